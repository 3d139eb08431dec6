"""A virtual dVRK: the MuJoCo PSM served on the dVRK 2.x topics over ROS 1, as strict as a real one
(``cosurgeon dvrk serve-sim``).

It stands in for the dVRK console (``dvrk_robot``/``dvrk_system``) so that :class:`~cosurgeon.robots.crtk.CRTKRobot`,
:class:`~cosurgeon.operators.mtm.MTMOperator`, the trial loop and a dVRK user's own scripts can be developed and
tested without an arm:

- **The PSM** (:class:`~cosurgeon.robots.virtual_arm.VirtualPSM`): the arm's states and transitions (``DISABLED``,
  powering, ``ENABLED`` not homed, homing = busy, homed; ``FAULT`` on a tracking error), every motion command refused
  with the dVRK's warning until homed, ``move_*`` as trajectories with ``is_busy``, the jaw's limits and rate.
- **Every topic of dvrk_python's** ``psm`` (:data:`~cosurgeon.robots.wire.PSM_TOPICS`) has its peer, plus ``error``,
  ``warning``, ``status``, ``goal_reached``, ``current_state`` and ``desired_state``. ``setpoint_js``, ``local/``,
  the jacobians and ``measured_cv`` come from the DH model; the wrenches are zero. As a dVRK does (cisst-ros 1.5:
  data not valid is not published), nothing but ``operating_state`` and the messages is published while the arm is
  unpowered, and nothing Cartesian before it is homed.
- **Rates**: the physics follows the wall clock in 4 ms steps; the motion topics go out at ``rate`` (the dVRK's
  default 100 Hz); ``operating_state`` is latched and published on change.
- **Versions**: ``dvrk_version`` 2.0/2.1 use ``geometry_msgs/TransformStamped`` on the ``_cp`` topics and
  ``crtk_msgs/operating_state``; 2.2+ ``PoseStamped`` and ``crtk_msgs/OperatingState`` (:mod:`cosurgeon.robots.wire`).
- **The surgeon side** (:mod:`cosurgeon.robots.virtual_console`), with ``mtm``: an MTM that stays rigid until freed,
  the foot pedals, and the console's teleoperation (``/console/teleop/enable``, ``enabled``), which when on also
  writes the PSM's ``servo_cp``.

Frames: poses on the wire are in the PSM base frame, by default the RCM frame: world minus ``SceneLayout.rcm``, with the
identity rotation; ``base_frame`` (``serve-sim --base-frame``) sets another one, as a real PSM's base frame is rotated
and offset (:class:`~cosurgeon.robots.crtk.Registration` covers both; ``cosurgeon dvrk register`` finds it).

Not CRTK (cosurgeon topics, ``std_msgs``):

- ``/<arm>/cosurgeon/scene`` (String, JSON, latched): the task status at ``scene_rate`` and on every event (schema in
  ``docs/dvrk.md``), with the trial's start pose (``start_tip``, ``start_yaw``);
- ``/<arm>/cosurgeon/reset`` (String, JSON ``{"id", "seed", "options", "target", "obstacle"}``): a new trial; a changed
  target or obstacle rebuilds the scene (the obstacle is part of the MJCF). The simulator places the tool at the
  start, as a simulator reset does (a real scene source does not; the client's ``move_cp`` does);
- ``/<arm>/cosurgeon/inject_fault`` (String): go to ``FAULT`` with that error;
- ``/<arm>/cosurgeon/mute`` (Float64 [s]): stop publishing the arm's motion topics for that long (stale-data tests);
- ``/<arm>/cosurgeon/virtual`` (String, JSON, latched): the mark of a virtual arm, published by the node that serves
  the arm (``{"virtual": "cosurgeon virtual dVRK", "cosurgeon_version", "dvrk_version", "registration":
  {"rotation", "translation"}}``, the registration being the true base-to-task transform). A client that finds this
  topic published by the same node as ``/<arm>/operating_state`` knows the arm is virtual
  (:attr:`cosurgeon.robots.crtk.CRTKRobot.virtual`); a real dVRK console publishes no such topic;
- with a simulated MTM, ``/<MTM>/cosurgeon/pause`` (Bool): stop (True) or resume (False) the MTM's topics.
"""

from __future__ import annotations

