"""GAIL, Random GAIL and tGAIL on Stable-Baselines3 PPO, built from free functions.

The generator is SB3's PPO, unmodified. The adversarial part lives around it:

- :class:`Discriminator` ``D(s, a)``: an MLP giving the logit of "this pair comes from the expert";
- :func:`update_discriminator`: binary cross-entropy steps, expert pairs labelled 1 and generator pairs 0;
- :class:`DiscriminatorReward`: a ``VecEnvWrapper`` that replaces the env reward with ``-log(1 - D(s, a))``;
- :class:`StartStates` and the selectors :class:`DemoStarts` (GAIL), :class:`UniformStarts` (Random GAIL) and
  :class:`TransverseStarts` (tGAIL): where each training episode starts; :data:`SELECTORS` maps each variant to
  its selector's factory;
- :func:`train_gail`: the loop, from free functions. :func:`collect_rollout` is one PPO rollout-and-update
  (``PPO.learn`` over one rollout, from fresh episodes), :func:`discriminator_step` the discriminator updates on that
  rollout, then the start selector learns the episode outcomes; :func:`write_checkpoint` writes the training
  checkpoint, tagged :data:`CHECKPOINT_FORMAT` (:func:`check_checkpoint_format` refuses another format).

The loop uses only SB3's public API; where SB3 has no public way (starting a rollout from fresh episodes, setting
the learning rate of a model in training), :func:`collect_rollout` and :func:`set_learning_rate` say how they do it,
and pyproject.toml pins the SB3 versions that this was tested with.

**Absorbing states.** ``-log(1 - D)`` is positive, so a generator would rather never finish: success terminates
the episode and ends the reward. Following Kostrikov et al. (2019, "Discriminator-Actor-Critic"), the discriminator
also sees an absorbing pair ``(s_abs, 0)``, which is a zero observation with an extra flag of 1. The expert's
demonstrations end in it, and so do the generator's successful episodes. A terminating step earns
``gamma / (1 - gamma) * r(s_abs)`` on top, which is the discounted value of staying absorbed for ever. Truncated
episodes bootstrap as usual.

**Inputs and regularisation** (the same for all variants): the policy and ``D`` see the task-frame features of
:mod:`cosurgeon.agents.features`; ``D`` has a zero-centred gradient penalty; behaviour cloning initialises the policy
and a few BC steps follow each PPO update; the PPO learning rate decays linearly; the kept agent (``actor.npz``) is
the evaluated policy with the best random-start success.

**tGAIL (Algorithm 1 of the paper).** There are candidate start points ``phi``. They are states along the expert
trajectories (every ``traj_stride``-th step; approach states with the block on its peg and transfer states with it
held) plus a coarse grid of tool poses over the start box: x, y, z points times tool yaws. Each candidate ``j`` keeps a
running failure-rate estimate ``f_j``, an exponential moving average of the outcomes of the episodes that started
there: ``f_j <- (1 - beta) f_j + beta * failed``. An episode counts as failed when it ends without success. Untried
candidates have ``f_j = 1``. Candidates are ranked worst first: highest ``f_j``, then least tried, then lowest index.
Each iteration the GAIL update ``min_G max_D V(D, G)`` is made on episodes that start from the worst points:

- ``rule="argmax"`` (the paper's rule, literally): every episode of the iteration starts from ``phi_i = argmax_j f_j``;
- ``rule="argmax-batch"`` (the default): each of the ``n_envs`` parallel environments starts from one of the
  ``n_envs`` worst candidates (``argmax`` over a vectorised rollout; with one environment it is ``argmax``);
- ``rule="prioritised"``: each episode draws its start with probability proportional to ``f_j + 0.05``.
"""

from __future__ import annotations

import dataclasses
import functools
import itertools
import json
import math
import os
import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from numpy.typing import NDArray

from cosurgeon.agents.features import (
    TASK_FEATURE_DIM,
    TASK_OBSTACLE_FEATURE_DIM,
    obstacle_task_features,
    task_features,
)
from cosurgeon.agents.weights import ACTOR_JSON, Actor, actor_from_sb3, file_stamp, read_actor, write_actor
from cosurgeon.data.demos import Trajectory
from cosurgeon.envs.observation import OBS_DIM, OBS_LAYOUT, extend_observation, obstacle_descriptor
from cosurgeon.errors import ConfigError, CosurgeonError, optional_imports, require
from cosurgeon.provenance import run_record, write_json

__all__ = [
    "CHECKPOINT_FORMAT",
    "SELECTORS",
    "VARIANTS",
    "DemoStarts",
    "Discriminator",
    "GAILConfig",
    "GAILPolicy",
    "Rollout",
    "SelectorContext",
    "StartStates",
    "TrainingState",
    "TransverseStarts",
    "UniformStarts",
    "check_checkpoint_format",
    "collect_rollout",
    "discriminator_step",
    "expert_inputs",
    "make_ppo",
    "make_selector",
    "make_vec_env",
    "read_training_state",
    "train_gail",
    "train_gail_job",
    "update_discriminator",
    "write_checkpoint",
]

VARIANTS: tuple[str, ...] = ("gail", "random-gail", "tgail")
#: tGAIL start-selection rules (see :class:`TransverseStarts`).
TGAIL_RULES: tuple[str, ...] = ("argmax", "argmax-batch", "prioritised")


def _torch() -> Any:
    return require("torch", "learn", what="GAIL")


