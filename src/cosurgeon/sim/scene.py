"""The FLS peg-transfer scene as an MJCF model: peg board, block with a hole, obstacle, endoscope and the PSM.

The PSM bodies are built row by row from :data:`cosurgeon.sim.psm.DH_TABLE`: modified DH
``Rx(alpha) Tx(a) Rz(theta) Tz(d)`` equals ``Tx(a) Rx(alpha) Tz(d) Rz(theta)``, so each body sits at
``pos = (a, 0, 0) + Rx(alpha) (0, 0, d)`` with ``quat = Rx(alpha) Rz(theta_offset)`` and its joint acts about (or
along) the body's local z axis. MuJoCo composes these with its own quaternion kinematics, which is what lets the tests
check :func:`cosurgeon.sim.psm.forward_kinematics` against the simulated tip independently.

World frame: x to the right of the endoscope view, y away from it, z up; the board's top surface is ``z = 0``.
Lengths are metres, angles radians, masses kilograms.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from cosurgeon.errors import ConfigError
from cosurgeon.sim import psm

__all__ = [
    "OBSTACLE_POSE_RANGE",
    "Obstacle",
    "ObstaclePose",
    "SceneLayout",
    "build_mjcf",
    "obstacle_pose",
    "peg_positions",
    "sample_obstacle_pose",
    "shifted_obstacle_pose",
]

Obstacle = Literal["none", "visual", "physical"]
OBSTACLES: tuple[str, ...] = ("none", "visual", "physical")

# Collision groups (contype / conaffinity bits). World statics collide with the block and the tool; the tool never
# collides with the block (the grasp is an equality constraint) nor with itself.
_WORLD, _BLOCK, _TOOL = 1, 2, 4


@dataclass(frozen=True)
class SceneLayout:
    """Geometry of the peg-transfer scene. Defaults are a scaled FLS peg board (lengths in metres).

    The FLS board has two groups of six pegs; here each group is a hexagon of pegs around a group centre. The block
    starts on ``start_peg``. The close target is a neighbour in the same group; the far target is in the other group.
    """

    board_half: tuple[float, float, float] = (0.11, 0.075, 0.005)
    """Half extents of the board box [m]; its top surface is z = 0."""
    group_centres: tuple[tuple[float, float], tuple[float, float]] = ((-0.05, 0.0), (0.05, 0.0))
    """Centres of the left and right peg groups [m]."""
    group_radius: float = 0.022
    """Distance of each peg from its group centre [m]; neighbouring pegs are this far apart."""
    peg_radius: float = 0.0015
    """Peg radius [m]."""
    peg_height: float = 0.02
    """Peg height above the board [m]."""
    block_half_width: float = 0.007
    """Half the outer width of the square block [m]."""
    hole_half_width: float = 0.0035
    """Half the width of the square hole [m]; must exceed ``peg_radius``."""
    block_half_height: float = 0.004
    """Half the block height [m]."""
    handle_half: tuple[float, float, float] = (0.0015, 0.001, 0.0025)
    """Half extents of the grasp tab on top of the block's +x wall [m]: it runs across the wall (x) and is thin in y,
    so the jaws close along the block's y axis, away from the peg."""
    start_peg: int = 3
    """Index of the start peg (0..11; 0..5 are the left group, angle 60 deg * index from +x)."""
    close_peg: int = 2
    """Index of the close target peg."""
    far_peg: int = 9
    """Index of the far target peg."""
    rcm: tuple[float, float, float] = (0.0, 0.0, 0.16)
    """Position of the PSM remote centre of motion in the world [m]; RCM axes are world axes."""
    endoscope_pos: tuple[float, float, float] = (-0.01, -0.125, 0.135)
    """Endoscope (ECM) camera position [m]."""
    endoscope_target: tuple[float, float, float] = (-0.018, 0.0, 0.0)
    """Point the endoscope looks at [m]."""
    endoscope_fovy: float = 55.0
    """Vertical field of view of the endoscope [deg]."""
    obstacle_half: tuple[float, float] = (0.004, 0.015)
    """Obstacle half thickness (along the transfer path) and half width [m]."""
    obstacle_base_height: float = 0.03
    """Height of the hard base of the obstacle [m]."""
    obstacle_top_height: float = 0.02
    """Height of the soft top of the obstacle [m]."""
    timestep: float = 0.004
    """Physics timestep [s]."""
    servo_bandwidth: float = 100.0
    """Natural frequency of the joint position servos [rad/s]; they are critically damped."""

    def __post_init__(self) -> None:
        if self.hole_half_width <= self.peg_radius:
            raise ConfigError("hole_half_width must exceed peg_radius, or the block cannot slide over a peg")
        if self.block_half_width <= self.hole_half_width:
            raise ConfigError("block_half_width must exceed hole_half_width")
        for name in ("start_peg", "close_peg", "far_peg"):
            if not 0 <= getattr(self, name) < 12:
                raise ConfigError(f"{name} must be a peg index in 0..11")
        if len({self.start_peg, self.close_peg, self.far_peg}) != 3:
            raise ConfigError("start_peg, close_peg and far_peg must be three different pegs")
        if self.timestep <= 0:
            raise ConfigError("timestep must be positive")

    @property
    def obstacle_height(self) -> float:
        """Total obstacle height [m]."""
        return self.obstacle_base_height + self.obstacle_top_height


