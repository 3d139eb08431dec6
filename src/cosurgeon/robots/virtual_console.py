"""The virtual dVRK's surgeon side: an MTM that stays rigid until it is freed, the foot pedals, and the console's own
teleoperation (which, left on, writes the PSM's ``servo_cp`` too, as a real one does). Served by
:class:`cosurgeon.robots.virtual_dvrk.VirtualDVRK`.

After the dVRK 2.x API (sawIntuitiveResearchKit wiki "API 2.x": Arms/All, MTM, Console/Tele-operation, Console/Foot
pedals) and ``mtsIntuitiveResearchKitArm.cpp``:

- **The MTM** has the arm life cycle (:class:`~cosurgeon.robots.lifecycle.ArmStateMachine`): nothing but
  ``operating_state`` is published before it is powered, and no ``measured_cp`` before it is homed. A homed MTM holds
  its position under its joint controller: the hand (:func:`scripted_hand`, or any ``hand(t)``) cannot move it. It is
  freed the way the dVRK's own teleoperation frees it: ``use_gravity_compensation`` true and an effort command
  (``body/servo_cf``, a zero wrench, or ``free``); ``hold`` (or any position command) makes it rigid again. Freed, it
  follows the hand from where it was; ``lock_orientation`` (a ``geometry_msgs/Quaternion``) keeps its orientation
  there until ``unlock_orientation``; ``orientation_locked`` reports it. The gripper is passive: it always follows the
  hand.
- **The pedals** (``sensor_msgs/Joy``, ``buttons[0]`` 1 pressed, 0 released, published on change and latched):
  ``/footpedals/clutch``, ``camera``, ``coag``; the console mirrors them as ``/console/clutch``, ``/console/camera``
  and ``/console/operator_present`` (COAG is the operator-present pedal of a console without a head sensor).
- **The console's teleoperation** (``/console/teleop/enable`` and ``/console/teleop/enabled``, ``std_msgs/Bool``;
  ``teleop/set_scale`` and ``teleop/scale``, ``std_msgs/Float64``, default 0.2): while enabled and the operator is
  present without the clutch, it frees the MTM and writes the PSM's ``servo_cp`` from the MTM's motion times the
  scale (into the arm directly, as the dVRK's teleoperation component does, not over ROS).
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import NDArray

from cosurgeon.errors import CosurgeonError
from cosurgeon.robots.lifecycle import ArmStateMachine, ArmStatus, arm_display_name, not_ready_warning
from cosurgeon.robots.topics import mtm_topics, parse_robot_spec
from cosurgeon.robots.wire import MTM_TOPICS, fill_jacobian, fill_joint_state, fill_pose, pose_of

__all__ = [
    "MTM_JOINT_NAMES",
    "MTM_REST_JOINTS",
    "ConsoleTeleop",
    "HandSample",
    "MTMModel",
    "Pedals",
    "SimulatedMTM",
    "quaternion_of_yaw",
    "scripted_hand",
    "stamp_now",
    "yaw_of_quaternion",
]

Message = tuple[str, str]
#: The MTM's joints (dVRK MTM: 7 DOF, the gripper apart).
MTM_JOINT_NAMES: tuple[str, ...] = (
    "outer_yaw",
    "shoulder_pitch",
    "elbow_pitch",
    "wrist_platform",
    "wrist_pitch",
    "wrist_yaw",
    "wrist_roll",
)
#: Where the virtual MTM's joints rest until ``servo_jp``/``move_jp`` move them [rad] (there is no MTM kinematic model:
#: the joints and the tip pose are independent).
MTM_REST_JOINTS: tuple[float, ...] = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)


class HandSample(NamedTuple):
    """What a surgeon's hand does on an MTM at one instant.

    Attributes:
        position: MTM tip position (3,) in its display frame [m].
        yaw: rotation of the MTM tip about the display's z axis [rad].
        gripper: MTM gripper angle [rad] (about 0 when squeezed).
        clutch, camera, coag: foot pedals held (COAG: the operator is present).
    """

    position: tuple[float, float, float]
    yaw: float
    gripper: float
    clutch: bool = False
    camera: bool = False
    coag: bool = False


def scripted_hand(t: float) -> HandSample:
    """A scripted hand motion at time ``t`` [s]: a slow figure in x-y (3 cm by 2 cm), a small z bob, a yaw sway of
    0.3 rad, the gripper closed for 2 s in every 4 s, the clutch held from 8.5 s to 10 s of every 10 s, and the
    operator present (COAG held) throughout."""
    two_pi = 2.0 * math.pi
    pos = (
        0.03 * math.sin(two_pi * 0.2 * t),
        0.02 * math.sin(two_pi * 0.1 * t),
        0.005 * math.sin(two_pi * 0.05 * t),
    )
    return HandSample(
        position=pos,
        yaw=0.3 * math.sin(two_pi * 0.1 * t),
        gripper=0.0 if (t % 4.0) >= 2.0 else 0.8,
        clutch=(t % 10.0) >= 8.5,
        coag=True,
    )


@dataclass
class _Rigid:
    """Where the MTM is held while rigid, and the hand sample when it was last freed."""

    position: NDArray[np.float64]
    yaw: float
    hand_at_free: HandSample | None = None


class MTMModel:
    """The MTM's state (no ROS): life cycle, rigid or freed, orientation lock, and its pose from the hand.

    Args:
        name: the MTM's name in its messages (``MTMR``).
        hand: ``hand(t)`` -> :class:`HandSample`, ``t`` [s] since the model started.
        start_state: ``DISABLED``, ``ENABLED`` or ``HOMED``.
        power_time, calibrate_time, homing_time: the life cycle's durations [s].
        clock: a monotonic clock [s].
    """

    def __init__(
        self,
        name: str = "MTMR",
        hand: Callable[[float], HandSample] | None = None,
        start_state: str = "DISABLED",
        power_time: float = 0.2,
        calibrate_time: float = 0.1,
        homing_time: float = 1.0,
        clock: Callable[[], float] = time.perf_counter,
    ) -> None:
        self.name = name
        self.hand = hand or scripted_hand
        self._clock = clock
        self._t0 = clock()
        self.machine = ArmStateMachine(name, power_time, calibrate_time, homing_time, state=start_state)
        h = self.hand(0.0)
        self._rigid = _Rigid(np.asarray(h.position, dtype=np.float64), float(h.yaw))
        self.gravity_compensation = False
        self.effort_mode = False
        self.following = False  # the console's teleoperation drives it (frees it)
        self.locked_yaw: float | None = None
        self.joints = np.array(MTM_REST_JOINTS, dtype=np.float64)
        self.ratio = 1.0
        self.cf_orientation_absolute = False
        self._last_warn = -math.inf
        self._dropped = 0

    def now(self) -> float:
        """Seconds since the model started."""
        return self._clock() - self._t0

    def sample(self) -> HandSample:
        """The hand now."""
        return self.hand(self.now())

    @property
    def freed(self) -> bool:
        """Whether the MTM moves with the hand: homed, and freed (gravity compensation with an effort command) or
        driven by the console's teleoperation."""
        return self.machine.ready and ((self.gravity_compensation and self.effort_mode) or self.following)

    def _update_freedom(self, was_free: bool, t: float) -> None:
        now_free = self.freed
        if now_free and not was_free:
            self._rigid.hand_at_free = self.hand(t)
        elif was_free and not now_free:
            p, yaw = self._pose_at(t, free=True)
            self._rigid = _Rigid(p, yaw)

    def _pose_at(self, t: float, free: bool) -> tuple[NDArray[np.float64], float]:
        r = self._rigid
        if not free or r.hand_at_free is None:
            return r.position.copy(), r.yaw
        h, h0 = self.hand(t), r.hand_at_free
        p = r.position + np.asarray(h.position) - np.asarray(h0.position)
        yaw = r.yaw + (h.yaw - h0.yaw)
        return p, yaw

    def pose(self) -> tuple[NDArray[np.float64], float]:
        """The MTM tip's position (3,) [m] and yaw [rad] in the display frame now (the locked yaw while locked)."""
        p, yaw = self._pose_at(self.now(), free=self.freed)
        return p, (self.locked_yaw if self.locked_yaw is not None else yaw)

    # ------------------------------------------------------------------------------------------------- commands
    def _not_ready(self, command: str) -> list[Message]:
        if self.machine.ready:
            self._dropped, self._last_warn = 0, -math.inf
            return []
        out: list[Message] = []
        t = self.now()
        if t - self._last_warn > 2.0:
            out.append(("warning", not_ready_warning(self.name, command, self._dropped)))
            self._last_warn = t
        self._dropped += 1
        return out

    def _change(self, fn: Callable[[], None]) -> None:
        t = self.now()
        was = self.freed
        fn()
        self._update_freedom(was, t)

    def state_command(self, command: str) -> list[Message]:
        """``state_command`` (as :class:`~cosurgeon.robots.lifecycle.ArmStateMachine`); leaving ``HOMED`` makes the
        MTM rigid (effort mode off)."""
        out: list[Message] = []

        def apply() -> None:
            out.extend(self.machine.command(command, self.now()))
            if not self.machine.ready:
                self.effort_mode = False

        self._change(apply)
        return out

    def step(self) -> list[Message]:
        """Run the life cycle's timed transitions."""
        out: list[Message] = []
        self._change(lambda: out.extend(self.machine.step(self.now())))
        return out

    def use_gravity_compensation(self, on: bool) -> list[Message]:
        """``use_gravity_compensation``."""
        self._change(lambda: setattr(self, "gravity_compensation", bool(on)))
        return []

    def effort(self, command: str) -> list[Message]:
        """An effort command (``body/servo_cf``, ``free``): effort mode, refused before homing."""
        out = self._not_ready(command)
        if not out and self.machine.ready:
            self._change(lambda: setattr(self, "effort_mode", True))
        return out

    def hold(self) -> list[Message]:
        """``hold`` (or any position command): rigid where it is."""
        out = self._not_ready("hold")
        if not out and self.machine.ready:
            self._change(lambda: setattr(self, "effort_mode", False))
        return out

    def move_joints(self, q: list[float], command: str, relative: bool = False) -> list[Message]:
        """``servo_jp``/``move_jp`` (``servo_jr``/``move_jr`` with ``relative``): the joints (7,) go there and the MTM
        holds (a position command); refused before homing, ignored with a warning unless 7 finite values."""
        out = self._not_ready(command)
        if out or not self.machine.ready:
            return out
        if len(q) != len(MTM_JOINT_NAMES) or not all(math.isfinite(v) for v in q):
            return [("warning", f"{self.name}: {command} needs {len(MTM_JOINT_NAMES)} finite joint values")]
        goal = np.asarray(q, dtype=np.float64)
        self.joints = self.joints + goal if relative else goal
        self._change(lambda: setattr(self, "effort_mode", False))
        return []

    def move_pose(self, position: NDArray[np.float64], yaw: float, command: str) -> list[Message]:
        """``servo_cp``/``move_cp``: the MTM holds at ``position`` (3,) [m] and ``yaw`` [rad]; refused before homing."""
        out = self._not_ready(command)
        if out or not self.machine.ready or not (np.all(np.isfinite(position)) and math.isfinite(yaw)):
            return out
        self._change(lambda: setattr(self, "effort_mode", False))
        self._rigid = _Rigid(np.asarray(position, dtype=np.float64).copy(), float(yaw))
        if self.freed:  # the console's teleoperation still drives it: from here
            self._rigid.hand_at_free = self.hand(self.now())
        return []

    def set_following(self, on: bool) -> None:
        """The console's teleoperation follows (frees the MTM) or stops."""
        self._change(lambda: setattr(self, "following", bool(on)))

    def lock_orientation(self, yaw: float | None) -> None:
        """``lock_orientation`` at ``yaw`` [rad] (the quaternion's yaw), or ``unlock_orientation`` (None)."""
        self.locked_yaw = None if yaw is None else float(yaw)


