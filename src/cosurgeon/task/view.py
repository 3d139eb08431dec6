"""The task view: what one control tick knows of the task, built once per tick from the robot.

The trial loop builds a :class:`TaskView` from the robot each tick (the tip from ``measured_cp``, the rest from the
task observation, the time from the loop's clock) and hands the same view to the controller. Its
:meth:`TaskView.target_distance` is the one definition of "near the target" that the segmented modes hand over on: the
horizontal distance from the tool tip to the current target, which is the block's grasp tab until it is held and the
goal peg while it is.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

__all__ = ["TaskView"]

Vec3 = tuple[float, float, float]


@dataclass(frozen=True)
class TaskView:
    """One tick's task state in the task frame. Positions [m], angles [rad].

    Attributes:
        tip: tool-tip position, at the observation's float32 precision (what the agents see).
        yaw: tool-tip yaw.
        grasp_point: the block's grasp tab.
        goal: top centre of the goal peg.
        grasped: the block is held.
        time: the tick's start on the trial's clock [s] (the loop's tick counter times the control period).
    """

    tip: Vec3
    yaw: float
    grasp_point: Vec3
    goal: Vec3
    grasped: bool
    time: float = 0.0

    @property
    def target(self) -> Vec3:
        """The current target: the grasp tab until the block is held, then the goal peg."""
        return self.goal if self.grasped else self.grasp_point

    def target_distance(self) -> float:
        """Horizontal distance from the tool tip to :attr:`target` [m] ("near the target" compares it to a radius).

        Example:
            >>> TaskView((0.0, 0.0, 0.05), 0.0, (0.03, 0.04, 0.0), (0.1, 0.0, 0.0), False).target_distance()
            0.05
        """
        gx, gy, _ = self.target
        return math.hypot(self.tip[0] - gx, self.tip[1] - gy)
