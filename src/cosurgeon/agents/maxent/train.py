"""Training the EG MaxEnt IRL agent: demonstrations -> grid model -> MaxEnt IRL reward -> epsilon-greedy q-table.

:func:`train_maxent_irl` returns the trained :class:`~cosurgeon.agents.maxent.policy.MaxEntIRLPolicy`;
:func:`train_and_evaluate_maxent_irl` also writes its checkpoint and runs it once from the demonstrations' start (what
``cosurgeon train maxent-irl`` reports).
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

from cosurgeon.agents.maxent.config import MaxEntIRLConfig
from cosurgeon.agents.maxent.mdp import maxent_irl
from cosurgeon.agents.maxent.policy import KeyPoses, MaxEntIRLPolicy
from cosurgeon.agents.maxent.qlearning import epsilon_greedy_q_learning
from cosurgeon.envs.grid import GridSpec, PegTransferMDP, grasp_release_indices
from cosurgeon.envs.observation import OBS_LAYOUT
from cosurgeon.errors import ConfigError

__all__ = ["Demonstration", "MaxEntIRLRun", "key_poses", "train_and_evaluate_maxent_irl", "train_maxent_irl"]


class Demonstration(Protocol):
    """What training reads of a demonstration (e.g. :class:`~cosurgeon.data.demos.Trajectory` or
    :class:`~cosurgeon.envs.rollout.EpisodeResult`)."""

    @property
    def observations(self) -> NDArray[np.float32]: ...  # (T + 1, 19)

    @property
    def actions(self) -> NDArray[np.float32]: ...  # (T, 5)


def key_poses(observations: Sequence[NDArray[np.float64]]) -> KeyPoses:
    """Where successful demonstrations grasp and release (means over them), from their observations (T + 1, 19).

    Raises:
        ConfigError: a demonstration does not grasp and release the block exactly once, or does not release it onto
            the goal peg.
    """
    grasp_tip, release_tip, grasp_off, release_h = [], [], [], []
    for i, obs in enumerate(observations):
        g = obs[:, OBS_LAYOUT["grasped"].start] > 0.5
        try:
            i_grasp, i_release = grasp_release_indices(g)
        except ConfigError as exc:
            raise ConfigError(f"trajectory {i}: {exc}") from None
        final = obs[-1]
        if np.linalg.norm(final[OBS_LAYOUT["block_pos"]][:2] - final[OBS_LAYOUT["goal_pos"]][:2]) > 0.002:
            raise ConfigError(f"trajectory {i} does not release the block onto the goal peg; use successful demos")
        grasp_tip.append(obs[i_grasp, OBS_LAYOUT["tip_pos"]])
        grasp_off.append(-obs[i_grasp, OBS_LAYOUT["block_rel"]])
        release_tip.append(obs[i_release, OBS_LAYOUT["tip_pos"]])
        release_h.append(
            obs[i_release, OBS_LAYOUT["tip_pos"].start + 2] - obs[i_release, OBS_LAYOUT["goal_pos"].start + 2]
        )

    def mean3(v: list[NDArray[np.float64]]) -> tuple[float, float, float]:
        m = np.mean(v, axis=0)
        return float(m[0]), float(m[1]), float(m[2])

    return KeyPoses(mean3(grasp_tip), mean3(release_tip), mean3(grasp_off), float(np.mean(release_h)))


def train_maxent_irl(
    trajectories: Sequence[Demonstration], config: MaxEntIRLConfig | None = None, seed: int = 0
) -> MaxEntIRLPolicy:
    """Train the EG MaxEnt IRL agent on successful demonstrations.

    Steps: read the grasp and release poses off the demonstrations (:class:`KeyPoses`); build the grid model
    (:class:`PegTransferMDP`) with the grasp and place cells there; discretise every demonstration into a state path;
    recover reward weights with :func:`maxent_irl`; train a q-table on the learned reward with
    :func:`epsilon_greedy_q_learning`.

    Args:
        trajectories: demonstrations with ``.observations`` (T + 1, 19) and ``.actions`` (T, 5), e.g.
            :class:`~cosurgeon.envs.rollout.EpisodeResult`; each must grasp once and release onto the goal peg.
        config: hyper-parameters.
        seed: seeds Q-learning (the IRL step is deterministic).

    Raises:
        ConfigError: no demonstrations, or one that is not a clean success.
    """
    t0 = time.perf_counter()
    cfg = config or MaxEntIRLConfig()
    obs = [np.asarray(t.observations, dtype=np.float64) for t in trajectories]
    if not obs:
        raise ConfigError("train_maxent_irl needs at least one demonstration")
    for i, o in enumerate(obs):
        if o.ndim != 2 or o.shape[1] != 19 or o.shape[0] < 3:
            raise ConfigError(f"trajectory {i}: observations must have shape (T + 1, 19), got {o.shape}")
    kp = key_poses(obs)
    grid = GridSpec.from_cell_size(cfg.workspace_low, cfg.workspace_high, cfg.cell_size)
    mdp = PegTransferMDP(grid, grid.cell_of(kp.grasp_tip), grid.cell_of(kp.release_tip))
    demos = [mdp.demo_states(o) for o in obs]
    longest = max(len(d) for d in demos)
    horizon = cfg.horizon if cfg.horizon is not None else longest + cfg.horizon_margin
    if horizon < longest:
        raise ConfigError(f"horizon {horizon} is shorter than the longest discretised demonstration ({longest})")
    P = mdp.transitions()
    F = mdp.features()
    theta, history = maxent_irl(P, F, demos, horizon, cfg.irl_lr, cfg.irl_iterations, l2=cfg.irl_l2)
    reward = np.asarray(F @ theta).ravel()
    if cfg.q_starts == "demo":
        initial = np.bincount([d[0] for d in demos], minlength=mdp.n_states) / len(demos)
    else:
        initial = np.zeros(mdp.n_states)
        initial[: mdp.n_cells] = 1.0 / mdp.n_cells
    q = epsilon_greedy_q_learning(
        P,
        reward,
        rng=np.random.default_rng(seed),
        episodes=cfg.q_episodes,
        max_steps=cfg.q_max_steps,
        epsilon=cfg.q_epsilon,
        alpha=cfg.q_alpha,
        gamma=cfg.q_gamma,
        initial=initial,
        q_init=float(reward.max()) / (1.0 - cfg.q_gamma) if cfg.q_optimistic else 0.0,
    )
    curve = [{"iteration": h.iteration, "log_likelihood": h.log_likelihood, "grad_norm": h.grad_norm} for h in history]
    return MaxEntIRLPolicy(
        mdp,
        q,
        theta,
        kp,
        cfg,
        seed=seed,
        curve=curve,
        train_time_s=time.perf_counter() - t0,
        horizon=horizon,
        n_demos=len(obs),
    )


@dataclass(frozen=True)
class MaxEntIRLRun:
    """What :func:`train_and_evaluate_maxent_irl` did."""

    policy: MaxEntIRLPolicy
    """The trained (or, when resumed, loaded) agent."""
    checkpoint: Path
    """Its checkpoint directory."""
    demo_start_success: bool
    """Whether the agent succeeded in one episode from the first demonstration's start."""
    demo_start_steps: int
    """Steps of that episode."""
    trained: bool
    """False when an existing checkpoint was reused (``resume=True``)."""