@dataclass
class Pedals:
    """The foot pedals' last published state (None: never published)."""

    clutch: bool | None = None
    camera: bool | None = None
    coag: bool | None = None

    def changes(self, s: HandSample) -> list[tuple[str, bool]]:
        """The pedals whose state differs from the last published one, updating it."""
        out: list[tuple[str, bool]] = []
        for k in ("clutch", "camera", "coag"):
            v = bool(getattr(s, k))
            if getattr(self, k) != v:
                setattr(self, k, v)
                out.append((k, v))
        return out


@dataclass
class ConsoleTeleop:
    """The console's MTM-to-PSM teleoperation (no ROS): on or off, the scale, and whether it follows now.

    :meth:`step` returns the PSM displacement [m] (base frame) to apply this cycle, or None.
    """

    enabled: bool = False
    scale: float = 0.2
    _prev: NDArray[np.float64] | None = None

    def step(self, mtm: MTMModel, operator_present: bool, clutch: bool, arm_ready: bool) -> NDArray[np.float64] | None:
        """The PSM displacement of this cycle (the MTM's motion since the last cycle times the scale), while enabled,
        the operator present, the clutch released and the PSM ready; also frees (or stops freeing) the MTM."""
        following = self.enabled and operator_present and not clutch and arm_ready and mtm.machine.ready
        mtm.set_following(following)
        if not following:
            self._prev = None
            return None
        p, _ = mtm.pose()
        prev, self._prev = self._prev, p
        if prev is None:
            return None
        out: NDArray[np.float64] = self.scale * (p - prev)
        return out


