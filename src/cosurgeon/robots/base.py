"""The robot interface, in the CRTK vocabulary that every dVRK (2.x and later) speaks.

The shared controller talks to a robot only through :class:`Robot`. Two backends implement it:

- :class:`cosurgeon.robots.sim.SimRobot`: the MuJoCo PSM in-process (the Gymnasium env stays the face for learning);
- :class:`cosurgeon.robots.crtk.CRTKRobot`: a dVRK PSM (or the virtual one, ``cosurgeon dvrk serve-sim``) over ROS 1.

Names follow the CRTK Robot API (collaborative-robotics.github.io, "CRTK: robot API") and the dVRK 2.x topics:

- ``measured_cp``: the measured Cartesian pose of the tool tip; ``setpoint_cp``: the last setpoint the robot accepted;
- ``measured_jaw``: the jaw opening (the jaw is its own sub-arm, ``PSM1/jaw/measured_js``);
- ``servo_cp``: stream an absolute Cartesian setpoint (non-blocking, at the control rate);
- ``jaw_servo_jp``: stream an absolute jaw angle;
- ``operating_state``: the life cycle (``DISABLED``, ``ENABLED``, ``PAUSED``, ``FAULT``).

Poses here are in the **task frame**: the peg board's world frame (x right of the endoscope view, y away from it, z up,
metres), the frame the agents were trained in. A backend converts to and from its own base frame (for a PSM, the RCM
frame) with its registration transform; see ``docs/dvrk.md`` for what a real setup must calibrate.

The tool points straight down during peg transfer, so orientation is carried as a yaw [rad] about the world z axis
(:func:`cosurgeon.sim.psm.tip_down_rotation` is the full rotation).

A backend also reports the **task status**: what the scene did in the last period (grasp, release, failures), and
whether the block is on the goal peg. In simulation that comes from the physics; on a real robot from a declared scene
source (a tracker, or the experimenter), which is the part of the task a robot alone cannot see.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Literal, NamedTuple, Protocol, runtime_checkable

import numpy as np
from numpy.typing import NDArray

from cosurgeon.errors import CosurgeonError
from cosurgeon.task.pose import TipPose  # defined with the task frame; re-exported as the robots' pose

if TYPE_CHECKING:
    from cosurgeon.sim.peg_transfer import SimState

__all__ = ["OPERATING_STATES", "OperatingState", "Robot", "RobotTimeoutError", "Stamped", "TaskStatus", "TipPose"]

OperatingState = Literal["DISABLED", "ENABLED", "PAUSED", "FAULT"]
#: The CRTK operating states (crtk_msgs/operating_state.state).
OPERATING_STATES: tuple[str, ...] = ("DISABLED", "ENABLED", "PAUSED", "FAULT")


class Stamped(NamedTuple):
    """A value and the time it was measured, on the robot's clock [s] (CRTK: "keep the latest with its stamp")."""

    value: Any
    stamp: float


@dataclass(frozen=True)
class TaskStatus:
    """What the task did in the last control period.

    Attributes:
        events: events in the period, as ``{"kind": ..., "time": ...}`` dicts (kinds of
            :class:`cosurgeon.sim.peg_transfer.Event`: grasp, release, collision, drop, off_board, workspace,
            obstacle_contact).
        failures: the failure kinds among them (collision, drop, off_board, workspace).
        success: the block rests on the goal peg and the tool has let go of it.
        grasped: the tool holds the block.
        block_location: ``"peg<i>"``, ``"board"``, ``"off_board"``, ``"held"`` or ``"moving"``.
        stage: the task stage (``approach``, ``grasp``, ``transfer``, ``place``).
    """

    events: tuple[dict[str, Any], ...] = ()
    failures: tuple[str, ...] = ()
    success: bool = False
    grasped: bool = False
    block_location: str = ""
    stage: str = "approach"
    extra: dict[str, Any] = field(default_factory=dict)


class RobotTimeoutError(CosurgeonError, RuntimeError):
    """The robot stopped answering (stale measurements past the watchdog limit, or the ROS master went away)."""


@runtime_checkable
class Robot(Protocol):
    """A PSM doing peg transfer, in CRTK terms. Units: metres, radians, seconds; poses in the task frame.

    The control loop calls, per period: :meth:`observation` (what the agent sees), :meth:`measured_cp` and
    :meth:`setpoint_cp`, then :meth:`servo_cp` and :meth:`jaw_servo_jp` with the bounded command, then :meth:`tick`,
    which advances the simulator by one period or waits for the next period on a real robot, and returns the task
    status.
    """

    control_dt: float
    """Control period [s]."""
    target: str
    """``"close"`` or ``"far"``: which peg is the goal."""
    obstacle: str
    """``"none"``, ``"visual"`` or ``"physical"``."""
    workspace_box: tuple[tuple[float, float, float], tuple[float, float, float]]
    """(low, high) corners of the task-frame box the tool tip is bounded to [m]: the reachable volume under the RCM
    that the safety layer clips every setpoint to (:func:`cosurgeon.control.safety.bound_command`)."""
    max_yaw_rate: float
    """Tool yaw rate at full command [rad/s] (the agents' action scale)."""

    def reset(self, seed: int | None = None, options: dict[str, Any] | None = None) -> TaskStatus:
        """Start a trial: a random start from ``seed``, or the start state ``options`` (env ``reset`` options).

        A real robot moves the tool to the start pose (``move_cp``) and waits for the scene to be ready.
        """
        ...

    def operating_state(self) -> str:
        """The CRTK operating state: ``DISABLED``, ``ENABLED``, ``PAUSED`` or ``FAULT``."""
        ...

    def measured_cp(self) -> Stamped:
        """The measured tool-tip pose (a :class:`TipPose`) with its stamp [s]."""
        ...

    def setpoint_cp(self) -> Stamped:
        """The last tool-tip setpoint the robot accepted (a :class:`TipPose`) with its stamp [s]."""
        ...

    def measured_jaw(self) -> Stamped:
        """The measured jaw opening angle [rad] with its stamp [s]."""
        ...

    def observation(self) -> NDArray[np.float32]:
        """The agent's observation (19,), laid out as :data:`cosurgeon.envs.peg_transfer.OBS_LAYOUT`."""
        ...

    def servo_cp(self, pose: TipPose) -> None:
        """Stream an absolute tool-tip setpoint. The caller has bounded it (:func:`cosurgeon.control.safety`)."""
        ...

    def jaw_servo_jp(self, closed: bool) -> None:
        """Stream the jaw setpoint: closed (grasp) or open."""
        ...

    def hold(self) -> None:
        """Stop moving: keep the current setpoint (sent when a tick has no valid command)."""
        ...

    def tick(self) -> TaskStatus:
        """Advance one control period (simulate it, or wait for it) and report what the task did."""
        ...

    def snapshot(self) -> SimState | None:
        """An exact simulator state for the reference-path planner, or None when the robot is real (the planner then
        starts its rollout from :meth:`observation`)."""
        ...

    def close(self) -> None:
        """Release the backend (stop streaming; a real arm is left holding its pose)."""
        ...
