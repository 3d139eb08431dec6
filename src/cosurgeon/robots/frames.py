"""Frames of a CRTK arm: the tool's yaw, and the registration from the arm's base frame to the task frame."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from cosurgeon.errors import ConfigError
from cosurgeon.sim.scene import SceneLayout

__all__ = ["Registration", "yaw_of"]


def yaw_of(r: ArrayLike) -> float:
    """Tool yaw [rad] of a tip rotation (3, 3): the angle of the tip's x axis in the xy plane.

    The inverse of :func:`cosurgeon.sim.psm.tip_down_rotation` (and what ``PegTransferSim.tip_yaw`` measures).
    """
    m = np.asarray(r, dtype=np.float64).reshape(3, 3)
    return math.atan2(float(m[1, 0]), float(m[0, 0]))


@dataclass(frozen=True)
class Registration:
    """The rigid transform from the arm's base frame (the frame of its ``measured_cp``) to the task frame.

    ``p_task = rotation @ p_base + translation``. For a PSM whose ``measured_cp`` is relative to its RCM, this is the
    RCM-to-board registration that a real setup must calibrate (``docs/dvrk.md``); the virtual arm's is
    :meth:`virtual`: identity rotation, translation = the RCM's position on the board.

    Attributes:
        rotation: rotation matrix (3, 3), row-major nested tuples.
        translation: the base frame's origin in the task frame (3,) [m].
    """

    rotation: tuple[tuple[float, float, float], tuple[float, float, float], tuple[float, float, float]] = (
        (1.0, 0.0, 0.0),
        (0.0, 1.0, 0.0),
        (0.0, 0.0, 1.0),
    )
    translation: tuple[float, float, float] = (0.0, 0.0, 0.16)

    def __post_init__(self) -> None:
        r = np.asarray(self.rotation, dtype=np.float64)
        t = np.asarray(self.translation, dtype=np.float64)
        if r.shape != (3, 3) or t.shape != (3,) or not (np.all(np.isfinite(r)) and np.all(np.isfinite(t))):
            raise ConfigError("Registration needs a finite 3x3 rotation and a finite 3-vector translation [m]")
        if not np.allclose(r @ r.T, np.eye(3), atol=1e-6) or np.linalg.det(r) < 0:
            raise ConfigError("Registration.rotation must be a proper rotation (orthonormal, det +1)")

    @classmethod
    def virtual(cls, layout: SceneLayout | None = None) -> Registration:
        """The virtual dVRK's registration: identity rotation, translation = ``layout.rcm`` [m]."""
        rcm = (layout or SceneLayout()).rcm
        return cls(translation=(float(rcm[0]), float(rcm[1]), float(rcm[2])))

    @property
    def matrix(self) -> NDArray[np.float64]:
        """The rotation as an array (3, 3)."""
        return np.asarray(self.rotation, dtype=np.float64)

    def to_task(self, p_base: ArrayLike, r_base: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Base-frame position (3,) [m] and rotation (3, 3) -> task-frame position and rotation."""
        r = self.matrix
        return r @ np.asarray(p_base, dtype=np.float64) + np.asarray(self.translation), r @ np.asarray(r_base)

    def to_base(self, p_task: ArrayLike, r_task: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Task-frame position (3,) [m] and rotation (3, 3) -> base-frame position and rotation."""
        r = self.matrix
        p = r.T @ (np.asarray(p_task, dtype=np.float64) - np.asarray(self.translation))
        return p, r.T @ np.asarray(r_task, dtype=np.float64)
