"""Run a policy for one episode and collect what happened."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import gymnasium as gym
import numpy as np
from numpy.typing import NDArray

from cosurgeon.envs.policy import Policy

__all__ = ["EpisodeResult", "rollout"]


@dataclass
class EpisodeResult:
    """Outcome of one episode.

    ``success`` is the env's ``is_success`` at the last step; ``clean`` is success with no failure event on the way.
    """

    seed: int | None
    success: bool
    steps: int
    sim_time: float  # [s]
    failures: list[str]
    events: list[dict[str, Any]]
    observations: NDArray[np.float32]  # (steps + 1, obs_dim)
    actions: NDArray[np.float32]  # (steps, 5)
    rewards: NDArray[np.float64]  # (steps,)
    frames: list[NDArray[np.uint8]] = field(default_factory=list)

    @property
    def clean(self) -> bool:
        """Succeeded without any failure event (drop, collision, workspace)."""
        return self.success and not self.failures


def rollout(
    env: gym.Env[Any, Any],
    policy: Policy,
    seed: int | None = None,
    options: dict[str, Any] | None = None,
    render: bool = False,
    max_steps: int | None = None,
) -> EpisodeResult:
    """Run ``policy`` in ``env`` from ``reset(seed=seed, options=options)`` until termination or truncation.

    Args:
        env: a ``cosurgeon/PegTransfer-v0`` environment (wrapped or not).
        policy: anything with ``reset()`` and ``act(obs)``.
        seed: reset seed; the same seed gives the same episode.
        options: start state for ``reset``.
        render: collect ``env.render()`` frames (needs ``render_mode="rgb_array"``).
        max_steps: optional cap on steps, below the env's own time limit.
    """
    obs, info = env.reset(seed=seed, options=options)
    policy.reset()
    observations, actions, rewards = [obs], [], []
    frames: list[NDArray[np.uint8]] = []
    if render:
        frames.append(np.asarray(env.render()))
    failures: list[str] = []
    events: list[dict[str, Any]] = []
    steps = 0
    while True:
        action = np.asarray(policy.act(obs), dtype=np.float32)
        obs, reward, terminated, truncated, info = env.step(action)
        steps += 1
        observations.append(obs)
        actions.append(action)
        rewards.append(float(reward))
        failures.extend(info["failure"])
        events.extend(info["events"])
        if render:
            frames.append(np.asarray(env.render()))
        if terminated or truncated or (max_steps is not None and steps >= max_steps):
            break
    return EpisodeResult(
        seed=seed,
        success=bool(info["is_success"]),
        steps=steps,
        sim_time=float(info["time"]),
        failures=failures,
        events=events,
        observations=np.asarray(observations, dtype=np.float32),
        actions=np.asarray(actions, dtype=np.float32).reshape(-1, 5),
        rewards=np.asarray(rewards, dtype=np.float64),
        frames=frames,
    )