def peg_positions(layout: SceneLayout) -> NDArray[np.float64]:
    """Positions of the 12 peg bases on the board top, shape (12, 3) [m]. Pegs 0..5 form the left group."""
    out = []
    for cx, cy in layout.group_centres:
        for k in range(6):
            ang = math.radians(60.0 * k)
            out.append((cx + layout.group_radius * math.cos(ang), cy + layout.group_radius * math.sin(ang), 0.0))
    return np.array(out)


def obstacle_pose(layout: SceneLayout, obstacle: str) -> tuple[NDArray[np.float64], float] | None:
    """Where the obstacle stands: (base centre on the board (3,) [m], yaw [rad]), or None for ``"none"``.

    ``physical`` stands across the straight path from the start peg to the far peg, in the gap between the two peg
    groups, its face perpendicular to the path. ``visual`` stands between the endoscope and the close peg, 0.03 m in
    front of it, facing the camera, so that it hides the close peg from the endoscope.
    """
    if obstacle == "none":
        return None
    pegs = peg_positions(layout)
    if obstacle == "physical":
        a, b = pegs[layout.start_peg], pegs[layout.far_peg]
        d = b - a
        yaw = math.atan2(d[1], d[0])
        gap_x = 0.5 * (layout.group_centres[0][0] + layout.group_centres[1][0])
        t = (gap_x - a[0]) / d[0] if abs(d[0]) > 1e-9 else 0.5
        centre = a + t * d
        return centre, yaw
    if obstacle == "visual":
        peg = pegs[layout.close_peg]
        cam = np.array(layout.endoscope_pos)
        toward = cam[:2] - peg[:2]
        toward /= np.linalg.norm(toward)
        centre = np.array([peg[0] + 0.03 * toward[0], peg[1] + 0.03 * toward[1], 0.0])
        return centre, math.atan2(toward[1], toward[0])
    raise ConfigError(f"unknown obstacle {obstacle!r}; use one of {', '.join(OBSTACLES)}")


#: Where an obstacle stands: (base centre on the board (3,) [m], yaw about the world z axis [rad]).
ObstaclePose = tuple[NDArray[np.float64], float]

#: Half ranges of the randomised physical obstacle (``PegTransferEnv(obstacle_poses="random")``), in the obstacle's
#: own frame at its nominal pose: (shift along the start-to-far-peg path [m], shift across it [m], yaw change [rad]).
#: At the extremes the obstacle still crosses the straight path and keeps at least 3 mm from a block on the start or
#: the far peg (the far block's edge is 21 mm from the nominal centre; the obstacle reaches 17.5 mm).
OBSTACLE_POSE_RANGE: tuple[float, float, float] = (0.008, 0.02, 0.4)