import json
import math
import threading
import time
import uuid
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from cosurgeon.errors import ConfigError, CosurgeonError, UnreachableError
from cosurgeon.robots.clock import RateLoop
from cosurgeon.robots.crtk import SCENE_VERSION
from cosurgeon.robots.frames import Registration
from cosurgeon.robots.lifecycle import ArmStatus, arm_display_name
from cosurgeon.robots.topics import arm_services, arm_topics, console_topics, default_console, parse_robot_spec
from cosurgeon.robots.virtual_arm import VirtualArmConfig, VirtualPSM
from cosurgeon.robots.virtual_arm import _tip_down_yaw as tip_down_yaw
from cosurgeon.robots.virtual_console import ConsoleTeleop, HandSample, Pedals, SimulatedMTM, scripted_hand, stamp_now
from cosurgeon.robots.wire import (
    ARM_EXTRA_TOPICS,
    PSM_TOPICS,
    cp_type_of_version,
    fill_jacobian,
    fill_joint_state,
    fill_pose,
    operating_state_type_of_version,
    pose_of,
)
from cosurgeon.sim.psm import JOINT_NAMES, forward_kinematics, inverse_kinematics, inverse_kinematics_tip_down
from cosurgeon.sim.scene import SceneLayout

__all__ = ["HandSample", "ServerStats", "SimulatedMTM", "VirtualDVRK", "scripted_hand"]

_START_STATES = ("DISABLED", "ENABLED", "HOMED")


# ------------------------------------------------------------------------------------------------ the virtual arm
@dataclass
class ServerStats:
    """What a :meth:`VirtualDVRK.run` did: cycles, physics steps, overruns, refused commands, wall time [s]."""

    cycles: int = 0
    physics_steps: int = 0
    dropped_steps: int = 0
    servo_received: int = 0
    ignored_not_ready: int = 0
    ignored_nonfinite: int = 0
    ignored_before_reset: int = 0
    teleop_writes: int = 0
    resets: int = 0
    wall_time: float = 0.0

    def as_dict(self) -> dict[str, float]:
        """The counters as a dict, plus the achieved cycle rate [Hz]."""
        d = {k: float(v) for k, v in self.__dict__.items()}
        d["rate_hz"] = self.cycles / self.wall_time if self.wall_time > 0 else 0.0
        return d


