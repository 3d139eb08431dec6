"""The training loop: :func:`train_gail` (and :func:`train_gail_job` for worker processes), from the free functions
of the other modules of :mod:`cosurgeon.agents.gail`."""

from __future__ import annotations

import json
import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from cosurgeon.agents.gail.checkpoint import GAILPolicy, TrainingState, read_training_state, write_checkpoint
from cosurgeon.agents.gail.config import GAILConfig
from cosurgeon.agents.gail.discriminator import Discriminator, _vec_reward_wrapper, discriminator_step, expert_inputs
from cosurgeon.agents.gail.lazy import torch as _torch
from cosurgeon.agents.gail.normalizer import ObsNormalizer
from cosurgeon.agents.gail.rollout import (
    BehaviourCloning,
    Rollout,
    behaviour_cloning,
    collect_rollout,
    exploration_log_std,
    learning_rate,
    make_ppo,
    make_vec_env,
    set_exploration,
    set_learning_rate,
)
from cosurgeon.agents.gail.starts import StartStates, _start_from_obs, make_selector
from cosurgeon.agents.policy import Policy
from cosurgeon.agents.weights import ACTOR_JSON, actor_from_sb3, write_actor
from cosurgeon.data.demos import Trajectory
from cosurgeon.envs.observation import OBS_DIM
from cosurgeon.errors import optional_imports

if TYPE_CHECKING:
    from rich.progress import Progress

__all__ = ["evaluate_policy", "train_gail", "train_gail_job"]


def _demo_start(trajectories: Sequence[Trajectory]) -> dict[str, Any]:
    return dict(trajectories[0].options) or _start_from_obs(trajectories[0].observations[0])


def _eval_seeds(seed: int, n: int) -> list[int]:
    return list(range(10_000 + seed * 100, 10_000 + seed * 100 + n))


def evaluate_policy(
    policy: Policy,
    env_kwargs: dict[str, Any],
    starts: Sequence[dict[str, Any] | None],
    seeds: Sequence[int],
    clean: bool | None = None,
) -> float:
    """Fraction of episodes that succeed from the given (options, seed) starts.

    ``clean=True`` counts a success only without a failure event (the paper's success: "a transfer without
    failures"); None (default) does so only with the physical obstacle, the rule of ``GAILConfig(success="placed")``.
    """
    from cosurgeon.envs.peg_transfer import PegTransferEnv
    from cosurgeon.envs.rollout import rollout

    env = PegTransferEnv(**env_kwargs)
    if clean is None:
        clean = env.obstacle == "physical"  # at the obstacle a success counts only without a collision
    ok = 0
    for o, s in zip(starts, seeds, strict=True):
        res = rollout(env, policy, seed=s, options=o)
        ok += bool(res.success) and not (clean and res.failures)
    env.close()
    return ok / max(1, len(seeds))


def train_gail(
    trajectories: Sequence[Trajectory],
    config: GAILConfig,
    seed: int,
    out: Path,
    env_kwargs: dict[str, Any] | None = None,
    resume: bool = False,
    progress: bool = False,
) -> GAILPolicy:
    """Train a GAIL-family agent from demonstrations and write a checkpoint directory ``out``.

    Each iteration: the start selector begins the iteration, :func:`collect_rollout` (a PPO rollout and update),
    :func:`discriminator_step`, a few behaviour-cloning steps, the selector learns the episode outcomes; every
    ``eval_every`` iterations the policy is evaluated, kept if best, and the checkpoint written.

    Args:
        trajectories: the expert demonstrations.
        config: algorithm settings; ``config.variant`` selects GAIL, Random GAIL or tGAIL (:data:`SELECTORS`).
        seed: seeds PPO, the discriminator, start selection and evaluation.
        out: checkpoint directory (``checkpoint.json``, ``actor.json`` and ``actor.npz`` (the kept agent as plain
            weights), ``normalizer.json``; SB3's ``policy.zip`` (the kept agent, never read to act); for resume
            ``model.zip``, ``discriminator.pt``, ``state.json``).
        env_kwargs: keyword arguments of ``PegTransferEnv`` (target, obstacle, ...); defaults to the demonstrations'.
        resume: continue from the checkpoint in ``out`` if there is one.
        progress: show a progress bar.

    Raises:
        MissingExtraError: PyTorch or Stable-Baselines3 is not installed.
        CosurgeonError: with ``resume``, the checkpoint in ``out`` is corrupt or of another format.
    """
    run = _start_run(trajectories, config, seed, Path(out), env_kwargs, resume)
    iterations = math.ceil(config.total_timesteps / (config.n_envs * config.n_steps))
    with _progress_bar(config.variant, progress) as bar:
        task = bar.add_task("train", total=iterations, completed=run.state.iteration, status="")
        while run.state.iteration < iterations:
            rollout, stats = _iterate(run, iterations)
            if run.state.iteration % config.eval_every == 0 or run.state.iteration == iterations:
                success = _evaluate_and_save(run, rollout, stats, iterations)
                bar.update(task, status=f"random-start success {success:.2f}")
            bar.update(task, completed=run.state.iteration)
    run.ppo_env.close()
    _convert_old_run(run.out, config.variant)
    return GAILPolicy.load(run.out)


