"""The task's own vocabulary, below the simulator-facing layers: the action codec and the per-tick task view.

Both the Gymnasium environment and the shared controller speak it, so neither needs the other:

- :class:`~cosurgeon.task.action.ActionCodec`: a normalised action ``[vx, vy, vz, yaw_rate, jaw]`` in [-1, 1] to
  increments in metres and radians and back, with the jaw's sign;
- :class:`~cosurgeon.task.view.TaskView`: what one control tick knows of the task (tip, yaw, grasp, the current
  target), built once per tick and read by the controller, with the one definition of "near the target";
- :class:`~cosurgeon.task.pose.TipPose`: a tool-tip pose in the task frame.
"""

from cosurgeon.task.action import ACTION_DIM, ActionCodec, Increment
from cosurgeon.task.pose import TipPose
from cosurgeon.task.view import TaskView

__all__ = ["ACTION_DIM", "ActionCodec", "Increment", "TaskView", "TipPose"]
