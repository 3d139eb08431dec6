"""Kinematics of the dVRK Patient Side Manipulator (PSM) with a Large Needle Driver tool.

Everything here is a pure function of numbers: no MuJoCo, no state. The model is the dVRK's modified
Denavit-Hartenberg table (Craig convention, ``T_i = Rx(alpha) Tx(a) Rz(theta) Tz(d)``) with the base frame at the
remote centre of motion (RCM). Sources: dVRK ``share/kinematic/PSM.json`` (rows 1-4, ``l_RCC`` = 0.4318 m, ``l_tool``
= 0.4162 m) and the Large Needle Driver tool file (rows 5-7: wrist offset 0.0091 m, jaw length 0.0102 m).

Frames are numbered 1..7; frame 7 is the tool tip. At ``q = 0`` the tool points along -z of the RCM frame.

The inverse kinematics is closed form (:func:`inverse_kinematics`). It enumerates the two wrist solutions and the
roll angles within limits, and returns the valid one nearest to a reference configuration.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from cosurgeon.errors import UnreachableError

__all__ = [
    "DH_TABLE",
    "JAW_RANGE",
    "JOINT_LOWER",
    "JOINT_NAMES",
    "JOINT_UPPER",
    "DHRow",
    "dh_row_frame",
    "forward_kinematics",
    "frame_transforms",
    "inverse_kinematics",
    "inverse_kinematics_tip_down",
    "tip_down_rotation",
    "within_limits",
]

L_RCC = 0.4318  # [m] dVRK PSM.json "l_RCC": insertion offset of the RCM
L_TOOL = 0.4162  # [m] dVRK PSM.json "l_tool": shaft length to the wrist pitch axis
L_PITCH2YAW = 0.0091  # [m] Large Needle Driver: wrist pitch axis to wrist yaw axis
L_YAW2TIP = 0.0102  # [m] Large Needle Driver: wrist yaw axis to the jaw tip


@dataclass(frozen=True)
class DHRow:
    """One row of the modified DH table: ``T = Rx(alpha) Tx(a) Rz(theta) Tz(d)``.

    For a revolute joint ``theta = q + offset`` and ``d`` is constant; for a prismatic joint ``d = q + offset`` and
    ``theta`` is constant. The fixed tool-tip row has ``kind = "fixed"``.
    """

    name: str
    kind: str  # "R", "P" or "fixed"
    alpha: float  # [rad]
    a: float  # [m]
    theta: float  # [rad] constant part (offset for "R")
    d: float  # [m] constant part (offset for "P")


DH_TABLE: tuple[DHRow, ...] = (
    DHRow("outer_yaw", "R", math.pi / 2, 0.0, math.pi / 2, 0.0),
    DHRow("outer_pitch", "R", -math.pi / 2, 0.0, -math.pi / 2, 0.0),
    DHRow("outer_insertion", "P", math.pi / 2, 0.0, 0.0, -L_RCC),
    DHRow("outer_roll", "R", 0.0, 0.0, 0.0, L_TOOL),
    DHRow("outer_wrist_pitch", "R", -math.pi / 2, 0.0, -math.pi / 2, 0.0),
    DHRow("outer_wrist_yaw", "R", -math.pi / 2, L_PITCH2YAW, -math.pi / 2, 0.0),
    DHRow("tool_tip", "fixed", -math.pi / 2, 0.0, math.pi / 2, L_YAW2TIP),
)

JOINT_NAMES: tuple[str, ...] = tuple(r.name for r in DH_TABLE[:6])
# Joint limits from the table (dVRK PSM.json and the LND tool file). Units: rad, except insertion [m].
JOINT_LOWER: NDArray[np.float64] = np.array([-1.588, -0.925, 0.0, -4.54, -1.396, -1.396])
JOINT_UPPER: NDArray[np.float64] = np.array([1.588, 0.925, 0.24, 4.54, 1.396, 1.396])
JAW_RANGE: tuple[float, float] = (0.0, math.radians(80.0))  # [rad] jaw opening angle
_LOWER: tuple[float, ...] = tuple(JOINT_LOWER.tolist())
_UPPER: tuple[float, ...] = tuple(JOINT_UPPER.tolist())
# The limits with the IK's 1e-9 tolerance, computed once (the same floats as ``lo[i] - 1e-9`` each time).
_LO_TOL: tuple[float, ...] = tuple(v - 1e-9 for v in _LOWER)
_HI_TOL: tuple[float, ...] = tuple(v + 1e-9 for v in _UPPER)
_TWO_PI = 2.0 * math.pi
_HALF_PI = math.pi / 2
_Q3_OFFSET = L_RCC - L_TOOL  # insertion q3 = |p5| + this [m]


def _rx(t: float) -> NDArray[np.float64]:
    c, s = math.cos(t), math.sin(t)
    return np.array([[1.0, 0.0, 0.0, 0.0], [0.0, c, -s, 0.0], [0.0, s, c, 0.0], [0.0, 0.0, 0.0, 1.0]])


def _rz(t: float) -> NDArray[np.float64]:
    c, s = math.cos(t), math.sin(t)
    return np.array([[c, -s, 0.0, 0.0], [s, c, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0], [0.0, 0.0, 0.0, 1.0]])


def _tx(a: float) -> NDArray[np.float64]:
    t = np.eye(4)
    t[0, 3] = a
    return t


def _tz(d: float) -> NDArray[np.float64]:
    t = np.eye(4)
    t[2, 3] = d
    return t


def dh_row_frame(row: DHRow) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """The fixed part of a DH row as a body frame in its parent's: position (3,) [m] and rotation (3, 3) of
    ``Rx(alpha) Tx(a) Rz(theta) Tz(d)`` with the joint at zero (the constant ``theta`` and ``d`` only). The joint
    then turns about, or slides along, the frame's z axis (how the MJCF model is built)."""
    rx = _rx(row.alpha)[:3, :3]
    pos = np.array([row.a, 0.0, 0.0]) + rx @ np.array([0.0, 0.0, row.d])
    rot = rx @ _rz(row.theta)[:3, :3]
    return pos, rot


