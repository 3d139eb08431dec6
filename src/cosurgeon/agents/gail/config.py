"""The GAIL family's settings: :class:`GAILConfig`, its variants and its ``--set KEY=VALUE`` parsing."""

from __future__ import annotations

import dataclasses
from collections.abc import Iterable
from dataclasses import dataclass
from typing import Any

from cosurgeon.errors import ConfigError

__all__ = ["REWARD_FORMS", "SUCCESS_RULES", "TGAIL_RULES", "VARIANTS", "GAILConfig"]

VARIANTS: tuple[str, ...] = ("gail", "random-gail", "tgail")
#: tGAIL start-selection rules (see :class:`TransverseStarts`).
TGAIL_RULES: tuple[str, ...] = ("argmax", "argmax-batch", "prioritised")

#: What a training episode's success is (:attr:`GAILConfig.success`).
SUCCESS_RULES: tuple[str, ...] = ("clean", "placed")

#: The generator's reward from the discriminator (:attr:`GAILConfig.reward_form`).
REWARD_FORMS: tuple[str, ...] = ("gail", "logit")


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
    success: str = "clean"
    """What counts as a success in training: ``clean`` (the paper's definition: placed on the goal peg with no
    failure event on the way), for tGAIL's failure rates, the training curve and the kept-policy selection; ``placed``
    (on the goal peg, failures or not, the rule until 2026-12-20 except at the physical obstacle, where the evaluation
    counted clean successes)."""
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
        if self.success not in SUCCESS_RULES:
            raise ConfigError(f"success must be one of {', '.join(SUCCESS_RULES)}, not {self.success!r}")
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
