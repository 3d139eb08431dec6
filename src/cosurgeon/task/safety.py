"""Safety: one function that bounds a tool command before any robot backend receives it.

Every backend (the in-process simulator, a dVRK over CRTK) gets its setpoints through :func:`bound_command`, so the
same limits hold in simulation and on the wire:

- **finite**: a NaN or inf in the command never reaches the robot; the tool holds its setpoint instead;
- **speed**: the translation per tick is capped at ``max_step`` [m] (``max_speed * control_dt``), the yaw change at
  ``max_yaw_step`` [rad]. The cap is on the translation's length; ``per_axis`` caps each component instead, as the
  environment clips an action (a diagonal command then keeps up to sqrt(3) ``max_step``);
- **workspace**: the setpoint is clipped to the robot's task-frame box (the reachable volume under the RCM), with
  :func:`cosurgeon.geometry.clamp_to_box`, the one workspace bound (the environment's actions use it too).

It is a pure function on plain floats (it runs every control tick).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from cosurgeon.errors import ConfigError
from cosurgeon.geometry import Box, clamp_to_box
from cosurgeon.task.pose import TipPose

__all__ = ["SafeCommand", "SafetyLimits", "bound_command"]


@dataclass(frozen=True)
class SafetyLimits:
    """Per-tick bounds on a tool command.

    Attributes:
        max_step: largest translation per tick [m].
        max_yaw_step: largest yaw change per tick [rad].
        workspace: (low, high) corners of the task-frame box the setpoint must stay in [m].
        per_axis: cap each component of the translation at ``max_step`` instead of its length (False, the default:
            the length). A diagnostic of the environment's clipping (docs/learning.md), not a safety setting.
    """

    max_step: float
    max_yaw_step: float
    workspace: Box
    per_axis: bool = False

    def __post_init__(self) -> None:
        if not (math.isfinite(self.max_step) and self.max_step > 0):
            raise ConfigError(f"max_step must be a positive distance [m], got {self.max_step}")
        if not (math.isfinite(self.max_yaw_step) and self.max_yaw_step > 0):
            raise ConfigError(f"max_yaw_step must be a positive angle [rad], got {self.max_yaw_step}")
        lo, hi = self.workspace
        if len(lo) != 3 or len(hi) != 3 or not all(a < b for a, b in zip(lo, hi, strict=True)):
            raise ConfigError(
                f"workspace must be two corners (low, high) with low < high per axis, got {self.workspace}"
            )


class SafeCommand(NamedTuple):
    """A bounded setpoint and what the bounds changed.

    ``dx`` [m] and ``dyaw`` [rad] are the increments actually applied to the setpoint; ``limited`` names the bounds
    that acted: any of ``"nonfinite"``, ``"speed"``, ``"yaw_rate"``, ``"workspace"``.
    """

    pose: TipPose
    dx: NDArray[np.float64]
    dyaw: float
    limited: tuple[str, ...]


def bound_command(setpoint: TipPose, dx: NDArray[np.floating], dyaw: float, limits: SafetyLimits) -> SafeCommand:
    """Apply the increment ``(dx, dyaw)`` to ``setpoint`` within ``limits``.

    Args:
        setpoint: the robot's current setpoint (task frame).
        dx: commanded translation (3,) [m].
        dyaw: commanded yaw change [rad].
        limits: the bounds.

    Returns:
        The new setpoint. With a non-finite input it is ``setpoint`` unchanged (the tool holds).

    Example:
        >>> lim = SafetyLimits(0.001, 0.03, ((-0.1, -0.1, 0.0), (0.1, 0.1, 0.1)))
        >>> c = bound_command(TipPose(np.array([0.0, 0.0, 0.05]), 0.0), np.array([0.003, 0.0, 0.0]), 0.0, lim)
        >>> [round(float(v), 6) for v in c.pose.position], c.limited
        ([0.001, 0.0, 0.05], ('speed',))
    """
    px, py, pz = (float(v) for v in setpoint.position)
    x, y, z = (float(v) for v in dx)
    w = float(dyaw)
    if not all(math.isfinite(v) for v in (x, y, z, w, px, py, pz, setpoint.yaw)):
        return SafeCommand(TipPose(np.array((px, py, pz)), float(setpoint.yaw)), np.zeros(3), 0.0, ("nonfinite",))
    limited: list[str] = []
    if limits.per_axis:
        cap = limits.max_step
        cx, cy, cz = min(cap, max(-cap, x)), min(cap, max(-cap, y)), min(cap, max(-cap, z))
        if (cx, cy, cz) != (x, y, z):
            x, y, z = cx, cy, cz
            limited.append("speed")
    elif (n := math.sqrt(x * x + y * y + z * z)) > limits.max_step:
        f = limits.max_step / n
        x, y, z = x * f, y * f, z * f
        limited.append("speed")
    if abs(w) > limits.max_yaw_step:
        w = math.copysign(limits.max_yaw_step, w)
        limited.append("yaw_rate")
    tx, ty, tz = px + x, py + y, pz + z
    cx, cy, cz = clamp_to_box(tx, ty, tz, limits.workspace)
    if (cx, cy, cz) != (tx, ty, tz):
        limited.append("workspace")
    yaw = min(math.pi, max(-math.pi, float(setpoint.yaw) + w))
    return SafeCommand(
        TipPose(np.array((cx, cy, cz)), yaw), np.array((cx - px, cy - py, cz - pz)), yaw - setpoint.yaw, tuple(limited)
    )
