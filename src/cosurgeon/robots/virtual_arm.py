"""The virtual PSM's controller: the dVRK arm's states, control modes and refusals around the MuJoCo PSM. No ROS here;
:mod:`cosurgeon.robots.virtual_dvrk` serves it on the dVRK's topics.

What it does, after the dVRK 2.x arm (jhu-dvrk/sawIntuitiveResearchKit ``mtsIntuitiveResearchKitArm.cpp``; see
:mod:`cosurgeon.robots.lifecycle` for the states):

- **Refusals.** Every motion command (``servo_cp``, ``servo_jp``, ``servo_jr``, ``move_cp``, ``move_jp``,
  ``move_jr``, ``hold``, ``free``, the efforts, the jaw's) is dropped unless the arm is ``HOMED``; the drop is warned
  as the dVRK warns it (:func:`~cosurgeon.robots.lifecycle.not_ready_warning`, at most every 2 s). Cartesian commands
  also need the tool past the cannula (insertion >= ``cannula_depth``), else ``"<arm>: tool/endoscope needs to be
  inserted past the cannula to switch to cartesian space"``.
- **servo.** ``servo_cp`` and ``servo_jp`` goals are applied at once, as the dVRK's PID does. A goal further from
  the measured position than the tracking tolerance is a tracking error: ``FAULT``, with the error ``"<arm>: received
  [tracking error ...]"`` (the dVRK's ``ErrorEventHandler`` forwards the PID's error the same way). A tool-down goal
  (``tip_down_rotation``) goes through the simulator's own Cartesian controller, as :class:`~cosurgeon.robots.sim.
  SimRobot`'s do; any other orientation through the PSM's closed-form inverse kinematics and the joints.
- **move.** ``move_jp``, ``move_jr`` and ``move_cp`` are joint trajectories (``move_cp`` solves the inverse
  kinematics first, as the dVRK does; a failure is the error ``"<arm>: unable to solve inverse kinematics (...)"``):
  quintic in time, each joint at most at its speed times ``trajectory_j/ratio``. ``is_busy`` is true while one runs;
  a servo command interrupts it (goal not reached).
- **Joint limits.** Goals are clipped to the PSM's limits with the warning ``"<arm>: PID position limit"`` (what the
  dVRK does: ``clip_jp``, ``PositionLimitEventHandler``). A joint that stays further than twice its tracking
  tolerance from its setpoint for ``fault_after`` (the tool blocked) is a tracking error: ``FAULT``.
- **The jaw.** ``jaw/servo_jp`` and ``jaw/move_jp`` goals are clipped to the jaw's range (-20 to 80 deg, dVRK's
  Large Needle Driver) and followed at the simulator's jaw rate; ``jaw/move_jp`` keeps the arm busy until the jaw
  arrives (or closes on the block). The simulator's jaw grasps only on a closing command: a goal below half the open
  angle closes the jaws.

Simplifications, not the dVRK: the arm homes in place (a real PSM moves to its zero position first); effort commands
(``servo_jf``, ``*/servo_cf``) and ``free`` hold the arm; a ``DISABLED`` arm holds (a real one is limp); the
measured wrench is zero; ``local/`` and the base frame coincide unless ``base_frame`` is given.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from cosurgeon.errors import ConfigError, UnreachableError
from cosurgeon.robots.lifecycle import ArmStateMachine, ArmStatus, not_ready_warning
from cosurgeon.sim import psm
from cosurgeon.sim.psm import JOINT_LOWER, JOINT_UPPER, forward_kinematics, frame_transforms, inverse_kinematics

__all__ = ["JointTrajectory", "VirtualArmConfig", "VirtualPSM", "psm_jacobians"]

Message = tuple[str, str]
_REVOLUTE = np.array([r.kind == "R" for r in psm.DH_TABLE[:6]])


@dataclass(frozen=True)
class VirtualArmConfig:
    """How strict the virtual PSM is. Lengths in metres, angles in radians, times in seconds.

    The tolerances and speeds are this model's choices (the dVRK's come from each arm's configuration files).
    """

    tracking_tolerance: float = 0.01
    """A Cartesian servo goal further than this from the measured tip is a tracking error [m]."""
    joint_tracking_tolerance: tuple[float, ...] = (0.1, 0.1, 0.01, 0.2, 0.2, 0.2)
    """A joint servo goal further than this from the measured joint is a tracking error [rad, rad, m, rad...]."""
    joint_speed: tuple[float, ...] = (1.0, 1.0, 0.1, 2.0, 2.0, 2.0)
    """Peak joint speeds of a trajectory at ``trajectory_j/ratio`` 1 [rad/s, m/s]."""
    jaw_range: tuple[float, float] = (math.radians(-20.0), math.radians(80.0))
    """The jaw's joint limits [rad] (dVRK Large Needle Driver tool file)."""
    cannula_depth: float = 0.05
    """Insertion needed for Cartesian control [m] (the dVRK's ECM uses 50 mm; ``is_safe_for_cartesian_control``)."""
    fault_after: float = 0.1
    """How long a joint may stay beyond twice its tracking tolerance before the arm faults [s]."""
    power_time: float = 0.2
    """``POWERING`` [s]."""
    calibrate_time: float = 0.1
    """``CALIBRATING_ENCODERS_FROM_POTS`` [s]."""
    homing_time: float = 1.0
    """``HOMING`` [s]."""
    min_trajectory_time: float = 0.05
    """The shortest trajectory [s] (a move to where the arm is still goes busy, then idle, as on a dVRK)."""

    def __post_init__(self) -> None:
        if len(self.joint_tracking_tolerance) != 6 or len(self.joint_speed) != 6:
            raise ConfigError("joint_tracking_tolerance and joint_speed need 6 values, one per PSM joint")
        vals = (self.tracking_tolerance, self.cannula_depth, self.fault_after, self.min_trajectory_time)
        if not all(math.isfinite(v) and v > 0 for v in (*vals, *self.joint_tracking_tolerance, *self.joint_speed)):
            raise ConfigError("the virtual arm's tolerances, speeds and times must be positive and finite")
        if not self.jaw_range[0] < self.jaw_range[1]:
            raise ConfigError("jaw_range must be (low, high) with low < high [rad]")