@dataclass
class GAILConfig:
    """Configuration of the GAIL family. Defaults are sized for 2 CPU cores (see ``cosurgeon train --help``)."""

    variant: str = "gail"
    """``gail`` (episodes start where the demonstrations start), ``random-gail`` (uniformly random starts) or
    ``tgail`` (the worst start point, Algorithm 1)."""
    total_timesteps: int = 300_000
    """Environment steps of generator experience."""
    n_envs: int = 8
    """Parallel environments (one process, SB3 DummyVecEnv)."""
    n_steps: int = 160
    """Steps per environment per rollout; a rollout has ``n_envs * n_steps`` steps. At least the training episode
    length (``time_limit / control_dt``), so that every environment finishes an episode in every rollout."""
    batch_size: int = 256
    """PPO minibatch size."""
    n_epochs: int = 5
    """PPO epochs per rollout."""
    learning_rate: float = 3e-4
    """PPO learning rate."""
    gamma: float = 0.98
    """Discount factor."""
    gae_lambda: float = 0.95
    """GAE lambda."""
    ent_coef: float = 0.0
    """PPO entropy coefficient."""
    clip_range: float = 0.2
    """PPO clip range."""
    net_arch: tuple[int, ...] = (128, 128)
    """Hidden layers of the policy and value networks."""
    log_std_init: float = -1.2
    """Initial log standard deviation of the Gaussian policy."""
    bc_epochs: int = 200
    """Behaviour-cloning epochs that initialise the policy mean on the demonstrations (0 disables). The same for
    all variants, so the comparison starts from the same initial settings."""
    disc_hidden: tuple[int, ...] = (128, 128)
    """Hidden layers of the discriminator."""
    disc_lr: float = 3e-4
    """Discriminator learning rate (Adam)."""
    disc_updates: int = 8
    """Discriminator minibatch steps per iteration."""
    disc_batch: int = 256
    """Discriminator minibatch size (per class)."""
    time_limit: float = 15.0
    """Length of training episodes [s]."""
    eval_every: int = 10
    """Evaluate (and checkpoint) every this many iterations."""
    eval_episodes: int = 40
    """Seeded random starts per evaluation (plus one from the demonstrations' start). Their seeds are not the
    generalisation test's."""
    select_best: bool = True
    """Keep, as the trained agent (``actor.npz``; SB3's copy ``policy.zip``), the evaluated policy with the highest
    random-start success (ties go to the later one); otherwise the final policy. Applies to every variant alike."""
    lr_final_fraction: float = 0.1
    """The PPO learning rate falls linearly from ``learning_rate`` to this fraction of it over training."""
    tgail_rule: str = "argmax-batch"
    """tGAIL start selection: ``argmax`` (the paper's rule: every episode of an iteration starts from the worst
    candidate), ``argmax-batch`` (each of the ``n_envs`` parallel episodes starts from one of the ``n_envs`` worst
    candidates: ``n_envs`` worst points per iteration instead of one) or ``prioritised`` (sampling by failure
    rate)."""
    tgail_beta: float = 0.3
    """tGAIL running failure-rate update weight."""
    tgail_grid: tuple[int, int, int, int] = (4, 3, 2, 4)
    """tGAIL coarse grid over the start space: x, y and z points over the start box, and tool yaws. The yaws are the
    centres of equal bins of [-pi/2, pi/2), which is every jaw orientation (the jaws are symmetric)."""
    tgail_stride: int = 6
    """tGAIL: every this many steps along each expert trajectory becomes a candidate."""
    torch_threads: int = 1
    """PyTorch CPU threads (small networks run fastest on one)."""
    features: str = "task"
    """Input of the policy and the discriminator: ``task`` (the task-frame features of
    :mod:`cosurgeon.agents.features`) or ``raw`` (the 19-D observation, standardised by the demonstrations). With
    demonstrations of version 2 observations (``cosurgeon demos record --obstacle-poses random``), ``task`` becomes
    ``task-obstacle``: the same features plus the obstacle's, so the agent knows where the obstacle stands."""
    disc_grad_penalty: float = 10.0
    """Weight of the zero-centred gradient penalty on the discriminator at points between expert and generator
    inputs (Gulrajani et al. 2017; Thanh-Tung et al. 2019). It keeps ``D`` smooth, so its reward keeps pointing
    towards the expert instead of saturating; 0 disables it."""
    bc_reg_steps: int = 64
    """Behaviour-cloning minibatch steps on the demonstrations after every PPO update (0 disables): a BC term that
    keeps the generator near the demonstrated actions on the demonstrated states (Jena et al. 2020). The same for all
    variants. 64 fixes the late-training collapse that 4 (the default until 2026-12-17, with which the shipped agents
    were trained) left: the policy's mean stopped releasing the block on the goal peg (docs/learning.md)."""
    disc_replay: int = 0
    """Late-collapse remedy (off by default): the discriminator's generator batch also holds the generator pairs of
    the last ``disc_replay`` iterations (a FIFO replay of older generator samples, as in Shrivastava et al. 2017), so
    that ``D`` keeps penalising behaviour the generator showed before and could drift back to. The buffer lives in
    memory: a resumed run starts it empty."""
    reward_norm: bool = False
    """Late-collapse remedy (off by default): scale the discriminator reward by the running standard deviation of the
    discounted return, with SB3's ``VecNormalize(norm_obs=False, norm_reward=True)``, so that the small differences
    of a near-0.5 ``D`` are not drowned by the constant part. Its statistics live in memory: a resumed run restarts
    them."""
    reward_form: str = "gail"
    """Late-collapse remedy: the generator's reward. ``gail`` (the default): ``-log(1 - D)``, which is positive on
    every step (the hypothesis this tests: holding on then pays about as well as finishing). ``logit``:
    ``log D - log(1 - D)`` (as in Kostrikov et al.'s DAC), zero where ``D = 0.5``. Measured over three tGAIL seeds it
    changed nothing (docs/learning.md)."""
    log_std_final: float | None = None
    """Late-collapse remedy (off by default): anneal the generator's exploration noise. The Gaussian policy's log
    standard deviation is then not learned but set each iteration, linearly from ``log_std_init`` to this value, so
    that the policy learns to succeed with the little noise it ends with, and its mean (the deployed agent) is what it
    was trained to be. See docs/learning.md: the collapsed policies succeed when sampled and fail at their mean."""
    contact_penalty: float = 0.0
    """Obstacle-aware training (off by default): subtracted from the generator's reward on every step with a
    collision or an obstacle contact event, beside the discriminator's reward. 0 leaves the discriminator alone to
    teach the detour."""
    tgail_obstacle_poses: int = 3
    """tGAIL with randomised obstacle poses: each grid start point is a candidate at this many obstacle poses (the
    nominal one and opposite corners of :data:`~cosurgeon.sim.scene.OBSTACLE_POSE_RANGE`), so the worst-start set
    spans obstacle configurations. Trajectory candidates keep their demonstration's pose."""
    target_kl: float | None = None
    """Late-collapse remedy (off by default): PPO's ``target_kl``; an update stops its epochs early once the
    approximate KL divergence from the rollout's policy exceeds 1.5 times this, which bounds how far one noisy update
    moves the policy."""

    def __post_init__(self) -> None:
        if self.variant not in VARIANTS:
            raise ConfigError(f"unknown GAIL variant {self.variant!r}; use one of {', '.join(VARIANTS)}")
        if self.tgail_rule not in TGAIL_RULES:
            raise ConfigError(f"tgail_rule must be one of {', '.join(TGAIL_RULES)}, not {self.tgail_rule!r}")
        if self.features not in ("task", "raw"):
            raise ConfigError(f"features must be 'task' or 'raw', not {self.features!r}")
        if self.disc_grad_penalty < 0 or self.bc_reg_steps < 0 or self.disc_replay < 0 or self.contact_penalty < 0:
            raise ConfigError("disc_grad_penalty, bc_reg_steps, disc_replay and contact_penalty must be >= 0")
        if self.reward_form not in REWARD_FORMS:
            raise ConfigError(f"reward_form must be one of {', '.join(REWARD_FORMS)}, not {self.reward_form!r}")
        if self.tgail_obstacle_poses < 1:
            raise ConfigError("tgail_obstacle_poses must be at least 1")
        if self.target_kl is not None and not self.target_kl > 0:
            raise ConfigError(f"target_kl must be > 0 (or None), not {self.target_kl!r}")
        for name in (
            "total_timesteps",
            "n_envs",
            "n_steps",
            "batch_size",
            "n_epochs",
            "disc_updates",
            "disc_batch",
            "eval_every",
            "eval_episodes",
        ):
            if getattr(self, name) < 1:
                raise ConfigError(f"{name} must be at least 1")
        if not 0 < self.lr_final_fraction <= 1:
            raise ConfigError("lr_final_fraction must be in (0, 1]")
        if not 0 < self.gamma < 1:
            raise ConfigError("gamma must be in (0, 1)")
        if self.n_steps < round(self.time_limit / 0.1):
            raise ConfigError("n_steps must cover a whole training episode: n_steps >= time_limit / control_dt")

    def with_overrides(self, pairs: Iterable[str | tuple[str, str]]) -> GAILConfig:
        """A copy with fields set from text, as ``cosurgeon train --set KEY=VALUE`` gives them.

        Each value is read as the type of the field's current value: ``true``/``false``/``1``/``0`` for a bool,
        comma-separated items for a tuple (``net_arch=64,64``), else the int, float or str itself. ``variant`` is
        not a field one overrides (pick the learner instead). The copy is validated as a new config is.

        Args:
            pairs: ``"KEY=VALUE"`` strings or ``(KEY, VALUE)`` pairs (as :func:`~cosurgeon.agents.sweep.variant_grid`
                gives them); a later one for the same key wins.

        Raises:
            ConfigError: one line naming the item: not ``KEY=VALUE``, an unknown key, a value that is not of the
                field's type, or a combination the config refuses.

        Example:
            >>> cfg = GAILConfig(variant="tgail").with_overrides(["tgail_rule=prioritised", ("net_arch", "64,64")])
            >>> cfg.tgail_rule, cfg.net_arch, cfg.variant
            ('prioritised', (64, 64), 'tgail')
        """
        names = {f.name for f in dataclasses.fields(self)} - {"variant"}
        values: dict[str, Any] = {}
        for item in pairs:
            if isinstance(item, str):
                key, sep, raw = item.partition("=")
                text = item
            else:
                (key, raw), sep = item, "="
                text = f"{key}={raw}"
            if not sep or key not in names:
                raise ConfigError(
                    f"{text!r}: expected KEY=VALUE with KEY a GAILConfig field ({', '.join(sorted(names))})"
                )
            current = getattr(self, key)
            if key in _OPTIONAL_FLOATS:
                current = None  # parsed as "none" or a float, whatever the current value
            try:
                values[key] = _parse_like(current, raw)
            except ValueError:
                raise ConfigError(f"{text!r}: {raw!r} is not a valid {type(current).__name__}") from None
        return dataclasses.replace(self, **values)

    @classmethod
    def quick(cls, variant: str) -> GAILConfig:
        """A tiny budget for CI smoke runs (two rollouts; the agent will not be good)."""
        base = cls(variant=variant)
        return cls(
            variant=variant,
            total_timesteps=2 * base.n_envs * base.n_steps,
            eval_every=2,
            eval_episodes=2,
            bc_epochs=5,
        )


