"""The peg-transfer simulator: a MuJoCo model and data, driven by tool-tip setpoints.

:class:`PegTransferSim` knows physics only. It has no notion of actions in [-1, 1], rewards or people. Each call to
:meth:`PegTransferSim.advance` takes a tool-tip setpoint (position [m], yaw [rad], jaw open or closed), solves the
closed-form IK once, hands the joint targets to the PSM's position servos and runs the physics substeps. Afterwards it
updates the grasp and scans the contact sensors for events.

The grasp works the usual simulator way. While the jaws are closing, with the block's grasp tab between them and the
jaw opening direction across the tab, a weld equality constraint is switched on at the current relative pose. Opening
the jaws switches it off.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import mujoco
import numpy as np
from numpy.typing import ArrayLike, NDArray

from cosurgeon.errors import ConfigError, StartStateError, UnreachableError
from cosurgeon.geometry import inside_rectangle
from cosurgeon.sim import psm
from cosurgeon.sim.events import Event
from cosurgeon.sim.scene import OBSTACLES, ObstaclePose, SceneLayout, build_mjcf, obstacle_pose, peg_positions

__all__ = ["Event", "PegTransferSim", "SimState", "Workspace"]

_STATE_SPEC = mujoco.mjtState.mjSTATE_INTEGRATION


@dataclass(frozen=True)
class Workspace:
    """Axis-aligned box that tool-tip setpoints stay in, in world coordinates [m] (the callers clip to it)."""

    low: tuple[float, float, float] = (-0.10, -0.065, 0.002)
    high: tuple[float, float, float] = (0.10, 0.065, 0.09)

    def contains(self, p: ArrayLike, tol: float = 1e-9) -> bool:
        """Whether point ``p`` (3,) [m] lies inside the box."""
        pa = np.asarray(p, dtype=np.float64)
        return bool(np.all(pa >= np.array(self.low) - tol) and np.all(pa <= np.array(self.high) + tol))


@dataclass
class SimState:
    """A complete, restorable snapshot of the simulator (physics, setpoint and grasp)."""

    physics: NDArray[np.float64]
    weld_data: NDArray[np.float64]
    tip_setpoint: NDArray[np.float64]
    yaw_setpoint: float
    jaw_setpoint: float
    jaw_closed: bool
    q_ref: NDArray[np.float64]
    grasped: bool
    block_location: str
    obstacle_pose: ObstaclePose | None = None
    """Where the obstacle stood (None: the scene has none); a snapshot restores it."""


class PegTransferSim:
    """MuJoCo simulation of the PSM peg-transfer scene.

    Args:
        layout: scene geometry and physics timestep.
        obstacle: ``"none"``, ``"visual"`` or ``"physical"``.
        workspace: box the tool-tip setpoint is clipped to.
        jaw_open_angle: jaw opening when open [rad], at most 80 deg.
        jaw_rate: slew rate of the jaw setpoint [rad/s]; the dVRK jaw takes a fraction of a second to close.
        collision_force: contact force above which a tool contact is a collision event [N].
        max_tracking_error: the setpoint never leads the measured tip by more than this [m] (anti wind-up when the tool
            is blocked, e.g. by the obstacle).
    """

    def __init__(
        self,
        layout: SceneLayout | None = None,
        obstacle: str = "none",
        workspace: Workspace | None = None,
        jaw_open_angle: float = math.radians(40.0),
        jaw_rate: float = math.radians(240.0),
        collision_force: float = 2.0,
        max_tracking_error: float = 0.004,
    ) -> None:
        if obstacle not in OBSTACLES:
            raise ConfigError(f"unknown obstacle {obstacle!r}; use one of {', '.join(OBSTACLES)}")
        if not 0.0 < jaw_open_angle <= psm.JAW_RANGE[1]:
            raise ConfigError("jaw_open_angle must be in (0, 80 deg]")
        if jaw_rate <= 0 or collision_force <= 0 or max_tracking_error <= 0:
            raise ConfigError("jaw_rate, collision_force and max_tracking_error must be positive")
        self.layout = layout or SceneLayout()
        self.obstacle = obstacle
        self.workspace = workspace or Workspace()
        self.jaw_open_angle = float(jaw_open_angle)
        self.jaw_rate = float(jaw_rate)
        self.collision_force = float(collision_force)
        self.max_tracking_error = float(max_tracking_error)

        self.model = mujoco.MjModel.from_xml_string(build_mjcf(self.layout, obstacle))
        self.data = mujoco.MjData(self.model)
        m = self.model
        self._rcm = np.array(self.layout.rcm)
        self._rcm_xyz = tuple(float(v) for v in self.layout.rcm)
        self._qadr = np.array([m.jnt_qposadr[m.joint(n).id] for n in psm.JOINT_NAMES])
        self._dadr = np.array([m.jnt_dofadr[m.joint(n).id] for n in psm.JOINT_NAMES])
        self._jaw_qadr = (m.jnt_qposadr[m.joint("jaw1").id], m.jnt_qposadr[m.joint("jaw2").id])
        self._block_qadr = m.jnt_qposadr[m.joint("block").id]
        self._block_dadr = m.jnt_dofadr[m.joint("block").id]
        self._block_body = m.body("block").id
        self._wrist_body = m.body("outer_wrist_yaw").id
        self._tip_site = m.site("tip").id
        self._grasp_site = m.site("grasp").id
        self._hole_site = m.site("hole").id
        self._weld = m.equality("grasp").id
        self._tool_sensor = m.sensor_adr[m.sensor("tool_contact").id]
        self._block_obstacle_sensor = m.sensor_adr[m.sensor("block_obstacle").id] if obstacle == "physical" else None
        self._tool_obstacle_sensor = m.sensor_adr[m.sensor("tool_obstacle").id] if obstacle == "physical" else None
        self._world_geoms = {m.geom(n).id: n for n in ["board"] + [f"peg{i}" for i in range(12)]}
        if obstacle == "physical":
            self._world_geoms.update({m.geom(n).id: n for n in ("obstacle_base", "obstacle_top")})
        self._tool_geoms = {m.geom(n).id for n in ("shaft", "wrist", "jaw1", "jaw2")}
        self.pegs = peg_positions(self.layout)
        self._peg_xy = [(float(p[0]), float(p[1])) for p in self.pegs]
        self._state_buf = np.empty(mujoco.mj_stateSize(m, _STATE_SPEC))
        self._lo = np.array(self.workspace.low)
        self._hi = np.array(self.workspace.high)
        self._obstacle_body = m.body("obstacle").id if obstacle != "none" else -1
        nominal = obstacle_pose(self.layout, obstacle)
        #: Where the obstacle stands now (None without one): the layout's pose until :meth:`set_obstacle_pose`.
        self.obstacle_pose: ObstaclePose | None = None if nominal is None else (nominal[0].copy(), nominal[1])
        self._reset_internal()

    # ------------------------------------------------------------------ state
    def _reset_internal(self) -> None:
        self.tip_setpoint = np.zeros(3)
        self.yaw_setpoint = 0.0
        self.jaw_setpoint = self.jaw_open_angle
        self.jaw_closed = False
        self.q_ref: list[float] = [0.0] * 6
        self.grasped = False
        self.block_location = f"peg{self.layout.start_peg}"
        self._touching_obstacle = False

    @property
    def time(self) -> float:
        """Simulation time [s]."""
        return float(self.data.time)

    def get_state(self) -> SimState:
        """Snapshot everything needed to continue the simulation identically (see :meth:`set_state`)."""
        mujoco.mj_getState(self.model, self.data, self._state_buf, _STATE_SPEC)
        return SimState(
            physics=self._state_buf.copy(),
            weld_data=self.model.eq_data[self._weld].copy(),
            tip_setpoint=self.tip_setpoint.copy(),
            yaw_setpoint=self.yaw_setpoint,
            jaw_setpoint=self.jaw_setpoint,
            jaw_closed=self.jaw_closed,
            q_ref=np.array(self.q_ref),
            grasped=self.grasped,
            block_location=self.block_location,
            obstacle_pose=None if self.obstacle_pose is None else (self.obstacle_pose[0].copy(), self.obstacle_pose[1]),
        )

    def set_state(self, state: SimState) -> None:
        """Restore a snapshot taken by :meth:`get_state` (possibly from another instance with the same layout)."""
        mujoco.mj_setState(self.model, self.data, state.physics, _STATE_SPEC)
        self.model.eq_data[self._weld] = state.weld_data
        self.tip_setpoint = state.tip_setpoint.copy()
        self.yaw_setpoint = state.yaw_setpoint
        self.jaw_setpoint = state.jaw_setpoint
        self.jaw_closed = state.jaw_closed
        self.q_ref = [float(v) for v in state.q_ref]
        self.grasped = state.grasped
        self.block_location = state.block_location
        if state.obstacle_pose is not None and self.obstacle_pose is not None:
            self._place_obstacle(state.obstacle_pose)
        # mj_forward refreshes the derived quantities (positions, sensors) but also overwrites the solver warm start;
        # setting the state again restores it, so that the continuation is bit-identical.
        mujoco.mj_forward(self.model, self.data)
        mujoco.mj_setState(self.model, self.data, state.physics, _STATE_SPEC)

    def set_obstacle_pose(self, centre: ArrayLike, yaw: float) -> None:
        """Move the obstacle to base centre ``centre`` (3,) or (2,) on the board [m] with yaw ``yaw`` [rad].

        Call it before :meth:`reset`, which checks the start state against the obstacle where it now stands.

        Raises:
            ConfigError: the scene has no obstacle, or the pose is not finite.
        """
        if self.obstacle_pose is None:
            raise ConfigError("this scene has no obstacle to move; build it with obstacle='physical' or 'visual'")
        c = np.asarray(centre, dtype=np.float64).ravel()
        if c.shape not in ((2,), (3,)) or not np.all(np.isfinite(c)) or not math.isfinite(float(yaw)):
            raise ConfigError(f"an obstacle pose is a finite (x, y[, z]) [m] and yaw [rad], got {c.tolist()}, {yaw}")
        full = np.array([c[0], c[1], c[2] if c.shape == (3,) else 0.0])
        self._place_obstacle((full, float(yaw)))
        mujoco.mj_forward(self.model, self.data)

    def _place_obstacle(self, pose: ObstaclePose) -> None:
        centre, yaw = pose
        self.obstacle_pose = (np.asarray(centre, dtype=np.float64).copy(), float(yaw))
        b = self._obstacle_body
        self.model.body_pos[b] = centre
        self.model.body_quat[b] = (math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2))

    # ------------------------------------------------------------ read-outs
    def tip_position(self) -> NDArray[np.float64]:
        """Measured tool-tip position (3,) in the world [m]."""
        out: NDArray[np.float64] = self.data.site_xpos[self._tip_site].copy()
        return out

    def tip_rotation(self) -> NDArray[np.float64]:
        """Measured tool-tip rotation (3, 3) in the world."""
        out: NDArray[np.float64] = self.data.site_xmat[self._tip_site].reshape(3, 3).copy()
        return out

    def tip_yaw(self) -> float:
        """Measured tool-tip yaw [rad]: the angle of the tip's x axis in the world xy plane."""
        r = self.data.site_xmat[self._tip_site]
        return math.atan2(float(r[3]), float(r[0]))

    def jaw_angle(self) -> float:
        """Measured jaw opening angle [rad]."""
        q = self.data.qpos
        return float(q[self._jaw_qadr[0]] - q[self._jaw_qadr[1]])

    def joint_positions(self) -> NDArray[np.float64]:
        """Measured PSM joint vector (6,) [rad, rad, m, rad, rad, rad]."""
        out: NDArray[np.float64] = self.data.qpos[self._qadr].copy()
        return out

    def block_position(self) -> NDArray[np.float64]:
        """Block centre (3,) in the world [m]."""
        out: NDArray[np.float64] = self.data.xpos[self._block_body].copy()
        return out

    def block_quaternion(self) -> NDArray[np.float64]:
        """Block orientation as a unit quaternion (w, x, y, z)."""
        out: NDArray[np.float64] = self.data.xquat[self._block_body].copy()
        return out

    def grasp_point(self) -> NDArray[np.float64]:
        """Centre of the block's grasp tab (3,) in the world [m]."""
        out: NDArray[np.float64] = self.data.site_xpos[self._grasp_site].copy()
        return out

    def hole_bottom(self) -> NDArray[np.float64]:
        """Centre of the bottom face of the block's hole (3,) in the world [m]."""
        out: NDArray[np.float64] = self.data.site_xpos[self._hole_site].copy()
        return out

    def peg_top(self, index: int) -> NDArray[np.float64]:
        """Top centre of peg ``index`` (3,) [m]."""
        p: NDArray[np.float64] = self.pegs[index].copy()
        p[2] = self.layout.peg_height
        return p

    # --------------------------------------------------------------- resets
    def reset(
        self,
        tip_pos: ArrayLike,
        tip_yaw: float = 0.0,
        jaw_angle: float | None = None,
        block_peg: int | None = None,
        block_pos: ArrayLike | None = None,
        block_yaw: float = 0.0,
        grasped: bool = False,
    ) -> None:
        """Put the simulator into an explicit start state.

        Args:
            tip_pos: tool-tip position (3,) in the world [m]; must be inside the workspace and reachable.
            tip_yaw: tool-tip yaw [rad].
            jaw_angle: jaw opening [rad]; defaults to open (closed when ``grasped``).
            block_peg: peg index the block sits on (default: the layout's start peg). Exclusive with ``block_pos``.
            block_pos: block centre (3,) [m] for a block anywhere else (it is dropped from there).
            block_yaw: block yaw [rad].
            grasped: start with the block held between the jaws (its pose is then set by the tip pose).

        Raises:
            StartStateError: the start state is malformed, outside the workspace or out of reach.
        """
        m, d = self.model, self.data
        p = np.asarray(tip_pos, dtype=np.float64)
        if p.shape != (3,) or not np.all(np.isfinite(p)):
            raise StartStateError("tip_pos must be 3 finite numbers [m]")
        if not self.workspace.contains(p):
            raise StartStateError(
                f"tip_pos {np.round(p, 4).tolist()} m is outside the workspace "
                f"{self.workspace.low}..{self.workspace.high}"
            )
        if not math.isfinite(tip_yaw) or not math.isfinite(block_yaw):
            raise StartStateError("tip_yaw and block_yaw must be finite [rad]")
        if block_peg is not None and block_pos is not None:
            raise StartStateError("give either block_peg or block_pos, not both")
        if grasped and (block_peg is not None or block_pos is not None):
            raise StartStateError("a grasped block's pose follows the tip; drop block_peg/block_pos or grasped")
        if block_peg is not None and not (isinstance(block_peg, int | np.integer) and 0 <= block_peg < 12):
            raise StartStateError(f"block_peg must be an integer peg index in 0..11, got {block_peg!r}")
        try:
            q = psm.inverse_kinematics(p - self._rcm, psm.tip_down_rotation(tip_yaw))
        except UnreachableError as exc:
            raise StartStateError(f"start tip pose cannot be reached: {exc}") from None
        jaw = (0.0 if grasped else self.jaw_open_angle) if jaw_angle is None else float(jaw_angle)
        if not (math.isfinite(jaw) and psm.JAW_RANGE[0] <= jaw <= psm.JAW_RANGE[1]):
            raise StartStateError("jaw_angle must be within 0..80 deg (in radians)")

        mujoco.mj_resetData(m, d)
        self._reset_internal()
        d.qpos[self._qadr] = q
        d.qpos[self._jaw_qadr[0]] = jaw / 2
        d.qpos[self._jaw_qadr[1]] = -jaw / 2
        d.eq_active[self._weld] = 0
        bq = self._block_qadr
        if grasped:
            mujoco.mj_kinematics(m, d)
            rot = self.tip_rotation()
            # Tab between the jaw tips, block upright, block y across the jaws (along the tip's y axis).
            by = rot[:, 1].copy()
            by[2] = 0.0
            by /= np.linalg.norm(by)
            bz = np.array([0.0, 0.0, 1.0])
            bx = np.cross(by, bz)
            r_block = np.column_stack([bx, by, bz])
            tab_local = self.model.site_pos[self._grasp_site]
            tab_world = p + rot @ np.array([0.0, 0.0, -0.003])
            d.qpos[bq : bq + 3] = tab_world - r_block @ tab_local
            quat = np.empty(4)
            mujoco.mju_mat2Quat(quat, r_block.reshape(9))
            d.qpos[bq + 3 : bq + 7] = quat
            self.block_location = "held"
        else:
            if block_pos is None:
                peg = self.layout.start_peg if block_peg is None else int(block_peg)
                centre = self.pegs[peg] + np.array([0.0, 0.0, self.layout.block_half_height])
                self.block_location = f"peg{peg}"
            else:
                centre = np.asarray(block_pos, dtype=np.float64)
                if centre.shape != (3,) or not np.all(np.isfinite(centre)):
                    raise StartStateError("block_pos must be 3 finite numbers [m]")
                half_x, half_y, _ = self.layout.board_half
                if abs(centre[0]) > half_x or abs(centre[1]) > half_y or not 0.0 <= centre[2] <= 0.15:
                    raise StartStateError(
                        "block_pos must be above the board (|x|, |y| within the board, 0 <= z <= 0.15)"
                    )
                self.block_location = "air"
            d.qpos[bq : bq + 3] = centre
            d.qpos[bq + 3 : bq + 7] = [math.cos(block_yaw / 2), 0.0, 0.0, math.sin(block_yaw / 2)]
        d.ctrl[:6] = q
        self.tip_setpoint = p.copy()
        self.yaw_setpoint = float(tip_yaw)
        self.jaw_setpoint = jaw
        self.jaw_closed = grasped or jaw <= 1e-6
        self.q_ref = [float(v) for v in q]
        self._set_jaw_ctrl(jaw)
        mujoco.mj_forward(m, d)
        if grasped:
            self._attach()
        elif block_pos is None:
            self._check_block_penetration()
        mujoco.mj_forward(m, d)

    def _check_block_penetration(self) -> None:
        if self.data.ncon and self._tool_touches_world():
            raise StartStateError("start tip pose puts the tool inside the board, a peg or the obstacle")

    def _tool_touches_world(self) -> bool:
        c = self.data.contact
        for g1, g2, dist in zip(c.geom1, c.geom2, c.dist, strict=True):
            if (g1 in self._tool_geoms or g2 in self._tool_geoms) and dist < -1e-4:
                return True
        return False

    # -------------------------------------------------------------- control
    def _set_jaw_ctrl(self, angle: float) -> None:
        self.data.ctrl[6] = angle / 2
        self.data.ctrl[7] = -angle / 2

    def advance(
        self,
        tip_target: Sequence[float] | NDArray[np.float64],
        yaw_target: float,
        close_jaw: bool,
        duration: float,
    ) -> list[Event]:
        """Move the setpoint to a new tool-tip target and simulate ``duration`` seconds.

        Args:
            tip_target: desired tool-tip position (3,) in the world [m], inside the workspace (the caller bounds it:
                :func:`cosurgeon.geometry.clamp_to_box`); limited to ``max_tracking_error`` ahead of the measured tip.
                A target the arm cannot reach is a ``workspace`` event and leaves the setpoint where it was.
            yaw_target: desired tool-tip yaw [rad].
            close_jaw: close (True) or open (False) the jaws; the jaw moves at ``jaw_rate``.
            duration: simulated time [s]; rounded to whole physics timesteps.

        Returns:
            The events of this step, in order.
        """
        d = self.data
        events: list[Event] = []
        # Plain floats: this runs every control tick and numpy's per-call overhead dominates on 3-vectors.
        if len(tip_target) != 3:
            raise ValueError(f"tip_target must be 3 numbers [m], got {len(tip_target)}")
        cx, cy, cz = (float(v) for v in tip_target)
        px, py, pz = d.site_xpos[self._tip_site].tolist()
        lx, ly, lz = cx - px, cy - py, cz - pz
        dist = math.sqrt(lx * lx + ly * ly + lz * lz)
        if dist > self.max_tracking_error:
            f = self.max_tracking_error / dist
            cx, cy, cz = px + lx * f, py + ly * f, pz + lz * f
        rx, ry, rz = self._rcm_xyz
        try:
            q = psm.inverse_kinematics_tip_down((cx - rx, cy - ry, cz - rz), float(yaw_target), self.q_ref)
            self.tip_setpoint = np.array((cx, cy, cz))
            self.yaw_setpoint = float(yaw_target)
            self.q_ref = q
            d.ctrl[:6] = q
        except UnreachableError as exc:
            events.append(Event("workspace", self.time, {"reason": str(exc)}))

        return self.step_jaw_and_physics(close_jaw, duration, events)

    def step_jaw_and_physics(self, close_jaw: bool, duration: float, events: list[Event] | None = None) -> list[Event]:
        """The part of a step after the arm's setpoint is set (by :meth:`advance`, or by a caller that servos the
        joints itself, as the virtual dVRK does): slew the jaw, grasp or release, simulate ``duration`` [s], and
        return ``events`` (default none yet) with the contacts and block events of the step appended.
        """
        m, d = self.model, self.data
        events = [] if events is None else events
        # Jaw: slew towards open / closed; while holding, stop at the tab's thickness.
        self.jaw_closed = bool(close_jaw)
        goal = self._holding_angle() if (close_jaw and self.grasped) else (0.0 if close_jaw else self.jaw_open_angle)
        step = self.jaw_rate * duration
        # The jaws close on the tab during this step if they are open now and the tab lies between them.
        closing = close_jaw and not self.grasped and self.jaw_angle() > 0.02
        self.jaw_setpoint += max(-step, min(step, goal - self.jaw_setpoint))
        if closing and self._tab_between_jaws():
            self._attach()
            events.append(Event("grasp", self.time))
            self.jaw_setpoint = max(self.jaw_setpoint, self._holding_angle())
        elif not close_jaw and self.grasped:
            self._detach()
            events.append(Event("release", self.time))
        self._set_jaw_ctrl(self.jaw_setpoint)

        nstep = max(1, round(duration / m.opt.timestep))
        mujoco.mj_step(m, d, nstep=nstep)
        # mj_step leaves positions from before its last integration; refresh them so read-outs match qpos (and a
        # restored snapshot, which mj_forward refreshes, reads the same).
        mujoco.mj_kinematics(m, d)
        events.extend(self._contact_events())
        events.extend(self._block_events())
        return events

    def _holding_angle(self) -> float:
        # Jaw angle at which the jaw tips touch the grasp tab of half thickness hx.
        hy = self.layout.handle_half[1]
        return 2.0 * math.asin(min(1.0, (hy + 0.0006) / psm.L_YAW2TIP))

    def _tab_between_jaws(self) -> bool:
        d = self.data
        r = d.site_xmat[self._tip_site].reshape(3, 3)
        rel = r.T @ (d.site_xpos[self._grasp_site] - d.site_xpos[self._tip_site])
        # Across the jaws (tip y) the tab's thin side must fit in the current opening; along the hinge axis (tip x)
        # the jaws must be over the tab's length; along the jaws (tip z) the tab centre lies between the jaw tips and
        # 9 mm back towards the wrist.
        hx, hy, hz = self.layout.handle_half
        half_open = psm.L_YAW2TIP * math.sin(self.jaw_angle() / 2)
        if not (abs(rel[1]) <= max(half_open - hy, 0.0) + 0.0005 and abs(rel[0]) <= hx + 0.001):
            return False
        if not -0.009 <= rel[2] <= hz:
            return False
        block_y = d.xmat[self._block_body].reshape(3, 3)[:, 1]
        return abs(float(block_y @ r[:, 1])) >= math.cos(math.radians(30.0))

    def _attach(self) -> None:
        m, d = self.model, self.data
        r1 = d.xmat[self._wrist_body].reshape(3, 3)
        p1 = d.xpos[self._wrist_body]
        p2 = d.xpos[self._block_body]
        rel_pos = r1.T @ (p2 - p1)
        q1_inv = np.empty(4)
        mujoco.mju_negQuat(q1_inv, d.xquat[self._wrist_body])
        rel_quat = np.empty(4)
        mujoco.mju_mulQuat(rel_quat, q1_inv, d.xquat[self._block_body])
        eq = m.eq_data[self._weld]
        eq[0:3] = 0.0  # anchor at the block origin
        eq[3:6] = rel_pos
        eq[6:10] = rel_quat
        d.eq_active[self._weld] = 1
        self.grasped = True
        self.block_location = "held"

    def _detach(self) -> None:
        self.data.eq_active[self._weld] = 0
        self.grasped = False
        self.block_location = "air"

    # --------------------------------------------------------------- events
    def max_tool_force(self) -> float:
        """Largest tool contact force with the world in the last physics step [N] (0 without contact)."""
        a = self._tool_sensor
        found, fx, fy, fz = self.data.sensordata[a : a + 4].tolist()
        return math.sqrt(fx * fx + fy * fy + fz * fz) if found > 0 else 0.0

    def _contact_events(self) -> list[Event]:
        s = self.data.sensordata
        events = []
        force = self.max_tool_force()
        if force > self.collision_force:
            events.append(
                Event("collision", self.time, {"by": "tool", "with": self._tool_contact_partner(), "force": force})
            )
        a = self._block_obstacle_sensor
        if a is not None:
            touching = False
            for adr, by in ((a, "block"), (self._tool_obstacle_sensor, "tool")):
                if adr is None or s[adr] <= 0:
                    continue
                fx, fy, fz = s[adr + 1 : adr + 4].tolist()
                f = math.sqrt(fx * fx + fy * fy + fz * fz)
                touching = touching or f > 0.05
                if by == "block" and f > self.collision_force:
                    events.append(Event("collision", self.time, {"by": "block", "with": "obstacle", "force": f}))
            if touching and not self._touching_obstacle:
                events.append(Event("obstacle_contact", self.time))
            self._touching_obstacle = touching
        return events

    def _tool_contact_partner(self) -> str:
        """Name of the world geom in the strongest tool contact (scanned only when a collision happened)."""
        m, d = self.model, self.data
        best, name = -1.0, "unknown"
        f6 = np.empty(6)
        force = f6[:3]
        tool = self._tool_geoms
        # The geom pairs of all contacts at once: a per-contact d.contact[i] wrapper costs more than the scan itself.
        for i, (g1, g2) in enumerate(d.contact.geom[: d.ncon].tolist()):
            other = g2 if g1 in tool else g1 if g2 in tool else None
            if other is None:
                continue
            mujoco.mj_contactForce(m, d, i, f6)
            f = math.sqrt(force.dot(force))  # = np.linalg.norm(force)
            if f > best:
                world = self._world_geoms.get(other)
                best, name = f, world if world is not None else m.geom(other).name
        return "obstacle" if name.startswith("obstacle") else ("peg" if name.startswith("peg") else name)

    def peg_under_block(self) -> int | None:
        """Index of the peg that passes through the block's hole, or None."""
        hx, hy, hz = self.data.site_xpos[self._hole_site].tolist()
        if hz > self.layout.peg_height - 0.002:
            return None
        clearance = self.layout.hole_half_width - self.layout.peg_radius + 0.0005
        for k, (x, y) in enumerate(self._peg_xy):
            if abs(x - hx) <= clearance and abs(y - hy) <= clearance:
                return k
        return None

    def _block_events(self) -> list[Event]:
        if self.grasped:
            return []
        prev = self.block_location
        d = self.data
        x, y, z = d.xpos[self._block_body].tolist()
        a = self._block_dadr
        vx, vy, vz = d.qvel[a : a + 3].tolist()
        bx, by, _ = self.layout.board_half
        if z < -0.002 or abs(x) > bx or abs(y) > by:
            loc = "off_board"
        else:
            peg = self.peg_under_block()
            if peg is not None:
                loc = f"peg{peg}"
            elif z < self.layout.block_half_height * 2.5 and vx * vx + vy * vy + vz * vz < 0.05**2:
                loc = "board"
            else:
                loc = "air" if prev in ("held", "air") else prev
        self.block_location = loc
        if loc != prev and loc in ("board", "off_board"):
            return [Event("drop" if loc == "board" else "off_board", self.time, {"from": prev})]
        return []

    # ------------------------------------------------------------ sampling
    def obstacle_blocks(self, p: ArrayLike, margin: float) -> bool:
        """Whether point ``p`` (3,) [m] lies within ``margin`` [m] of the obstacle (physical or visual)."""
        pose = self.obstacle_pose
        if pose is None:
            return False
        centre, yaw = pose
        pa = np.asarray(p, dtype=np.float64)
        ht, hw = self.layout.obstacle_half
        return inside_rectangle(pa, centre, yaw, (ht + margin, hw + margin)) and bool(
            pa[2] - centre[2] <= self.layout.obstacle_height + margin
        )