def yaw_of_quaternion(x: float, y: float, z: float, w: float) -> float:
    """The yaw [rad] of a quaternion ``(x, y, z, w)`` (its rotated x axis in the xy plane)."""
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def quaternion_of_yaw(yaw: float) -> tuple[float, float, float, float]:
    """The quaternion ``(x, y, z, w)`` of a rotation ``yaw`` [rad] about z."""
    return 0.0, 0.0, math.sin(yaw / 2.0), math.cos(yaw / 2.0)


def stamp_now(rospy: Any, last: list[Any]) -> Any:
    """``rospy.Time.now()``, strictly after the previous stamp (crtk_python_client keeps an operating state only
    when its stamp is newer than the last one's)."""
    t = rospy.Time.now()
    if last and t <= last[0]:
        t = last[0] + rospy.Duration(0, 1000)
    if last:
        last[0] = t
    else:
        last.append(t)
    return t


# -------------------------------------------------------------------------------------------------- the fake MTM
class SimulatedMTM:
    """An MTM and the foot pedals over ROS (the model is :class:`~cosurgeon.robots.virtual_console.MTMModel`).

    Topics (under ``/<mtm>``, :func:`~cosurgeon.robots.crtk.mtm_topics`): publishes ``operating_state`` (latched, on
    change), ``measured_cp`` and ``setpoint_cp`` (once homed), ``gripper/measured_js`` (once powered),
    ``orientation_locked`` and the messages; subscribes ``state_command``, ``use_gravity_compensation``,
    ``body/servo_cf``, ``body/set_cf_orientation_absolute``, ``hold``, ``free``, ``lock_orientation``,
    ``unlock_orientation``. The pedals go to ``<pedals>/clutch``, ``camera``, ``coag``.

    Args:
        mtm: the MTM's namespace (``MTMR`` or ``MTML``).
        hand: ``hand(t)`` -> :class:`HandSample`, ``t`` [s] since start (default :func:`scripted_hand`).
        pedals: the foot pedals' namespace (``/footpedals`` on a dVRK).
        start_state: ``DISABLED``, ``ENABLED`` or ``HOMED``.
        cp_type, op_type: the ``_cp`` and operating-state class names (the dVRK version's).
        homing_time: how long homing takes [s].
    """

    def __init__(
        self,
        mtm: str = "MTMR",
        hand: Callable[[float], HandSample] | None = None,
        pedals: str = "/footpedals",
        start_state: str = "HOMED",
        cp_type: str = "PoseStamped",
        op_type: str = "OperatingState",
        homing_time: float = 1.0,
    ) -> None:
        from cosurgeon.robots import ros

        m = ros.ros_modules()
        rospy, gm, sm, stdm, crtk = (m[k] for k in ("rospy", "geometry_msgs", "sensor_msgs", "std_msgs", "crtk_msgs"))
        self.rospy = rospy
        self.mtm = parse_robot_spec(f"crtk:{mtm}")
        self.model = MTMModel(arm_display_name(self.mtm), hand, start_state, homing_time=homing_time)
        self.topics = t = mtm_topics(self.mtm, pedals)
        self._cp_cls, self._op_cls, self._str_cls = getattr(gm, cp_type), getattr(crtk, op_type), stdm.String
        self._joy_cls, self._bool_cls = sm.Joy, stdm.Bool
        self._grip = sm.JointState(name=["gripper"], position=[0.0])
        self._lock = threading.Lock()
        self._msgs: list[tuple[str, str]] = []
        self._last_status: ArmStatus | None = None
        self._last_locked: bool | None = None
        self._stamps: list[Any] = []
        self.pedals = Pedals()
        types = {
            "cp": self._cp_cls,
            "operating_state": self._op_cls,
            "crtk_msgs/StringStamped": crtk.StringStamped,
            "crtk_msgs/CartesianImpedance": crtk.CartesianImpedance,
            "sensor_msgs/JointState": sm.JointState,
            "geometry_msgs/TwistStamped": gm.TwistStamped,
            "geometry_msgs/WrenchStamped": gm.WrenchStamped,
            "geometry_msgs/Quaternion": gm.Quaternion,
            "std_msgs/Empty": stdm.Empty,
            "std_msgs/Bool": stdm.Bool,
            "std_msgs/Float64": stdm.Float64,
            "std_msgs/Float64MultiArray": stdm.Float64MultiArray,
        }
        self._js_cls, self._twist_cls, self._wrench_cls = sm.JointState, gm.TwistStamped, gm.WrenchStamped
        self._array_cls, self._dim_cls, self._float_cls = stdm.Float64MultiArray, stdm.MultiArrayDimension, stdm.Float64
        fast = {"measured_cp", "setpoint_cp", "measured_js", "setpoint_js", "gripper/measured_js"}
        pub = rospy.Publisher
        self._pub = {
            name: pub(t[name], types[kind], queue_size=1 if name in fast else 10, tcp_nodelay=name in fast)
            for name, kind, direction in MTM_TOPICS
            if direction == "pub" and name not in ("operating_state", "trajectory_j/ratio")
        }
        self._pub.update(
            {
                "operating_state": pub(t["operating_state"], self._op_cls, queue_size=10, latch=True),
                "trajectory_j/ratio": pub(t["trajectory_j/ratio"], stdm.Float64, queue_size=5, latch=True),
                "orientation_locked": pub(t["orientation_locked"], stdm.Bool, queue_size=5, latch=True),
                **{k: pub(t[k], stdm.String, queue_size=50) for k in ("error", "warning", "status")},
                # Pedals are events (published on change, as the dVRK does); latched so a late subscriber gets them.
                **{k: pub(t[k], sm.Joy, queue_size=5, latch=True) for k in ("clutch", "camera", "coag")},
            }
        )
        md = self.model

        def joints(command: str, relative: bool = False) -> Callable[[Any], None]:
            return lambda msg: self._do(md.move_joints, list(msg.position), command, relative)

        handlers: dict[str, Callable[[Any], None]] = {
            "state_command": lambda msg: self._do(md.state_command, str(msg.string)),
            "use_gravity_compensation": lambda msg: self._do(md.use_gravity_compensation, msg.data),
            "body/servo_cf": lambda msg: self._do(md.effort, "body_servo_cf"),
            "spatial/servo_cf": lambda msg: self._do(md.effort, "spatial_servo_cf"),
            "servo_jf": lambda msg: self._do(md.effort, "servo_jf"),
            "servo_ci": lambda msg: self._do(md.effort, "servo_ci"),
            "body/set_cf_orientation_absolute": lambda msg: setattr(md, "cf_orientation_absolute", bool(msg.data)),
            "free": lambda msg: self._do(md.effort, "free"),
            "hold": lambda msg: self._do(md.hold),
            "lock_orientation": self._on_lock,
            "unlock_orientation": lambda msg: self._do(md.lock_orientation, None),
            "servo_jp": joints("servo_jp"),
            "move_jp": joints("move_jp"),
            "servo_jr": joints("servo_jr", relative=True),
            "move_jr": joints("move_jr", relative=True),
            "servo_cp": lambda msg: self._on_cp(msg, "servo_cp"),
            "move_cp": lambda msg: self._on_cp(msg, "move_cp"),
            "trajectory_j/set_ratio": self._on_ratio,
        }
        sub = rospy.Subscriber
        self._subs = [
            sub(t[name], types[kind], handlers[name], queue_size=10)
            for name, kind, direction in (("state_command", "crtk_msgs/StringStamped", "sub"), *MTM_TOPICS)
            if direction == "sub"
        ]
        self._subs.append(sub(t["pause"], stdm.Bool, self._on_pause, queue_size=5))
        self._last_ratio: float | None = None
        self._last_cv: tuple[float, NDArray[np.float64], float] | None = None
        self.paused = False

    def _do(self, fn: Callable[..., Any], *args: Any) -> None:
        with self._lock:
            out = fn(*args)
            if out:
                self._msgs.extend(out)

    def _on_lock(self, msg: Any) -> None:
        self._do(self.model.lock_orientation, yaw_of_quaternion(msg.x, msg.y, msg.z, msg.w))

    def _on_cp(self, msg: Any, command: str) -> None:
        try:
            p, r = pose_of(msg)
        except CosurgeonError:
            return
        self._do(self.model.move_pose, p, math.atan2(float(r[1, 0]), float(r[0, 0])), command)

    def _on_ratio(self, msg: Any) -> None:
        r = float(msg.data)
        if math.isfinite(r) and 0.0 < r <= 1.0:
            with self._lock:
                self.model.ratio = r
        else:
            self._do(lambda: [("warning", f"{self.model.name}: trajectory_j/set_ratio must be in ]0, 1], got {r}")])

    def _on_pause(self, msg: Any) -> None:
        self.paused = bool(msg.data)

    def publish(self, stamp: Any, motion: bool = True) -> None:
        """Run the MTM's life cycle and publish its state, messages and pedals; the motion topics when ``motion``
        (nothing but the life cycle while paused)."""
        with self._lock:
            self._msgs.extend(self.model.step())
            msgs, self._msgs = self._msgs, []
            status = self.model.machine.status()
            locked = self.model.locked_yaw is not None
        for level, text in msgs:
            self._pub[level].publish(self._str_cls(data=text))
        if status != self._last_status:
            self._last_status = status
            op = self._op_cls(state=status.state, is_homed=status.is_homed, is_busy=status.is_busy)
            op.header.stamp = stamp_now(self.rospy, self._stamps)
            self._pub["operating_state"].publish(op)
        with self._lock:
            ratio = self.model.ratio
        if ratio != self._last_ratio:
            self._last_ratio = ratio
            self._pub["trajectory_j/ratio"].publish(self._float_cls(data=ratio))
        if locked != self._last_locked:
            self._last_locked = locked
            self._pub["orientation_locked"].publish(self._bool_cls(data=locked))
        if self.paused:
            return
        s = self.model.sample()
        for k, pressed in self.pedals.changes(s):
            joy = self._joy_cls()
            joy.header.stamp = stamp
            joy.buttons = [1 if pressed else 0]
            self._pub[k].publish(joy)
        if not motion:
            return
        machine = self.model.machine
        powered = machine.state not in ("DISABLED", "POWERING", "FAULT")
        if powered:
            self._grip.header.stamp = stamp
            self._grip.position = [float(s.gripper)]
            self._pub["gripper/measured_js"].publish(self._grip)
            with self._lock:
                q = [float(v) for v in self.model.joints]
            for k in ("measured_js", "setpoint_js"):
                js = fill_joint_state(self._js_cls(), q, [0.0] * len(q), [0.0] * len(q), MTM_JOINT_NAMES)
                js.header.stamp = stamp
                self._pub[k].publish(js)
        if powered and machine.homed:
            with self._lock:
                p, yaw = self.model.pose()
            x, y, z, w = quaternion_of_yaw(yaw)
            r = np.array(
                [
                    [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                    [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                    [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
                ]
            )
            for k in ("measured_cp", "setpoint_cp", "local/measured_cp", "local/setpoint_cp"):
                msg = fill_pose(self._cp_cls(), p, r)
                msg.header.stamp = stamp
                self._pub[k].publish(msg)
            self._publish_rates(stamp, p, yaw)

    def _publish_rates(self, stamp: Any, p: NDArray[np.float64], yaw: float) -> None:
        """``measured_cv`` (the tip's motion since the last publish), zero wrenches (no force sensing), and jacobians
        (6, 7) of zeros (the virtual MTM has no kinematic model)."""
        t = stamp.to_sec()
        tw = self._twist_cls()
        tw.header.stamp = stamp
        last = self._last_cv
        if last is not None and t > last[0]:
            dt = t - last[0]
            v = (p - last[1]) / dt
            tw.twist.linear.x, tw.twist.linear.y, tw.twist.linear.z = (float(x) for x in v)
            tw.twist.angular.z = (yaw - last[2]) / dt
        self._last_cv = (t, p.copy(), yaw)
        self._pub["measured_cv"].publish(tw)
        for k in ("spatial/measured_cf", "body/measured_cf"):
            w = self._wrench_cls()
            w.header.stamp = stamp
            self._pub[k].publish(w)
        for k in ("spatial/jacobian", "body/jacobian"):
            self._pub[k].publish(fill_jacobian(self._array_cls(), self._dim_cls, np.zeros((6, len(MTM_JOINT_NAMES)))))

    def close(self) -> None:
        """Unregister the topics."""
        for s in self._subs:
            s.unregister()
        for p in self._pub.values():
            p.unregister()
