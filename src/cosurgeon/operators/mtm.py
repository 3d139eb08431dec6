"""A dVRK master tool manipulator (MTM) and the surgeon console's foot pedals over ROS 1 / CRTK, as an operator.

Topics (dVRK 2.x API, jhu-dvrk/sawIntuitiveResearchKit wiki "API 2.x": Arms/All ``measured_cp``, MTM
``gripper/measured_js``, Console/Foot pedals; see :func:`cosurgeon.robots.topics.mtm_topics`):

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

**Freeing the MTM.** A homed MTM holds its position under its joint controller. :meth:`MTMOperator.connect` brings
it up as the dVRK's own scripts do (enable, home, each with a timeout and a one-line error naming the state it stuck
in) and then frees it the way the dVRK's teleoperation does: ``use_gravity_compensation`` true and a zero
``body/servo_cf`` wrench. While the clutch is pressed its orientation is locked (``lock_orientation`` with the
orientation at the press, ``unlock_orientation`` at the release), as the console's teleoperation does.
:meth:`MTMOperator.disconnect` holds it (``hold``). ``MTMMap.operator_topic`` (e.g. ``/console/operator_present`` or
``/footpedals/coag``) makes every reading invalid while the operator is not present (the robot holds; longer than the
controller's ``dropout_abort_s`` aborts the trial).

**The console's teleoperation.** With ``MTMMap.console`` set, :meth:`MTMOperator.connect` turns the console's own
MTM-to-PSM teleoperation off (``<console>/teleop/enable`` false, then waits for ``teleop/enabled`` false) before it
frees the MTM: left on, the console drives the MTM and the PSM too. It is then watched: turned back on, :meth:`read`
raises :class:`~cosurgeon.robots.lifecycle.ConsoleTeleopError` once (the trial loop logs it as a ``device_error``)
and every later reading is invalid, so the robot holds and the trial aborts at the dropout limit. (A CRTK robot
watches the same topic and aborts at once.)

``make_operator("mtm")`` (``--operator mtm``, ``mtm:MTMR``, ``mtm:lab/MTML``) builds one with the pedals and the
console beside the MTM (:func:`mtm_map`), COAG's ``<console>/operator_present`` as the operator-present pedal.

Per tick :meth:`MTMOperator.read` returns the hand's displacement since the previous read (unscaled: the controller
applies the 0.2 motion scale), rotated into the task frame by ``MTMMap.rotation`` (the MTM's ``measured_cp`` is in the
stereo display's frame; identity matches the virtual MTM, a real console needs its display-to-endoscope rotation), and
the yaw increment about the display's z axis. A reading older than ``MTMMap.dropout`` [s], a non-finite value or no
reading yet gives ``valid=False`` (and re-bases the displacement, so a recovered MTM does not jump). Pedals are events
(published on change), so their last value holds until the next message.
"""

from __future__ import annotations

import contextlib
import logging
import math
import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from cosurgeon.errors import ConfigError
from cosurgeon.geometry import yaw_from_quaternion
from cosurgeon.operators.base import Connectable, HumanCommand, OperatorContext
from cosurgeon.operators.device import INVALID, checked_command

__all__ = ["MTMMap", "MTMOperator", "mtm_map"]

