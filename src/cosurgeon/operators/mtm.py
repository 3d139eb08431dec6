"""A dVRK master tool manipulator (MTM) and the surgeon console's foot pedals over ROS 1 / CRTK, as an operator.

Topics (dVRK 2.x API, jhu-dvrk/sawIntuitiveResearchKit wiki "API 2.x": Arms/All ``measured_cp``, MTM
``gripper/measured_js``, Console/Foot pedals; see :func:`cosurgeon.robots.crtk.mtm_topics`):

==============================  =========================  ==================================================
topic                           type                       used for
==============================  =========================  ==================================================
``/MTMR/measured_cp``           geometry_msgs/PoseStamped  hand displacement per tick, yaw increment
``/MTMR/gripper/measured_js``   sensor_msgs/JointState     jaw: closed while ``position[0] < jaw_closed_below``
``/footpedals/clutch``          sensor_msgs/Joy            clutch while ``buttons[0] == 1``
``/footpedals/camera``          sensor_msgs/Joy            the take-over pedal while ``buttons[0] == 1``
==============================  =========================  ==================================================

**Take-over pedal: CAMERA.** The dVRK console uses the COAG pedal as the operator-present dead-man switch on setups
without a head sensor (dVRK console schema, ``PEDALS_ONLY``: "the operator was considered present if and only if the
COAG pedal was pressed"), so it is held throughout teleoperation and cannot signal a take-over. CAMERA switches the
console's own MTM teleoperation from the PSMs to the ECM; cosurgeon replaces the console's PSM teleoperation (the
dVRK MTM-PSM teleop must be off, otherwise it too sends ``servo_cp``) and drives no ECM, so CAMERA is free for the
take-over. ``MTMMap.pedal_topic`` changes it (e.g. to ``/footpedals/bicoag``).

Per tick :meth:`MTMOperator.read` returns the hand's displacement since the previous read (unscaled: the controller
applies the 0.2 motion scale), rotated into the task frame by ``MTMMap.rotation`` (the MTM's ``measured_cp`` is in the
stereo display's frame; identity matches the virtual MTM, a real console needs its display-to-endoscope rotation), and
the yaw increment about the display's z axis. A reading older than ``MTMMap.dropout`` [s], a non-finite value or no
reading yet gives ``valid=False`` (and re-bases the displacement, so a recovered MTM does not jump). Pedals are events
(published on change), so their last value holds until the next message.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from cosurgeon.errors import ConfigError
from cosurgeon.geometry import yaw_from_quaternion
from cosurgeon.operators.base import Connectable, HumanCommand, OperatorContext
from cosurgeon.operators.device import INVALID, checked_command

__all__ = ["MTMMap", "MTMOperator"]


@dataclass(frozen=True)
class MTMMap:
    """Which MTM and pedals drive the operator, and how.

    Attributes:
        mtm: the MTM's namespace (``MTMR`` or ``MTML``).
        clutch_topic: the clutch pedal (``sensor_msgs/Joy``).
        pedal_topic: the take-over pedal (``sensor_msgs/Joy``); CAMERA by default, see the module docstring.
        jaw_closed_below: gripper angle under which the jaws close [rad].
        dropout: an MTM pose older than this is a dropout [s].
        rotation: display-to-task rotation (3, 3), row-major nested tuples, applied to the hand displacement.
    """

    mtm: str = "MTMR"
    clutch_topic: str = "/footpedals/clutch"
    pedal_topic: str = "/footpedals/camera"
    jaw_closed_below: float = 0.15
    dropout: float = 0.1
    rotation: tuple[tuple[float, float, float], tuple[float, float, float], tuple[float, float, float]] = (
        (1.0, 0.0, 0.0),
        (0.0, 1.0, 0.0),
        (0.0, 0.0, 1.0),
    )

    def __post_init__(self) -> None:
        if not (math.isfinite(self.dropout) and self.dropout > 0):
            raise ConfigError(f"MTMMap.dropout must be a positive time [s], got {self.dropout!r}")
        if not math.isfinite(self.jaw_closed_below):
            raise ConfigError("MTMMap.jaw_closed_below must be a finite angle [rad]")
        r = np.asarray(self.rotation, dtype=np.float64)
        if r.shape != (3, 3) or not np.allclose(r @ r.T, np.eye(3), atol=1e-6):
            raise ConfigError("MTMMap.rotation must be a 3x3 rotation matrix")


class _Slot:
    __slots__ = ("arrived", "msg")

    def __init__(self) -> None:
        self.msg: Any = None
        self.arrived = -math.inf


class MTMOperator(Connectable):
    """An MTM and the foot pedals over ROS 1 as an :class:`~cosurgeon.operators.base.Operator`.

    :meth:`connect` starts this process's ROS node if needed and subscribes; :meth:`read` never raises.

    Args:
        mapping: MTM, pedals, thresholds; defaults to :class:`MTMMap`.
    """

    def __init__(self, mapping: MTMMap | None = None) -> None:
        self.mapping = mapping or MTMMap()
        self._rot = np.asarray(self.mapping.rotation, dtype=np.float64)
        self._subs: list[Any] = []
        self._cp, self._grip, self._clutch, self._pedal = _Slot(), _Slot(), _Slot(), _Slot()
        self.reset()

    def connect(self) -> None:
        """Subscribe to the MTM and the pedals.

        Raises:
            RosMissingError: ROS 1 is not installed (``bash scripts/install-ros.sh``).
            RosMasterError: no ROS master answers.
        """
        if self._subs:
            return
        from cosurgeon.robots import ros
        from cosurgeon.robots.crtk import mtm_topics

        m = ros.ros_modules()
        rospy = ros.ensure_node("cosurgeon_mtm")
        gm, sm = m["geometry_msgs"], m["sensor_msgs"]
        t = mtm_topics(self.mapping.mtm)  # the pedals come from the mapping
        store, mp = self._store, self.mapping

        def subscribe() -> list[Any]:
            return [
                rospy.Subscriber(t["measured_cp"], gm.PoseStamped, store, self._cp, queue_size=1, tcp_nodelay=True),
                rospy.Subscriber(t["gripper/measured_js"], sm.JointState, store, self._grip, queue_size=1),
                rospy.Subscriber(mp.clutch_topic, sm.Joy, store, self._clutch, queue_size=5),
                rospy.Subscriber(mp.pedal_topic, sm.Joy, store, self._pedal, queue_size=5),
            ]

        self._subs = ros.register(subscribe, f"subscribing to /{mp.mtm}")

    @staticmethod
    def _store(msg: Any, slot: _Slot) -> None:
        slot.msg = msg
        slot.arrived = time.perf_counter()

    def disconnect(self) -> None:
        """Unregister the subscriptions."""
        from cosurgeon.robots import ros

        ros.unregister(self._subs)
        self._subs = []

    def reset(self, seed: int | None = None) -> None:
        """Forget the previous hand pose: the next read has zero displacement."""
        self._prev: tuple[np.ndarray, float] | None = None

    @staticmethod
    def _pressed(slot: _Slot) -> bool:
        msg = slot.msg
        return msg is not None and len(msg.buttons) > 0 and int(msg.buttons[0]) == 1

    def read(self, context: OperatorContext) -> HumanCommand:
        """The hand's motion since the last read; ``valid=False`` on a dropout or a bad reading (never raises)."""
        try:
            msg = self._cp.msg
            if msg is None or time.perf_counter() - self._cp.arrived > self.mapping.dropout:
                self._prev = None
                return INVALID
            p, q = msg.pose.position, msg.pose.orientation
            pos = np.array((p.x, p.y, p.z), dtype=np.float64)
            # Yaw about the display z axis of the MTM's orientation (quaternion x, y, z, w).
            yaw = yaw_from_quaternion((q.w, q.x, q.y, q.z))
            if not (np.all(np.isfinite(pos)) and math.isfinite(yaw)):
                self._prev = None
                return INVALID
            prev = self._prev
            self._prev = (pos, yaw)
            if prev is None:
                dpos, dyaw = np.zeros(3), 0.0
            else:
                dpos = self._rot @ (pos - prev[0])
                dyaw = math.remainder(yaw - prev[1], 2.0 * math.pi)
            grip = self._grip.msg
            jaw_closed = bool(grip is not None and grip.position and grip.position[0] < self.mapping.jaw_closed_below)
            return checked_command(
                dpos, dyaw, jaw_closed=jaw_closed, clutch=self._pressed(self._clutch), pedal=self._pressed(self._pedal)
            )
        except Exception:  # a read never raises: the robot holds instead
            return INVALID