def shifted_obstacle_pose(layout: SceneLayout, along: float, across: float, dyaw: float) -> ObstaclePose:
    """The physical obstacle's nominal pose (:func:`obstacle_pose`) moved in its own frame.

    Args:
        layout: the scene.
        along: shift along the start-to-far-peg path [m]. across: shift across it [m]. dyaw: added yaw [rad].
    """
    nominal = obstacle_pose(layout, "physical")
    assert nominal is not None
    centre, yaw = nominal
    c, s = math.cos(yaw), math.sin(yaw)
    moved = centre + np.array([c * along - s * across, s * along + c * across, 0.0])
    return moved, float(yaw + dyaw)


def sample_obstacle_pose(layout: SceneLayout, rng: np.random.Generator) -> ObstaclePose:
    """A physical-obstacle pose drawn uniformly from :data:`OBSTACLE_POSE_RANGE` around the nominal one."""
    a, b, w = OBSTACLE_POSE_RANGE
    along, across, dyaw = rng.uniform((-a, -b, -w), (a, b, w))
    return shifted_obstacle_pose(layout, float(along), float(across), float(dyaw))


def _quat_from_matrix(r: NDArray[np.float64]) -> NDArray[np.float64]:
    import mujoco

    q = np.empty(4)
    mujoco.mju_mat2Quat(q, np.ascontiguousarray(r, dtype=np.float64).reshape(9))
    return q


def _fmt(v: object) -> str:
    return " ".join(f"{float(x):.10g}" for x in np.ravel(np.asarray(v, dtype=np.float64)))


def _camera_xyaxes(pos: NDArray[np.float64], target: NDArray[np.float64]) -> NDArray[np.float64]:
    f = target - pos
    f /= np.linalg.norm(f)
    x = np.cross(f, np.array([0.0, 0.0, 1.0]))
    x /= np.linalg.norm(x)
    y = np.cross(-f, x)
    return np.concatenate([x, y])


@dataclass(frozen=True)
class _Servo:
    kp: float
    kv: float


def _servo(inertia: float, bandwidth: float) -> _Servo:
    return _Servo(kp=bandwidth**2 * inertia, kv=2.0 * bandwidth * inertia)


# Reflected inertia per joint (armature) [kg m^2, or kg for the insertion], standing in for the dVRK's geared motors.
_ARMATURE = (0.01, 0.01, 0.2, 1e-4, 1e-4, 1e-4)
_JAW_ARMATURE = 1e-5


@dataclass
class _Xml:
    lines: list[str] = field(default_factory=list)

    def add(self, line: str) -> None:
        self.lines.append(line)