#: GAILConfig fields that are a float or None.
_OPTIONAL_FLOATS = frozenset({"target_kl", "log_std_final"})


def _parse_like(current: Any, raw: str) -> Any:
    """``raw`` read as the type of ``current`` (see :meth:`GAILConfig.with_overrides`); ValueError if it is not."""
    if current is None:  # an optional float (target_kl): "none" keeps it off
        return None if raw.lower() in ("none", "null", "") else float(raw)
    if isinstance(current, bool):
        if raw.lower() not in ("true", "false", "1", "0"):
            raise ValueError(raw)
        return raw.lower() in ("true", "1")
    if isinstance(current, tuple):
        return tuple(type(current[0])(v) for v in raw.split(","))
    return type(current)(raw)


# --------------------------------------------------------------------------------------------- normalisation
@dataclass(frozen=True)
class ObsNormalizer:
    """The learners' input map. ``kind="raw"``: ``(obs - mean) / std`` with statistics of the demonstrations;
    ``kind="task"``: :func:`~cosurgeon.agents.features.task_features` (``mean``/``std`` unused);
    ``kind="task-obstacle"``: :func:`~cosurgeon.agents.features.obstacle_task_features`, which needs version 2
    observations (25,). ``task`` and ``raw`` read the first 19 values of a version 2 observation."""

    mean: NDArray[np.float32]  # (19,)
    std: NDArray[np.float32]  # (19,)
    kind: str = "raw"

    @classmethod
    def from_demos(cls, trajectories: Sequence[Trajectory], kind: str = "raw") -> ObsNormalizer:
        """Statistics of all demonstration observations; ``std`` is floored at 1 cm / 0.1 rad scale."""
        obs = np.concatenate([t.observations for t in trajectories]).astype(np.float64)
        return cls(obs.mean(0).astype(np.float32), np.maximum(obs.std(0), 0.01).astype(np.float32), kind)

    @property
    def dim(self) -> int:
        """Size of the mapped input."""
        if self.kind == "task":
            return TASK_FEATURE_DIM
        if self.kind == "task-obstacle":
            return TASK_OBSTACLE_FEATURE_DIM
        return int(self.mean.shape[0])

    @property
    def obs_version(self) -> int:
        """The observation version the map needs (2 for ``task-obstacle``, else 1)."""
        return 2 if self.kind == "task-obstacle" else 1

    def __call__(self, obs: NDArray[np.floating]) -> NDArray[np.float32]:
        if self.kind == "task":
            return task_features(obs)
        if self.kind == "task-obstacle":
            return obstacle_task_features(obs)
        o = np.asarray(obs, dtype=np.float32)[..., : self.mean.shape[0]]
        return ((o - self.mean) / self.std).astype(np.float32)

    def to_json(self) -> dict[str, Any]:
        """JSON-ready form (``normalizer.json``)."""
        return {"kind": self.kind, "mean": self.mean.tolist(), "std": self.std.tolist()}

    @classmethod
    def from_json(cls, d: dict[str, Any]) -> ObsNormalizer:
        """Inverse of :meth:`to_json`; files without ``kind`` are ``raw``."""
        return cls(np.asarray(d["mean"], np.float32), np.asarray(d["std"], np.float32), str(d.get("kind", "raw")))


class NormalizeObs(gym.ObservationWrapper):
    """Applies an :class:`ObsNormalizer` to the observations."""

    def __init__(self, env: gym.Env[Any, Any], normalizer: ObsNormalizer) -> None:
        super().__init__(env)
        self.normalizer = normalizer
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, (normalizer.dim,), np.float32)

    def observation(self, observation: Any) -> NDArray[np.float32]:
        return self.normalizer(observation)


# ------------------------------------------------------------------------------------------------ start states
def _start_from_obs(obs: NDArray[np.floating]) -> dict[str, Any]:
    """Reset options that recreate the state of observation ``obs`` (tool pose, and the block held or on its peg)."""
    tip = [float(v) for v in obs[OBS_LAYOUT["tip_pos"]]]
    opts: dict[str, Any] = {"tip_pos": tip, "tip_yaw": float(obs[OBS_LAYOUT["tip_yaw"]][0])}
    if obs[OBS_LAYOUT["grasped"]][0] > 0.5:
        opts["grasped"] = True
    if len(obs) > OBS_DIM and obs[23] > 0.5:  # a version 2 observation with a physical obstacle: keep its pose
        opts["obstacle_pose"] = [float(obs[19]), float(obs[20]), float(obs[22])]
    return opts


class StartStates:
    """Chooses the start state of each training episode. Subclasses override :meth:`sample` and may learn."""

    name = "base"

    def sample(self, rng: np.random.Generator) -> tuple[int, dict[str, Any] | None]:
        """(candidate id, reset options) of the next episode; options None means the env's random start."""
        raise NotImplementedError

    def begin_iteration(self, rng: np.random.Generator) -> None:
        """Called once before each rollout."""

    def record(self, start_id: int, success: bool) -> None:
        """Called with the outcome of each finished training episode."""

    def state_dict(self) -> dict[str, Any]:
        """JSON-ready state for checkpoints."""
        return {}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore :meth:`state_dict`."""


class DemoStarts(StartStates):
    """GAIL: every episode starts where a demonstration started (chosen uniformly among them)."""

    name = "demo"

    def __init__(self, trajectories: Sequence[Trajectory]) -> None:
        self.starts = [t.options or _start_from_obs(t.observations[0]) for t in trajectories]

    def sample(self, rng: np.random.Generator) -> tuple[int, dict[str, Any] | None]:
        i = int(rng.integers(len(self.starts)))
        return i, dict(self.starts[i])


class UniformStarts(StartStates):
    """Random GAIL: every episode starts from the env's uniformly random start state."""

    name = "uniform"

    def sample(self, rng: np.random.Generator) -> tuple[int, dict[str, Any] | None]:
        return -1, None


