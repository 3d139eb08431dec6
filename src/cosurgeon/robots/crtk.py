"""A dVRK PSM over ROS 1 and CRTK: :class:`CRTKRobot`, the :class:`~cosurgeon.robots.base.Robot` of a real (or the
virtual, ``cosurgeon dvrk serve-sim``) arm.

The client is thin, as CRTK clients are: it subscribes, keeps the latest message of each topic with its stamp and the
time it arrived, publishes setpoints, and decides about staleness itself (the watchdog in :meth:`CRTKRobot.tick`).

Topics (``<arm>`` is e.g. ``PSM1``; see :func:`arm_topics`), from the dVRK 2.x API (jhu-dvrk/sawIntuitiveResearchKit
wiki "API 2.x", sections Arms/All and PSM) and the CRTK robot API (collaborative-robotics/documentation wiki
"Robot-API-motion", "Robot-API-status"):

=============================  ===================================  ===========  ===================================
topic                          type                                 direction    meaning
=============================  ===================================  ===========  ===================================
``/<arm>/measured_cp``         geometry_msgs/PoseStamped            subscribed   measured tool-tip pose (base frame)
``/<arm>/setpoint_cp``         geometry_msgs/PoseStamped            subscribed   the setpoint the arm accepted
``/<arm>/jaw/measured_js``     sensor_msgs/JointState               subscribed   jaw angle [rad], ``position[0]``
``/<arm>/operating_state``     crtk_msgs/operating_state            subscribed   DISABLED/ENABLED/PAUSED/FAULT
``/<arm>/servo_cp``            geometry_msgs/PoseStamped            published    streamed Cartesian setpoint
``/<arm>/jaw/servo_jp``        sensor_msgs/JointState               published    streamed jaw angle [rad]
``/<arm>/state_command``       crtk_msgs/StringStamped              published    ``enable``, ``disable``, ``home``...
``/<arm>/cosurgeon/scene``     std_msgs/String (JSON, see below)    subscribed   task status (not CRTK)
``/<arm>/cosurgeon/reset``     std_msgs/String (JSON)               published    start a trial (not CRTK)
=============================  ===================================  ===========  ===================================

The ``_cp`` topics are ``PoseStamped`` since crtk_python_client 1.2.0 / dVRK 2.2 (crtk_python_client CHANGELOG:
"Use PoseStamped instead of TransformStamped for CRTK _cp commands"); dVRK 2.0 and 2.1 used ``TransformStamped``.
``crtk_msgs/operating_state`` was renamed ``crtk_msgs/OperatingState`` in crtk_msgs 1.1.0 with the same fields; the
md5sums agree, and rospy matches connections by md5sum, so either name interoperates (:data:`OPERATING_STATE_TYPE`).

The task status (block pose, grasp, events, success) is not part of CRTK: a **scene source** publishes it as JSON on
``/<arm>/cosurgeon/scene`` (schema :data:`SCENE_VERSION`, documented in ``docs/dvrk.md``); the virtual dVRK does so
from its physics, a real setup from a tracker or the experimenter's tool. Scene positions are in the task frame.

Frames: poses on the wire are in the arm's base frame (for the virtual arm, the RCM frame: world minus
``SceneLayout.rcm``, identity rotation). :class:`Registration` maps them to the task frame (the peg board's), which is
what :class:`CRTKRobot` returns and accepts.

Safety (see ``docs/dvrk.md``): no command is published unless the arm reports ``ENABLED`` (the refusal is counted in
the tick status's ``extra``); NaN or inf raises :class:`~cosurgeon.errors.InvalidActionError` and nothing is published;
a ``measured_cp`` older than ``stale_after`` makes :meth:`CRTKRobot.tick` hold, older than ``abort_after`` raises
:class:`~cosurgeon.robots.ros.RosTimeoutError`, as does a ROS master that stops answering.
"""

from __future__ import annotations

import contextlib
import json
import logging
import math
import threading
import time
import uuid
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from cosurgeon.envs.observation import build_observation
from cosurgeon.errors import ConfigError, InvalidActionError, StartStateError
from cosurgeon.geometry import clamp_to_box
from cosurgeon.robots.base import Stamped, TaskStatus, TipPose
from cosurgeon.robots.clock import RateLoop
from cosurgeon.robots.frames import Registration, yaw_of
from cosurgeon.robots.lifecycle import ArmFaultError, ArmStateError, ArmStatus, ConsoleTeleopError, RobotFaultError
from cosurgeon.robots.link import ArmLink, Latest, arm_message_types
from cosurgeon.robots.scene import SCENE_SOURCES, InferredScene, InferredSceneConfig, seeded_start
from cosurgeon.robots.setpoint import StreamLimits, bound_jaw, bound_setpoint
from cosurgeon.robots.topics import arm_topics, console_topics, default_console, mtm_topics, parse_robot_spec
from cosurgeon.robots.wire import CP_TYPES, fill_pose, matrix_from_quaternion, pose_of, quaternion_from_matrix
from cosurgeon.sim.events import FAILURE_KINDS
from cosurgeon.sim.psm import tip_down_rotation
from cosurgeon.sim.scene import SceneLayout, peg_positions

__all__ = [
    "OPERATING_STATE_TYPE",
    "SCENE_VERSION",
    "ArmFaultError",
    "ArmLink",
    "ArmStateError",
    "CRTKConfig",
    "CRTKRobot",
    "ConsoleTeleopError",
    "RateLoop",
    "Registration",
    "RobotFaultError",
    "arm_message_types",
    "arm_topics",
    "console_topics",
    "default_console",
    "matrix_from_quaternion",
    "mtm_topics",
    "parse_robot_spec",
    "quaternion_from_matrix",
    "time_to_first_servo",
    "yaw_of",
]

#: How long a move's end waits for the measured tip to settle within ``arrive_tolerance`` [s].
_SETTLE_S = 1.0
#: Version of the ``/<arm>/cosurgeon/scene`` JSON schema.
SCENE_VERSION = 1
#: The operating-state message class the clients subscribe with when the arm's type is not known: crtk_msgs 1.3's
#: name (``crtk_msgs/operating_state`` before 1.1; same fields and md5sum, see :mod:`cosurgeon.robots.wire`).
OPERATING_STATE_TYPE = "OperatingState"