def _psm_xml(layout: SceneLayout, x: _Xml) -> None:
    rows = psm.DH_TABLE
    link_geoms = {
        # shaft: a capsule from above the RCM down to the wrist-pitch axis (frame 4 origin), LND shaft 8 mm diameter
        3: [
            f'<geom name="shaft" type="capsule" fromto="0 0 -0.30 0 0 -0.003" size="0.004" {_tool_geom()} '
            'rgba="0.75 0.75 0.78 1"/>'
        ],
        # wrist link between the pitch and yaw axes
        4: [
            f'<geom name="wrist" type="box" pos="{psm.L_PITCH2YAW / 2:.6g} 0 0" size="{psm.L_PITCH2YAW / 2:.6g} '
            f'0.0025 0.003" {_tool_geom()} rgba="0.3 0.3 0.32 1"/>'
        ],
    }
    depth = 0
    x.add(f'<body name="psm_base" pos="{_fmt(layout.rcm)}">')
    x.add('<site name="rcm" size="0.002" rgba="1 1 0 0.5"/>')
    depth += 1
    for i, row in enumerate(rows[:6]):
        pos, rot = psm.dh_row_frame(row)
        x.add(f'<body name="{row.name}" pos="{_fmt(pos)}" quat="{_fmt(_quat_from_matrix(rot))}" gravcomp="1">')
        x.add('<inertial pos="0 0 0" mass="0.02" diaginertia="1e-6 1e-6 1e-6"/>')
        jtype = "slide" if row.kind == "P" else "hinge"
        lo, hi = psm.JOINT_LOWER[i], psm.JOINT_UPPER[i]
        x.add(
            f'<joint name="{row.name}" type="{jtype}" axis="0 0 1" range="{lo:.6g} {hi:.6g}" '
            f'armature="{_ARMATURE[i]:.6g}" damping="0"/>'
        )
        for g in link_geoms.get(i, []):
            x.add(g)
    # Frame 6 (wrist yaw) carries the two jaws, which turn about z6 by +-jaw/2, and the tip site (row 7).
    tip = rows[6]
    tip_pos, tip_rot = psm.dh_row_frame(tip)
    x.add(
        f'<site name="tip" pos="{_fmt(tip_pos)}" quat="{_fmt(_quat_from_matrix(tip_rot))}" size="0.0008" '
        'rgba="0 1 0 1"/>'
    )
    jaw_len = psm.L_YAW2TIP + 0.001
    for name, sign in (("jaw1", 1.0), ("jaw2", -1.0)):
        x.add(f'<body name="{name}" gravcomp="1">')
        x.add('<inertial pos="0 0.005 0" mass="0.002" diaginertia="1e-8 1e-8 1e-8"/>')
        lo, hi = (0.0, psm.JAW_RANGE[1] / 2) if sign > 0 else (-psm.JAW_RANGE[1] / 2, 0.0)
        x.add(
            f'<joint name="{name}" type="hinge" axis="0 0 1" range="{lo:.6g} {hi:.6g}" armature="{_JAW_ARMATURE:.6g}"/>'
        )
        x.add(
            f'<geom name="{name}" type="box" pos="{-sign * 0.0006:.6g} {jaw_len / 2:.6g} 0" '
            f'size="0.0006 {jaw_len / 2:.6g} 0.0012" {_tool_geom()} rgba="0.55 0.55 0.6 1"/>'
        )
        x.add("</body>")
    for _ in range(6):
        x.add("</body>")
    x.add("</body>")


def _tool_geom() -> str:
    return f'contype="{_TOOL}" conaffinity="{_WORLD}" group="1"'


def _world_geom() -> str:
    return f'contype="{_WORLD}" conaffinity="{_BLOCK | _TOOL}"'


def _block_xml(layout: SceneLayout, x: _Xml) -> None:
    w, h, hh = layout.block_half_width, layout.hole_half_width, layout.block_half_height
    t = (w - h) / 2  # half wall thickness
    c = h + t  # wall centre offset
    pegs = peg_positions(layout)
    start = pegs[layout.start_peg]
    attrs = f'contype="{_BLOCK}" conaffinity="{_WORLD}" material="block" density="1100" condim="3"'
    x.add(f'<body name="block" pos="{_fmt(start + np.array([0.0, 0.0, hh]))}">')
    x.add('<freejoint name="block"/>')
    x.add(f'<geom name="block_px" type="box" pos="{c:.6g} 0 0" size="{t:.6g} {w:.6g} {hh:.6g}" {attrs}/>')
    x.add(f'<geom name="block_nx" type="box" pos="{-c:.6g} 0 0" size="{t:.6g} {w:.6g} {hh:.6g}" {attrs}/>')
    x.add(f'<geom name="block_py" type="box" pos="0 {c:.6g} 0" size="{h:.6g} {t:.6g} {hh:.6g}" {attrs}/>')
    x.add(f'<geom name="block_ny" type="box" pos="0 {-c:.6g} 0" size="{h:.6g} {t:.6g} {hh:.6g}" {attrs}/>')
    hx, hy, hz = layout.handle_half
    x.add(
        f'<geom name="block_handle" type="box" pos="{c:.6g} 0 {hh + hz:.6g}" size="{hx:.6g} {hy:.6g} {hz:.6g}" '
        f"{attrs}/>"
    )
    x.add(f'<site name="grasp" pos="{c:.6g} 0 {hh + hz:.6g}" size="0.0008" rgba="0 0 1 1"/>')
    x.add(f'<site name="hole" pos="0 0 {-hh:.6g}" size="0.0008" rgba="1 0 1 1"/>')
    x.add("</body>")