class TransverseStarts(StartStates):
    """tGAIL: candidates along the expert trajectories plus a grid; the worst one is trained on (see module doc)."""

    name = "transverse"

    def __init__(
        self,
        trajectories: Sequence[Trajectory],
        start_low: Sequence[float],
        start_high: Sequence[float],
        grid: tuple[int, int, int, int] = (4, 3, 2, 4),
        stride: int = 6,
        beta: float = 0.3,
        rule: str = "argmax",
        is_clear: Callable[..., bool] | None = None,
        batch: int = 1,
        obstacle_poses: Sequence[Sequence[float]] = (),
    ) -> None:
        self.candidates: list[dict[str, Any]] = []
        for t in trajectories:
            for k in range(0, len(t), max(1, stride)):
                self.candidates.append(_start_from_obs(t.observations[k]))
        lo, hi = np.asarray(start_low, dtype=np.float64), np.asarray(start_high, dtype=np.float64)
        axes = [np.linspace(lo[i], hi[i], grid[i]) for i in range(3)]
        n_yaw = grid[3] if len(grid) > 3 else 1
        yaws = -math.pi / 2 + (np.arange(n_yaw) + 0.5) * math.pi / n_yaw
        for x, y, z in itertools.product(*axes):
            p = np.array([x, y, z])
            if not obstacle_poses:
                if is_clear is None or is_clear(p):
                    self.candidates.extend({"tip_pos": p.tolist(), "tip_yaw": float(w)} for w in yaws)
                continue
            for pose in obstacle_poses:  # obstacle_poses: the worst-start set spans obstacle configurations
                if is_clear is None or is_clear(p, pose):
                    self.candidates.extend(
                        {"tip_pos": p.tolist(), "tip_yaw": float(w), "obstacle_pose": list(pose)} for w in yaws
                    )
        self.failure = np.ones(len(self.candidates))
        self.tries = np.zeros(len(self.candidates), dtype=np.int64)
        self.beta, self.rule, self.batch = float(beta), rule, int(batch)
        self.current = 0
        self._worst, self._cursor = [0], 0

    def ranking(self) -> NDArray[np.int64]:
        """Candidate indices from worst to best: highest failure rate first, then least tried, then lowest index."""
        return np.lexsort((np.arange(len(self.failure)), self.tries, -self.failure))

    def begin_iteration(self, rng: np.random.Generator) -> None:
        order = self.ranking()
        self.current = int(order[0])
        self._worst = [int(i) for i in order[: max(1, self.batch)]]
        self._cursor = 0

    def sample(self, rng: np.random.Generator) -> tuple[int, dict[str, Any] | None]:
        if self.rule == "prioritised":
            p = self.failure + 0.05
            i = int(rng.choice(len(p), p=p / p.sum()))
        elif self.rule == "argmax-batch":
            i = self._worst[self._cursor % len(self._worst)]
            self._cursor += 1
        else:
            i = self.current
        return i, dict(self.candidates[i])

    def record(self, start_id: int, success: bool) -> None:
        if 0 <= start_id < len(self.failure):
            self.tries[start_id] += 1
            self.failure[start_id] += self.beta * ((0.0 if success else 1.0) - self.failure[start_id])

    def state_dict(self) -> dict[str, Any]:
        return {"failure": self.failure.tolist(), "tries": self.tries.tolist(), "current": self.current}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        if len(state.get("failure", [])) == len(self.failure):
            self.failure = np.asarray(state["failure"], dtype=np.float64)
            self.tries = np.asarray(state["tries"], dtype=np.int64)
            self.current = int(state.get("current", 0))


class StartStateWrapper(gym.Wrapper):
    """On a reset without options, draws the start from a :class:`StartStates` selector and tags the episode."""

    def __init__(self, env: gym.Env[Any, Any], selector: StartStates, seed: int) -> None:
        super().__init__(env)
        self.selector = selector
        self.rng = np.random.default_rng(seed)
        self.start_id = -1

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[Any, dict[str, Any]]:
        if options is None:
            self.start_id, options = self.selector.sample(self.rng)
        obs, info = self.env.reset(seed=seed, options=options)
        info["start_id"] = self.start_id
        return obs, info

    def step(self, action: Any) -> tuple[Any, Any, bool, bool, dict[str, Any]]:
        obs, reward, terminated, truncated, info = self.env.step(action)
        info["start_id"] = self.start_id
        return obs, reward, terminated, truncated, info


# ---------------------------------------------------------------------------------------------- discriminator
def _mlp(torch: Any, sizes: Sequence[int]) -> Any:
    layers: list[Any] = []
    for a, b in itertools.pairwise(sizes[:-1]):
        layers += [torch.nn.Linear(a, b), torch.nn.Tanh()]
    layers.append(torch.nn.Linear(sizes[-2], sizes[-1]))
    return torch.nn.Sequential(*layers)


#: The generator's reward from the discriminator (:attr:`GAILConfig.reward_form`).
REWARD_FORMS: tuple[str, ...] = ("gail", "logit")


class Discriminator:
    """``D(s, a)``: an MLP on (normalised observation, action, absorbing flag) giving the expert logit."""

    def __init__(
        self, obs_dim: int, act_dim: int, hidden: Sequence[int], lr: float, seed: int, reward_form: str = "gail"
    ) -> None:
        if reward_form not in REWARD_FORMS:
            raise ConfigError(f"reward_form must be one of {', '.join(REWARD_FORMS)}, not {reward_form!r}")
        torch = _torch()
        torch.manual_seed(seed)
        self.torch = torch
        self.reward_form = reward_form
        self.net = _mlp(torch, [obs_dim + act_dim + 1, *hidden, 1])
        self.opt = torch.optim.Adam(self.net.parameters(), lr=lr)
        self.obs_dim, self.act_dim = obs_dim, act_dim

    def inputs(self, obs: NDArray[np.floating], act: NDArray[np.floating], absorbing: float = 0.0) -> Any:
        """Network input batch from (N, obs_dim) observations and (N, act_dim) actions."""
        n = obs.shape[0]
        x = np.concatenate([obs, np.clip(act, -1, 1), np.full((n, 1), absorbing)], axis=1)
        return self.torch.as_tensor(x, dtype=self.torch.float32)

    def absorbing(self, n: int = 1) -> Any:
        """The absorbing pair, repeated n times."""
        x = np.zeros((n, self.obs_dim + self.act_dim + 1), dtype=np.float32)
        x[:, -1] = 1.0
        return self.torch.as_tensor(x)

    def reward(self, x: Any) -> NDArray[np.float64]:
        """The generator's reward for an input batch: ``-log(1 - D) = softplus(logit)`` (``reward_form="gail"``) or
        ``log D - log(1 - D) = logit`` (``"logit"``)."""
        with self.torch.no_grad():
            logit = self.net(x)
            out = self.torch.nn.functional.softplus(logit) if self.reward_form == "gail" else logit
            r: NDArray[np.float64] = out.squeeze(-1).double().numpy()
        return r


def update_discriminator(
    disc: Discriminator,
    expert: Any,
    generator: Any,
    updates: int,
    batch: int,
    rng: np.random.Generator,
    grad_penalty: float = 0.0,
) -> dict[str, float]:
    """Binary cross-entropy steps: expert inputs labelled 1, generator inputs 0.

    With ``grad_penalty > 0`` each step adds ``grad_penalty * E ||grad_x logit(x)||^2`` at random points ``x``
    on the segments between the expert and generator minibatch inputs (a zero-centred gradient penalty).

    Args:
        disc: the discriminator.
        expert, generator: input tensors (N, obs_dim + act_dim + 1) from :meth:`Discriminator.inputs`.
        updates: minibatch steps.
        batch: minibatch size per class.
        rng: minibatch sampling.

    Returns:
        Mean loss, and the mean expert / generator probabilities in the last minibatch.
    """
    torch = disc.torch
    bce = torch.nn.functional.binary_cross_entropy_with_logits
    losses = []
    pe = pg = 0.0
    for _ in range(updates):
        ie = rng.integers(0, expert.shape[0], batch)
        ig = rng.integers(0, generator.shape[0], batch)
        xe, xg = expert[ie], generator[ig]
        le, lg = disc.net(xe), disc.net(xg)
        loss = bce(le, torch.ones_like(le)) + bce(lg, torch.zeros_like(lg))
        if grad_penalty > 0:
            u = torch.rand(batch, 1)
            xm = (u * xe + (1 - u) * xg).requires_grad_(True)
            (grad,) = torch.autograd.grad(disc.net(xm).sum(), xm, create_graph=True)
            loss = loss + grad_penalty * (grad**2).sum(-1).mean()
        disc.opt.zero_grad()
        loss.backward()
        disc.opt.step()
        losses.append(float(loss.detach()))
        pe, pg = float(torch.sigmoid(le).mean().detach()), float(torch.sigmoid(lg).mean().detach())
    return {"disc_loss": float(np.mean(losses)), "d_expert": pe, "d_generator": pg}


#: Events that :attr:`GAILConfig.contact_penalty` penalises.
_CONTACT_EVENTS = frozenset({"collision", "obstacle_contact"})