@dataclass
class _Run:
    """What one :func:`train_gail` run holds between iterations (built by :func:`_start_run`).

    ``rew_env``, ``ppo_env``, ``model`` and ``expert`` are SB3 and PyTorch objects, Any here (imported lazily).
    """

    config: GAILConfig
    seed: int
    out: Path
    env_kwargs: dict[str, Any]
    """``PegTransferEnv`` keyword arguments of the evaluations (and of the record); training adds its time limit."""
    n_demos: int
    normalizer: ObsNormalizer
    selector: StartStates
    disc: Discriminator
    rew_env: Any
    """The :class:`~cosurgeon.agents.gail.discriminator.DiscriminatorReward` wrapper the rollouts come from."""
    ppo_env: Any
    """What PPO trains on: ``rew_env``, or ``rew_env`` under ``VecNormalize`` (``config.reward_norm``)."""
    model: Any
    expert: Any
    """The discriminator's expert batch (:func:`expert_inputs`)."""
    bc_reg: BehaviourCloning
    rng: np.random.Generator
    """Start selection and discriminator minibatches."""
    state: TrainingState
    started: float
    """``time.perf_counter()`` when this run (not the checkpoint) began [s]."""
    demo_start: list[dict[str, Any]]
    """Reset options of the demonstrations' start (the demo-start evaluation)."""
    eval_seeds: list[int]
    """Seeds of the random-start evaluation episodes."""
    replay: list[Any] = field(default_factory=list)
    """The discriminator's generator replay (:attr:`GAILConfig.disc_replay`), in memory only."""


def _environments(
    trajectories: Sequence[Trajectory], config: GAILConfig, seed: int, train_kwargs: dict[str, Any]
) -> tuple[ObsNormalizer, StartStates, Discriminator, Any, Any, Any]:
    """The input map, start selector, discriminator, reward wrapper, PPO's env and a fresh PPO model of a run."""
    features = config.features
    if features == "task" and trajectories[0].observations.shape[1] > OBS_DIM:
        features = "task-obstacle"  # version 2 demonstrations: the agent sees the obstacle
    normalizer = ObsNormalizer.from_demos(trajectories, features)
    selector = make_selector(trajectories, config, train_kwargs)
    venv = make_vec_env(train_kwargs, selector, normalizer, config.n_envs, seed)
    disc = Discriminator(normalizer.dim, 5, config.disc_hidden, config.disc_lr, seed, config.reward_form)
    rew_env = _vec_reward_wrapper()(venv, disc, config.gamma, config.contact_penalty, config.success == "clean")
    ppo_env = rew_env
    if config.reward_norm:
        with optional_imports("learn", what="GAIL training"):
            from stable_baselines3.common.vec_env import VecNormalize
        ppo_env = VecNormalize(rew_env, norm_obs=False, norm_reward=True, gamma=config.gamma)
    return normalizer, selector, disc, rew_env, ppo_env, make_ppo(ppo_env, config, seed)


def _start_run(
    trajectories: Sequence[Trajectory],
    config: GAILConfig,
    seed: int,
    out: Path,
    env_kwargs: dict[str, Any] | None,
    resume: bool,
) -> _Run:
    """Build a run: fresh (behaviour cloning initialises the policy) or, with ``resume``, from the checkpoint."""
    torch = _torch()
    with optional_imports("learn", what="GAIL training"):
        from stable_baselines3 import PPO
        from stable_baselines3.common.logger import Logger

    from cosurgeon.data.demos import stack

    torch.set_num_threads(config.torch_threads)
    out.mkdir(parents=True, exist_ok=True)
    kwargs = dict(env_kwargs or {})
    kwargs.setdefault("target", "far")
    kwargs.setdefault("obstacle", "none")
    train_kwargs = dict(kwargs, time_limit=config.time_limit)
    normalizer, selector, disc, rew_env, ppo_env, model = _environments(trajectories, config, seed, train_kwargs)
    demo_obs, demo_act = stack(trajectories)
    demo_obs_n = normalizer(demo_obs)
    expert_in = expert_inputs(disc, demo_obs_n, demo_act, len(trajectories))
    rng = np.random.default_rng(seed)
    started = time.perf_counter()
    saved = read_training_state(out) if resume else None
    if saved is not None:
        state = TrainingState.from_json(saved)
        model = PPO.load(out / "model.zip", env=ppo_env, device="cpu")
        disc.net.load_state_dict(torch.load(out / "discriminator.pt", weights_only=True))
        selector.load_state_dict(saved.get("selector", {}))
        rng = np.random.default_rng([seed, state.iteration])
    else:
        state = TrainingState(bc_loss=behaviour_cloning(model, demo_obs_n, demo_act, config.bc_epochs, seed))
    bc_reg = BehaviourCloning(model, demo_obs_n, demo_act, 3e-4, seed + 1)
    # A logger of our own: otherwise every PPO.learn call makes a fresh SB3-<time> folder in the temp directory.
    model.set_logger(Logger(folder=None, output_formats=[]))
    return _Run(
        config, seed, out, kwargs, len(trajectories), normalizer, selector, disc, rew_env, ppo_env, model,
        expert_in, bc_reg, rng, state, started, [_demo_start(trajectories)], _eval_seeds(seed, config.eval_episodes),
    )  # fmt: skip


