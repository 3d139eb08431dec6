"""A tool-tip pose in the task frame, the one pose type the controller's safety bound and every robot share."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

__all__ = ["TipPose"]


class TipPose(NamedTuple):
    """A tool-tip pose in the task frame: position (3,) [m] and yaw about z [rad]."""

    position: NDArray[np.float64]
    yaw: float