_log = logging.getLogger("cosurgeon.dvrk")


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
        operator_topic: the operator-present pedal (``sensor_msgs/Joy``); None: not required.
        free: bring the MTM up and free it on :meth:`MTMOperator.connect` (and hold it on disconnect).
        enable_timeout: how long the MTM may take to power [s].
        home_timeout: how long the MTM may take to home [s].
        lock_on_clutch: lock the MTM's orientation while the clutch is pressed.
        console: the dVRK console's namespace (``/console``) whose teleoperation is turned off at connect and
            watched; None: left alone.
        teleop_timeout: how long the console may take to turn its teleoperation off [s].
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
    operator_topic: str | None = None
    free: bool = True
    enable_timeout: float = 5.0
    home_timeout: float = 20.0
    lock_on_clutch: bool = True
    console: str | None = None
    teleop_timeout: float = 2.0

    def __post_init__(self) -> None:
        if not (math.isfinite(self.dropout) and self.dropout > 0):
            raise ConfigError(f"MTMMap.dropout must be a positive time [s], got {self.dropout!r}")
        if not math.isfinite(self.jaw_closed_below):
            raise ConfigError("MTMMap.jaw_closed_below must be a finite angle [rad]")
        r = np.asarray(self.rotation, dtype=np.float64)
        if r.shape != (3, 3) or not np.allclose(r @ r.T, np.eye(3), atol=1e-6):
            raise ConfigError("MTMMap.rotation must be a 3x3 rotation matrix")
        for name in ("enable_timeout", "home_timeout", "teleop_timeout"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ConfigError(f"MTMMap.{name} must be a positive time [s], got {v!r}")


def mtm_map(spec: str = "mtm") -> MTMMap:
    """The mapping of an ``--operator`` spec ``mtm`` or ``mtm:<MTM>`` (``mtm:MTMR``, ``mtm:MTML``, ``mtm:lab/MTMR``):
    that MTM (default ``MTMR``), the foot pedals and the console beside it (``/footpedals``, ``/console``; under
    ``lab/`` for ``lab/MTMR``), the operator present while COAG is pressed (``<console>/operator_present``), the
    console's teleoperation turned off and watched.

    Raises:
        ConfigError: a spec of another form.
    """
    from cosurgeon.robots.topics import default_console, default_pedals, parse_robot_spec

    if spec == "mtm":
        name = "MTMR"
    elif spec.startswith("mtm:"):
        try:
            name = parse_robot_spec("crtk:" + spec[len("mtm:") :])
        except ConfigError:
            raise ConfigError(f"operator spec {spec!r} names no valid MTM: use mtm:<MTM>, e.g. mtm:MTMR") from None
    else:
        raise ConfigError(f"operator spec {spec!r} is not an MTM: use mtm or mtm:<MTM> (e.g. mtm:MTMR)")
    pedals, console = default_pedals(name), default_console(name)
    return MTMMap(
        mtm=name,
        clutch_topic=f"{pedals}/clutch",
        pedal_topic=f"{pedals}/camera",
        operator_topic=f"{console}/operator_present",
        console=console,
    )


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
        self._pubs: dict[str, Any] = {}
        self._pub_teleop: Any = None
        self._cp, self._grip, self._clutch, self._pedal = _Slot(), _Slot(), _Slot(), _Slot()
        self._present = _Slot()
        self._teleop = _Slot()
        self._teleop_off_at: float | None = None  # when connect made sure the console's teleoperation was off
        self.fault: str | None = None
        self._locked = False
        self.link: Any = None
        self.reset()

    def connect(self) -> None:
        """Subscribe to the MTM and the pedals; with ``mapping.free``, bring the MTM up and free it.

        Raises:
            RosMissingError: ROS 1 is not installed (``bash scripts/install-ros.sh``).
            RosMasterError: no ROS master answers.
            RosTimeoutError: the MTM advertises nothing.
            RobotFaultError, ArmStateError: the MTM is in FAULT or does not power or home in time.
        """
        if self._subs:
            return
        self.fault = None
        from cosurgeon.robots import ros
        from cosurgeon.robots.link import ArmLink, arm_message_types
        from cosurgeon.robots.topics import console_topics, mtm_topics

        m = ros.ros_modules()
        rospy = ros.ensure_node("cosurgeon_mtm")
        gm, sm, stdm, crtk = m["geometry_msgs"], m["sensor_msgs"], m["std_msgs"], m["crtk_msgs"]
        mp = self.mapping
        t = mtm_topics(mp.mtm)  # the pedals come from the mapping
        cp_name, op_name = arm_message_types(ros, mp.mtm, mp.enable_timeout)
        cp = getattr(gm, cp_name)
        self.link = link = ArmLink(mp.mtm, ros, getattr(crtk, op_name), _wait)
        store = self._store
        self._quat_cls, self._empty_cls, self._bool_cls = gm.Quaternion, stdm.Empty, stdm.Bool
        self._wrench_cls = gm.WrenchStamped

        def subscribe() -> list[Any]:
            subs = [
                rospy.Subscriber(t["measured_cp"], cp, store, self._cp, queue_size=1, tcp_nodelay=True),
                rospy.Subscriber(t["gripper/measured_js"], sm.JointState, store, self._grip, queue_size=1),
                rospy.Subscriber(mp.clutch_topic, sm.Joy, store, self._clutch, queue_size=5),
                rospy.Subscriber(mp.pedal_topic, sm.Joy, store, self._pedal, queue_size=5),
            ]
            if mp.operator_topic:
                subs.append(rospy.Subscriber(mp.operator_topic, sm.Joy, store, self._present, queue_size=5))
            if mp.console:
                ct = console_topics(mp.console)
                subs.append(rospy.Subscriber(ct["teleop/enabled"], stdm.Bool, store, self._teleop, queue_size=5))
                self._pub_teleop = rospy.Publisher(ct["teleop/enable"], stdm.Bool, queue_size=1, latch=True)
                subs.append(self._pub_teleop)
            pub = rospy.Publisher
            self._pubs = {
                "use_gravity_compensation": pub(t["use_gravity_compensation"], stdm.Bool, queue_size=1, latch=True),
                "body/servo_cf": pub(t["body/servo_cf"], gm.WrenchStamped, queue_size=1, latch=True),
                "hold": pub(t["hold"], stdm.Empty, queue_size=1),
                "lock_orientation": pub(t["lock_orientation"], gm.Quaternion, queue_size=1),
                "unlock_orientation": pub(t["unlock_orientation"], stdm.Empty, queue_size=1),
            }
            return [*subs, *self._pubs.values(), *link.handles(rospy, stdm, crtk)]

        self._subs = ros.register(subscribe, f"subscribing to /{mp.mtm}")
        try:
            if mp.console:
                self._console_teleop_off()
            if mp.free:
                _wait(lambda: link.state.count > 0, mp.enable_timeout, f"no operating_state from /{mp.mtm}")
                link.bring_up(mp.enable_timeout, mp.home_timeout)
                self._free()
        except BaseException:
            self.disconnect()
            raise

    def _console_teleop_off(self) -> None:
        """Turn the console's own teleoperation off and wait until it says so (``MTMMap.console``).

        Raises:
            ConsoleTeleopError: it stays on.
        """
        from cosurgeon.robots.lifecycle import ConsoleTeleopError
        from cosurgeon.robots.ros import RosTimeoutError
        from cosurgeon.robots.topics import console_topics

        mp = self.mapping
        assert mp.console is not None
        ct = console_topics(mp.console)
        pub = self._pub_teleop
        # No console on this master (nobody publishes teleop/enabled): nothing to turn off.
        with contextlib.suppress(RosTimeoutError):
            _wait(lambda: pub.get_num_connections() > 0 or self._teleop.msg is not None, 0.5, "")
        with contextlib.suppress(RosTimeoutError):
            _wait(lambda: self._teleop.msg is not None, 0.5 if pub.get_num_connections() == 0 else 2.0, "")
        msg = self._teleop.msg
        if msg is not None and bool(msg.data):
            pub.publish(self._bool_cls(data=False))
            try:
                _wait(lambda: not bool(self._teleop.msg.data), mp.teleop_timeout, "")
            except RosTimeoutError:
                raise ConsoleTeleopError(
                    f"the dVRK console's teleoperation stays on ({ct['teleop/enabled']}) after {ct['teleop/enable']} "
                    f"false: it drives /{mp.mtm} and the PSM too; turn it off on the console, then rerun"
                ) from None
        self._teleop_off_at = time.perf_counter()

    def _teleop_back_on(self) -> bool:
        """Whether the console's teleoperation was turned on after :meth:`connect` turned it off."""
        off_at, msg = self._teleop_off_at, self._teleop.msg
        return off_at is not None and msg is not None and bool(msg.data) and self._teleop.arrived > off_at

    def _publish(self, key: str, msg: Any, wait: float = 2.0) -> None:
        """Publish once the MTM subscribes (ROS 1 drops what is sent before a connection)."""
        pub = self._pubs.get(key)
        if pub is None:
            return
        end = time.perf_counter() + wait
        while pub.get_num_connections() == 0 and time.perf_counter() < end:
            time.sleep(0.01)
        pub.publish(msg)

    def _free(self) -> None:
        """Free the MTM: gravity compensation on, then a zero body wrench (effort mode)."""
        self._publish("use_gravity_compensation", self._bool_cls(data=True))
        self._publish("body/servo_cf", self._wrench_cls())

    def hold_mtm(self) -> None:
        """Make the MTM rigid where it is (``hold``)."""
        if self._pubs:
            self._publish("hold", self._empty_cls(), wait=0.5)

    @staticmethod
    def _store(msg: Any, slot: _Slot) -> None:
        slot.msg = msg
        slot.arrived = time.perf_counter()

    def disconnect(self) -> None:
        """Hold the MTM (when this operator freed it) and unregister."""
        from cosurgeon.robots import ros

        if self.mapping.free and self._pubs:
            with contextlib.suppress(Exception):  # best effort on the way out
                self.hold_mtm()
        ros.unregister(self._subs)
        self._subs, self._pubs = [], {}
        self._teleop_off_at = None

    def reset(self, seed: int | None = None) -> None:
        """Forget the previous hand pose: the next read has zero displacement."""
        self._prev: tuple[np.ndarray, float] | None = None

    @staticmethod
    def _pressed(slot: _Slot) -> bool:
        msg = slot.msg
        return msg is not None and len(msg.buttons) > 0 and int(msg.buttons[0]) == 1

    def read(self, context: OperatorContext) -> HumanCommand:
        """The hand's motion since the last read; ``valid=False`` on a dropout or a bad reading.

        Never raises, but once: :class:`~cosurgeon.robots.lifecycle.ConsoleTeleopError` when the console's
        teleoperation is turned back on (``MTMMap.console``); every reading after that is invalid.
        """
        if self.fault is not None:
            return INVALID
        if self._teleop_back_on():
            from cosurgeon.robots.lifecycle import ConsoleTeleopError

            topic = self._teleop_topic()
            self.fault = (
                f"the dVRK console's teleoperation was turned on mid-trial ({topic}): it drives /{self.mapping.mtm} "
                "and the PSM too, the trial is aborted; turn it off on the console, then rerun the trial"
            )
            _log.error(self.fault)
            raise ConsoleTeleopError(self.fault)
        try:
            msg = self._cp.msg
            if msg is None or time.perf_counter() - self._cp.arrived > self.mapping.dropout:
                self._prev = None
                return INVALID
            if hasattr(msg, "pose"):  # PoseStamped (dVRK 2.2+)
                p, q = msg.pose.position, msg.pose.orientation
            else:  # TransformStamped (dVRK 2.0/2.1)
                p, q = msg.transform.translation, msg.transform.rotation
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
            if self.mapping.operator_topic and not self._pressed(self._present):
                self._prev = None
                return INVALID  # nobody at the console: the robot holds
            grip = self._grip.msg
            jaw_closed = bool(grip is not None and grip.position and grip.position[0] < self.mapping.jaw_closed_below)
            clutch = self._pressed(self._clutch)
            self._lock_orientation(clutch, q)
            return checked_command(dpos, dyaw, jaw_closed=jaw_closed, clutch=clutch, pedal=self._pressed(self._pedal))
        except Exception:  # a read never raises: the robot holds instead
            return INVALID

    def _teleop_topic(self) -> str:
        from cosurgeon.robots.topics import console_topics

        return console_topics(self.mapping.console or "/console")["teleop/enabled"]

    def _lock_orientation(self, clutch: bool, q: Any) -> None:
        """Lock the MTM's orientation at the clutch press, unlock it at the release (the console's teleoperation)."""
        if not self.mapping.lock_on_clutch or not self._pubs or clutch == self._locked:
            return
        self._locked = clutch
        if clutch:
            self._pubs["lock_orientation"].publish(self._quat_cls(x=q.x, y=q.y, z=q.z, w=q.w))
        else:
            self._pubs["unlock_orientation"].publish(self._empty_cls())


def _wait(cond: Any, timeout: float, message: str) -> None:
    """Wait until ``cond()`` [s]; raise :class:`~cosurgeon.robots.ros.RosTimeoutError` with ``message`` after
    ``timeout``."""
    from cosurgeon.robots.ros import RosTimeoutError

    end = time.perf_counter() + timeout
    while not cond():
        if time.perf_counter() > end:
            raise RosTimeoutError(message)
        time.sleep(0.005)