def _iterate(run: _Run, iterations: int) -> tuple[Rollout, dict[str, float]]:
    """One iteration: the schedules, a PPO rollout and update, the discriminator update, behaviour-cloning steps;
    the selector learns the episode outcomes. Returns the rollout and the update statistics."""
    config, model, state = run.config, run.model, run.state
    set_learning_rate(model, learning_rate(config, state.iteration, iterations))
    noise = exploration_log_std(config, state.iteration, iterations)
    if noise is not None:
        set_exploration(model, noise)
    run.selector.begin_iteration(run.rng)
    rollout = collect_rollout(model, run.rew_env)
    stats = discriminator_step(run.disc, run.expert, rollout, config, run.rng, run.replay)
    if config.bc_reg_steps:
        stats["bc_reg_loss"] = run.bc_reg.steps(config.bc_reg_steps)
    for start_id, success in rollout.finished:
        run.selector.record(start_id, success)
    state.iteration += 1
    return rollout, stats


def _evaluate_and_save(run: _Run, rollout: Rollout, stats: dict[str, float], iterations: int) -> float:
    """Evaluate the policy (a row of the curve), keep it if best, write the checkpoint; returns its random-start
    success."""
    config, state, model, out = run.config, run.state, run.model, run.out
    agent = GAILPolicy.from_model(model, run.normalizer, config.variant)
    eval_starts: list[dict[str, Any] | None] = [None] * len(run.eval_seeds)
    clean = True if config.success == "clean" else None
    row = {
        "iteration": state.iteration,
        "timesteps": state.iteration * (config.n_envs * config.n_steps),
        "seconds": state.elapsed_before + time.perf_counter() - run.started,
        "success_demo_start": evaluate_policy(agent, run.env_kwargs, run.demo_start, [run.seed], clean),
        "success_random": evaluate_policy(agent, run.env_kwargs, eval_starts, run.eval_seeds, clean),
        "train_success": rollout.success_rate,
        "episodes": len(rollout.finished),
        **stats,
    }
    state.curve.append(row)
    if not config.select_best or row["success_random"] >= state.best_score:
        state.best_score = row["success_random"]
        model.save(out / "policy.zip")  # SB3's copy, for SB3 tools; acting loads the plain weights
        write_actor(out, agent.actor, algo=config.variant, source="policy.zip")
    write_checkpoint(
        out,
        model=model,
        disc=run.disc,
        normalizer=run.normalizer,
        selector=run.selector,
        state=state,
        config=config,
        seed=run.seed,
        env_kwargs=run.env_kwargs,
        n_demos=run.n_demos,
        elapsed=state.elapsed_before + time.perf_counter() - run.started,
        final=state.iteration == iterations,
    )
    return row["success_random"]


def _progress_bar(variant: str, progress: bool) -> Progress:
    """The training progress bar (hidden unless ``progress``)."""
    from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn

    columns = [
        TextColumn(f"train {variant}"),
        BarColumn(),
        TextColumn("{task.completed}/{task.total} it"),
        TextColumn("{task.fields[status]}"),
        TimeElapsedColumn(),
        TimeRemainingColumn(),
    ]
    return Progress(*columns, disable=not progress)


def _convert_old_run(out: Path, variant: str) -> None:
    """A run begun before ``actor.npz`` existed: write the plain weights of its kept ``policy.zip``."""
    if not (out / ACTOR_JSON).is_file() and (out / "policy.zip").is_file():
        with optional_imports("learn", what="GAIL training"):
            from stable_baselines3 import PPO

        write_actor(out, actor_from_sb3(PPO.load(out / "policy.zip", device="cpu")), algo=variant, source="policy.zip")


def train_gail_job(
    trajectories: Sequence[Trajectory], config: GAILConfig, seed: int, out: Path, env_kwargs: dict[str, Any]
) -> float:
    """:func:`train_gail` with ``resume=True`` and no progress bar, for a worker process (its result pickles).

    Returns:
        The kept policy's evaluation success (``best_score`` of ``checkpoint.json``).
    """
    train_gail(trajectories, config, seed, out, env_kwargs=env_kwargs, resume=True, progress=False)
    return float(json.loads((Path(out) / "checkpoint.json").read_text()).get("best_score", math.nan))