class VirtualDVRK:
    """The MuJoCo PSM behind the dVRK's topics (see the module docstring).

    Args:
        arm: the PSM's namespace, e.g. ``"PSM1"``.
        rate: publishing rate of the motion topics [Hz] (1..1000; the dVRK's default is 100).
        target: ``"close"`` or ``"far"`` (a reset request may change it).
        obstacle: ``"none"``, ``"visual"`` or ``"physical"`` (a reset request may change it).
        seed: seed of the first trial's random start.
        control_dt: the client's control period [s]; as in :class:`cosurgeon.robots.sim.SimRobot` it sets the
            simulator's tracking lead, ``2 * max_speed * control_dt``.
        max_speed: the agents' speed scale [m/s].
        scene_rate: how often the scene is published without events [Hz].
        mtm: also simulate this MTM (``"MTMR"``), the foot pedals and the console; None: none of them.
        hand: the simulated MTM's hand motion (default :func:`scripted_hand`).
        pedals: the simulated foot pedals' namespace.
        start_enabled: start homed (as ``start_state="HOMED"``; kept for the command line's ``--enabled``).
        layout: scene geometry.
        max_catchup: most physics steps simulated in one cycle; beyond that the simulation drops behind the wall
            clock (counted in ``dropped_steps``) instead of spiralling.
        start_state: ``"DISABLED"`` (as a dVRK starts), ``"ENABLED"`` (powered, not homed) or ``"HOMED"``.
        dvrk_version: ``"2.0"``, ``"2.1"`` (``TransformStamped``, ``crtk_msgs/operating_state``), ``"2.2"`` or
            ``"2.3"`` (``PoseStamped``, ``crtk_msgs/OperatingState``).
        console: the console's namespace; None: beside the arm (:func:`~cosurgeon.robots.crtk.default_console`).
        console_teleop: start with the console's teleoperation on (with ``mtm``).
        arm_config: the virtual PSM's tolerances, speeds and life-cycle times.
        base_frame: the arm's base frame (4, 4): ``measured_cp = base_frame @ local/measured_cp`` (``local/`` is the
            RCM frame); None: identity.
        marked: publish ``/<arm>/cosurgeon/virtual``; False: clients take the arm for a real one (they then need a
            registration, as on a lab's dVRK).
    """

    def __init__(
        self,
        arm: str = "PSM1",
        rate: float = 100.0,
        target: str = "far",
        obstacle: str = "none",
        seed: int | None = 0,
        control_dt: float = 0.02,
        max_speed: float = 0.05,
        scene_rate: float = 50.0,
        mtm: str | None = None,
        hand: Callable[[float], HandSample] | None = None,
        pedals: str = "/footpedals",
        start_enabled: bool = False,
        layout: SceneLayout | None = None,
        max_catchup: int = 25,
        start_state: str | None = None,
        dvrk_version: str = "2.2",
        console: str | None = None,
        console_teleop: bool = False,
        arm_config: VirtualArmConfig | None = None,
        base_frame: NDArray[np.float64] | None = None,
        marked: bool = True,
    ) -> None:
        if not (math.isfinite(rate) and 1.0 <= rate <= 1000.0):
            raise ConfigError(f"rate must be within 1..1000 Hz, got {rate!r}")
        if not (math.isfinite(scene_rate) and scene_rate > 0):
            raise ConfigError(f"scene_rate must be a positive rate [Hz], got {scene_rate!r}")
        state = start_state or ("HOMED" if start_enabled else "DISABLED")
        if state not in _START_STATES:
            raise ConfigError(f"start_state must be one of {', '.join(_START_STATES)}, got {state!r}")
        self.arm = parse_robot_spec(f"crtk:{arm}")
        self.rate = float(rate)
        self.publish_period = 1.0 / self.rate
        self.scene_period = 1.0 / float(scene_rate)
        self.control_dt = float(control_dt)
        self.max_speed = float(max_speed)
        self.layout = layout or SceneLayout()
        self.max_catchup = int(max_catchup)
        self.topics = arm_topics(self.arm)
        self.console = console or default_console(self.arm)
        self.console_topics = console_topics(self.console)
        self.cp_type = cp_type_of_version(dvrk_version)
        self.op_type = operating_state_type_of_version(dvrk_version)
        self.dvrk_version = dvrk_version
        self.start_state = state
        self.marked = bool(marked)
        self.stats = ServerStats()
        self._rcm = np.array(self.layout.rcm, dtype=np.float64)
        self._build(target, obstacle)
        self.env.reset(seed=seed)
        self.name = arm_display_name(self.arm)
        base = np.eye(4) if base_frame is None else np.asarray(base_frame, dtype=np.float64)
        self.psm = VirtualPSM(
            self.name, self.env.sim, self.layout.rcm, arm_config or VirtualArmConfig(), state, base_frame=base
        )
        self._session = uuid.uuid4().hex[:12]
        self._seq = 0
        self._reset_count = 0
        self._reset_id: str | None = None
        self._error: str | None = None
        self._lock = threading.RLock()
        self._reset_stamp = 0.0
        self._resets: list[dict[str, Any]] = []
        self._mute_until = 0.0
        self._events: list[dict[str, Any]] = []
        self._msgs: list[tuple[str, str]] = []
        self._last_status: ArmStatus | None = None
        self._last_state_name = ""
        self._last_goal_reached: bool | None = None
        self._last_ratio: float | None = None
        self._last_teleop: tuple[bool, float] | None = None
        self._stamps: list[Any] = []
        self._fault_reason = ""
        self._mtm_name = mtm
        self._hand = hand
        self._pedals = pedals
        self.mtm: SimulatedMTM | None = None
        self.teleop = ConsoleTeleop(enabled=bool(console_teleop and mtm))
        self.rospy: Any = None
        self._t0 = time.perf_counter()
        self._start_tip = self._tip_now()

    def _now(self) -> float:
        return time.perf_counter() - self._t0

    @property
    def registration(self) -> Registration:
        """The true transform from this arm's base frame (its ``measured_cp``'s) to the task frame: ``p_task = R
        p_base + t`` (the inverse of the base frame, then the RCM's place on the board)."""
        inv = np.linalg.inv(self.psm.base_frame)
        t = inv[:3, 3] + np.asarray(self.layout.rcm, dtype=np.float64)
        return Registration(
            rotation=tuple(tuple(float(v) for v in row) for row in inv[:3, :3]),  # type: ignore[arg-type]
            translation=(float(t[0]), float(t[1]), float(t[2])),
        )

    def marker(self) -> dict[str, Any]:
        """The content of ``/<arm>/cosurgeon/virtual`` (see the module docstring)."""
        from cosurgeon import __version__

        reg = self.registration
        return {
            "virtual": "cosurgeon virtual dVRK",
            "cosurgeon_version": __version__,
            "dvrk_version": self.dvrk_version,
            "registration": {"rotation": [list(r) for r in reg.rotation], "translation": list(reg.translation)},
        }

    def _tip_now(self) -> tuple[list[float], float]:
        sim = self.env.sim
        return [float(v) for v in sim.tip_position()], float(sim.tip_yaw())

    def _build(self, target: str, obstacle: str) -> None:
        from cosurgeon.envs.peg_transfer import PegTransferEnv

        old = getattr(self, "env", None)
        if old is not None:
            old.close()
        self.env = PegTransferEnv(
            target=target,
            obstacle=obstacle,
            control_dt=self.control_dt,
            max_speed=self.max_speed,
            time_limit=1e9,
            layout=self.layout,
        )
        self.target, self.obstacle = target, obstacle
        self._goal_location = f"peg{self.env.goal_peg}"
        self._steps_anchor = time.perf_counter()
        self._steps_done = 0

    # ------------------------------------------------------------------------------------------------ callbacks
    def _arm(self, fn: Callable[..., list[tuple[str, str]]], *args: Any) -> None:
        """Run a :class:`VirtualPSM` command under the lock, keeping the messages it sends."""
        with self._lock:
            self._msgs.extend(fn(*args, self._now()))

    def _finite_pose(self, msg: Any) -> tuple[NDArray[np.float64], NDArray[np.float64]] | None:
        try:
            p, r = pose_of(msg)
        except CosurgeonError:
            return None
        if not (np.all(np.isfinite(p)) and np.all(np.isfinite(r))):
            return None
        return p, r

    def _on_servo_cp(self, msg: Any) -> None:
        with self._lock:
            self.stats.servo_received += 1
            pose = self._finite_pose(msg)
            if pose is None:
                self.stats.ignored_nonfinite += 1
                return
            stamp = msg.header.stamp.to_sec()
            if 0.0 < stamp < self._reset_stamp:  # sent before the last reset: not for this trial
                self.stats.ignored_before_reset += 1
                return
            if not self.psm.machine.ready:
                self.stats.ignored_not_ready += 1
            self._msgs.extend(self.psm.servo_cp(pose[0], pose[1], self._now()))

    def _on_move_cp(self, msg: Any) -> None:
        pose = self._finite_pose(msg)
        if pose is None:
            with self._lock:
                self._msgs.append(("warning", f"{self.name}: move_cp goal is not a finite pose"))
            return
        self._arm(self.psm.move_cp, pose[0], pose[1])

    def _on_joints(self, msg: Any, kind: str) -> None:
        if kind in ("servo_jf", "jaw/servo_jf"):
            self._arm(self.psm.effort, kind)
            return
        if kind.startswith("jaw/"):
            angle = float(msg.position[0]) if msg.position else math.nan
            with self._lock:
                self._msgs.extend(self.psm.jaw_servo_jp(angle, self._now(), move=kind == "jaw/move_jp"))
            return
        relative = kind.endswith("jr")
        with self._lock:
            now = self._now()
            if kind.startswith("servo"):
                self._msgs.extend(self.psm.servo_jp(list(msg.position), now, relative=relative))
            else:
                self._msgs.extend(self.psm.move_jp(list(msg.position), now, relative=relative))

    def _on_forward_kinematics(self, req: Any) -> Any:
        """``forward_kinematics``: the DH model's tip pose of ``jp`` (6,), in the base frame (``measured_cp``'s)."""
        res = self._fk_response()
        jp = list(req.jp)
        if len(jp) != 6 or not all(math.isfinite(v) for v in jp):
            res.result = False
            res.message = f"{self.name}: forward_kinematics needs 6 finite joint values, got {len(jp)}"
            return res
        t = self.psm.to_base(forward_kinematics(jp))
        res.cp = fill_pose(self._pose_stamped(), t[:3, 3], t[:3, :3]).pose
        res.result = True
        return res

    def _on_inverse_kinematics(self, req: Any) -> Any:
        """``inverse_kinematics``: the joints (6,) of a base-frame pose ``cp``, the solution nearest ``jp`` (the
        measured joints when ``jp`` is empty); ``result`` False with a message when unreachable."""
        res = self._ik_response()
        pose = self._finite_pose(self._pose_stamped(pose=req.cp))
        ref = list(req.jp)
        if pose is None or not (len(ref) in (0, 6) and all(math.isfinite(v) for v in ref)):
            res.result = False
            res.message = f"{self.name}: inverse_kinematics needs a finite pose and 0 or 6 finite reference joints"
            return res
        with self._lock:
            q_ref = ref or [float(v) for v in self.psm.measured_jp()]
            local = self.psm.to_local(pose[0], pose[1])
        p, r = local[:3, 3], local[:3, :3]
        try:
            yaw = tip_down_yaw(r)
            if yaw is not None:
                q = inverse_kinematics_tip_down((float(p[0]), float(p[1]), float(p[2])), yaw, q_ref)
            else:
                q = [float(v) for v in inverse_kinematics(p, r, q_ref)]
        except UnreachableError as exc:
            res.result, res.message = False, f"{self.name}: unable to solve inverse kinematics ({exc})"
            return res
        res.jp, res.result = q, True
        return res

    def _on_state_command(self, msg: Any) -> None:
        self._arm(self.psm.state_command, str(msg.string))

    def _on_fault(self, msg: Any) -> None:
        self._arm(self.psm.inject_fault, str(msg.data) or "injected fault")

    def _on_mute(self, msg: Any) -> None:
        seconds = float(msg.data)
        if math.isfinite(seconds) and seconds > 0:
            self._mute_until = time.perf_counter() + seconds

    def _on_reset(self, msg: Any) -> None:
        try:
            req = json.loads(msg.data)
        except ValueError:
            req = {"error": f"reset request is not JSON: {msg.data[:80]!r}"}
        with self._lock:
            self._resets.append(req if isinstance(req, dict) else {"error": "reset request must be a JSON object"})

    def _on_teleop_enable(self, msg: Any) -> None:
        with self._lock:
            self.teleop.enabled = bool(msg.data) and self.mtm is not None

    def _on_teleop_scale(self, msg: Any) -> None:
        v = float(msg.data)
        if math.isfinite(v) and v > 0:
            with self._lock:
                self.teleop.scale = v

    # ----------------------------------------------------------------------------------------------------- loop
    def _handle_reset(self, req: dict[str, Any]) -> None:
        self._reset_id = str(req.get("id")) if req.get("id") is not None else None
        self._error = req.get("error")
        if self._error:
            return
        target = req.get("target") or self.target
        obstacle = req.get("obstacle") or self.obstacle
        with self._lock:
            try:
                if (target, obstacle) != (self.target, self.obstacle):
                    self._build(str(target), str(obstacle))
                seed = req.get("seed")
                self.env.reset(seed=None if seed is None else int(seed), options=req.get("options") or None)
            except (CosurgeonError, ValueError, TypeError) as exc:
                self._error = str(exc)
                self.psm.attach(self.env.sim)
                return
            self.psm.attach(self.env.sim)
            self._start_tip = self._tip_now()
            self._reset_stamp = self.rospy.Time.now().to_sec()
            self._events = []
        self._reset_count += 1
        self.stats.resets += 1
        self._steps_anchor = time.perf_counter()
        self._steps_done = 0

    def _step_physics(self, now: float) -> None:
        dt = self.layout.timestep
        owed = int((now - self._steps_anchor) / dt) - self._steps_done
        if owed > self.max_catchup:
            self.stats.dropped_steps += owed - self.max_catchup
            self._steps_done += owed - self.max_catchup
            owed = self.max_catchup
        if owed <= 0:
            return
        with self._lock:
            events, msgs = self.psm.advance(owed * dt, self._now())
            self._msgs.extend(msgs)
            self._teleop_step()
        self._steps_done += owed
        self.stats.physics_steps += owed
        if events:
            self._events.extend({"kind": e.kind, "time": e.time, **_plain(e.detail)} for e in events)

    def _teleop_step(self) -> None:
        """The console's teleoperation: the MTM's motion, scaled, onto the PSM's setpoint (when it follows)."""
        mtm = self.mtm
        if mtm is None:
            return
        s = mtm.model.sample()
        d = self.teleop.step(mtm.model, bool(s.coag), bool(s.clutch), self.psm.machine.ready)
        if d is None or not np.any(d):
            return
        sp = self.psm.to_base(self.psm.local_setpoint())
        self.stats.teleop_writes += 1
        self._msgs.extend(self.psm.servo_cp(sp[:3, 3] + d, sp[:3, :3], self._now()))

    def _stamped(self, msg: Any, stamp: Any) -> Any:
        msg.header.stamp = stamp
        return msg

    def _publish_motion(self, stamp: Any) -> None:
        arm, pub, cp = self.psm, self._pub, self._cp_cls
        with self._lock:
            joint_ok, cart_ok = arm.joint_valid, arm.cartesian_valid
            q, qd, q_sp = arm.measured_jp(), arm.measured_jv(), arm.setpoint_jp()
            jaw, jaw_sp = arm.jaw_measured()
            if cart_ok:
                local_m, local_s = arm.local_measured(), arm.local_setpoint()
                spatial, body = arm.jacobians()
        if not joint_ok:
            return
        js = self._js_cls
        pub["measured_js"].publish(self._stamped(fill_joint_state(js(), q, qd, np.zeros(6), JOINT_NAMES), stamp))
        pub["setpoint_js"].publish(self._stamped(fill_joint_state(js(), q_sp, (), (), JOINT_NAMES), stamp))
        pub["jaw/measured_js"].publish(self._stamped(fill_joint_state(js(), [jaw], (), (), ["jaw"]), stamp))
        pub["jaw/setpoint_js"].publish(self._stamped(fill_joint_state(js(), [jaw_sp], (), (), ["jaw"]), stamp))
        if not cart_ok:
            return
        base_m, base_s = arm.to_base(local_m), arm.to_base(local_s)
        for key, t in (
            ("measured_cp", base_m),
            ("setpoint_cp", base_s),
            ("local/measured_cp", local_m),
            ("local/setpoint_cp", local_s),
        ):
            pub[key].publish(self._stamped(fill_pose(cp(), t[:3, 3], t[:3, :3]), stamp))
        v = spatial @ qd
        tw = self._twist_cls()
        tw.header.stamp = stamp
        tw.twist.linear.x, tw.twist.linear.y, tw.twist.linear.z = (float(x) for x in v[:3])
        tw.twist.angular.x, tw.twist.angular.y, tw.twist.angular.z = (float(x) for x in v[3:])
        pub["measured_cv"].publish(tw)
        for key in ("spatial/measured_cf", "body/measured_cf"):
            pub[key].publish(self._stamped(self._wrench_cls(), stamp))
        pub["spatial/jacobian"].publish(fill_jacobian(self._array_cls(), self._dim_cls, spatial))
        pub["body/jacobian"].publish(fill_jacobian(self._array_cls(), self._dim_cls, body))

    def _publish_state(self) -> bool:
        """Publish the messages, and ``operating_state`` (and the state names) when they changed; returns whether the
        operating state changed."""
        with self._lock:
            msgs, self._msgs = self._msgs, []
            status = self.psm.status()
            state_name, desired = self.psm.machine.state, self.psm.machine.desired
            goal_reached, self.psm.goal_reached = self.psm.goal_reached, None
            ratio = self.psm.ratio
            teleop = (self.teleop.enabled, self.teleop.scale)
        for level, text in msgs:
            self._pub[level].publish(self._str_cls(data=text))
            if level == "error":
                self._fault_reason = text
        if goal_reached is not None:
            self._pub["goal_reached"].publish(self._bool_cls(data=goal_reached))
        if ratio != self._last_ratio:
            self._last_ratio = ratio
            self._pub["trajectory_j/ratio"].publish(self._float_cls(data=ratio))
        if teleop != self._last_teleop and self.mtm is not None:
            self._last_teleop = teleop
            self._pub["console:teleop/enabled"].publish(self._bool_cls(data=teleop[0]))
            self._pub["console:teleop/scale"].publish(self._float_cls(data=teleop[1]))
        if state_name != self._last_state_name:
            self._last_state_name = state_name
            self._pub["current_state"].publish(self._str_cls(data=state_name))
            self._pub["desired_state"].publish(self._str_cls(data=desired))
        if status == self._last_status:
            return False
        self._last_status = status
        msg = self._op_cls(state=status.state, is_homed=status.is_homed, is_busy=status.is_busy)
        msg.header.stamp = stamp_now(self.rospy, self._stamps)
        self._pub["operating_state"].publish(msg)
        return True

    def scene(self) -> dict[str, Any]:
        """The scene message's content now (the events since the last message are added by the loop)."""
        from cosurgeon.envs.peg_transfer import task_stage

        sim = self.env.sim
        tip = sim.tip_position()
        grasp = sim.grasp_point()
        hole = sim.hole_bottom()
        goal = self.env.goal_pos
        on_goal = sim.block_location == self._goal_location
        stage = task_stage(
            sim.grasped,
            float(np.linalg.norm(grasp - tip)),
            float(math.hypot(hole[0] - goal[0], hole[1] - goal[1])),
            on_goal,
        )
        start_pos, start_yaw = self._start_tip
        return {
            "version": SCENE_VERSION,
            "frame": "task",
            "session": self._session,
            "reset_count": self._reset_count,
            "reset_id": self._reset_id,
            "error": self._error,
            "time": sim.time,
            "target": self.target,
            "obstacle": self.obstacle,
            "block_pos": sim.block_position().tolist(),
            "block_quat": sim.block_quaternion().tolist(),
            "grasp_point": grasp.tolist(),
            "goal_pos": [float(v) for v in goal],
            "grasped": bool(sim.grasped),
            "block_location": sim.block_location,
            "stage": stage,
            "success": bool((not sim.grasped) and on_goal),
            "start_tip": start_pos,
            "start_yaw": start_yaw,
            "operating_state": self.psm.status().state,
            "fault": self._fault_reason if self.psm.machine.state == "FAULT" else "",
        }

    def _publish_scene(self, stamp: Any) -> None:
        data = self.scene()
        self._seq += 1
        data["seq"] = self._seq
        data["stamp"] = stamp.to_sec()
        data["events"], self._events = self._events, []
        self._pub["scene"].publish(self._str_cls(data=json.dumps(data, default=str)))

    def _connect(self) -> None:
        from cosurgeon.robots import ros

        m = ros.ros_modules()
        rospy, gm, sm, stdm, crtk = (m[k] for k in ("rospy", "geometry_msgs", "sensor_msgs", "std_msgs", "crtk_msgs"))
        self.rospy = ros.ensure_node("cosurgeon_virtual_dvrk")
        t = self.topics
        self._op_cls = getattr(crtk, self.op_type)
        self._cp_cls = getattr(gm, self.cp_type)
        self._str_cls, self._bool_cls, self._float_cls = stdm.String, stdm.Bool, stdm.Float64
        self._js_cls, self._twist_cls, self._wrench_cls = sm.JointState, gm.TwistStamped, gm.WrenchStamped
        self._array_cls, self._dim_cls = stdm.Float64MultiArray, stdm.MultiArrayDimension
        types = {
            "cp": self._cp_cls,
            "operating_state": self._op_cls,
            "crtk_msgs/StringStamped": crtk.StringStamped,
            "sensor_msgs/JointState": sm.JointState,
            "geometry_msgs/TwistStamped": gm.TwistStamped,
            "geometry_msgs/WrenchStamped": gm.WrenchStamped,
            "std_msgs/Empty": stdm.Empty,
            "std_msgs/Bool": stdm.Bool,
            "std_msgs/Float64": stdm.Float64,
            "std_msgs/Float64MultiArray": stdm.Float64MultiArray,
            "std_msgs/String": stdm.String,
        }
        fast = {"measured_cp", "setpoint_cp", "measured_js", "setpoint_js", "jaw/measured_js", "jaw/setpoint_js"}
        latched = {"operating_state", "trajectory_j/ratio", "current_state", "desired_state"}
        self._pub = {}
        for name, kind, direction in (*PSM_TOPICS, *ARM_EXTRA_TOPICS):
            if direction == "pub":
                self._pub[name] = rospy.Publisher(
                    t[name], types[kind], queue_size=1 if name in fast else 50, latch=name in latched,
                    tcp_nodelay=name in fast,
                )  # fmt: skip
        self._pub["scene"] = rospy.Publisher(t["scene"], stdm.String, queue_size=100, latch=True)
        if self.marked:
            self._pub["virtual"] = rospy.Publisher(t["virtual"], stdm.String, queue_size=1, latch=True)
            self._pub["virtual"].publish(stdm.String(data=json.dumps(self.marker())))
        handlers: dict[str, Callable[[Any], None]] = {
            "state_command": self._on_state_command,
            "servo_cp": self._on_servo_cp,
            "move_cp": self._on_move_cp,
            "hold": lambda msg: self._arm(self.psm.hold),
            "free": lambda msg: self._arm(self.psm.free),
            "spatial/servo_cf": lambda msg: self._arm(self.psm.effort, "spatial/servo_cf"),
            "body/servo_cf": lambda msg: self._arm(self.psm.effort, "body/servo_cf"),
            "body/set_cf_orientation_absolute": lambda msg: setattr(self.psm, "cf_orientation_absolute", msg.data),
            "use_gravity_compensation": lambda msg: setattr(self.psm, "gravity_compensation", msg.data),
            "trajectory_j/set_ratio": lambda msg: self._arm(lambda r, now: self.psm.set_ratio(r), float(msg.data)),
            "emulate_tool_present": lambda msg: None,  # the virtual PSM always has its tool
        }
        self._subs = []
        for name, kind, direction in PSM_TOPICS:
            if direction != "sub":
                continue
            if kind == "sensor_msgs/JointState":
                sub = rospy.Subscriber(t[name], sm.JointState, self._on_joints, name, queue_size=1, tcp_nodelay=True)
            else:
                sub = rospy.Subscriber(t[name], types[kind], handlers[name], queue_size=10, tcp_nodelay=True)
            self._subs.append(sub)
        self._subs += [
            rospy.Subscriber(t["inject_fault"], stdm.String, self._on_fault, queue_size=10),
            rospy.Subscriber(t["mute"], stdm.Float64, self._on_mute, queue_size=10),
            rospy.Subscriber(t["reset"], stdm.String, self._on_reset, queue_size=10),
        ]
        srv, names = m["crtk_srv"], arm_services(self.arm)
        self._fk_response, self._ik_response = srv.QueryForwardKinematicsResponse, srv.QueryInverseKinematicsResponse
        self._pose_stamped = gm.PoseStamped
        self._services = [
            rospy.Service(names["forward_kinematics"], srv.QueryForwardKinematics, self._on_forward_kinematics),
            rospy.Service(names["inverse_kinematics"], srv.QueryInverseKinematics, self._on_inverse_kinematics),
        ]
        if self._mtm_name:
            self.mtm = SimulatedMTM(
                self._mtm_name,
                self._hand,
                self._pedals,
                self.start_state,
                self.cp_type,
                self.op_type,
                self.psm.config.homing_time,
            )
            ct = self.console_topics
            self._pub["console:teleop/enabled"] = rospy.Publisher(
                ct["teleop/enabled"], stdm.Bool, queue_size=5, latch=True
            )
            self._pub["console:teleop/scale"] = rospy.Publisher(
                ct["teleop/scale"], stdm.Float64, queue_size=5, latch=True
            )
            for key in ("operator_present", "clutch", "camera"):
                self._pub[f"console:{key}"] = rospy.Publisher(ct[key], sm.Joy, queue_size=5, latch=True)
            self._subs += [
                rospy.Subscriber(ct["teleop/enable"], stdm.Bool, self._on_teleop_enable, queue_size=5),
                rospy.Subscriber(ct["teleop/set_scale"], stdm.Float64, self._on_teleop_scale, queue_size=5),
            ]
            self._console_pedals = Pedals()

    def _publish_console(self, stamp: Any) -> None:
        """The console's copies of the pedals: ``clutch``, ``camera`` and ``operator_present`` (COAG)."""
        mtm = self.mtm
        if mtm is None or mtm.paused:
            return
        for k, pressed in self._console_pedals.changes(mtm.model.sample()):
            joy = mtm._joy_cls()
            joy.header.stamp = stamp
            joy.buttons = [1 if pressed else 0]
            self._pub[f"console:{'operator_present' if k == 'coag' else k}"].publish(joy)

    def run(
        self,
        duration: float | None = None,
        stop: threading.Event | None = None,
        on_ready: Callable[[VirtualDVRK], None] | None = None,
    ) -> ServerStats:
        """Serve until ``duration`` [s] has passed, ``stop`` is set or ROS shuts down; then unregister.

        Args:
            duration: how long to serve [s]; None: until stopped.
            stop: an event that ends the loop when set (a signal handler sets it).
            on_ready: called once the topics are up.

        Raises:
            RosMissingError, RosMasterError: no ROS, or no master.
        """
        self._connect()
        rospy = self.rospy
        # Cycles at least as often as the physics steps, and a whole number of them per publishing period.
        per_publish = max(1, math.ceil(self.publish_period / self.layout.timestep - 1e-9))
        loop = RateLoop(self.publish_period / per_publish, spin=0.0)
        stop = stop or threading.Event()
        t_start = time.perf_counter()
        self._steps_anchor = t_start
        self._steps_done = 0
        last_scene = -math.inf
        cycle = 0
        if on_ready is not None:
            on_ready(self)
        try:
            while not stop.is_set() and not rospy.is_shutdown():
                now = loop.sleep()
                if duration is not None and now - t_start >= duration:
                    break
                with self._lock:
                    resets, self._resets = self._resets, []
                for req in resets:
                    self._handle_reset(req)
                self._step_physics(now)
                stamp = rospy.Time.now()
                motion_due = cycle % per_publish == 0
                cycle += 1
                if motion_due and now >= self._mute_until:
                    self._publish_motion(stamp)
                changed = self._publish_state()
                if resets or changed or self._events or now - last_scene >= self.scene_period:
                    self._publish_scene(stamp)
                    last_scene = now
                if self.mtm is not None:
                    self.mtm.publish(stamp, motion=motion_due)
                    self._publish_console(stamp)
                self.stats.cycles += 1
        finally:
            self.stats.wall_time = time.perf_counter() - t_start
            self.close()
        return self.stats

    def close(self) -> None:
        """Unregister every topic (the node stays up until the process ends)."""
        for s in getattr(self, "_subs", ()):
            s.unregister()
        for p in getattr(self, "_pub", {}).values():
            p.unregister()
        for v in getattr(self, "_services", ()):
            v.shutdown()
        self._subs, self._pub, self._services = [], {}, []
        if self.mtm is not None:
            self.mtm.close()
            self.mtm = None
        self.env.close()


def _plain(detail: dict[str, Any]) -> dict[str, Any]:
    """An event's detail with numpy values made JSON-serialisable."""
    out: dict[str, Any] = {}
    for k, v in detail.items():
        if isinstance(v, np.ndarray):
            out[k] = v.tolist()
        elif isinstance(v, np.generic):
            out[k] = v.item()
        elif isinstance(v, tuple):
            out[k] = list(v)
        else:
            out[k] = v
    return out