def _vec_reward_wrapper() -> type:
    with optional_imports("learn", what="GAIL training"):
        from stable_baselines3.common.vec_env import VecEnvWrapper

    class DiscriminatorReward(VecEnvWrapper):
        """Replaces the env reward with the discriminator's (``-log(1 - D(s, a))`` by default, see
        :attr:`GAILConfig.reward_form`) plus the absorbing-state bonus on termination."""

        def __init__(self, venv: Any, disc: Discriminator, gamma: float, contact_penalty: float = 0.0) -> None:
            super().__init__(venv)
            self.disc, self.gamma, self.contact_penalty = disc, gamma, float(contact_penalty)
            self._obs: Any = None
            self._act: NDArray[np.float32] | None = None
            self.finished: list[tuple[int, bool]] = []  # (start id, success) of episodes that ended
            self.terminal_pairs: list[NDArray[np.float32]] = []

        def reset(self) -> Any:
            self._obs = self.venv.reset()
            return self._obs

        def step_async(self, actions: Any) -> None:
            self._act = np.asarray(actions, dtype=np.float32)
            self.venv.step_async(actions)

        def step_wait(self) -> Any:
            obs, _, dones, infos = self.venv.step_wait()
            assert self._obs is not None and self._act is not None
            r = self.disc.reward(self.disc.inputs(self._obs, self._act))
            absorbing = float(self.disc.reward(self.disc.absorbing())[0])
            for i, (done, info) in enumerate(zip(dones, infos, strict=True)):
                if self.contact_penalty and any(e["kind"] in _CONTACT_EVENTS for e in info.get("events", ())):
                    r[i] -= self.contact_penalty
                if done:
                    success = bool(info.get("is_success", False))
                    self.finished.append((int(info.get("start_id", -1)), success))
                    if not info.get("TimeLimit.truncated", False):  # terminated: success (or a failure stop)
                        r[i] += self.gamma / (1.0 - self.gamma) * absorbing
            self._obs = obs
            return obs, r.astype(np.float32), dones, infos

    return DiscriminatorReward


# --------------------------------------------------------------------------------------------------- policy
class GAILPolicy:
    """A trained GAIL-family agent behind the :class:`~cosurgeon.agents.policy.Policy` protocol (deterministic).

    It acts from plain weights (:class:`~cosurgeon.agents.weights.Actor`): the PPO actor's mean path in NumPy. Build
    one from an SB3 model in memory with :meth:`from_model`, or read a checkpoint with :meth:`load`, which touches
    neither PyTorch nor SB3's pickled zip.
    """

    algo = "gail"
    stateless = True  # act() depends on the observation only: shared control may reuse it for rollouts

    def __init__(self, actor: Actor, normalizer: ObsNormalizer, name: str = "gail") -> None:
        if actor.in_dim != normalizer.dim:
            raise CosurgeonError(f"the actor takes {actor.in_dim} inputs but the normalizer gives {normalizer.dim}")
        self.actor, self.normalizer, self.name = actor, normalizer, name
        #: 2 for an obstacle-aware agent (it reads the obstacle part of version 2 observations), else 1.
        self.obs_version = normalizer.obs_version
        self._scene: NDArray[np.float32] | None = None

    def set_scene(self, obstacle: str, pose: tuple[Any, float] | None) -> None:
        """Tell an obstacle-aware agent (``obs_version == 2``) where the obstacle stands, for the version 1 (19,)
        observations of the shared-control loop and its planner; it appends them to each one. No effect otherwise.

        Args:
            obstacle: ``"none"``, ``"visual"`` or ``"physical"``. pose: (base centre (3,) [m], yaw [rad]) or None.
        """
        if self.obs_version == 2:
            self._scene = obstacle_descriptor(obstacle, pose)

    @classmethod
    def from_model(cls, model: Any, normalizer: ObsNormalizer, name: str = "gail") -> GAILPolicy:
        """The agent of an SB3 PPO model in memory (a copy of its weights; imports PyTorch)."""
        return cls(actor_from_sb3(model), normalizer, name)

    def reset(self) -> None:
        """No per-episode state."""

    def act(self, obs: NDArray[np.floating]) -> NDArray[np.float32]:
        """Deterministic action (the policy mean), clipped to [-1, 1].

        The actor network is evaluated in NumPy, in float64, from the float32 weights: for one observation that is
        tens of microseconds, against about a millisecond through PyTorch when other processes share the cores.
        """
        if self.obs_version == 2 and np.shape(obs)[-1] == OBS_DIM:
            if self._scene is None:
                raise CosurgeonError(
                    f"the obstacle-aware agent {self.name!r} got a 19-D observation and no scene: give it version 2 "
                    "observations (PegTransferEnv(obs_version=2)) or call set_scene(obstacle, pose) first"
                )
            obs = extend_observation(obs, self._scene)
        return self.actor.mean(self.normalizer(obs)).clip(-1.0, 1.0).astype(np.float32)  # = np.clip

    @classmethod
    def load(cls, directory: Path) -> GAILPolicy:
        """Load the agent from a checkpoint directory: ``actor.json``/``actor.npz`` (plain weights, see
        :mod:`cosurgeon.agents.weights`), ``normalizer.json`` and ``checkpoint.json``.

        SB3's ``policy.zip``/``model.zip`` are never read here: unpickling them could run code. The files are read
        once per process (cached on their inode, mtime and size); every call returns a new policy object.

        Raises:
            UnsafeCheckpointError: the directory has only SB3's zip, or the weights hold pickled objects.
            CosurgeonError: a file is missing or corrupt, or ``checkpoint.json`` is of another format than
                :data:`CHECKPOINT_FORMAT`.
        """
        actor = read_actor(directory)
        d = os.path.abspath(directory)
        try:
            stamps = tuple(file_stamp(os.path.join(d, f)) for f in ("normalizer.json", "checkpoint.json"))
        except FileNotFoundError as exc:
            raise CosurgeonError(f"checkpoint {d} is incomplete: {Path(str(exc.filename)).name} is missing") from None
        normalizer, name = _read_gail_json(d, stamps)
        return cls(actor, normalizer, name)


@functools.lru_cache(maxsize=64)
def _read_gail_json(directory: str, stamps: tuple[tuple[int, int, int], ...]) -> tuple[ObsNormalizer, str]:
    """(normalizer, variant name) of a checkpoint directory; ``stamps`` keys the cache on the files' versions."""
    d = Path(directory)
    try:
        normalizer = ObsNormalizer.from_json(json.loads((d / "normalizer.json").read_text()))
        normalizer.mean.flags.writeable = False
        normalizer.std.flags.writeable = False
        meta = json.loads((d / "checkpoint.json").read_text())
        fmt = meta.get("format")
        name = str(meta.get("config", {}).get("variant", meta.get("algo", "gail")))
    except (OSError, ValueError, KeyError, TypeError, AttributeError) as exc:
        raise CosurgeonError(f"checkpoint {d} is corrupt ({type(exc).__name__}: {exc})") from None
    check_checkpoint_format({"format": fmt}, d / "checkpoint.json")
    return normalizer, name


# ------------------------------------------------------------------------------------------------ start selectors
@dataclass(frozen=True)
class SelectorContext:
    """What a start selector is built from (see :data:`SELECTORS`)."""

    trajectories: Sequence[Trajectory]
    """The expert demonstrations."""
    config: GAILConfig
    """The run's settings (tGAIL reads its ``tgail_*`` fields and ``n_envs``)."""
    start_low: list[float]
    """Low corner of the env's random-start box [m]."""
    start_high: list[float]
    """High corner of the env's random-start box [m]."""
    is_clear: Callable[..., bool]
    """Whether a tool-tip position [m] keeps clear of the obstacle, where it stands or at an obstacle pose
    ``(x, y, yaw)`` given as a second argument (valid only while the selector is built)."""
    obstacle_poses: list[list[float]] = field(default_factory=list)
    """Obstacle poses ``(x, y, yaw)`` that tGAIL's grid candidates span; empty when the obstacle does not move."""


