"""The generator: SB3's PPO (unmodified) on the training environments, one rollout-and-update at a time
(:func:`collect_rollout`), its per-iteration schedules (learning rate, exploration noise) and behaviour cloning.

SB3 is imported lazily (at use, through :func:`cosurgeon.errors.optional_imports`); its types are named for the type
checker only.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Protocol

import gymnasium as gym
import numpy as np
from numpy.typing import NDArray

from cosurgeon.agents.gail.config import GAILConfig
from cosurgeon.agents.gail.lazy import torch as _torch
from cosurgeon.agents.gail.normalizer import NormalizeObs, ObsNormalizer
from cosurgeon.agents.gail.starts import StartStates, StartStateWrapper
from cosurgeon.errors import optional_imports

if TYPE_CHECKING:
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import VecEnv

__all__ = [
    "BehaviourCloning",
    "Rollout",
    "behaviour_cloning",
    "collect_rollout",
    "exploration_log_std",
    "learning_rate",
    "make_ppo",
    "make_vec_env",
    "set_exploration",
    "set_learning_rate",
]


def make_vec_env(
    env_kwargs: dict[str, Any], selector: StartStates, normalizer: ObsNormalizer, n_envs: int, seed: int
) -> VecEnv:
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


def make_ppo(env: VecEnv, config: GAILConfig, seed: int) -> PPO:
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


def set_exploration(model: PPO, log_std: float) -> None:
    """Fix the PPO policy's (state-independent) log standard deviation to ``log_std`` and stop PPO learning it.

    ``policy.log_std`` is the public parameter of SB3's Gaussian policies; without a gradient, Adam leaves it alone.
    """
    param = model.policy.log_std
    param.requires_grad_(False)
    param.data.fill_(float(log_std))


def set_learning_rate(model: PPO, lr: float) -> None:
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


class RolloutEnv(Protocol):
    """The training environments as :func:`collect_rollout` reads them: the discriminator's reward wrapper."""

    num_envs: int
    finished: list[tuple[int, bool]]
    """(start id, success) of the episodes that ended since the last rollout."""


def collect_rollout(model: PPO, env: RolloutEnv) -> Rollout:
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


class BehaviourCloning:
    """MSE between the PPO policy's action mean and the demonstrated actions, minimised by its own Adam.

    Args:
        model: an SB3 PPO model; only its policy network (and not the value network) is trained.
        obs: (N, d) mapped demonstration inputs.
        act: (N, 5) demonstrated actions (clipped to [-1, 1]).
        lr: Adam learning rate.
        seed: minibatch order.
    """

    def __init__(self, model: PPO, obs: NDArray[np.float32], act: NDArray[np.float32], lr: float, seed: int) -> None:
        torch = _torch()
        self.torch = torch
        self.policy: Any = model.policy  # its distribution's type follows the action space (a diagonal Gaussian here)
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


def behaviour_cloning(model: PPO, obs: NDArray[np.float32], act: NDArray[np.float32], epochs: int, seed: int) -> float:
    """Fit the PPO policy's action mean to the demonstrations by MSE (Adam, lr 1e-3); returns the final loss."""
    if epochs <= 0:
        return math.nan
    return BehaviourCloning(model, obs, act, 1e-3, seed).epochs(epochs)