def _row_transform(row: DHRow, qi: float) -> NDArray[np.float64]:
    theta = row.theta + (qi if row.kind == "R" else 0.0)
    d = row.d + (qi if row.kind == "P" else 0.0)
    return _rx(row.alpha) @ _tx(row.a) @ _rz(theta) @ _tz(d)


def _as_q(q: ArrayLike) -> NDArray[np.float64]:
    qa = np.asarray(q, dtype=np.float64)
    if qa.shape != (6,):
        raise ValueError(f"joint vector must have shape (6,), got {qa.shape}")
    return qa


def frame_transforms(q: ArrayLike) -> NDArray[np.float64]:
    """Poses of frames 1..7 in the RCM frame.

    Args:
        q: joint vector (6,) [rad, rad, m, rad, rad, rad].

    Returns:
        Stacked homogeneous transforms, shape (7, 4, 4); entry ``i`` is frame ``i + 1``.
    """
    qa = _as_q(q)
    out = np.empty((7, 4, 4))
    t = np.eye(4)
    for i, row in enumerate(DH_TABLE):
        t = t @ _row_transform(row, float(qa[i]) if i < 6 else 0.0)
        out[i] = t
    return out


def forward_kinematics(q: ArrayLike) -> NDArray[np.float64]:
    """Pose of the tool tip (DH row 7) in the RCM frame.

    Args:
        q: joint vector (6,): outer yaw [rad], outer pitch [rad], insertion [m], roll [rad], wrist pitch [rad],
            wrist yaw [rad].

    Returns:
        Homogeneous transform (4, 4); translation in metres.

    Example:
        >>> import numpy as np
        >>> T = forward_kinematics(np.array([0.0, 0.0, 0.1, 0.0, 0.0, 0.0]))
        >>> np.round(T[:3, 3], 4).tolist()  # straight down the shaft, 0.1 - 0.0156 + 0.0091 + 0.0102 m
        [0.0, 0.0, -0.1037]
    """
    tip: NDArray[np.float64] = frame_transforms(q)[6]
    return tip


def within_limits(q: ArrayLike, tol: float = 1e-9) -> bool:
    """Whether joint vector ``q`` (6,) lies inside the PSM joint limits (with tolerance ``tol``)."""
    qa = _as_q(q)
    return bool(np.all(qa >= JOINT_LOWER - tol) and np.all(qa <= JOINT_UPPER + tol))


def tip_down_rotation(yaw: float) -> NDArray[np.float64]:
    """Tool-tip orientation pointing straight down (-z), rotated by ``yaw`` [rad] about z.

    The tip's z axis is the jaw direction and its y axis is the direction in which the jaws open; ``yaw`` is the angle
    of the tip's x axis (the jaw hinge axis) in the xy plane.

    Returns:
        Rotation matrix (3, 3) whose columns are the tip axes.
    """
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([[c, s, 0.0], [s, -c, 0.0], [0.0, 0.0, -1.0]])