def _demo_starts(ctx: SelectorContext) -> StartStates:
    return DemoStarts(ctx.trajectories)


def _uniform_starts(ctx: SelectorContext) -> StartStates:
    return UniformStarts()


def _transverse_starts(ctx: SelectorContext) -> StartStates:
    c = ctx.config
    return TransverseStarts(
        ctx.trajectories,
        ctx.start_low,
        ctx.start_high,
        c.tgail_grid,
        c.tgail_stride,
        c.tgail_beta,
        c.tgail_rule,
        is_clear=ctx.is_clear,
        batch=c.n_envs,
        obstacle_poses=ctx.obstacle_poses,
    )


#: variant -> the factory of its start selector: where each training episode starts. One entry per :data:`VARIANTS`.
SELECTORS: dict[str, Callable[[SelectorContext], StartStates]] = {
    "gail": _demo_starts,
    "random-gail": _uniform_starts,
    "tgail": _transverse_starts,
}


def tgail_obstacle_poses(layout: Any, n: int) -> list[list[float]]:
    """``n`` obstacle poses ``[x, y, yaw]`` [m, m, rad] for tGAIL's grid: the nominal pose, then the corners of
    :data:`~cosurgeon.sim.scene.OBSTACLE_POSE_RANGE` (along, across, yaw each at plus or minus its half range) in a
    fixed order, opposite corners first."""
    from cosurgeon.sim.scene import OBSTACLE_POSE_RANGE, shifted_obstacle_pose

    a, b, w = OBSTACLE_POSE_RANGE
    corners = [(-1, 1, 1), (1, -1, -1), (1, 1, -1), (-1, -1, 1), (1, 1, 1), (-1, -1, -1), (1, -1, 1), (-1, 1, -1)]
    shifts = [(0, 0, 0), *corners]
    out = []
    for k in range(n):
        sa, sb, sw = shifts[k % len(shifts)]
        centre, yaw = shifted_obstacle_pose(layout, sa * a, sb * b, sw * w)
        out.append([float(centre[0]), float(centre[1]), float(yaw)])
    return out


def make_selector(trajectories: Sequence[Trajectory], config: GAILConfig, env_kwargs: dict[str, Any]) -> StartStates:
    """The start selector of ``config.variant`` (:data:`SELECTORS`), built against a probe ``PegTransferEnv``."""
    from cosurgeon.envs.peg_transfer import PegTransferEnv

    probe = PegTransferEnv(**env_kwargs)

    def is_clear(p: NDArray[np.float64], pose: Sequence[float] | None = None) -> bool:
        if pose is not None:
            probe.sim.set_obstacle_pose(pose[:2], pose[2])
        return not probe.sim.obstacle_blocks(p, 0.012)

    poses: list[list[float]] = []
    if probe.obstacle_poses == "random":
        poses = tgail_obstacle_poses(probe.layout, config.tgail_obstacle_poses)
    try:
        ctx = SelectorContext(
            trajectories,
            config,
            probe.start_low.tolist(),
            probe.start_high.tolist(),
            is_clear=is_clear,
            obstacle_poses=poses,
        )
        return SELECTORS[config.variant](ctx)
    finally:
        probe.close()


# ------------------------------------------------------------------------------------------- training checkpoint
#: Version tag of the training checkpoint that :func:`train_gail` writes (``format`` in ``checkpoint.json`` and
#: ``state.json``). Checkpoints written before the tag existed have no ``format`` and the same layout; they load.
CHECKPOINT_FORMAT = "cosurgeon.gail/1"


def check_checkpoint_format(record: dict[str, Any], path: str | Path) -> None:
    """Refuse a ``checkpoint.json`` or ``state.json`` of another format than :data:`CHECKPOINT_FORMAT`.

    Raises:
        CosurgeonError: one line naming the file, its format, the one read here and the fix.
    """
    fmt = record.get("format")
    if fmt is not None and fmt != CHECKPOINT_FORMAT:
        raise CosurgeonError(
            f"{path}: checkpoint format {fmt!r} is not {CHECKPOINT_FORMAT!r}, the one this cosurgeon reads; use the "
            "cosurgeon version that wrote it, or retrain with `cosurgeon train` into a new --out"
        )


@dataclass
class TrainingState:
    """Where a :func:`train_gail` run stands; ``state.json`` holds it between runs (``--resume``)."""

    iteration: int = 0
    """Iterations done (one rollout, PPO update and discriminator update each)."""
    curve: list[dict[str, Any]] = field(default_factory=list)
    """One row per evaluation."""
    best_score: float = -math.inf
    """Random-start success of the kept policy."""
    bc_loss: float = math.nan
    """Final behaviour-cloning loss of the initialisation (NaN when resumed)."""
    elapsed_before: float = 0.0
    """Training seconds of earlier runs of the same checkpoint."""

    def to_json(self, selector: StartStates, elapsed: float) -> dict[str, Any]:
        """The content of ``state.json``."""
        return {
            "format": CHECKPOINT_FORMAT,
            "iteration": self.iteration,
            "curve": self.curve,
            "selector": selector.state_dict(),
            "elapsed_s": elapsed,
            "best_score": self.best_score,
        }

    @classmethod
    def from_json(cls, state: dict[str, Any]) -> TrainingState:
        """Inverse of :meth:`to_json` (the selector's part is restored by its ``load_state_dict``)."""
        return cls(
            iteration=int(state["iteration"]),
            curve=state["curve"],
            best_score=float(state.get("best_score", -math.inf)),
            elapsed_before=float(state.get("elapsed_s", 0.0)),
        )


def _read_record(path: Path) -> dict[str, Any]:
    try:
        record = json.loads(path.read_text())
    except (OSError, ValueError) as exc:
        raise CosurgeonError(f"{path} is corrupt ({exc}); retrain with `cosurgeon train` into a new --out") from None
    if not isinstance(record, dict):
        raise CosurgeonError(f"{path} is corrupt (not a JSON object); retrain with `cosurgeon train` into a new --out")
    return record


def read_training_state(out: Path) -> dict[str, Any] | None:
    """``state.json`` of a checkpoint that ``--resume`` can continue (it and ``model.zip`` exist), else None.

    Raises:
        CosurgeonError: ``state.json`` or ``checkpoint.json`` is unreadable or of another format.
    """
    state_file, meta_file = out / "state.json", out / "checkpoint.json"
    if not (state_file.is_file() and (out / "model.zip").is_file()):
        return None
    state = _read_record(state_file)
    check_checkpoint_format(state, state_file)
    if meta_file.is_file():
        check_checkpoint_format(_read_record(meta_file), meta_file)
    return state


def write_checkpoint(
    out: Path,
    *,
    model: Any,
    disc: Discriminator,
    normalizer: ObsNormalizer,
    selector: StartStates,
    state: TrainingState,
    config: GAILConfig,
    seed: int,
    env_kwargs: dict[str, Any],
    n_demos: int,
    elapsed: float,
    final: bool,
) -> None:
    """Write the training checkpoint: ``model.zip`` and ``discriminator.pt`` (for ``--resume``), ``normalizer.json``,
    ``state.json`` and ``checkpoint.json`` (the run record, tagged :data:`CHECKPOINT_FORMAT`)."""
    torch = _torch()
    rollout_size = config.n_envs * config.n_steps
    model.save(out / "model.zip")
    torch.save(disc.net.state_dict(), out / "discriminator.pt")
    write_json(out / "normalizer.json", normalizer.to_json())
    write_json(out / "state.json", state.to_json(selector, elapsed))
    write_json(
        out / "checkpoint.json",
        run_record(
            f"train {config.variant}",
            asdict(config),
            seed,
            format=CHECKPOINT_FORMAT,
            algo=config.variant,
            env=env_kwargs,
            curve=state.curve,
            iterations=state.iteration,
            timesteps=state.iteration * rollout_size,
            train_seconds=elapsed,
            final=final,
            bc_loss=state.bc_loss,
            best_score=state.best_score,
            agent="actor.npz: " + ("best evaluated policy" if config.select_best else "final policy"),
            demos=n_demos,
        ),
    )