def _obstacle_xml(layout: SceneLayout, obstacle: str, x: _Xml) -> None:
    pose = obstacle_pose(layout, obstacle)
    if pose is None:
        return
    centre, yaw = pose
    ht, hw = layout.obstacle_half
    hb, htop = layout.obstacle_base_height / 2, layout.obstacle_top_height / 2
    if obstacle == "physical":
        base_attr = _world_geom()
        # Soft top (Fig. 5): a compliant contact (time constant 0.05 s, wide impedance) so the tool sinks into it.
        top_attr = _world_geom() + ' solref="0.05 1" solimp="0.1 0.9 0.01"'
    else:
        base_attr = top_attr = 'contype="0" conaffinity="0"'
    x.add(f'<body name="obstacle" pos="{_fmt(centre)}" euler="0 0 {yaw:.6g}">')
    x.add(
        f'<geom name="obstacle_base" type="box" pos="0 0 {hb:.6g}" size="{ht:.6g} {hw:.6g} {hb:.6g}" '
        f'{base_attr} material="obstacle_base"/>'
    )
    x.add(
        f'<geom name="obstacle_top" type="box" pos="0 0 {2 * hb + htop:.6g}" size="{ht:.6g} {hw:.6g} '
        f'{htop:.6g}" {top_attr} material="obstacle_top"/>'
    )
    x.add("</body>")


