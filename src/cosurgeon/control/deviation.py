"""The deviation distance D of eq. (2): how far the tool tip is from the agent's reference path.

The paper defines D as "the distance between the autonomous agent pattern and end-effector position in one time step".
cosurgeon makes that concrete:

- **Reference path.** The agent's own rollout in a cloned simulation, starting from the state where the current task
  stage began. It is a polyline of tool-tip positions of at most ``horizon_s`` seconds, and it stops early at success.
  The planners are in :mod:`cosurgeon.trial.planner`.
- **D** is the distance from the current tool tip to that polyline [m]: the minimum over its segments.
- **Regeneration.** The path is regenerated when the task stage changes (grasp, release) or the block is dropped,
  since the old path no longer describes what the agent will do. It is also regenerated after the operator has been
  idle for ``idle_regenerate_s`` seconds (time with the clutch pressed is repositioning, not idleness). After a
  correction, the agent then resumes from where the operator left the
  tool instead of pulling it back onto the old path. With ``regenerate_at_end`` it is also regenerated when the tool
  reaches the end of a path that the horizon cut short; otherwise D grows past the path's end and authority passes to
  the human by default. The tool has reached the end when its closest point on the path is the end *along* the path
  (within ``end_margin`` of the path's length), not merely near the end point: an agent whose rollout comes back to
  where it began (a tabular policy circling between grid cells) gives a path whose end lies beside its start, and the
  tool at the start has not reached it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from cosurgeon.errors import ConfigError

__all__ = ["DeviationConfig", "closest_on_polyline", "distance_to_polyline"]


def closest_on_polyline(p: NDArray[np.floating], path: NDArray[np.floating]) -> tuple[float, NDArray[np.float64]]:
    """Distance from point ``p`` (3,) to the polyline ``path`` (N, 3) [m], and the closest point on it (3,) [m]."""
    return Polyline(path).closest(p)


class Polyline:
    """A polyline (N, 3) [m] with its segments prepared once, for many :meth:`closest` queries.

    A reference path is queried every control tick but changes only when it is re-planned; this keeps the per-path
    part of :func:`closest_on_polyline` (the segments and their squared lengths) and its total ``length`` [m], so a
    query does only the per-point part. The arithmetic is exactly that of :func:`closest_on_polyline`.
    """

    __slots__ = ("_a", "_ab", "_cum", "_positive", "_safe", "_seg", "length", "points", "source")

    def __init__(self, path: NDArray[np.floating]) -> None:
        self.source = path  # the array this was made from (planners check it is still their current path)
        pts = np.asarray(path, dtype=np.float64)
        self.points: NDArray[np.float64] = pts
        self.length = 0.0
        if pts.shape[0] >= 2:
            a = pts[:-1]
            ab = pts[1:] - a
            denom = np.einsum("ij,ij->i", ab, ab)
            self._a, self._ab = a, ab
            self._positive = denom > 0
            self._safe = np.where(self._positive, denom, 1.0)
            self._seg = np.linalg.norm(ab, axis=1)
            self._cum = np.concatenate(([0.0], np.cumsum(self._seg)[:-1]))  # arc length at each segment's start
            self.length = float(self._seg.sum())

    def closest(self, p: NDArray[np.floating]) -> tuple[float, NDArray[np.float64]]:
        """Distance from point ``p`` (3,) to the polyline [m], and the closest point on it (3,) [m]."""
        d, point, _ = self.closest_along(p)
        return d, point

    def closest_along(self, p: NDArray[np.floating]) -> tuple[float, NDArray[np.float64], float]:
        """As :meth:`closest`, plus how far along the polyline the closest point lies (its arc length from the first
        point) [m]. Where several points are equally close, the earliest along the polyline is taken."""
        pts = self.points
        q = np.asarray(p, dtype=np.float64)
        n = pts.shape[0]
        if n == 0:
            raise ValueError("empty reference path")
        if n == 1:
            v = q - pts[0]
            return math.sqrt(v.dot(v)), pts[0].copy(), 0.0  # = np.linalg.norm(v): sqrt of the dot product
        a, ab = self._a, self._ab
        t = np.where(self._positive, np.einsum("ij,ij->i", q - a, ab) / self._safe, 0.0)
        t = np.clip(t, 0.0, 1.0)
        closest = a + t[:, None] * ab
        diff = closest - q
        d2 = np.einsum("ij,ij->i", diff, diff)
        i = int(d2.argmin())
        return math.sqrt(d2[i]), closest[i], float(self._cum[i] + t[i] * self._seg[i])


def distance_to_polyline(p: NDArray[np.floating], path: NDArray[np.floating]) -> float:
    """Euclidean distance from point ``p`` (3,) to the polyline ``path`` (N, 3) [m]; to the point when N == 1."""
    return closest_on_polyline(p, path)[0]


@dataclass(frozen=True)
class DeviationConfig:
    """How the reference path is made and renewed."""

    horizon_s: float = 4.0
    """Longest rollout of the agent in the clone [s] (simulated time, at the control period)."""
    idle_regenerate_s: float = 1.0
    """Regenerate the path after the operator has been idle this long [s]."""
    idle_speed: float = 0.002
    """Human command speed below which the operator counts as idle [m/s]."""
    regenerate_at_end: bool = True
    """Regenerate the path when the tool reaches the end of a path that the horizon cut short."""
    end_margin: float = 0.002
    """The tool is at the end of the path when its closest point lies within this of the last point [m]."""

    def __post_init__(self) -> None:
        if not (self.horizon_s > 0 and self.idle_regenerate_s > 0 and self.idle_speed >= 0 and self.end_margin >= 0):
            raise ConfigError(
                "horizon_s and idle_regenerate_s must be > 0 [s], idle_speed and end_margin >= 0; "
                f"got {self.horizon_s}, {self.idle_regenerate_s}, {self.idle_speed}, {self.end_margin}"
            )