# Frame 7 in frame 6 is Rx(-pi/2) Rz(pi/2): x7 = -z6, y7 = -x6, z7 = y6 (so z6 = -x7).


def _wrap_near(angle: float, ref: float) -> float:
    return angle + 2.0 * math.pi * round((ref - angle) / (2.0 * math.pi))


def _r3(q1: float, q2: float) -> NDArray[np.float64]:
    """Rotation of frame 3 (the shaft before roll) in the RCM frame, in closed form (columns x3, y3, z3)."""
    s1, c1, s2, c2 = math.sin(q1), math.cos(q1), math.sin(q2), math.cos(q2)
    return np.array([[-s1 * s2, -c1, s1 * c2], [-c2, 0.0, -s2], [c1 * s2, -s1, -c1 * c2]])


def inverse_kinematics(
    position: ArrayLike,
    rotation: ArrayLike,
    q_ref: ArrayLike | None = None,
) -> NDArray[np.float64]:
    """Closed-form inverse kinematics of the PSM tool tip.

    Derivation: the wrist-yaw origin is ``p6 = p7 - 0.0102 z7`` and its axis is ``z6 = -x7``. The wrist-pitch axis
    ``z5 = x5 x z6`` must be perpendicular to the shaft, which passes through the RCM and the wrist-pitch origin
    ``p5 = p6 - 0.0091 x5``. That forces ``x5`` to be +-(the part of ``p6`` perpendicular to ``z6``), normalised.
    ``p5`` fixes outer yaw, pitch and insertion (``z3 = p5/|p5|``, ``q3 = |p5| + l_RCC - l_tool``). With ``R5 = [x5,
    z6, x5 x z6]`` and ``M = R3^T R5 = Rz(q4) Rx(-pi/2) Rz(q5 - pi/2)``, roll and wrist pitch are read off ``M``; the
    wrist yaw comes from ``(R5 Rx(-pi/2))^T R6 = Rz(q6 - pi/2)``. Both wrist branches and the roll angles ``q4 + 2 pi
    k`` are tried; the valid solution nearest ``q_ref`` wins.

    Args:
        position: target tip position (3,) in the RCM frame [m].
        rotation: target tip rotation (3, 3) in the RCM frame.
        q_ref: configuration (6,) to stay near (roll wrapping and the wrist branch); defaults to zeros.

    Returns:
        Joint vector (6,) within the joint limits.

    Raises:
        UnreachableError: no solution lies within the joint limits, or the target is singular or not finite.
    """
    p7 = np.asarray(position, dtype=np.float64).reshape(3)
    r7 = np.asarray(rotation, dtype=np.float64).reshape(3, 3)
    if not (np.all(np.isfinite(p7)) and np.all(np.isfinite(r7))):
        raise UnreachableError("IK target contains NaN or inf; pass a finite position and rotation")
    ref = (0.0,) * 6 if q_ref is None else tuple(float(v) for v in _as_q(q_ref))
    (r00, r01, r02), (r10, r11, r12), (r20, r21, r22) = r7.tolist()
    return np.array(_ik(tuple(p7.tolist()), (r00, r01, r02, r10, r11, r12, r20, r21, r22), ref))


def inverse_kinematics_tip_down(
    position: tuple[float, float, float], yaw: float, q_ref: tuple[float, ...] | list[float]
) -> list[float]:
    """Fast path of :func:`inverse_kinematics` for :func:`tip_down_rotation` targets, on plain floats.

    Used once per control tick. ``position`` [m] is in the RCM frame, ``yaw`` [rad], ``q_ref`` (6,) as in
    :func:`inverse_kinematics`. Returns the joint vector as a list; raises :class:`UnreachableError` likewise.
    """
    c, s = math.cos(yaw), math.sin(yaw)
    return _ik(position, (c, s, 0.0, s, -c, 0.0, 0.0, 0.0, -1.0), q_ref)