# ------------------------------------------------------------------------------------ behaviour cloning, evaluation
class BehaviourCloning:
    """MSE between the PPO policy's action mean and the demonstrated actions, minimised by its own Adam.

    Args:
        model: an SB3 PPO model; only its policy network (and not the value network) is trained.
        obs: (N, d) mapped demonstration inputs.
        act: (N, 5) demonstrated actions (clipped to [-1, 1]).
        lr: Adam learning rate.
        seed: minibatch order.
    """

    def __init__(self, model: Any, obs: NDArray[np.float32], act: NDArray[np.float32], lr: float, seed: int) -> None:
        torch = _torch()
        self.torch, self.policy = torch, model.policy
        self.x, self.y = torch.as_tensor(obs), torch.as_tensor(np.clip(act, -1, 1))
        self.opt = torch.optim.Adam(self.policy.parameters(), lr=lr)
        self.rng = np.random.default_rng(seed)

    def step(self, idx: NDArray[np.int64]) -> float:
        """One Adam step on the demonstration pairs ``idx``; returns the minibatch loss."""
        mean = self.policy.get_distribution(self.x[idx]).distribution.mean
        loss = ((mean - self.y[idx]) ** 2).mean()
        self.opt.zero_grad()
        loss.backward()
        self.opt.step()
        return float(loss.detach())

    def epochs(self, n: int, batch: int = 256) -> float:
        """``n`` passes over the demonstrations in random order; returns the last minibatch loss."""
        loss = math.nan
        for _ in range(n):
            idx = self.rng.permutation(len(self.x))
            for k in range(0, len(idx), batch):
                loss = self.step(idx[k : k + batch])
        return loss

    def steps(self, n: int, batch: int = 256) -> float:
        """``n`` minibatch steps on random demonstration pairs; returns the mean loss."""
        losses = [self.step(self.rng.integers(0, len(self.x), batch)) for _ in range(n)]
        return float(np.mean(losses)) if losses else math.nan


def behaviour_cloning(model: Any, obs: NDArray[np.float32], act: NDArray[np.float32], epochs: int, seed: int) -> float:
    """Fit the PPO policy's action mean to the demonstrations by MSE (Adam, lr 1e-3); returns the final loss."""
    if epochs <= 0:
        return math.nan
    return BehaviourCloning(model, obs, act, 1e-3, seed).epochs(epochs)


def evaluate_policy(
    policy: Any, env_kwargs: dict[str, Any], starts: Sequence[dict[str, Any] | None], seeds: Sequence[int]
) -> float:
    """Fraction of episodes that succeed from the given (options, seed) starts; with the physical obstacle, that
    succeed without a failure event (the paper's success: "a transfer without failures")."""
    from cosurgeon.envs.peg_transfer import PegTransferEnv
    from cosurgeon.envs.rollout import rollout

    env = PegTransferEnv(**env_kwargs)
    clean = env.obstacle == "physical"  # at the obstacle a success counts only without a collision (the paper's)
    ok = 0
    for o, s in zip(starts, seeds, strict=True):
        res = rollout(env, policy, seed=s, options=o)
        ok += bool(res.success) and not (clean and res.failures)
    env.close()
    return ok / max(1, len(seeds))


# ------------------------------------------------------------------------------------------------- generator
def make_vec_env(
    env_kwargs: dict[str, Any], selector: StartStates, normalizer: ObsNormalizer, n_envs: int, seed: int
) -> Any:
    """``n_envs`` training environments in one SB3 ``DummyVecEnv``, seeded with ``seed``.

    Each draws its episodes' starts from ``selector`` (environment ``i`` with the generator seed ``seed * 1000 + i``)
    and gives the mapped inputs of ``normalizer``.
    """
    with optional_imports("learn", what="GAIL training"):
        from stable_baselines3.common.vec_env import DummyVecEnv

    from cosurgeon.envs.peg_transfer import PegTransferEnv

    def make(i: int) -> Callable[[], gym.Env[Any, Any]]:
        def thunk() -> gym.Env[Any, Any]:
            env: gym.Env[Any, Any] = PegTransferEnv(**env_kwargs)
            env = StartStateWrapper(env, selector, seed * 1000 + i)
            return NormalizeObs(env, normalizer)

        return thunk

    venv = DummyVecEnv([make(i) for i in range(n_envs)])
    venv.seed(seed)
    return venv


def make_ppo(env: Any, config: GAILConfig, seed: int) -> Any:
    """SB3's PPO (the generator, unmodified) on ``env`` with the settings of ``config``, on the CPU."""
    with optional_imports("learn", what="GAIL training"):
        from stable_baselines3 import PPO

    return PPO(
        "MlpPolicy",
        env,
        n_steps=config.n_steps,
        batch_size=config.batch_size,
        n_epochs=config.n_epochs,
        learning_rate=config.learning_rate,
        gamma=config.gamma,
        gae_lambda=config.gae_lambda,
        ent_coef=config.ent_coef,
        clip_range=config.clip_range,
        target_kl=config.target_kl,
        policy_kwargs={"net_arch": list(config.net_arch), "log_std_init": config.log_std_init},
        seed=seed,
        device="cpu",
        verbose=0,
    )


def learning_rate(config: GAILConfig, iteration: int, iterations: int) -> float:
    """The PPO learning rate of an iteration: linear from ``learning_rate`` to ``lr_final_fraction`` of it."""
    return config.learning_rate * (1.0 - (1.0 - config.lr_final_fraction) * iteration / max(1, iterations - 1))


def exploration_log_std(config: GAILConfig, iteration: int, iterations: int) -> float | None:
    """The generator's log standard deviation for an iteration under :attr:`GAILConfig.log_std_final` (linear from
    ``log_std_init`` at the first iteration to ``log_std_final`` at the last), or None when it is learned."""
    if config.log_std_final is None:
        return None
    frac = iteration / max(1, iterations - 1)
    return config.log_std_init + (config.log_std_final - config.log_std_init) * min(1.0, frac)


def set_exploration(model: Any, log_std: float) -> None:
    """Fix the PPO policy's (state-independent) log standard deviation to ``log_std`` and stop PPO learning it.

    ``policy.log_std`` is the public parameter of SB3's Gaussian policies; without a gradient, Adam leaves it alone.
    """
    param = model.policy.log_std
    param.requires_grad_(False)
    param.data.fill_(float(log_std))


def set_learning_rate(model: Any, lr: float) -> None:
    """Make PPO's next update use ``lr``.

    SB3 has no setter for the learning rate of a model being trained; ``lr_schedule`` is the public attribute that
    every update reads (``train()`` applies ``lr_schedule(progress)`` to the optimiser), so it becomes a constant.
    """
    with optional_imports("learn", what="GAIL training"):
        from stable_baselines3.common.utils import ConstantSchedule

    model.lr_schedule = ConstantSchedule(lr)


@dataclass(frozen=True)
class Rollout:
    """The generator's experience of one iteration."""

    obs: NDArray[np.float32]
    """(N, d) mapped observations, the policy's inputs."""
    actions: NDArray[np.float32]
    """(N, 5) actions taken."""
    finished: list[tuple[int, bool]]
    """(start id, success) of every episode that ended during the rollout."""

    @property
    def successes(self) -> int:
        """Finished episodes that succeeded (each ends in the absorbing state)."""
        return sum(1 for _, s in self.finished if s)

    @property
    def success_rate(self) -> float:
        """Fraction of the finished episodes that succeeded (NaN when none finished)."""
        return float(np.mean([s for _, s in self.finished])) if self.finished else math.nan


