"""The action codec: one definition of what a normalised action means in metres and radians.

An action is ``[vx, vy, vz, yaw_rate, jaw]`` in [-1, 1] (the ``cosurgeon/PegTransfer-v0`` action space). Over one
control period it moves the tool tip by ``a[:3] * step_len`` [m] and its yaw by ``a[3] * yaw_step`` [rad], where
``step_len = max_speed * control_dt`` and ``yaw_step = max_yaw_rate * control_dt``; ``a[4] < 0`` closes the jaws. The
environment decodes its actions with it, the shared controller decodes the agent's, and the trial log encodes the
executed command back into an action for demonstration files.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

__all__ = ["ACTION_DIM", "ActionCodec", "Increment"]

#: Length of an action vector: three velocities, the yaw rate and the jaw.
ACTION_DIM = 5


class Increment(NamedTuple):
    """One tick's motion: translation ``(dx, dy, dz)`` [m], yaw change [rad], and whether the jaws close."""

    dx: tuple[float, float, float]
    dyaw: float
    jaw_closed: bool


def _clip1(v: float) -> float:
    return -1.0 if v < -1.0 else (1.0 if v > 1.0 else v)


@dataclass(frozen=True)
class ActionCodec:
    """Normalised action <-> per-tick increments.

    Attributes:
        step_len: tip translation per tick at action magnitude 1 [m] (``max_speed * control_dt``).
        yaw_step: yaw change per tick at action magnitude 1 [rad] (``max_yaw_rate * control_dt``).

    Example:
        >>> c = ActionCodec.for_rate(max_speed=0.05, max_yaw_rate=1.0, control_dt=0.1)
        >>> inc = c.decode([1.0, -2.0, 0.0, 0.5, -1.0])
        >>> [round(v, 6) for v in inc.dx], round(inc.dyaw, 6), inc.jaw_closed
        ([0.005, -0.005, 0.0], 0.05, True)
        >>> c.encode(inc.dx, inc.dyaw, inc.jaw_closed).tolist()
        [1.0, -1.0, 0.0, 0.5, -1.0]
    """

    step_len: float
    yaw_step: float

    @classmethod
    def for_rate(cls, max_speed: float, max_yaw_rate: float, control_dt: float) -> ActionCodec:
        """The codec of a loop at ``control_dt`` [s] with speed caps ``max_speed`` [m/s], ``max_yaw_rate`` [rad/s]."""
        return cls(max_speed * control_dt, max_yaw_rate * control_dt)

    def decode(self, action: NDArray[np.floating] | list[float] | tuple[float, ...]) -> Increment:
        """The increments of ``action`` (5,), each component clipped to [-1, 1] first (NaN is the caller's check)."""
        vx, vy, vz, wz, jaw = (_clip1(float(v)) for v in action[:ACTION_DIM])
        s = self.step_len
        return Increment((vx * s, vy * s, vz * s), wz * self.yaw_step, jaw < 0.0)

    def encode(
        self, dx: NDArray[np.floating] | tuple[float, ...], dyaw: float, jaw_closed: bool
    ) -> NDArray[np.float32]:
        """The action (5,) float32 that :meth:`decode` maps to ``(dx [m], dyaw [rad], jaw_closed)``."""
        action = np.zeros(ACTION_DIM, dtype=np.float32)
        action[:3] = np.asarray(dx, dtype=np.float64) / self.step_len
        action[3] = dyaw / self.yaw_step
        action[4] = jaw_sign(jaw_closed)
        return action


def jaw_sign(closed: bool) -> float:
    """The jaw component of an action: -1 closes, +1 opens."""
    return -1.0 if closed else 1.0