def train_and_evaluate_maxent_irl(
    trajectories: Sequence[Demonstration],
    out: str | Path,
    seed: int = 0,
    config: MaxEntIRLConfig | None = None,
    env_kwargs: dict[str, Any] | None = None,
    resume: bool = False,
) -> MaxEntIRLRun:
    """Train EG MaxEnt IRL, write its checkpoint to ``out``, and run it once from the demonstrations' start.

    The evaluation episode is ``reset(seed=seed, options=<the first demonstration's start options>)`` in a
    ``PegTransferEnv(**env_kwargs)``, as ``cosurgeon train maxent-irl`` reports it.

    Args:
        trajectories: the demonstrations (:class:`Demonstration`, e.g. :class:`~cosurgeon.data.demos.Trajectory`, whose
            reset ``options`` the evaluation episode starts from).
        out: checkpoint directory.
        seed: seeds Q-learning and the evaluation episode.
        config: hyper-parameters (default :class:`MaxEntIRLConfig`).
        env_kwargs: keyword arguments of ``PegTransferEnv`` (target, obstacle), e.g.
            :func:`~cosurgeon.data.demos.demos_env_kwargs`; default the env's.
        resume: reuse a checkpoint already in ``out`` instead of training again.

    Raises:
        ConfigError: no demonstrations, one that is not a clean success, or (with ``resume``) a corrupt checkpoint.
    """
    from cosurgeon.envs.peg_transfer import PegTransferEnv
    from cosurgeon.envs.rollout import rollout

    if not trajectories:
        raise ConfigError("train_and_evaluate_maxent_irl needs at least one demonstration")
    ck = Path(out)
    trained = not (resume and (ck / "checkpoint.json").is_file())
    if trained:
        policy = train_maxent_irl(trajectories, config, seed)
        policy.save(ck)
    else:
        policy = MaxEntIRLPolicy.load(ck)
    options = dict(getattr(trajectories[0], "options", None) or {}) or None
    env = PegTransferEnv(**(env_kwargs or {}))
    try:
        episode = rollout(env, policy, seed=seed, options=options)
    finally:
        env.close()
    return MaxEntIRLRun(policy, ck, bool(episode.success), int(episode.steps), trained)