# ------------------------------------------------------------------------------------------------------ kinematics
def psm_jacobians(q: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """The PSM's geometric jacobians at ``q`` (6,): spatial (both parts in the RCM frame) and body (both in the tip
    frame), each (6, 6) with rows ``(vx, vy, vz, wx, wy, wz)`` of the tool tip.

    A revolute joint ``i`` turns about the z axis of DH frame ``i``; the prismatic insertion slides along it.
    """
    t = frame_transforms(q)  # (7, 4, 4)
    tip = t[6, :3, 3]
    spatial = np.zeros((6, 6))
    for i in range(6):
        z = t[i, :3, 2]
        if _REVOLUTE[i]:
            spatial[:3, i] = np.cross(z, tip - t[i, :3, 3])
            spatial[3:, i] = z
        else:
            spatial[:3, i] = z
    r = t[6, :3, :3]
    body = np.vstack((r.T @ spatial[:3], r.T @ spatial[3:]))
    return spatial, body


class JointTrajectory:
    """A quintic joint trajectory from ``start`` to ``goal`` (6,), starting at ``t0`` [s].

    Its duration makes the fastest joint reach its speed limit at the midpoint (a quintic's peak speed is 1.875 times
    its mean), and is at least ``min_time`` [s].
    """

    def __init__(self, start: ArrayLike, goal: ArrayLike, t0: float, speed: ArrayLike, min_time: float = 0.05) -> None:
        self.start = np.asarray(start, dtype=np.float64).copy()
        self.goal = np.asarray(goal, dtype=np.float64).copy()
        self.t0 = float(t0)
        span = np.abs(self.goal - self.start) / np.asarray(speed, dtype=np.float64)
        self.duration = max(float(min_time), 1.875 * float(np.max(span)))

    def sample(self, t: float) -> NDArray[np.float64]:
        """The joint setpoint (6,) at time ``t`` [s]."""
        s = min(1.0, max(0.0, (t - self.t0) / self.duration))
        f = s * s * s * (10.0 - 15.0 * s + 6.0 * s * s)
        out: NDArray[np.float64] = self.start + f * (self.goal - self.start)
        return out

    def done(self, t: float) -> bool:
        """Whether the trajectory has ended at ``t`` [s]."""
        return t >= self.t0 + self.duration


@dataclass
class _Throttle:
    """The dVRK's "arm not ready" throttle: one warning per 2 s, counting the drops in between."""

    last: float = -math.inf
    dropped: int = 0
    cannula: int = 0


def _tip_down_yaw(r: NDArray[np.float64], tol: float = 1e-6) -> float | None:
    """The yaw of a :func:`~cosurgeon.sim.psm.tip_down_rotation`, or None when ``r`` is not one."""
    if abs(r[2, 2] + 1.0) > tol or max(abs(r[0, 2]), abs(r[1, 2]), abs(r[2, 0]), abs(r[2, 1])) > tol:
        return None
    yaw = math.atan2(float(r[1, 0]), float(r[0, 0]))
    if np.max(np.abs(psm.tip_down_rotation(yaw) - r)) > 10 * tol:
        return None
    return yaw


@dataclass
class VirtualPSM:
    """The virtual PSM: an :class:`~cosurgeon.robots.lifecycle.ArmStateMachine` and the control modes of a dVRK arm
    around a :class:`~cosurgeon.sim.peg_transfer.PegTransferSim` (see the module docstring).

    Args:
        name: the arm's name in its messages (``PSM1``).
        sim: the simulator (replace it with :meth:`attach` after a rebuild).
        rcm: the RCM's position in the world [m] (``SceneLayout.rcm``).
        config: tolerances, speeds and times.
        start_state: ``DISABLED``, ``ENABLED`` or ``HOMED``.
        base_frame: the base frame in the RCM frame (4, 4): ``measured_cp = base_frame @ local/measured_cp``;
            default identity (the virtual dVRK's ``measured_cp`` is in the RCM frame).

    Commands take the time ``now`` [s] and return the messages the arm sends, ``(level, text)`` with level
    ``status``, ``warning`` or ``error``. :meth:`advance` runs the physics.
    """

    name: str
    sim: Any
    rcm: tuple[float, float, float]
    config: VirtualArmConfig = field(default_factory=VirtualArmConfig)
    start_state: str = "DISABLED"
    base_frame: NDArray[np.float64] = field(default_factory=lambda: np.eye(4))

    def __post_init__(self) -> None:
        c = self.config
        self.machine = ArmStateMachine(self.name, c.power_time, c.calibrate_time, c.homing_time, state=self.start_state)
        self._rcm = np.asarray(self.rcm, dtype=np.float64)
        b = np.asarray(self.base_frame, dtype=np.float64)
        if b.shape != (4, 4) or not np.allclose(b[:3, :3] @ b[:3, :3].T, np.eye(3), atol=1e-9):
            raise ConfigError("base_frame must be a rigid transform (4, 4)")
        self._base = b
        self._base_inv = np.linalg.inv(b)
        self.ratio = 1.0
        self.goal_reached: bool | None = None  # the last trajectory's outcome, for the goal_reached topic
        self.gravity_compensation = False
        self.cf_orientation_absolute = False
        self._throttle = _Throttle()
        self._jaw_open_default = float(self.sim.jaw_open_angle)
        self.attach(self.sim)

    # ----------------------------------------------------------------------------------------------- the simulator
    def attach(self, sim: Any) -> None:
        """Use ``sim`` (a new scene, or after a reset): the arm holds where the simulator put the tool."""
        self.sim = sim
        self._mode = "cartesian"  # the simulator's own setpoint: where its reset put the tool
        self._goal_world: tuple[float, float, float] | None = None
        self._goal_yaw = float(sim.yaw_setpoint)
        self._q_sp = np.asarray(sim.joint_positions(), dtype=np.float64)
        self._traj: JointTrajectory | None = None
        self._jaw_goal: float | None = None
        self._jaw_busy = False
        self._jaw_busy_since = -math.inf
        self._qd = np.zeros(6)
        self._track_since: float | None = None

    # ----------------------------------------------------------------------------------------------------- status
    def status(self) -> ArmStatus:
        """The CRTK operating status; ``is_busy`` also while a trajectory or a jaw move runs."""
        s = self.machine.status()
        busy = s.is_busy or self._traj is not None or self._jaw_busy
        return ArmStatus(s.state, s.is_homed, busy)

    @property
    def joint_valid(self) -> bool:
        """The joint readings are valid (the arm is powered): the dVRK publishes ``measured_js`` only then."""
        return self.machine.state not in ("DISABLED", "POWERING", "FAULT")

    @property
    def cartesian_valid(self) -> bool:
        """The Cartesian readings are valid (powered and homed): the dVRK publishes ``measured_cp`` only then."""
        return self.joint_valid and self.machine.homed

    # ------------------------------------------------------------------------------------------------- read-outs
    def measured_jp(self) -> NDArray[np.float64]:
        """Measured joints (6,) [rad, rad, m, rad, rad, rad]."""
        out: NDArray[np.float64] = np.asarray(self.sim.joint_positions(), dtype=np.float64)
        return out

    def measured_jv(self) -> NDArray[np.float64]:
        """Joint velocities (6,) over the last :meth:`advance` [rad/s, m/s]."""
        return self._qd.copy()

    def setpoint_jp(self) -> NDArray[np.float64]:
        """The joint setpoint (6,): what the PID is given (the simulator's actuator targets)."""
        return np.asarray(self.sim.data.ctrl[:6], dtype=np.float64).copy()

    def local_measured(self) -> NDArray[np.float64]:
        """The measured tip (4, 4) in the RCM frame (``local/measured_cp``)."""
        t = np.eye(4)
        t[:3, :3] = self.sim.tip_rotation()
        t[:3, 3] = self.sim.tip_position() - self._rcm
        return t

    def local_setpoint(self) -> NDArray[np.float64]:
        """The tip of the joint setpoint (4, 4) in the RCM frame (``local/setpoint_cp``)."""
        return forward_kinematics(self.setpoint_jp())

    def to_base(self, local: NDArray[np.float64]) -> NDArray[np.float64]:
        """A pose (4, 4) in the RCM frame -> the base frame (``measured_cp``'s)."""
        out: NDArray[np.float64] = self._base @ local
        return out

    def to_local(self, position: ArrayLike, rotation: ArrayLike) -> NDArray[np.float64]:
        """A pose in the base frame, position (3,) [m] and rotation (3, 3) -> the RCM frame (4, 4)."""
        p, r = self._local_goal(position, rotation)
        t = np.eye(4)
        t[:3, :3], t[:3, 3] = r, p
        return t

    def jacobians(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Spatial and body jacobians (6, 6) at the measured joints (:func:`psm_jacobians`)."""
        return psm_jacobians(self.measured_jp())

    def jaw_measured(self) -> tuple[float, float]:
        """The jaw's measured angle [rad] and its setpoint [rad]."""
        return float(self.sim.jaw_angle()), float(self.sim.jaw_setpoint)

    # ------------------------------------------------------------------------------------------------- refusals
    def _ready(self, command: str, now: float, cartesian: bool = False) -> tuple[bool, list[Message]]:
        t = self._throttle
        if self.machine.ready:
            if cartesian and self.measured_jp()[2] < self.config.cannula_depth:
                out: list[Message] = []
                if t.cannula == 0:
                    out.append(
                        (
                            "warning",
                            f"{self.name}: tool/endoscope needs to be inserted past the cannula to switch to "
                            "cartesian space",
                        )
                    )
                t.cannula = (t.cannula + 1) % 1000
                return False, out
            t.dropped, t.last, t.cannula = 0, -math.inf, 0
            return True, []
        msgs: list[Message] = []
        if now - t.last > 2.0:
            msgs.append(("warning", not_ready_warning(self.name, command, t.dropped)))
            t.last = now
        t.dropped += 1
        return False, msgs

    def _clip(self, q: NDArray[np.float64]) -> tuple[NDArray[np.float64], list[Message]]:
        c = np.clip(q, JOINT_LOWER, JOINT_UPPER)
        if np.array_equal(c, q):
            return q, []
        return c, [("warning", f"{self.name}: PID position limit")]

    def _stop_trajectory(self) -> None:
        if self._traj is not None:
            self._traj = None
            self.goal_reached = False  # interrupted: the goal was not reached

    def _tracking_fault(self, detail: str, now: float) -> list[Message]:
        self._stop_trajectory()
        self._hold_here()
        return self.machine.fault(f"received [{self.name}-PID: tracking error, {detail}]", now)

    def _hold_here(self) -> None:
        self._mode = "joint"
        self._q_sp = self.setpoint_jp()

    # ------------------------------------------------------------------------------------------------- commands
    def state_command(self, command: str, now: float) -> list[Message]:
        """``state_command``: ``enable``, ``home``, ``disable``, ``pause``, ``resume``, ``unhome``."""
        out = self.machine.command(command, now)
        if not self.machine.ready:
            self._stop_trajectory()
            self._jaw_busy = False
        return out

    def inject_fault(self, reason: str, now: float) -> list[Message]:
        """Go to ``FAULT`` with ``reason`` as the error (a test hook)."""
        self._stop_trajectory()
        self._jaw_busy = False
        return self.machine.fault(reason, now)

    def _local_goal(self, position: ArrayLike, rotation: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        t = np.eye(4)
        t[:3, :3] = np.asarray(rotation, dtype=np.float64)
        t[:3, 3] = np.asarray(position, dtype=np.float64)
        local = self._base_inv @ t
        return local[:3, 3].copy(), local[:3, :3].copy()

    def servo_cp(self, position: ArrayLike, rotation: ArrayLike, now: float) -> list[Message]:
        """Servo the tip to a pose in the base frame: position (3,) [m], rotation (3, 3)."""
        ok, out = self._ready("servo_cp", now, cartesian=True)
        if not ok:
            return out
        self._stop_trajectory()
        p, r = self._local_goal(position, rotation)
        world = p + self._rcm
        dist = float(np.linalg.norm(world - self.sim.tip_position()))
        if dist > self.config.tracking_tolerance:
            return self._tracking_fault(
                f"servo_cp goal {dist * 1e3:.1f} mm from the measured tip "
                f"(tolerance {self.config.tracking_tolerance * 1e3:.0f} mm)",
                now,
            )
        yaw = _tip_down_yaw(r)
        if yaw is not None:
            self._mode = "cartesian"
            self._goal_world = (float(world[0]), float(world[1]), float(world[2]))
            self._goal_yaw = yaw
            return out
        try:
            q = inverse_kinematics(p, r, self.setpoint_jp())
        except UnreachableError as exc:
            return [*out, ("error", f"{self.name}: unable to solve inverse kinematics ({exc})")]
        self._mode, self._q_sp = "joint", q
        return out

    def servo_jp(self, q: ArrayLike, now: float, relative: bool = False) -> list[Message]:
        """Servo the joints to ``q`` (6,) (``relative``: ``servo_jr``, an increment on the setpoint)."""
        ok, out = self._ready("servo_jr" if relative else "servo_jp", now)
        if not ok:
            return out
        goal = _six(q, self.setpoint_jp() if relative else None)
        if goal is None:
            return [*out, ("warning", f"{self.name}: servo_jp needs 6 finite joint values")]
        self._stop_trajectory()
        goal, clipped = self._clip(goal)
        err = np.abs(goal - self.measured_jp())
        tol = np.asarray(self.config.joint_tracking_tolerance)
        if np.any(err > tol):
            i = int(np.argmax(err / tol))
            return self._tracking_fault(
                f"joint {psm.JOINT_NAMES[i]} goal {err[i]:.4f} from measured (tolerance {tol[i]:g})", now
            )
        self._mode, self._q_sp = "joint", goal
        return [*out, *clipped]

    def move_jp(self, q: ArrayLike, now: float, relative: bool = False) -> list[Message]:
        """A joint trajectory to ``q`` (6,) (``relative``: ``move_jr``); ``is_busy`` until it ends."""
        ok, out = self._ready("move_jr" if relative else "move_jp", now)
        if not ok:
            return out
        base = self._traj.goal if (relative and self._traj is not None) else self.setpoint_jp()
        goal = _six(q, base if relative else None)
        if goal is None:
            return [*out, ("warning", f"{self.name}: move_jp needs 6 finite joint values")]
        goal, clipped = self._clip(goal)
        self._start_trajectory(goal, now)
        return [*out, *clipped]

    def move_cp(self, position: ArrayLike, rotation: ArrayLike, now: float) -> list[Message]:
        """A joint trajectory to the inverse kinematics of a base-frame pose; ``is_busy`` until it ends."""
        ok, out = self._ready("move_cp", now, cartesian=True)
        if not ok:
            return out
        p, r = self._local_goal(position, rotation)
        try:
            q = inverse_kinematics(p, r, self.measured_jp())
        except UnreachableError as exc:
            self.goal_reached = False
            return [*out, ("error", f"{self.name}: unable to solve inverse kinematics ({exc})")]
        q, clipped = self._clip(q)
        self._start_trajectory(q, now)
        return [*out, *clipped]

    def _start_trajectory(self, goal: NDArray[np.float64], now: float) -> None:
        speed = np.asarray(self.config.joint_speed) * self.ratio
        self._traj = JointTrajectory(self.setpoint_jp(), goal, now, speed, self.config.min_trajectory_time)
        self._mode = "joint"
        self.goal_reached = None

    def hold(self, now: float) -> list[Message]:
        """``hold``: stop any trajectory and keep the current joint setpoint."""
        ok, out = self._ready("hold", now)
        if ok:
            self._stop_trajectory()
            self._hold_here()
        return out

    def free(self, now: float) -> list[Message]:
        """``free``: zero effort on a dVRK; the virtual PSM holds instead (no effort model)."""
        ok, out = self._ready("free", now)
        if ok:
            self._stop_trajectory()
            self._hold_here()
        return out

    def effort(self, command: str, now: float) -> list[Message]:
        """An effort command (``servo_jf``, ``spatial/servo_cf``, ``body/servo_cf``, ``jaw/servo_jf``): refused like
        any command before homing; then the virtual PSM holds (no effort model)."""
        ok, out = self._ready(command.replace("/", "_"), now, cartesian=command.endswith("servo_cf"))
        if ok:
            self._stop_trajectory()
            self._hold_here()
        return out

    def set_ratio(self, ratio: float) -> list[Message]:
        """``trajectory_j/set_ratio``: the fraction of the joint speeds trajectories use, in ]0, 1]."""
        if not (math.isfinite(ratio) and 0.0 < ratio <= 1.0):
            return [("warning", f"{self.name}: trajectory_j_set_ratio, ratio must be within ]0;1], received {ratio}")]
        self.ratio = float(ratio)
        return []

    def jaw_servo_jp(self, angle: float, now: float, move: bool = False) -> list[Message]:
        """The jaw's goal angle [rad] (``move``: ``jaw/move_jp``, which keeps the arm busy until the jaw arrives)."""
        ok, out = self._ready("jaw/move_jp" if move else "jaw/servo_jp", now)
        if not ok:
            return out
        if not math.isfinite(angle):
            return [*out, ("warning", f"{self.name}: jaw goal must be a finite angle")]
        lo, hi = self.config.jaw_range
        clipped = min(hi, max(lo, float(angle)))
        if clipped != angle:
            out = [*out, ("warning", f"{self.name}: PID position limit")]
        self._jaw_goal = clipped
        self._jaw_busy = move
        self._jaw_busy_since = now
        return out

    # ------------------------------------------------------------------------------------------------- physics
    def advance(self, duration: float, now: float) -> tuple[list[Any], list[Message]]:
        """Run the state machine and ``duration`` [s] of physics towards the current goals.

        Returns:
            The simulator's events of the step and the messages the arm sent.
        """
        msgs = self.machine.step(now)
        sim = self.sim
        q_before = self.measured_jp()
        close, open_angle = self._jaw_command()
        sim.jaw_open_angle = open_angle
        jaw_before = float(sim.jaw_setpoint)
        try:
            if self._mode == "cartesian":
                if self._goal_world is None:
                    sp = sim.tip_setpoint
                    goal: tuple[float, float, float] = (float(sp[0]), float(sp[1]), float(sp[2]))
                else:
                    goal = self._goal_world
                events = list(sim.advance(goal, self._goal_yaw, close, duration))
                self._q_sp = self.setpoint_jp()
            else:
                q = self._traj.sample(now) if self._traj is not None else self._q_sp
                events = self._advance_joints(q, close, duration)
        finally:
            sim.jaw_open_angle = self._jaw_open_default  # the simulator's reset opens to its own angle
        if self._traj is not None and self._traj.done(now):
            self._q_sp = self._traj.goal
            self._traj = None
            self.goal_reached = True
        if (
            self._jaw_busy
            and abs(float(sim.jaw_setpoint) - jaw_before) < 1e-9
            and now - self._jaw_busy_since >= self.config.min_trajectory_time
        ):
            self._jaw_busy = False  # arrived, or closed on the block (and busy long enough to be seen)
        q_after = self.measured_jp()
        self._qd = (q_after - q_before) / duration if duration > 0 else np.zeros(6)
        msgs.extend(self._check_tracking(now))
        return events, msgs

    def _jaw_command(self) -> tuple[bool, float]:
        """(close the jaws, the open angle) for the simulator from the jaw goal [rad]."""
        goal = self._jaw_goal
        if goal is None:
            return bool(self.sim.jaw_closed), self._jaw_open_default
        if goal < self._jaw_open_default / 2.0:
            return True, self._jaw_open_default
        return False, max(1e-3, goal)

    def _advance_joints(self, q: NDArray[np.float64], close: bool, duration: float) -> list[Any]:
        """Physics with the joint setpoint ``q`` (6,) in the actuators.

        ``PegTransferSim.advance`` drives the joints through its tool-down Cartesian controller; here the joint
        setpoint goes to the actuators directly, and the rest of the step is the simulator's own
        (:meth:`PegTransferSim.step_jaw_and_physics`).
        """
        sim = self.sim
        d = sim.data
        qf = [float(v) for v in q]
        d.ctrl[:6] = qf
        sim.q_ref = qf
        t = forward_kinematics(qf)
        sim.tip_setpoint = t[:3, 3] + self._rcm
        sim.yaw_setpoint = math.atan2(float(t[1, 0]), float(t[0, 0]))
        events: list[Any] = sim.step_jaw_and_physics(bool(close), duration)
        return events

    def _check_tracking(self, now: float) -> list[Message]:
        if self._mode != "joint" or self.machine.state != "HOMED":
            self._track_since = None
            return []
        err = np.abs(self.setpoint_jp() - self.measured_jp())
        tol = 2.0 * np.asarray(self.config.joint_tracking_tolerance)
        if not np.any(err > tol):
            self._track_since = None
            return []
        if self._track_since is None:
            self._track_since = now
            return []
        if now - self._track_since < self.config.fault_after:
            return []
        i = int(np.argmax(err / tol))
        self._track_since = None
        return self._tracking_fault(
            f"joint {psm.JOINT_NAMES[i]} {err[i]:.4f} from its setpoint for {self.config.fault_after:g} s", now
        )


def _six(q: ArrayLike, base: NDArray[np.float64] | None) -> NDArray[np.float64] | None:
    """``q`` as 6 finite joint values (plus ``base`` for a relative command), or None."""
    try:
        a = np.asarray(q, dtype=np.float64).reshape(-1)
    except (TypeError, ValueError):
        return None
    if a.shape != (6,) or not np.all(np.isfinite(a)):
        return None
    out: NDArray[np.float64] = a + base if base is not None else a
    return out