# ------------------------------------------------------------------------------------------------------ the client
@dataclass(frozen=True)
class CRTKConfig:
    """How :class:`CRTKRobot` talks to an arm. Times in seconds, angles in radians, lengths in metres."""

    stale_after: float = 0.05
    """A ``measured_cp`` older than this [s] is stale: :meth:`CRTKRobot.tick` holds and no ``servo_cp`` is sent."""
    abort_after: float = 0.5
    """A ``measured_cp`` older than this [s] raises :class:`~cosurgeon.robots.ros.RosTimeoutError` (trial aborts)."""
    master_check_period: float = 0.25
    """How often a background thread asks the ROS master whether it is alive [s]."""
    master_timeout: float = 1.0
    """A master silent for longer than this [s] raises :class:`~cosurgeon.robots.ros.RosTimeoutError`."""
    connect_timeout: float = 5.0
    """How long the constructor waits for the arm's topics and its first ``operating_state`` [s]."""
    reset_timeout: float = 15.0
    """How long :meth:`CRTKRobot.reset` waits for the scene source to confirm the new trial [s]."""
    enable_timeout: float = 5.0
    """How long ``enable`` may take to reach ``ENABLED`` and idle (powering) [s]."""
    home_timeout: float = 20.0
    """How long ``home`` may take to reach ``is_homed`` and idle [s] (a real PSM homes in seconds)."""
    move_timeout: float = 20.0
    """How long the ``move_cp`` to a trial's start may take [s]."""
    enable_on_reset: bool = True
    """:meth:`CRTKRobot.reset` enables and homes an arm that is not ready (as dVRK scripts do before moving one);
    False: the arm must already be homed, from the console."""
    move_to_start: bool = True
    """:meth:`CRTKRobot.reset` moves the tool to the trial's start pose with ``move_cp`` and waits for it."""
    arrive_tolerance: float = 0.002
    """How close the tool must be to the start pose after the ``move_cp`` [m]."""
    cp_type: str = "auto"
    """The ``_cp`` message type: ``"auto"`` (what the arm's ``measured_cp`` is advertised as), ``"PoseStamped"``
    (dVRK 2.2+) or ``"TransformStamped"`` (dVRK 2.0 and 2.1)."""
    console: str | None = None
    """The dVRK console's namespace; None: beside the arm (:func:`default_console`)."""
    console_teleop: str = "turn_off"
    """When the console's own teleoperation is on at a reset: ``"turn_off"`` (publish ``teleop/enable`` false and
    wait), ``"refuse"`` (raise :class:`ConsoleTeleopError`) or ``"ignore"``. Turned on mid-trial, it aborts."""
    jaw_open: float = math.radians(40.0)
    """Jaw angle sent for "open" [rad] (the simulator's open angle)."""
    jaw_closed: float = math.radians(-10.0)
    """Jaw angle sent for "closed" [rad]: slightly negative, so the jaws squeeze (the PSM jaw servo goes below 0)."""
    jaw_rate: float = math.radians(240.0)
    """Fastest jaw angle change streamed [rad/s] (the simulator's jaw rate)."""
    max_rotation_rate: float = math.pi / 2
    """Fastest tool rotation streamed [rad/s] (any axis; the agents' yaw rate)."""
    spin: float = 0.0005
    """Busy-wait before each tick deadline [s] (:class:`RateLoop`); 0 saves CPU at the price of ~0.1 ms jitter."""
    workspace_box: tuple[tuple[float, float, float], tuple[float, float, float]] = (
        (-0.10, -0.065, 0.002),
        (0.10, 0.065, 0.09),
    )
    """Task-frame box the setpoints are bounded to [m] (default: the simulator's workspace)."""
    max_yaw_rate: float = math.pi / 2
    """Tool yaw rate at full command [rad/s] (the agents' action scale, as in the simulator)."""

    def __post_init__(self) -> None:
        for name in (
            "stale_after",
            "abort_after",
            "master_check_period",
            "master_timeout",
            "connect_timeout",
            "enable_timeout",
            "home_timeout",
            "move_timeout",
            "arrive_tolerance",
            "jaw_rate",
            "max_rotation_rate",
        ):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ConfigError(f"CRTKConfig.{name} must be a positive number, got {v!r}")
        if self.abort_after < self.stale_after:
            raise ConfigError("CRTKConfig.abort_after must be at least stale_after")
        if self.cp_type not in ("auto", *CP_TYPES):
            raise ConfigError(f"CRTKConfig.cp_type must be auto, PoseStamped or TransformStamped, got {self.cp_type!r}")
        if self.console_teleop not in ("turn_off", "refuse", "ignore"):
            raise ConfigError(
                f"CRTKConfig.console_teleop must be turn_off, refuse or ignore, got {self.console_teleop!r}"
            )


@dataclass
class _Scene:
    data: dict[str, Any] = field(default_factory=dict)
    arrived: float = -math.inf


_log = logging.getLogger("cosurgeon.dvrk")