def _ik(
    p: tuple[float, float, float] | tuple[float, ...],
    r: tuple[float, float, float, float, float, float, float, float, float],
    ref: tuple[float, ...] | list[float],
) -> list[float]:
    # Plain floats from here on, one local per component: this runs once per control tick (and per step of every
    # reference-path rollout), and numpy's per-call overhead dominates at (3,). _wrap_near is written out inline.
    r00, r01, r02, r10, r11, r12, r20, r21, r22 = r
    px, py, pz = p
    z60, z61, z62 = -r00, -r10, -r20
    x60, x61, x62 = -r01, -r11, -r21
    p60, p61, p62 = px - L_YAW2TIP * r02, py - L_YAW2TIP * r12, pz - L_YAW2TIP * r22
    along = p60 * z60 + p61 * z61 + p62 * z62
    n0, n1, n2 = p60 - along * z60, p61 - along * z61, p62 - along * z62
    n_norm = math.sqrt(n0 * n0 + n1 * n1 + n2 * n2)
    if n_norm < 1e-9:
        raise UnreachableError("IK target is singular: the wrist-yaw axis passes through the RCM")
    lt, ht = _LO_TOL, _HI_TOL
    two_pi, half_pi, atan2 = _TWO_PI, _HALF_PI, math.atan2
    best_q: list[float] | None = None
    best_cost = math.inf
    out_of_range: set[str] = set()
    for sign in (1.0, -1.0):
        x50, x51, x52 = sign * n0 / n_norm, sign * n1 / n_norm, sign * n2 / n_norm
        p50, p51, p52 = p60 - L_PITCH2YAW * x50, p61 - L_PITCH2YAW * x51, p62 - L_PITCH2YAW * x52
        length = math.sqrt(p50 * p50 + p51 * p51 + p52 * p52)
        if length < 1e-9:
            continue
        ux, uy, uz = p50 / length, p51 / length, p52 / length
        q3 = length + _Q3_OFFSET
        q1 = atan2(ux, -uz)
        q2 = atan2(-uy, math.hypot(ux, uz))
        z50 = x51 * z62 - x52 * z61
        z51 = x52 * z60 - x50 * z62
        z52 = x50 * z61 - x51 * z60
        s1, c1, s2, c2 = math.sin(q1), math.cos(q1), math.sin(q2), math.cos(q2)
        # Columns of R3 (see _r3): x3 = (-s1 s2, -c2, c1 s2), y3 = (-c1, 0, -s1), z3 = (ux, uy, uz).
        m02 = -s1 * s2 * z50 + -c2 * z51 + c1 * s2 * z52
        m12 = -c1 * z50 + -s1 * z52
        m20 = ux * x50 + uy * x51 + uz * x52
        m21 = ux * z60 + uy * z61 + uz * z62
        q4 = atan2(-m02, m12)
        q5 = atan2(-m20, -m21) + half_pi
        q5 = q5 + two_pi * round((0.0 - q5) / two_pi)
        # (R5 Rx(-pi/2)) has columns (x5, -z5, z6); N = that^T R6 = Rz(q6 - pi/2).
        n00 = x50 * x60 + x51 * x61 + x52 * x62
        n10 = -(z50 * x60 + z51 * x61 + z52 * x62)
        q6 = atan2(n10, n00) + half_pi
        q6 = q6 + two_pi * round((0.0 - q6) / two_pi)
        if not (
            lt[0] <= q1 <= ht[0]
            and lt[1] <= q2 <= ht[1]
            and lt[2] <= q3 <= ht[2]
            and lt[4] <= q5 <= ht[4]
            and lt[5] <= q6 <= ht[5]
        ):
            fixed = (q1, q2, q3, q5, q6)
            out_of_range.update(
                JOINT_NAMES[i] for i, v in zip((0, 1, 2, 4, 5), fixed, strict=True) if not lt[i] <= v <= ht[i]
            )
            continue
        base = (q1 - ref[0]) ** 2 + (q2 - ref[1]) ** 2 + (q3 - ref[2]) ** 2 + (q5 - ref[4]) ** 2 + (q6 - ref[5]) ** 2
        r3 = ref[3]
        q4_near = q4 + two_pi * round((r3 - q4) / two_pi)
        for q4k in (q4_near, q4_near - two_pi, q4_near + two_pi):
            if not lt[3] <= q4k <= ht[3]:
                out_of_range.add(JOINT_NAMES[3])
                continue
            cost = base + (q4k - r3) ** 2
            if cost < best_cost:
                best_q, best_cost = [q1, q2, q3, q4k, q5, q6], cost
    if best_q is None:
        raise UnreachableError(
            f"tip pose at {[round(v, 4) for v in p]} m (RCM frame) is out of reach "
            f"(limits of {', '.join(sorted(out_of_range))} "
            "exceeded); choose a target inside the PSM workspace"
        )
    return best_q
