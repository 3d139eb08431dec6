"""The learners' input map: :class:`ObsNormalizer` (task-frame features or standardised observations) and the
Gymnasium wrapper :class:`NormalizeObs` that applies it."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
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
from cosurgeon.data.demos import Trajectory

__all__ = ["NormalizeObs", "ObsNormalizer"]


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

    def observation(self, observation: NDArray[np.floating]) -> NDArray[np.float32]:
        return self.normalizer(observation)