def collect_rollout(model: Any, env: Any) -> Rollout:
    """One PPO rollout-and-update from fresh episodes: ``PPO.learn`` over one rollout (``n_envs * n_steps`` steps)
    of ``env``, the :class:`DiscriminatorReward` wrapper ``model`` trains on; then that rollout.

    Every rollout starts fresh episodes, so that they start where the selector says for this iteration. SB3 offers no
    public call for that: ``learn(reset_num_timesteps=True)`` resets the environment because its ``_setup_learn``
    does so whenever it resets the step counter. That is stable-baselines3 2.x behaviour, tested with the versions
    pinned in pyproject.toml (the ``learn`` extra); ``test_every_rollout_starts_fresh_episodes`` fails if it changes.
    The counter it resets feeds only SB3's progress for its schedules and logs: the learning rate here is set per
    iteration (:func:`set_learning_rate`) and the clip range is constant, so nothing else changes. The model's
    ``num_timesteps`` (public) is then set back to the run's total, which is what its saved zip reports.
    """
    total = model.num_timesteps
    n = env.num_envs * model.n_steps
    model.learn(total_timesteps=n, reset_num_timesteps=True, progress_bar=False)
    model.num_timesteps = total + n
    buf = model.rollout_buffer
    finished, env.finished = env.finished, []
    obs, act = buf.observations, buf.actions
    return Rollout(obs.reshape(-1, obs.shape[-1]), act.reshape(-1, act.shape[-1]), finished)


def expert_inputs(disc: Discriminator, obs: NDArray[np.float32], act: NDArray[np.float32], n_demos: int) -> Any:
    """The discriminator's expert batch: every demonstrated (mapped observation, action) pair, plus one absorbing
    pair per demonstration (each ends in success)."""
    return disc.torch.cat([disc.inputs(obs, act), disc.absorbing(n_demos)])


def discriminator_step(
    disc: Discriminator,
    expert: Any,
    rollout: Rollout,
    config: GAILConfig,
    rng: np.random.Generator,
    replay: list[Any] | None = None,
) -> dict[str, float]:
    """The discriminator update of an iteration: :func:`update_discriminator` between ``expert`` (from
    :func:`expert_inputs`) and the rollout's pairs plus one absorbing pair per successful episode.

    With ``config.disc_replay > 0``, ``replay`` (a list the caller keeps between iterations) holds the generator
    batches of the last ``disc_replay`` iterations; they join this one's, and this one's joins the list."""
    generator = disc.inputs(rollout.obs, rollout.actions)
    if rollout.successes:
        generator = disc.torch.cat([generator, disc.absorbing(rollout.successes)])
    if config.disc_replay and replay is not None:
        current = generator
        generator = disc.torch.cat([current, *replay])
        replay.append(current)
        del replay[: max(0, len(replay) - config.disc_replay)]
    return update_discriminator(
        disc, expert, generator, config.disc_updates, config.disc_batch, rng, config.disc_grad_penalty
    )


def _demo_start(trajectories: Sequence[Trajectory]) -> dict[str, Any]:
    return dict(trajectories[0].options) or _start_from_obs(trajectories[0].observations[0])


def _eval_seeds(seed: int, n: int) -> list[int]:
    return list(range(10_000 + seed * 100, 10_000 + seed * 100 + n))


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
    torch = _torch()
    from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn

    with optional_imports("learn", what="GAIL training"):
        from stable_baselines3 import PPO
        from stable_baselines3.common.logger import Logger

    from cosurgeon.data.demos import stack

    torch.set_num_threads(config.torch_threads)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    kwargs = dict(env_kwargs or {})
    kwargs.setdefault("target", "far")
    kwargs.setdefault("obstacle", "none")
    train_kwargs = dict(kwargs, time_limit=config.time_limit)
    features = config.features
    if features == "task" and trajectories[0].observations.shape[1] > OBS_DIM:
        features = "task-obstacle"  # version 2 demonstrations: the agent sees the obstacle
    normalizer = ObsNormalizer.from_demos(trajectories, features)
    selector = make_selector(trajectories, config, train_kwargs)
    venv = make_vec_env(train_kwargs, selector, normalizer, config.n_envs, seed)
    disc = Discriminator(normalizer.dim, 5, config.disc_hidden, config.disc_lr, seed, config.reward_form)
    rew_env = _vec_reward_wrapper()(venv, disc, config.gamma, config.contact_penalty)
    ppo_env = rew_env
    if config.reward_norm:
        with optional_imports("learn", what="GAIL training"):
            from stable_baselines3.common.vec_env import VecNormalize
        ppo_env = VecNormalize(rew_env, norm_obs=False, norm_reward=True, gamma=config.gamma)
    model = make_ppo(ppo_env, config, seed)

    demo_obs, demo_act = stack(trajectories)
    demo_obs_n = normalizer(demo_obs)
    expert_in = expert_inputs(disc, demo_obs_n, demo_act, len(trajectories))
    rng = np.random.default_rng(seed)
    replay: list[Any] = []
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

    demo_start = [_demo_start(trajectories)]
    eval_seeds = _eval_seeds(seed, config.eval_episodes)
    eval_starts: list[dict[str, Any] | None] = [None] * len(eval_seeds)
    rollout_size = config.n_envs * config.n_steps
    iterations = math.ceil(config.total_timesteps / rollout_size)

    columns = [
        TextColumn(f"train {config.variant}"),
        BarColumn(),
        TextColumn("{task.completed}/{task.total} it"),
        TextColumn("{task.fields[status]}"),
        TimeElapsedColumn(),
        TimeRemainingColumn(),
    ]
    with Progress(*columns, disable=not progress) as bar:
        task = bar.add_task("train", total=iterations, completed=state.iteration, status="")
        while state.iteration < iterations:
            set_learning_rate(model, learning_rate(config, state.iteration, iterations))
            noise = exploration_log_std(config, state.iteration, iterations)
            if noise is not None:
                set_exploration(model, noise)
            selector.begin_iteration(rng)
            rollout = collect_rollout(model, rew_env)
            stats = discriminator_step(disc, expert_in, rollout, config, rng, replay)
            if config.bc_reg_steps:
                stats["bc_reg_loss"] = bc_reg.steps(config.bc_reg_steps)
            for start_id, success in rollout.finished:
                selector.record(start_id, success)
            state.iteration += 1
            if state.iteration % config.eval_every == 0 or state.iteration == iterations:
                agent = GAILPolicy.from_model(model, normalizer, config.variant)
                row = {
                    "iteration": state.iteration,
                    "timesteps": state.iteration * rollout_size,
                    "seconds": state.elapsed_before + time.perf_counter() - started,
                    "success_demo_start": evaluate_policy(agent, kwargs, demo_start, [seed]),
                    "success_random": evaluate_policy(agent, kwargs, eval_starts, eval_seeds),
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
                    disc=disc,
                    normalizer=normalizer,
                    selector=selector,
                    state=state,
                    config=config,
                    seed=seed,
                    env_kwargs=kwargs,
                    n_demos=len(trajectories),
                    elapsed=state.elapsed_before + time.perf_counter() - started,
                    final=state.iteration == iterations,
                )
                bar.update(task, status=f"random-start success {row['success_random']:.2f}")
            bar.update(task, completed=state.iteration)
    ppo_env.close()
    if not (out / ACTOR_JSON).is_file() and (out / "policy.zip").is_file():  # a run begun before actor.npz existed
        write_actor(
            out, actor_from_sb3(PPO.load(out / "policy.zip", device="cpu")), algo=config.variant, source="policy.zip"
        )
    return GAILPolicy.load(out)


def train_gail_job(
    trajectories: Sequence[Trajectory], config: GAILConfig, seed: int, out: Path, env_kwargs: dict[str, Any]
) -> float:
    """:func:`train_gail` with ``resume=True`` and no progress bar, for a worker process (its result pickles).

    Returns:
        The kept policy's evaluation success (``best_score`` of ``checkpoint.json``).
    """
    train_gail(trajectories, config, seed, out, env_kwargs=env_kwargs, resume=True, progress=False)
    return float(json.loads((Path(out) / "checkpoint.json").read_text()).get("best_score", math.nan))