class CRTKRobot:
    """A PSM over ROS 1 / CRTK as a :class:`~cosurgeon.robots.base.Robot` (poses in the task frame).

    Creating one starts this process's ROS node if needed (:func:`cosurgeon.robots.ros.ensure_node`), finds the
    message types the arm advertises (``_cp`` and ``operating_state``, or ``config.cp_type``), subscribes and waits
    for the arm's first ``operating_state`` (a dVRK publishes no ``measured_cp`` before it is homed).
    :meth:`reset` brings the arm up (enable, home), moves it to the trial's start with ``move_cp`` and then streams.

    Args:
        arm: the arm's namespace, e.g. ``"PSM1"`` (see :func:`parse_robot_spec`).
        target: ``"close"`` or ``"far"``: the goal peg (sent to the scene source on reset).
        obstacle: ``"none"``, ``"visual"`` or ``"physical"`` (sent to the scene source on reset).
        control_dt: control period [s]; :meth:`tick` waits for the next multiple of it on the wall clock.
        registration: base-to-task transform (:func:`cosurgeon.robots.registration.load_registration` reads the file
            of ``cosurgeon dvrk register``). None: the virtual dVRK's own (from its ``cosurgeon/virtual`` mark, else
            :meth:`Registration.virtual`); a real arm (:attr:`virtual` None) then refuses to start, unless
            ``task_frame`` is False.
        config: timeouts, jaw angles, stream limits and watchdog limits.
        layout: the board geometry for the goal peg when the scene source does not send ``goal_pos``.
        max_speed: the fastest translation streamed [m/s] (the controller's speed scale; the step bound is
            ``max_speed * control_dt``).
        task_frame: whether this client needs the task frame (a trial, a benchmark in it); False for what only
            brings the arm up or times it (``dvrk start``), which a real arm allows without a registration.
        scene: where the block's state comes from: ``"topic"`` (default: a scene source on ``/<arm>/cosurgeon/scene``,
            a tracker or the virtual dVRK's physics) or ``"inferred"`` (no tracker: :class:`~cosurgeon.robots.scene.
            InferredScene`, from the registered board and the jaw, which the experimenter confirms or corrects with
            :meth:`mark` and :meth:`confirm_outcome`).
        scene_config: the inferred scene's thresholds (``scene="inferred"`` only).

    Attributes:
        virtual: the virtual dVRK's mark (``/<arm>/cosurgeon/virtual``, published by the node that publishes the
            arm's ``operating_state``), or None: a real arm.

    Raises:
        RegistrationRequiredError: a real arm, no ``registration`` and ``task_frame``.
        RosMissingError: ROS 1 is not installed.
        RosMasterError: no ROS master answers.
        RosTimeoutError: the arm advertises or publishes nothing within ``config.connect_timeout``.
    """

    def __init__(
        self,
        arm: str = "PSM1",
        target: str = "far",
        obstacle: str = "none",
        control_dt: float = 0.02,
        registration: Registration | None = None,
        config: CRTKConfig | None = None,
        layout: SceneLayout | None = None,
        max_speed: float = 0.05,
        task_frame: bool = True,
        scene: str = "topic",
        scene_config: InferredSceneConfig | None = None,
    ) -> None:
        from cosurgeon.robots import ros

        if scene not in SCENE_SOURCES:
            raise ConfigError(f"unknown scene source {scene!r}; use {' or '.join(SCENE_SOURCES)}")
        if scene_config is not None and scene != "inferred":
            raise ConfigError("scene_config sets the inferred scene's thresholds: pass scene='inferred' with it")

        if target not in ("close", "far"):
            raise ConfigError(f"unknown target {target!r}; use close or far")
        if obstacle not in ("none", "visual", "physical"):
            raise ConfigError(f"unknown obstacle {obstacle!r}; use none, visual or physical")
        if not (math.isfinite(control_dt) and control_dt > 0):
            raise ConfigError(f"control_dt must be a positive number of seconds, got {control_dt!r}")
        if not (math.isfinite(max_speed) and max_speed > 0):
            raise ConfigError(f"max_speed must be a positive speed [m/s], got {max_speed!r}")
        self.arm = parse_robot_spec(f"crtk:{arm}")
        self.target, self.obstacle = target, obstacle
        self.control_dt = float(control_dt)
        self.registration = registration or Registration.virtual(layout)  # until the arm says whether it is virtual
        self.virtual: dict[str, Any] | None = None
        self.config = cfg = config or CRTKConfig()
        self.workspace_box = cfg.workspace_box
        self.max_yaw_rate = float(cfg.max_yaw_rate)
        slack = 1.0 + 1e-6  # a command bounded upstream at exactly the limit is not re-bounded
        self.limits = StreamLimits.checked(
            cfg.workspace_box,
            max_speed * control_dt * slack,
            cfg.max_rotation_rate * control_dt * slack,
            cfg.jaw_rate * control_dt * slack,
        )
        self.layout = layout or SceneLayout()
        self.scene_source = scene
        self._inferred = InferredScene(target, self.layout, scene_config) if scene == "inferred" else None
        self._ticks = 0
        self._outcome: bool | None = None
        pegs = peg_positions(self.layout)
        goal_peg = self.layout.close_peg if target == "close" else self.layout.far_peg
        self._layout_goal = (float(pegs[goal_peg][0]), float(pegs[goal_peg][1]), float(self.layout.peg_height))
        self.topics = arm_topics(self.arm)
        self.console = cfg.console or default_console(self.arm)
        self.console_topics = console_topics(self.console)
        self.loop = RateLoop(self.control_dt, spin=cfg.spin)

        self._ros = ros
        self._m = ros.ros_modules()
        self.rospy = ros.ensure_node("cosurgeon_crtk")
        self._lock = threading.Lock()
        self._meas = Latest()
        self._setp = Latest()
        self._jaw = Latest()
        self._teleop = Latest()
        self._mark = Latest()
        self._scene = _Scene()
        self._events: list[dict[str, Any]] = []
        self._scene_seen: tuple[str, int] = ("", -1)
        self._refused: dict[str, int] = {}
        self._limited: dict[str, int] = {}
        self._stale_ticks = 0
        self._closed = False
        self._master_ok_at = time.perf_counter()
        self._master_uri = ros.master_uri()
        self._reset_stream()
        self.timings: dict[str, float] = {}
        """Seconds the last :meth:`reset` spent: ``scene``, ``enable_home``, ``move_to_start``."""

        rospy, gm, sm, stdm, crtk = (
            self._m[k] for k in ("rospy", "geometry_msgs", "sensor_msgs", "std_msgs", "crtk_msgs")
        )
        self._subs: list[Any] = []
        self._pubs: list[Any] = []
        self._master_thread = threading.Thread(target=self._watch_master, name=f"crtk-master-{self.arm}", daemon=True)
        self._master_thread.start()
        try:
            cp_name, op_name = self._discover_types(cfg.connect_timeout)
            self.cp_type = cp_name
            self._cp_cls = getattr(gm, cp_name)
            self.link = ArmLink(self.arm, ros, getattr(crtk, op_name), self._wait)
            t, ct = self.topics, self.console_topics

            def connect() -> None:
                cp = self._cp_cls
                self._subs = [
                    rospy.Subscriber(t["measured_cp"], cp, self._on_latest, self._meas, queue_size=1),
                    rospy.Subscriber(t["setpoint_cp"], cp, self._on_latest, self._setp, queue_size=1),
                    rospy.Subscriber(t["jaw/measured_js"], sm.JointState, self._on_latest, self._jaw, queue_size=1),
                    rospy.Subscriber(ct["teleop/enabled"], stdm.Bool, self._on_latest, self._teleop, queue_size=5),
                    rospy.Subscriber(t["virtual"], stdm.String, self._on_latest, self._mark, queue_size=1),
                ]
                if self._inferred is None:  # the inferred scene needs no scene source
                    self._subs.append(rospy.Subscriber(t["scene"], stdm.String, self._on_scene, queue_size=100))
                self._pub_servo = rospy.Publisher(t["servo_cp"], cp, queue_size=1, tcp_nodelay=True)
                self._pub_move = rospy.Publisher(t["move_cp"], cp, queue_size=1)
                self._pub_jaw = rospy.Publisher(t["jaw/servo_jp"], sm.JointState, queue_size=1, tcp_nodelay=True)
                self._pub_hold = rospy.Publisher(t["hold"], stdm.Empty, queue_size=1)
                self._pub_teleop = rospy.Publisher(ct["teleop/enable"], stdm.Bool, queue_size=1, latch=True)
                self._pubs = [self._pub_servo, self._pub_move, self._pub_jaw, self._pub_hold, self._pub_teleop]
                if self._inferred is None:
                    self._pub_reset = rospy.Publisher(t["reset"], stdm.String, queue_size=1)
                    self._pubs.append(self._pub_reset)
                self._subs += self.link.handles(rospy, stdm, crtk)

            ros.register(connect, f"connecting to /{self.arm}", cfg.connect_timeout, self._master_uri)
            self._js_cls, self._str_cls, self._empty_cls, self._bool_cls = (
                sm.JointState,
                stdm.String,
                stdm.Empty,
                stdm.Bool,
            )
            self._wait(
                lambda: self.link.state.count > 0,
                cfg.connect_timeout,
                f"no operating_state from /{self.arm} within {cfg.connect_timeout:g} s: is the dVRK console (or "
                f"`cosurgeon dvrk serve-sim --arm {self.arm}`) running on ROS_MASTER_URI={self._master_uri}?",
            )
            self.virtual = self._find_mark(cfg.connect_timeout)
            if registration is None:
                if self.virtual is not None:
                    self.registration = _mark_registration(self.virtual) or self.registration
                elif task_frame:
                    from cosurgeon.robots.registration import RegistrationRequiredError

                    raise RegistrationRequiredError(
                        f"/{self.arm} is a real dVRK arm (not cosurgeon's virtual dVRK): it needs the peg board's "
                        f"registration; run `cosurgeon dvrk register --robot crtk:{self.arm} --out board.json` and "
                        "pass --registration board.json"
                    )
        except BaseException:
            self.close()
            raise

    # ------------------------------------------------------------------------------------------------ connecting
    def _find_mark(self, timeout: float) -> dict[str, Any] | None:
        """The virtual dVRK's mark, if the node that publishes this arm's ``operating_state`` also publishes
        ``/<arm>/cosurgeon/virtual``; None (a real arm) otherwise."""
        pubs = self._ros.topic_publishers(self._master_uri, 0.5)
        if not pubs:  # a live master lists the operating_state just received: ask once more, with time to answer
            pubs = self._ros.topic_publishers(self._master_uri, 2.0)
        if not pubs and not self._ros.master_online(self._master_uri, 2.0):
            raise self._ros.RosTimeoutError(
                f"the ROS master at {self._master_uri} stopped answering while connecting to /{self.arm}: restart "
                "roscore and the dVRK console (or serve-sim), then run the same command again"
            )
        marked = set(pubs.get(self.topics["virtual"], ())) & set(pubs.get(self.topics["operating_state"], ()))
        if not marked:
            return None
        with contextlib.suppress(self._ros.RosTimeoutError):
            self._wait(lambda: self._mark.msg is not None, timeout, "")
        try:
            data = json.loads(self._mark.msg.data) if self._mark.msg is not None else {}
        except (TypeError, ValueError):
            data = {}
        return data if isinstance(data, dict) and data.get("virtual") else {"virtual": "unknown"}

    def _discover_types(self, timeout: float) -> tuple[str, str]:
        return arm_message_types(self._ros, self.arm, timeout, self.config.cp_type, self._master_uri, self._check_alive)

    def _reset_stream(self) -> None:
        self._last_sent: TipPose | None = None
        self._last_sent_rot: NDArray[np.float64] | None = None  # task frame
        self._last_sent_at = -math.inf
        self._last_sent_stamp = math.nan
        self._last_jaw: float | None = None
        self._streaming_since: float | None = None  # perf_counter; None: not streaming (no watch for faults)

    # ------------------------------------------------------------------------------------------------ callbacks
    @staticmethod
    def _on_latest(msg: Any, slot: Latest) -> None:
        slot.msg = msg
        slot.arrived = time.perf_counter()
        slot.count += 1

    def _on_scene(self, msg: Any) -> None:
        try:
            data = json.loads(msg.data)
        except (TypeError, ValueError):
            return
        if not isinstance(data, dict):
            return
        key = (str(data.get("session", "")), int(data.get("seq", 0)))
        with self._lock:
            # A latched message seen again after a reconnection must not repeat its events.
            if key[0] == self._scene_seen[0] and key[1] <= self._scene_seen[1]:
                return
            self._scene_seen = key
            self._scene = _Scene(data, time.perf_counter())
            evs = data.get("events") or ()
            self._events.extend(e for e in evs if isinstance(e, dict))

    def _watch_master(self) -> None:
        period = self.config.master_check_period
        while not self._closed:
            if self._ros.master_online(self._master_uri, timeout=min(0.5, period * 2)):
                self._master_ok_at = time.perf_counter()
            time.sleep(period)

    def _wait(self, cond: Callable[[], bool], timeout: float, message: str) -> None:
        end = time.perf_counter() + timeout
        while not cond():
            if time.perf_counter() > end:
                raise self._ros.RosTimeoutError(message)
            self._check_alive()
            time.sleep(0.002)

    def _check_alive(self) -> None:
        silent = time.perf_counter() - self._master_ok_at
        if silent > self.config.master_timeout:
            raise self._ros.RosTimeoutError(
                f"the ROS master at {self._master_uri} stopped answering ({silent:.1f} s): restart roscore and the "
                "dVRK console (or serve-sim), then run the same command again"
            )
        if self.rospy.is_shutdown():
            raise self._ros.RosTimeoutError("this process's ROS node has shut down; restart the program")

    # ------------------------------------------------------------------------------------------------- conversions
    def _task_pose(self, slot: Latest, what: str) -> tuple[NDArray[np.float64], NDArray[np.float64], float]:
        msg = slot.msg
        if msg is None:
            raise self._ros.RosTimeoutError(
                f"no {what} received from /{self.arm} yet (a dVRK publishes it once homed): home the arm"
            )
        p, r = pose_of(msg)
        pos, rot = self.registration.to_task(p, r)
        return pos, rot, msg.header.stamp.to_sec()

    def _pose_of(self, slot: Latest, what: str) -> Stamped:
        pos, rot, stamp = self._task_pose(slot, what)
        return Stamped(TipPose(pos, yaw_of(rot)), stamp)

    def _age(self, slot: Latest) -> float:
        return time.perf_counter() - slot.arrived

    def _cp_msg(self, p_task: ArrayLike, r_task: ArrayLike) -> Any:
        """A ``_cp`` message (the arm's type) of a task-frame pose, in the arm's base frame, stamped now.

        Raises:
            InvalidActionError: the pose is not finite in the arm's frame (a broken registration).
        """
        p_base, r_base = self.registration.to_base(p_task, r_task)
        if not (np.all(np.isfinite(p_base)) and np.all(np.isfinite(r_base))):
            raise InvalidActionError(
                f"the pose {np.asarray(p_task).tolist()} is not finite in the arm's frame; check the registration"
            )
        msg = fill_pose(self._cp_cls(), p_base, r_base)
        msg.header.stamp = self.rospy.Time.now()
        return msg

    # ------------------------------------------------------------------------------------------------- Robot API
    def operating_state(self) -> str:
        """The arm's latest CRTK operating state (``DISABLED`` before any message)."""
        return self.link.status().state

    def status(self) -> ArmStatus:
        """The arm's latest operating status: state, ``is_homed``, ``is_busy``."""
        return self.link.status()

    def measured_cp(self) -> Stamped:
        """The latest measured tool-tip pose in the task frame, stamped with the arm's header time [s]."""
        return self._pose_of(self._meas, "measured_cp")

    def wait_for_measured_cp(self, timeout: float | None = None) -> None:
        """Wait for the arm's first ``measured_cp`` since connecting: a homed dVRK publishes it all the time, but the
        first message can still be on its way when the connection returns (on a loaded machine).

        Args:
            timeout: at most this long [s; default ``CRTKConfig.connect_timeout``].

        Raises:
            RosTimeoutError: none arrived (the arm is not homed, or it is not publishing).
        """
        limit = self.config.connect_timeout if timeout is None else timeout
        self._wait(lambda: self._meas.msg is not None, limit,
                   f"no measured_cp received from /{self.arm} within {limit:g} s (a dVRK publishes it once homed): "
                   "home the arm")  # fmt: skip

    def measured_cp_rotation(self) -> NDArray[np.float64]:
        """The latest measured tool rotation (3, 3) in the task frame (the whole rotation, not only its yaw)."""
        _, rot, _ = self._task_pose(self._meas, "measured_cp")
        return rot

    def _setpoint_full(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """The current setpoint in the task frame: position (3,) and full rotation (3, 3) (see :meth:`setpoint_cp`)."""
        if self._last_sent is not None and self._last_sent_rot is not None and self._setp.arrived < self._last_sent_at:
            return np.asarray(self._last_sent.position, dtype=np.float64), self._last_sent_rot
        slot = self._setp if self._setp.msg is not None else self._meas
        pos, rot, _ = self._task_pose(slot, "setpoint_cp")
        return pos, rot

    def setpoint_cp(self) -> Stamped:
        """The arm's current setpoint in the task frame.

        The arm's ``setpoint_cp``, unless it arrived before this client's last ``servo_cp``: then the arm has not
        reported since that command, and the command is the better estimate (stamp: the send time on the ROS clock).
        """
        last = self._last_sent
        if last is not None and self._setp.arrived < self._last_sent_at:
            return Stamped(last, self._last_sent_stamp)
        if self._setp.msg is None:
            return self.measured_cp()
        return self._pose_of(self._setp, "setpoint_cp")

    def measured_jaw(self) -> Stamped:
        """The latest jaw angle [rad] with its stamp [s]."""
        msg = self._jaw.msg
        if msg is None or not msg.position:
            return Stamped(math.nan, math.nan)
        return Stamped(float(msg.position[0]), msg.header.stamp.to_sec())

    def scene(self) -> dict[str, Any]:
        """The latest scene message (see ``docs/dvrk.md``), empty before the first."""
        return self._scene.data

    def observation(self) -> NDArray[np.float32]:
        """The observation (19,) from ``measured_cp``, the jaw and the latest scene (task frame)."""
        meas = self.measured_cp().value
        jaw = self.measured_jaw().value
        sc = self._scene.data
        block = sc.get("block_pos") or (0.0, 0.0, 0.0)
        return build_observation(
            meas.position,
            meas.yaw,
            0.0 if not math.isfinite(jaw) else jaw,
            block,
            sc.get("block_quat") or (1.0, 0.0, 0.0, 0.0),
            sc.get("grasp_point") or block,
            sc.get("goal_pos") or self._layout_goal,
            bool(sc.get("grasped", False)),
        )

    def _refuse(self, reason: str) -> None:
        self._refused[reason] = self._refused.get(reason, 0) + 1

    def _may_command(self) -> bool:
        st = self.link.status()
        if st.state != "ENABLED":
            self._refuse("not_enabled")
            return False
        if not st.is_homed:
            self._refuse("not_homed")
            return False
        if st.is_busy:
            self._refuse("busy")
            return False
        if self._age(self._meas) > self.config.stale_after:
            self._refuse("stale")
            return False
        return True

    def servo_cp(self, pose: TipPose) -> None:
        """Stream the task-frame setpoint ``pose`` as ``servo_cp`` (tool pointing down, rotated by its yaw), bounded by
        :func:`~cosurgeon.robots.setpoint.bound_setpoint`: clamped to the workspace, then at most one step
        (``max_speed * control_dt``) and one rotation step (``max_rotation_rate * control_dt``) from the current
        setpoint. What the bound changed is counted in the next tick's ``extra["limited"]``.

        Nothing is sent, and the refusal is counted in the next tick's ``extra["refused"]``, unless the arm is
        ``ENABLED``, homed and idle and its ``measured_cp`` is fresh.

        Raises:
            InvalidActionError: the pose contains NaN or inf (nothing is published).
        """
        p = np.asarray(pose.position, dtype=np.float64)
        yaw = float(pose.yaw)
        if p.shape != (3,) or not (np.all(np.isfinite(p)) and math.isfinite(yaw)):
            raise InvalidActionError(f"servo_cp pose must be 3 finite numbers [m] and a finite yaw, got {pose!r}")
        p_check, r_check = self.registration.to_base(p, tip_down_rotation(yaw))
        if not (np.all(np.isfinite(p_check)) and np.all(np.isfinite(r_check))):  # a broken registration
            raise InvalidActionError(f"servo_cp pose {pose!r} is not finite in the arm's frame; check the registration")
        if not self._may_command():
            return
        base_p, base_r = self._setpoint_full()
        b = bound_setpoint(base_p, base_r, p, tip_down_rotation(yaw), self.limits)
        for k in b.limited:
            self._limited[k] = self._limited.get(k, 0) + 1
        msg = self._cp_msg(b.position, b.rotation)
        self._pub_servo.publish(msg)
        self._last_sent = TipPose(b.position.copy(), yaw if not b.limited else yaw_of(b.rotation))
        self._last_sent_rot = b.rotation
        self._last_sent_at = time.perf_counter()
        self._last_sent_stamp = msg.header.stamp.to_sec()

    def jaw_servo_jp(self, closed: bool) -> None:
        """Stream the jaw towards ``config.jaw_closed`` or ``config.jaw_open`` [rad], at most ``jaw_rate *
        control_dt`` per call from the last angle sent (the measured angle at first). Not sent unless the arm is
        ready (as :meth:`servo_cp`)."""
        if not self._may_command():
            return
        target = self.config.jaw_closed if closed else self.config.jaw_open
        base = self._last_jaw
        if base is None:
            measured = self.measured_jaw().value
            base = measured if math.isfinite(measured) else target
        angle = bound_jaw(base, target, self.limits.max_jaw_step)
        if angle != target:
            self._limited["jaw"] = self._limited.get("jaw", 0) + 1
        msg = self._js_cls()
        msg.header.stamp = self.rospy.Time.now()
        msg.name = ["jaw"]
        msg.position = [angle]
        self._pub_jaw.publish(msg)
        self._last_jaw = angle

    def hold(self) -> None:
        """Keep the current setpoint: re-send the last one this client sent, if any (never while not ready)."""
        last, rot = self._last_sent, self._last_sent_rot
        st = self.link.status()
        if last is None or rot is None or not st.ready:
            return
        self._pub_servo.publish(self._cp_msg(last.position, rot))

    def _abort(self, message: str) -> ArmFaultError:
        """Hold the arm (the dVRK's ``hold``, which a faulted arm refuses harmlessly), stop streaming, and return the
        error that aborts the trial."""
        with contextlib.suppress(Exception):
            self._pub_hold.publish(self._empty_cls())
        self._streaming_since = None
        _log.error("/%s: %s", self.arm, message)
        return ArmFaultError(message)

    def _check_arm(self) -> None:
        """While streaming: FAULT, lost homing, a fault message or the console's teleoperation turned on abort."""
        since = self._streaming_since
        if since is None:
            return
        st = self.link.status()
        if st.state != "ENABLED" or not st.is_homed:
            last = self.link.last_message(since)
            said = f" ({last})" if last else ""
            raise self._abort(
                f"/{self.arm} went to {st.describe()} mid-trial{said}: the trial is aborted and the arm holds; clear "
                "it on the dVRK console, then rerun the trial"
            )
        fault = self.link.fault_since(since)
        if fault is not None:
            kind, m = fault
            raise self._abort(
                f"/{self.arm} reported {kind} mid-trial ({m.text}): the trial is aborted and the arm holds; fix it on "
                "the dVRK console, then rerun the trial"
            )
        tm = self._teleop.msg
        if tm is not None and bool(tm.data) and self._teleop.arrived > since:
            raise self._abort(
                f"the dVRK console's teleoperation was turned on mid-trial ({self.console_topics['teleop/enabled']}): "
                "two writers on the arm, the trial is aborted; turn it off on the console, then rerun the trial"
            )

    def tick(self) -> TaskStatus:
        """Wait for the next control period, run the watchdog and report what the task did since the last tick.

        Watchdog: a ``measured_cp`` older than ``stale_after`` -> :meth:`hold`, ``extra["stale"] = True``; older than
        ``abort_after``, or a silent ROS master -> :class:`~cosurgeon.robots.ros.RosTimeoutError`. While streaming
        (after :meth:`reset`), an arm that leaves ``ENABLED`` and homed, reports a fault (``error``, or a warning of
        :data:`~cosurgeon.robots.lifecycle.FAULT_PATTERNS`) or gets a second writer (the console's teleoperation)
        raises :class:`~cosurgeon.robots.lifecycle.ArmFaultError` after sending ``hold``.

        ``extra`` also carries ``operating_state``, ``enabled``, ``measured_age`` [s], ``refused`` (commands not sent
        since the last tick, by reason: ``not_enabled``, ``not_homed``, ``busy``, ``stale``), ``limited`` (what the
        stream bound changed: ``workspace``, ``step``, ``rotation``, ``jaw``), ``missed_ticks`` and ``scene_age`` [s].
        """
        self.loop.sleep()
        self._check_alive()
        self._check_arm()
        age = self._age(self._meas)
        if age > self.config.abort_after:
            self._streaming_since = None
            raise self._ros.RosTimeoutError(
                f"/{self.arm}/measured_cp is {age * 1e3:.0f} ms old (limit {self.config.abort_after * 1e3:.0f} ms): "
                "the arm stopped publishing; check the dVRK console (or serve-sim) and rerun the trial"
            )
        stale = age > self.config.stale_after
        if stale:
            self._stale_ticks += 1
            self.hold()
        self._ticks += 1
        if self._inferred is not None:
            self._inferred_update(self.trial_time)
        with self._lock:
            events, self._events = self._events, []
            sc = self._scene.data
            scene_age = time.perf_counter() - self._scene.arrived
        success = bool(sc.get("success", False)) if self._outcome is None else self._outcome
        refused, self._refused = self._refused, {}
        limited, self._limited = self._limited, {}
        state = self.operating_state()
        return TaskStatus(
            events=tuple(events),
            failures=tuple(str(e.get("kind")) for e in events if e.get("kind") in FAILURE_KINDS),
            success=success,
            grasped=bool(sc.get("grasped", False)),
            block_location=str(sc.get("block_location", "")),
            stage=str(sc.get("stage", "approach")),
            extra={
                "operating_state": state,
                "pending": bool(sc.get("pending", False)),
                "enabled": state == "ENABLED",
                "stale": stale,
                "measured_age": age,
                "refused": refused,
                "limited": limited,
                "missed_ticks": self.loop.missed,
                "scene_age": scene_age,
            },
        )

    @property
    def tick_times(self) -> list[float]:
        """Wake-up times of the ticks so far [s, time.perf_counter]."""
        return list(self.loop.wakes)

    # ------------------------------------------------------------------------------------------------ life cycle
    def state_command(self, command: str) -> None:
        """Publish a CRTK state command (``enable``, ``disable``, ``home``, ``unhome``, ``pause``, ``resume``)."""
        self.link.command(command)

    def enable(self, timeout: float | None = None) -> None:
        """Send ``enable`` and wait for ``ENABLED`` and idle (powered; not yet homed).

        Raises:
            RobotFaultError: the arm is in FAULT (clear it on the console: disable, then enable).
            ArmStateError: not enabled in time (the message names the state it is stuck in).
        """
        self.link.enable(self.config.enable_timeout if timeout is None else timeout)

    def home(self, timeout: float | None = None) -> None:
        """Send ``home`` and wait until ``is_homed`` and idle (the arm must be ``ENABLED``).

        Raises:
            ArmStateError: not homed in time (the message names the state it is stuck in).
        """
        self.link.home(self.config.home_timeout if timeout is None else timeout)

    def bring_up(self) -> float:
        """Enable, home, and wait for a fresh ``measured_cp`` (a dVRK publishes it only once homed); returns the
        seconds it took.

        Raises:
            RobotFaultError, ArmStateError: see :meth:`enable` and :meth:`home`.
        """
        t0 = time.perf_counter()
        self.enable()
        self.home()
        t_homed = time.perf_counter()
        self._wait(
            lambda: self._meas.arrived > t_homed,
            self.config.connect_timeout,
            f"/{self.arm} is homed but publishes no measured_cp within {self.config.connect_timeout:g} s; check the "
            "dVRK console",
        )
        return time.perf_counter() - t0

    def disable(self, timeout: float = 2.0) -> None:
        """Send ``disable`` and wait (bounded) for ``DISABLED``."""
        self._streaming_since = None
        self.link.command("disable")
        with contextlib.suppress(self._ros.RosTimeoutError):
            self._wait(lambda: self.operating_state() == "DISABLED", timeout, "")

    def move_cp(self, pose: TipPose, timeout: float | None = None) -> None:
        """Move the tool to the task-frame ``pose`` (tool down, at its yaw) with the arm's ``move_cp`` trajectory, and
        wait until it ends (``is_busy`` true, then false) and the tool is within ``config.arrive_tolerance``.

        Raises:
            InvalidActionError: a non-finite pose.
            RobotFaultError: the arm is not ready (enable and home it first).
            ArmStateError: the move did not end in time, or ended away from the pose (e.g. the inverse kinematics
                failed: the arm's error says so).
        """
        p = np.asarray(pose.position, dtype=np.float64)
        if p.shape != (3,) or not (np.all(np.isfinite(p)) and math.isfinite(float(pose.yaw))):
            raise InvalidActionError(f"move_cp pose must be 3 finite numbers [m] and a finite yaw, got {pose!r}")
        self._move(p, tip_down_rotation(float(pose.yaw)), timeout)

    def _move(self, p: NDArray[np.float64], rot: NDArray[np.float64], timeout: float | None) -> None:
        st = self.link.status()
        if not st.ready:
            raise RobotFaultError(f"/{self.arm} is {st.describe()}: enable and home it before a move_cp")
        limit = self.config.move_timeout if timeout is None else timeout
        # ROS 1 drops what a publisher sends before its subscriber has connected: a fresh client that finds the arm
        # already homed gets here within milliseconds of advertising move_cp.
        self._wait(
            lambda: self._pub_move.get_num_connections() > 0,
            self.config.connect_timeout,
            f"/{self.arm} does not subscribe to {self.topics['move_cp']}: check the dVRK console (or serve-sim)",
        )
        msg = self._cp_msg(p, rot)
        sent = time.perf_counter()
        self._pub_move.publish(msg)
        self.link.wait_move(sent, limit, "move_cp")
        t_done = time.perf_counter()
        self._wait(lambda: self._meas.arrived > t_done, self.config.connect_timeout, f"no measured_cp from /{self.arm}")

        # The trajectory's setpoint has ended; the measured tip lags it under the joint servos: let it settle.
        def off_now() -> float:
            return float(np.linalg.norm(self.measured_cp().value.position - p))

        with contextlib.suppress(self._ros.RosTimeoutError):
            self._wait(lambda: off_now() <= self.config.arrive_tolerance, _SETTLE_S, "")
        off = off_now()
        if off > self.config.arrive_tolerance:
            last = self.link.last_message(sent)
            said = f"; it said {last!r}" if last else ""
            raise ArmStateError(
                f"/{self.arm} ended its move_cp {off * 1e3:.1f} mm from the goal {np.round(p, 4).tolist()} m "
                f"(tolerance {self.config.arrive_tolerance * 1e3:.1f} mm){said}; check the registration and the "
                "workspace"
            )
        self._last_sent, self._last_sent_rot = None, None  # the arm's own setpoint is the base from here

    def move_tip(self, position: ArrayLike, timeout: float | None = None) -> None:
        """Move the tool tip to the task-frame ``position`` [m] with ``move_cp``, keeping the tool's measured
        orientation, and wait until it arrives (as :meth:`move_cp`). For touching points (the registration), where
        the tool keeps whatever orientation the experimenter gave it.

        Raises:
            InvalidActionError, RobotFaultError, ArmStateError: as :meth:`move_cp`.
        """
        p = np.asarray(position, dtype=np.float64)
        if p.shape != (3,) or not np.all(np.isfinite(p)):
            raise InvalidActionError(f"move_tip position must be 3 finite numbers [m], got {position!r}")
        _, rot, _ = self._task_pose(self._meas, "measured_cp")
        self._move(p, rot, timeout)

    def _console_teleop_off(self) -> None:
        """Make sure the console's own teleoperation does not drive the arm (``config.console_teleop``)."""
        policy = self.config.console_teleop
        if policy == "ignore" or (self._pub_teleop.get_num_connections() == 0 and self._teleop.msg is None):
            return  # no console on this master
        msg = self._teleop.msg
        if msg is None or not bool(msg.data):
            return
        topic = self.console_topics["teleop/enabled"]
        if policy == "refuse":
            raise ConsoleTeleopError(
                f"the dVRK console's teleoperation is on ({topic} is true): it streams servo_cp to /{self.arm} too; "
                "turn it off on the console (or set CRTKConfig.console_teleop='turn_off'), then rerun"
            )
        self._wait(lambda: self._pub_teleop.get_num_connections() > 0, 2.0, "")
        self._pub_teleop.publish(self._bool_cls(data=False))
        try:
            self._wait(lambda: not bool(self._teleop.msg.data), 2.0, "")
        except self._ros.RosTimeoutError:
            raise ConsoleTeleopError(
                f"the dVRK console's teleoperation stays on ({topic}) after {self.console_topics['teleop/enable']} "
                f"false: it streams servo_cp to /{self.arm} too; turn it off on the console, then rerun"
            ) from None
        _log.info("/%s: turned the console's teleoperation off (%s)", self.arm, topic)

    def _start_pose(self, options: dict[str, Any] | None) -> TipPose | None:
        """The trial's start pose (task frame): the scene's ``start_tip``/``start_yaw``, else ``options``'
        ``tip_pos``/``tip_yaw``, else None (stay)."""
        sc = self._scene.data
        pos, yaw = sc.get("start_tip"), sc.get("start_yaw")
        if pos is None and options:
            pos, yaw = options.get("tip_pos"), options.get("tip_yaw", 0.0)
        if pos is None:
            return None
        try:
            p = np.asarray(pos, dtype=np.float64).reshape(3)
            y = float(yaw if yaw is not None else 0.0)
        except (TypeError, ValueError):
            return None
        lo, hi = self.workspace_box
        p = np.array(clamp_to_box(float(p[0]), float(p[1]), float(p[2]), (lo, hi)))
        return TipPose(p, y)

    def reset(self, seed: int | None = None, options: dict[str, Any] | None = None) -> TaskStatus:
        """Start a trial: ask the scene source for it, bring the arm up, move it to the start pose, then stream.

        1. The request goes to ``/<arm>/cosurgeon/reset`` as JSON ``{"id", "seed", "options", "target",
           "obstacle"}``; the scene source answers with a scene message carrying the same ``reset_id`` (and
           ``error`` if the start state is invalid). The virtual dVRK sets its scene up at once; on a real arm the
           experimenter does.
        2. The console's own teleoperation is turned off (``config.console_teleop``).
        3. The arm is enabled and homed if it is not ready (``config.enable_on_reset``), each step with its timeout.
        4. The tool moves to the start pose with ``move_cp`` (the scene's ``start_tip``, else ``options``'
           ``tip_pos``; clamped to the workspace) and the client waits until it arrives (``config.move_to_start``).
        5. From here until the next reset, a fault, a lost homing or the console's teleoperation aborts (:meth:`tick`).

        Raises:
            RosTimeoutError: no confirmation within ``config.reset_timeout``.
            StartStateError: the scene source rejected the start state.
            RobotFaultError, ArmStateError, ConsoleTeleopError: the arm is in FAULT, does not come up, does not
                reach the start, or has a second writer.
        """
        self._streaming_since = None
        t0 = time.perf_counter()
        rid = uuid.uuid4().hex[:12]
        limit = self.config.reset_timeout
        hint = (
            f"no scene source answered the reset on {self.topics['reset']} within {limit:g} s: run "
            f"`cosurgeon dvrk serve-sim --arm {self.arm}` (or your scene tracker)"
        )
        if self._inferred is None:
            req = {"id": rid, "seed": seed, "options": _jsonable(options), "target": self.target,
                   "obstacle": self.obstacle}  # fmt: skip
            self._wait(lambda: self._pub_reset.get_num_connections() > 0, min(limit, 5.0), hint)
            self._pub_reset.publish(self._str_cls(data=json.dumps(req)))
            self._wait(lambda: self._scene.data.get("reset_id") == rid, limit, hint)
            err = self._scene.data.get("error")
            if err:
                raise StartStateError(f"the scene source rejected the start state: {err}")
        else:
            self._inferred_reset(seed, options)
            hint = f"/{self.arm} publishes no measured_cp: check the dVRK console (or serve-sim)"
        t_scene = time.perf_counter()
        self._console_teleop_off()
        if self.config.enable_on_reset:
            self.bring_up()
        else:
            st = self.link.status()
            if st.state == "FAULT":
                raise RobotFaultError(f"/{self.arm} is in FAULT: clear it on the dVRK console before a trial")
            if not st.ready:
                raise ArmStateError(
                    f"/{self.arm} is {st.describe()}, not ready: home it on the dVRK console (or set "
                    "CRTKConfig.enable_on_reset)"
                )
        t_up = time.perf_counter()
        self._wait(lambda: self._meas.arrived > t_scene, min(limit, 2.0), hint)  # measured_cp from after the reset
        self.check_in_workspace("before the move to the start")
        start = self._start_pose(options) if self.config.move_to_start else None
        if start is not None:
            self.move_cp(start)
        t_moved = time.perf_counter()
        self.check_in_workspace("at the start")
        with self._lock:
            self._events = []
        if self._inferred is not None:
            self._inferred_start()
        self._ticks, self._outcome = 0, None
        self._reset_stream()
        self._refused, self._limited = {}, {}
        self.timings = {"scene": t_scene - t0, "enable_home": t_up - t_scene, "move_to_start": t_moved - t_up}
        self._streaming_since = time.perf_counter()
        self.loop.start()
        sc = self._scene.data
        return TaskStatus(
            success=bool(sc.get("success", False)),
            grasped=bool(sc.get("grasped", False)),
            block_location=str(sc.get("block_location", "")),
            stage=str(sc.get("stage", "approach")),
            extra={"operating_state": self.operating_state(), "reset_id": rid, "timings": dict(self.timings)},
        )

    def check_in_workspace(self, when: str = "") -> None:
        """Refuse to move or stream while the tool (task frame, through the registration) is outside the workspace:
        hold the arm and raise one line."""
        here = self.measured_cp().value.position
        lo, hi = self.workspace_box
        tol = self.config.arrive_tolerance
        if all(lo[i] - tol <= here[i] <= hi[i] + tol for i in range(3)):
            return
        with contextlib.suppress(Exception):
            self._pub_hold.publish(self._empty_cls())
        at = f"{np.round(here, 4).tolist()} m in the task frame" + (f" {when}" if when else "")
        raise ArmStateError(
            f"/{self.arm}'s tool is at {at}, outside the workspace "
            f"{[list(lo), list(hi)]}: the arm holds; check the registration (--registration), or move the tool into "
            "the workspace"
        )

    # ------------------------------------------------------------------------------------------ the inferred scene
    def _inferred_reset(self, seed: int | None, options: dict[str, Any] | None) -> None:
        """The inferred scene's new trial: the block back on its peg, the start pose from ``options``' ``tip_pos``
        and ``tip_yaw``, else the seed's draw (:func:`~cosurgeon.robots.scene.seeded_start`), else where the tool is.

        Raises:
            StartStateError: options the inferred scene cannot set up (a held block, a block off the pegs).
        """
        assert self._inferred is not None
        opts = dict(options or {})
        unsupported = sorted(set(opts) - {"tip_pos", "tip_yaw", "block_peg", "block_yaw", "jaw_angle"})
        if unsupported or opts.get("grasped"):
            raise StartStateError(
                "the inferred scene starts the block on a peg with the jaws empty; it cannot set "
                f"{unsupported or ['grasped']}"
            )
        self._inferred.reset(opts.get("block_peg"), float(opts.get("block_yaw", 0.0)))
        data: dict[str, Any] = self._inferred.scene()
        if "tip_pos" not in opts and seed is not None:
            tip, yaw = seeded_start(seed, self.target, self.obstacle, self.layout)
            data.update(start_tip=[float(v) for v in tip], start_yaw=yaw)
        with self._lock:
            self._scene = _Scene(data, time.perf_counter())

    def _inferred_update(self, t: float) -> None:
        """Feed the inferred scene this period's tip and jaw (the jaw's last command when it reports none)."""
        assert self._inferred is not None
        here = self.measured_cp().value
        jaw = self.measured_jaw().value
        if not math.isfinite(jaw) and self._last_jaw is not None:
            jaw = self._last_jaw
        self._inferred.update(here.position, here.yaw, jaw, t)
        self._publish_inferred()

    def _publish_inferred(self) -> None:
        assert self._inferred is not None
        events = self._inferred.take_events()
        with self._lock:
            self._events.extend(events)
            self._scene = _Scene(self._inferred.scene(), time.perf_counter())

    def _inferred_start(self) -> None:
        """The jaw's state at the start of the trial (no event), after the move to the start pose."""
        self._inferred_update(0.0)
        assert self._inferred is not None
        with self._lock:
            self._events = []

    # ----------------------------------------------------------------------------------------- the experimenter
    @property
    def trial_time(self) -> float:
        """Control periods since the last :meth:`reset` times ``control_dt`` [s] (the trial loop's clock)."""
        return self._ticks * self.control_dt

    def mark(self, kind: str, t: float | None = None) -> None:
        """The experimenter marks a failure (``drop``, ``collision``, ``off_board``) at trial time ``t`` [s] (default
        now); it is one of the next tick's events (``source: experimenter``), so the trial counts it as a failure.
        With the inferred scene a drop also puts the block on the board.

        Raises:
            ConfigError: an unknown kind.
        """
        from cosurgeon.robots.scene import MARKS

        if kind not in MARKS:
            raise ConfigError(f"unknown mark {kind!r}; use one of {', '.join(MARKS)}")
        when = self.trial_time if t is None else float(t)
        if self._inferred is not None:
            self._inferred.mark(kind, when)
            self._publish_inferred()
            return
        with self._lock:
            self._events.append({"kind": kind, "time": when, "source": "experimenter"})

    def confirm_outcome(self, placed: bool, t: float | None = None) -> None:
        """The experimenter's outcome at trial time ``t`` [s]: placed (the next tick reports ``success``, and the trial
        ends) or not (a placement the scene reported is overruled until the next reset)."""
        when = self.trial_time if t is None else float(t)
        if self._inferred is not None:
            self._inferred.confirm(placed, when)
            self._publish_inferred()
            return
        self._outcome = bool(placed)
        with self._lock:
            self._events.append({"kind": "outcome", "time": when, "source": "experimenter", "placed": bool(placed)})

    @property
    def outcome_pending(self) -> bool:
        """A placement waits for the experimenter's confirmation (the inferred scene's ``confirm_placement``)."""
        return bool(self._scene.data.get("pending", False))

    def snapshot(self) -> Any:
        """None: a real arm has no simulator state (the planner starts from :meth:`observation`)."""
        return None

    def close(self) -> None:
        """Stop the master watchdog and unregister the topics. The arm keeps holding its last setpoint."""
        if self._closed:
            return
        self._closed = True
        self._streaming_since = None
        self._ros.unregister([*getattr(self, "_subs", ()), *getattr(self, "_pubs", ())])

    def __enter__(self) -> CRTKRobot:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def time_to_first_servo(robot: CRTKRobot, from_disabled: bool = True, timeout: float = 30.0) -> dict[str, float]:
    """How long an arm takes from ``enable`` to the first ``servo_cp`` it accepts, homing included [s].

    ``disable`` first (``from_disabled``), then :meth:`CRTKRobot.bring_up` (enable, home, a fresh ``measured_cp``),
    then a ``servo_cp`` 0.5 mm from the tool every tick until the arm's ``setpoint_cp`` shows it. The arm ends
    0.5 mm from where it was, homed and idle.

    Returns:
        ``{"enable_home": s, "first_servo": s, "total": s}`` (``first_servo``: from homed to the accepted setpoint).

    Raises:
        ArmStateError: the arm does not come up, or accepts no ``servo_cp`` within ``timeout`` [s].
    """
    if from_disabled:
        robot.disable()
    t0 = time.perf_counter()
    robot.bring_up()
    t_up = time.perf_counter()
    here = robot.measured_cp().value
    goal = TipPose(np.asarray(here.position) + np.array([0.0005, 0.0, 0.0]), here.yaw)
    robot._reset_stream()
    robot.loop.start()
    while True:
        robot.servo_cp(goal)
        robot.tick()
        sp = robot._setp
        fresh = sp.msg is not None and sp.arrived > robot._last_sent_at
        if fresh and float(np.linalg.norm(robot._pose_of(sp, "setpoint_cp").value.position - goal.position)) < 1e-5:
            break
        if time.perf_counter() - t_up > timeout:
            raise ArmStateError(f"/{robot.arm} accepted no servo_cp within {timeout:g} s of being homed")
    t_end = time.perf_counter()
    return {"enable_home": t_up - t0, "first_servo": t_end - t_up, "total": t_end - t0}


def _mark_registration(mark: dict[str, Any]) -> Registration | None:
    """The base-to-task transform a virtual dVRK's mark carries, or None."""
    reg = mark.get("registration")
    if not isinstance(reg, dict):
        return None
    try:
        return Registration(
            rotation=tuple(tuple(float(v) for v in row) for row in reg["rotation"]),  # type: ignore[arg-type]
            translation=tuple(float(v) for v in reg["translation"]),  # type: ignore[arg-type]
        )
    except (KeyError, TypeError, ValueError, ConfigError):
        return None


def _jsonable(obj: Any) -> Any:
    """``obj`` with numpy arrays and scalars turned into lists and floats (for the reset request)."""
    if isinstance(obj, dict):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, np.generic):
        return obj.item()
    return obj
