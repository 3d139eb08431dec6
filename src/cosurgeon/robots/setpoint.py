"""The bound on every setpoint a CRTK client streams to a dVRK arm: workspace first, then the step, then the rotation.

The dVRK API says a ``servo_cp`` goal must be reachable within one clock tick and that large motions use ``move_cp``
(sawIntuitiveResearchKit wiki "API 2.x", ``servo_cp``). The shared controller's bound
(:func:`cosurgeon.control.safety.bound_command`) limits the step and then clamps to the workspace, so a clamped
target may lie any distance from the arm. :func:`bound_setpoint` is the client's own last bound, in the other order:

1. the position is clamped to the task-frame workspace (:func:`cosurgeon.geometry.clamp_to_box`);
2. the step from the arm's current setpoint is limited to ``max_step`` [m];
3. the rotation from the current setpoint's rotation is limited to ``max_rotation`` [rad] (the geodesic angle),
   along the shortest path.

A target that already satisfies all three comes back unchanged (bit for bit), so the bound does not change a trial
whose commands were bounded upstream. :func:`bound_jaw` limits the jaw angle's change per tick the same way.

Pure functions on numpy arrays; units: metres, radians.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from cosurgeon.errors import ConfigError
from cosurgeon.geometry import Box, clamp_to_box

__all__ = [
    "BoundedSetpoint",
    "StreamLimits",
    "bound_jaw",
    "bound_setpoint",
    "rotation_angle",
    "rotation_toward",
]


class StreamLimits(NamedTuple):
    """Per-tick bounds of a streamed setpoint.

    Attributes:
        workspace: (low, high) corners of the task-frame box [m].
        max_step: largest translation per tick [m].
        max_rotation: largest rotation per tick [rad].
        max_jaw_step: largest jaw angle change per tick [rad].
    """

    workspace: Box
    max_step: float
    max_rotation: float
    max_jaw_step: float

    @classmethod
    def checked(cls, workspace: Box, max_step: float, max_rotation: float, max_jaw_step: float) -> StreamLimits:
        """The limits, validated (positive and finite; ``low < high`` per axis).

        Raises:
            ConfigError: a limit is not positive and finite, or the box is empty.
        """
        for name, v in (("max_step", max_step), ("max_rotation", max_rotation), ("max_jaw_step", max_jaw_step)):
            if not (math.isfinite(v) and v > 0):
                raise ConfigError(f"{name} must be positive and finite, got {v!r}")
        lo, hi = workspace
        if not all(a < b for a, b in zip(lo, hi, strict=True)):
            raise ConfigError(f"the workspace needs low < high per axis, got {workspace}")
        return cls(workspace, float(max_step), float(max_rotation), float(max_jaw_step))


class BoundedSetpoint(NamedTuple):
    """A bounded setpoint: position (3,) [m], rotation (3, 3), and the bounds that acted (``"workspace"``,
    ``"step"``, ``"rotation"``)."""

    position: NDArray[np.float64]
    rotation: NDArray[np.float64]
    limited: tuple[str, ...]


def rotation_angle(r: ArrayLike) -> float:
    """The angle [rad] of a rotation matrix (3, 3), in [0, pi].

    Example:
        >>> round(rotation_angle([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]]), 6)
        1.570796
    """
    m = np.asarray(r, dtype=np.float64)
    c = (float(np.trace(m)) - 1.0) / 2.0
    return math.acos(max(-1.0, min(1.0, c)))


def _axis(rel: NDArray[np.float64], angle: float) -> NDArray[np.float64]:
    """The unit axis of the rotation ``rel`` of angle ``angle`` (0 < angle <= pi)."""
    w: NDArray[np.float64] = np.array([rel[2, 1] - rel[1, 2], rel[0, 2] - rel[2, 0], rel[1, 0] - rel[0, 1]])
    n = float(np.linalg.norm(w))
    if n > 1e-6:
        return w / n
    # Near pi the skew part vanishes: the axis is the column of (rel + I) / 2 with the largest norm.
    b = (rel + np.eye(3)) / 2.0
    k = int(np.argmax(np.diag(b)))
    col: NDArray[np.float64] = b[:, k]
    return col / float(np.linalg.norm(col))


def _rodrigues(axis: NDArray[np.float64], angle: float) -> NDArray[np.float64]:
    x, y, z = axis
    k = np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])
    out: NDArray[np.float64] = np.eye(3) + math.sin(angle) * k + (1.0 - math.cos(angle)) * (k @ k)
    return out


def rotation_toward(r_from: ArrayLike, r_to: ArrayLike, max_angle: float) -> tuple[NDArray[np.float64], bool]:
    """``r_to``, or the rotation ``max_angle`` [rad] from ``r_from`` along the geodesic towards it when it is further.

    Returns:
        The rotation (3, 3) and whether it was limited.
    """
    a = np.asarray(r_from, dtype=np.float64)
    b = np.asarray(r_to, dtype=np.float64)
    rel = a.T @ b
    angle = rotation_angle(rel)
    if angle <= max_angle:
        return b, False
    return a @ _rodrigues(_axis(rel, angle), max_angle), True


def bound_setpoint(
    base_position: ArrayLike,
    base_rotation: ArrayLike,
    position: ArrayLike,
    rotation: ArrayLike,
    limits: StreamLimits,
) -> BoundedSetpoint:
    """Bound a setpoint: clamp ``position`` to the workspace, then limit the step from ``base_position`` and the
    rotation from ``base_rotation``.

    Args:
        base_position: the arm's current setpoint (3,) [m], task frame.
        base_rotation: its rotation (3, 3).
        position: the commanded position (3,) [m].
        rotation: the commanded rotation (3, 3).
        limits: the bounds.

    Example:
        >>> lim = StreamLimits(((-0.1, -0.1, 0.0), (0.1, 0.1, 0.1)), 0.001, 0.05, 0.1)
        >>> b = bound_setpoint([0.0995, 0.0, 0.05], np.eye(3), [0.5, 0.0, 0.05], np.eye(3), lim)
        >>> [round(float(v), 6) for v in b.position], b.limited  # clamped to x = 0.1 first: 0.5 mm away, in reach
        ([0.1, 0.0, 0.05], ('workspace',))
    """
    bp = np.asarray(base_position, dtype=np.float64)
    p = np.asarray(position, dtype=np.float64)
    limited: list[str] = []
    c = np.array(clamp_to_box(float(p[0]), float(p[1]), float(p[2]), limits.workspace))
    if not np.array_equal(c, p):
        limited.append("workspace")
    d = c - bp
    n = float(np.linalg.norm(d))
    if n > limits.max_step:
        c = bp + d * (limits.max_step / n)
        limited.append("step")
    r, rot_limited = rotation_toward(base_rotation, rotation, limits.max_rotation)
    if rot_limited:
        limited.append("rotation")
    return BoundedSetpoint(c, r, tuple(limited))


def bound_jaw(base: float, target: float, max_step: float) -> float:
    """The jaw angle ``target`` [rad], moved at most ``max_step`` [rad] from ``base``.

    Example:
        >>> round(bound_jaw(0.7, -0.17, 0.08), 6)
        0.62
    """
    return base + max(-max_step, min(max_step, target - base))