def build_mjcf(layout: SceneLayout, obstacle: str = "none") -> str:
    """MJCF text of the peg-transfer scene.

    Args:
        layout: scene geometry.
        obstacle: ``"none"``, ``"visual"`` (hides the close peg from the endoscope, no collision) or ``"physical"``
            (across the path to the far peg: hard base, soft top).

    Returns:
        An MJCF document for :meth:`mujoco.MjModel.from_xml_string`.
    """
    if obstacle not in OBSTACLES:
        raise ConfigError(f"unknown obstacle {obstacle!r}; use one of {', '.join(OBSTACLES)}")
    x = _Xml()
    x.add('<mujoco model="cosurgeon_peg_transfer">')
    x.add('<compiler angle="radian" autolimits="true"/>')
    x.add(f'<option timestep="{layout.timestep:.6g}" integrator="implicitfast" cone="pyramidal"/>')
    x.add(
        '<visual><global offwidth="1280" offheight="960"/><quality shadowsize="2048"/>'
        '<headlight ambient="0.35 0.35 0.35" diffuse="0.5 0.5 0.5"/></visual>'
    )
    x.add("<asset>")
    x.add(
        '<texture name="grid" type="2d" builtin="checker" rgb1="0.78 0.77 0.72" rgb2="0.7 0.69 0.64" '
        'width="256" height="256"/>'
    )
    x.add('<material name="board" texture="grid" texrepeat="8 6"/>')
    x.add('<material name="peg" rgba="0.25 0.25 0.27 1" specular="0.3"/>')
    x.add('<material name="block" rgba="0.85 0.15 0.12 1" specular="0.2"/>')
    x.add('<material name="goal" rgba="0.1 0.75 0.2 1"/>')
    x.add('<material name="obstacle_base" rgba="0.35 0.45 0.6 1"/>')
    x.add('<material name="obstacle_top" rgba="0.95 0.6 0.65 1"/>')
    x.add('<material name="tissue" rgba="0.55 0.25 0.22 1"/>')
    x.add("</asset>")
    x.add("<worldbody>")
    x.add('<light pos="-0.01 -0.125 0.3" dir="0 0.3 -1" diffuse="0.6 0.6 0.6" castshadow="true"/>')
    bx, by, bz = layout.board_half
    x.add(
        f'<geom name="floor" type="plane" pos="0 0 {-2 * bz - 0.002:.6g}" size="0.4 0.4 0.01" material="tissue" '
        f'contype="{_WORLD}" conaffinity="{_BLOCK}"/>'
    )
    x.add(
        f'<geom name="board" type="box" pos="0 0 {-bz:.6g}" size="{bx:.6g} {by:.6g} {bz:.6g}" material="board" '
        f"{_world_geom()}/>"
    )
    hp = layout.peg_height / 2
    for i, p in enumerate(peg_positions(layout)):
        x.add(
            f'<geom name="peg{i}" type="cylinder" pos="{p[0]:.6g} {p[1]:.6g} {hp:.6g}" '
            f'size="{layout.peg_radius:.6g} {hp:.6g}" material="peg" {_world_geom()}/>'
        )
    for name, idx in (("close", layout.close_peg), ("far", layout.far_peg)):
        p = peg_positions(layout)[idx]
        x.add(
            f'<site name="goal_{name}" pos="{p[0]:.6g} {p[1]:.6g} 0.0003" type="cylinder" size="0.004 0.0003" '
            'material="goal"/>'
        )
    cam = np.array(layout.endoscope_pos)
    xy = _camera_xyaxes(cam, np.array(layout.endoscope_target))
    x.add(f'<camera name="endoscope" pos="{_fmt(cam)}" xyaxes="{_fmt(xy)}" fovy="{layout.endoscope_fovy:.6g}"/>')
    over = np.array([0.0, -0.30, 0.32])
    x.add(f'<camera name="overview" pos="{_fmt(over)}" xyaxes="{_fmt(_camera_xyaxes(over, np.zeros(3)))}" fovy="45"/>')
    _obstacle_xml(layout, obstacle, x)
    _block_xml(layout, x)
    _psm_xml(layout, x)
    x.add("</worldbody>")
    x.add(
        '<equality><weld name="grasp" body1="outer_wrist_yaw" body2="block" active="false" '
        'solref="0.004 1"/></equality>'
    )
    x.add("<sensor>")
    # Contact sensors, evaluated inside mj_step: the strongest tool contact with the world (board, pegs, obstacle;
    # the tool collides with nothing else), and the strongest contacts of the block and of the tool with the obstacle.
    x.add('<contact name="tool_contact" subtree1="outer_yaw" data="found force" reduce="maxforce" num="1"/>')
    if obstacle == "physical":
        x.add(
            '<contact name="block_obstacle" body1="block" body2="obstacle" data="found force" reduce="maxforce" '
            'num="1"/>'
        )
        x.add(
            '<contact name="tool_obstacle" subtree1="outer_yaw" body2="obstacle" data="found force" '
            'reduce="maxforce" num="1"/>'
        )
    x.add("</sensor>")
    x.add("<actuator>")
    bw = layout.servo_bandwidth
    for i, row in enumerate(psm.DH_TABLE[:6]):
        s = _servo(_ARMATURE[i], bw)
        lo, hi = psm.JOINT_LOWER[i], psm.JOINT_UPPER[i]
        x.add(
            f'<position name="{row.name}" joint="{row.name}" kp="{s.kp:.6g}" kv="{s.kv:.6g}" '
            f'ctrlrange="{lo:.6g} {hi:.6g}"/>'
        )
    js = _servo(_JAW_ARMATURE, bw)
    half = psm.JAW_RANGE[1] / 2
    x.add(f'<position name="jaw1" joint="jaw1" kp="{js.kp:.6g}" kv="{js.kv:.6g}" ctrlrange="0 {half:.6g}"/>')
    x.add(f'<position name="jaw2" joint="jaw2" kp="{js.kp:.6g}" kv="{js.kv:.6g}" ctrlrange="{-half:.6g} 0"/>')
    x.add("</actuator>")
    x.add("</mujoco>")
    return "\n".join(x.lines)
