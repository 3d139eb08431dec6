"""The dVRK's messages on the wire: which types each dVRK version uses, and poses, joint states and jacobians in and
out of them. Duck-typed on the message objects (no ROS import here), so the conversions are tested without ROS.

Sources:

- ``_cp`` topics: ``geometry_msgs/TransformStamped`` in dVRK 2.0 and 2.1 (sawIntuitiveResearchKit wiki "API 2.x",
  2021: ``measured_cp``, ``setpoint_cp``, ``servo_cp``, ``move_cp``, ``local/*``), ``geometry_msgs/PoseStamped`` from
  dVRK 2.2 (crtk_python_client CHANGELOG 1.2.0: "Use PoseStamped instead of TransformStamped for CRTK _cp commands").
- ``operating_state``: ``crtk_msgs/operating_state`` (crtk_msgs 1.0, dVRK 2.0/2.1), renamed ``crtk_msgs/OperatingState``
  in crtk_msgs 1.1 (the name of crtk_msgs 1.3 and of crtk_python_client 1.4's subscriber); same fields, same md5sum.
- jacobians: ``std_msgs/Float64MultiArray`` with two layout dimensions (rows, columns), as crtk_python_client's
  ``jacobian()`` reshapes them.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any, Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from cosurgeon.errors import ConfigError, InvalidActionError

__all__ = [
    "ARM_EXTRA_TOPICS",
    "CONSOLE_TOPICS",
    "CP_TYPES",
    "DVRK_VERSIONS",
    "MTM_TOPICS",
    "PSM_TOPICS",
    "CpType",
    "cp_type_of_version",
    "fill_jacobian",
    "fill_joint_state",
    "fill_pose",
    "matrix_from_quaternion",
    "operating_state_type_of_version",
    "pose_of",
    "quaternion_from_matrix",
]

CpType = Literal["PoseStamped", "TransformStamped"]
#: The message types of the ``_cp`` topics (``geometry_msgs``).
CP_TYPES: tuple[str, ...] = ("PoseStamped", "TransformStamped")
#: The dVRK versions ``serve-sim --dvrk-version`` emulates.
DVRK_VERSIONS: tuple[str, ...] = ("2.0", "2.1", "2.2", "2.3")


def cp_type_of_version(version: str) -> CpType:
    """The ``_cp`` message type of a dVRK version: ``TransformStamped`` before 2.2, ``PoseStamped`` from 2.2.

    Raises:
        ConfigError: not a version of :data:`DVRK_VERSIONS`.
    """
    if version not in DVRK_VERSIONS:
        raise ConfigError(f"unknown dVRK version {version!r}; use one of {', '.join(DVRK_VERSIONS)}")
    return "TransformStamped" if version in ("2.0", "2.1") else "PoseStamped"


def operating_state_type_of_version(version: str) -> str:
    """The ``crtk_msgs`` class of ``operating_state`` in a dVRK version: ``operating_state`` before 2.2, then
    ``OperatingState``."""
    return "operating_state" if cp_type_of_version(version) == "TransformStamped" else "OperatingState"


def quaternion_from_matrix(r: ArrayLike) -> tuple[float, float, float, float]:
    """Unit quaternion ``(x, y, z, w)`` (ROS order) of a rotation matrix (3, 3), with ``w >= 0``."""
    m = np.asarray(r, dtype=np.float64).reshape(3, 3)
    tr = m[0, 0] + m[1, 1] + m[2, 2]
    if tr > 0.0:
        s = math.sqrt(tr + 1.0) * 2.0
        w, x, y, z = 0.25 * s, (m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s
    elif m[0, 0] > m[1, 1] and m[0, 0] > m[2, 2]:
        s = math.sqrt(1.0 + m[0, 0] - m[1, 1] - m[2, 2]) * 2.0
        w, x, y, z = (m[2, 1] - m[1, 2]) / s, 0.25 * s, (m[0, 1] + m[1, 0]) / s, (m[0, 2] + m[2, 0]) / s
    elif m[1, 1] > m[2, 2]:
        s = math.sqrt(1.0 + m[1, 1] - m[0, 0] - m[2, 2]) * 2.0
        w, x, y, z = (m[0, 2] - m[2, 0]) / s, (m[0, 1] + m[1, 0]) / s, 0.25 * s, (m[1, 2] + m[2, 1]) / s
    else:
        s = math.sqrt(1.0 + m[2, 2] - m[0, 0] - m[1, 1]) * 2.0
        w, x, y, z = (m[1, 0] - m[0, 1]) / s, (m[0, 2] + m[2, 0]) / s, (m[1, 2] + m[2, 1]) / s, 0.25 * s
    n = math.sqrt(w * w + x * x + y * y + z * z)
    sign = 1.0 if w >= 0.0 else -1.0
    return (sign * x / n, sign * y / n, sign * z / n, sign * w / n)


def matrix_from_quaternion(x: float, y: float, z: float, w: float) -> NDArray[np.float64]:
    """Rotation matrix (3, 3) of the quaternion ``(x, y, z, w)`` (normalised first).

    Raises:
        InvalidActionError: the quaternion is non-finite or zero.
    """
    n = math.sqrt(x * x + y * y + z * z + w * w)
    if not (math.isfinite(n) and n > 1e-12):
        raise InvalidActionError(f"quaternion ({x}, {y}, {z}, {w}) is not a rotation")
    x, y, z, w = x / n, y / n, z / n, w / n
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def pose_of(msg: Any) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Position (3,) [m] and rotation (3, 3) of a ``PoseStamped`` or a ``TransformStamped``.

    Raises:
        InvalidActionError: the quaternion is not a rotation (zero or not finite).
    """
    if hasattr(msg, "pose"):
        p, q = msg.pose.position, msg.pose.orientation
    else:
        p, q = msg.transform.translation, msg.transform.rotation
    return np.array((p.x, p.y, p.z), dtype=np.float64), matrix_from_quaternion(q.x, q.y, q.z, q.w)


def fill_pose(msg: Any, position: ArrayLike, rotation: ArrayLike) -> Any:
    """Write a position (3,) [m] and a rotation (3, 3) into a ``PoseStamped`` or ``TransformStamped``; returns it."""
    x, y, z = (float(v) for v in np.asarray(position, dtype=np.float64))
    qx, qy, qz, qw = quaternion_from_matrix(np.asarray(rotation, dtype=np.float64))
    if hasattr(msg, "pose"):
        p, o = msg.pose.position, msg.pose.orientation
    else:
        p, o = msg.transform.translation, msg.transform.rotation
    p.x, p.y, p.z = x, y, z
    o.x, o.y, o.z, o.w = qx, qy, qz, qw
    return msg


def fill_joint_state(
    msg: Any,
    position: Sequence[float] | NDArray[np.float64],
    velocity: Sequence[float] | NDArray[np.float64] = (),
    effort: Sequence[float] | NDArray[np.float64] = (),
    names: Sequence[str] | None = None,
) -> Any:
    """Write a ``sensor_msgs/JointState`` (positions [rad or m], velocities, efforts); returns it."""
    if names is not None:
        msg.name = list(names)
    msg.position = [float(v) for v in position]
    msg.velocity = [float(v) for v in velocity]
    msg.effort = [float(v) for v in effort]
    return msg


def fill_jacobian(msg: Any, dim_cls: Any, jacobian: ArrayLike) -> Any:
    """Write a jacobian (rows, cols) into a ``std_msgs/Float64MultiArray`` (row-major, two layout dimensions named
    ``rows`` and ``cols``); ``dim_cls`` is ``std_msgs.msg.MultiArrayDimension``. Returns the message."""
    j = np.asarray(jacobian, dtype=np.float64)
    rows, cols = j.shape
    if not msg.layout.dim:
        msg.layout.dim = [
            dim_cls(label="rows", size=rows, stride=rows * cols),
            dim_cls(label="cols", size=cols, stride=cols),
        ]
    msg.data = j.reshape(-1).tolist()
    return msg


def finite(values: Sequence[float]) -> bool:
    """Whether every value is a finite number."""
    return all(math.isfinite(v) for v in values)


# ---------------------------------------------------------------------------------------------------------- topics
#: The topics that dvrk_python's ``dvrk.psm(ral, 'PSM1')`` creates (``dvrk/arm.py`` and ``dvrk/psm.py``, dVRK 2.x,
#: through crtk_python_client's ``utils.add_*``), seen from the arm: ``(name, type, "pub" or "sub")``. ``"cp"`` is
#: the version's ``_cp`` type (:func:`cp_type_of_version`), ``"operating_state"`` its operating-state type.
PSM_TOPICS: tuple[tuple[str, str, str], ...] = (
    ("operating_state", "operating_state", "pub"),
    ("state_command", "crtk_msgs/StringStamped", "sub"),
    ("setpoint_js", "sensor_msgs/JointState", "pub"),
    ("setpoint_cp", "cp", "pub"),
    ("measured_js", "sensor_msgs/JointState", "pub"),
    ("measured_cp", "cp", "pub"),
    ("measured_cv", "geometry_msgs/TwistStamped", "pub"),
    ("hold", "std_msgs/Empty", "sub"),
    ("free", "std_msgs/Empty", "sub"),
    ("servo_jp", "sensor_msgs/JointState", "sub"),
    ("servo_jr", "sensor_msgs/JointState", "sub"),
    ("servo_cp", "cp", "sub"),
    ("servo_jf", "sensor_msgs/JointState", "sub"),
    ("move_jp", "sensor_msgs/JointState", "sub"),
    ("move_jr", "sensor_msgs/JointState", "sub"),
    ("move_cp", "cp", "sub"),
    ("spatial/measured_cf", "geometry_msgs/WrenchStamped", "pub"),
    ("spatial/servo_cf", "geometry_msgs/WrenchStamped", "sub"),
    ("spatial/jacobian", "std_msgs/Float64MultiArray", "pub"),
    ("body/measured_cf", "geometry_msgs/WrenchStamped", "pub"),
    ("body/servo_cf", "geometry_msgs/WrenchStamped", "sub"),
    ("body/jacobian", "std_msgs/Float64MultiArray", "pub"),
    ("local/measured_cp", "cp", "pub"),
    ("local/setpoint_cp", "cp", "pub"),
    ("body/set_cf_orientation_absolute", "std_msgs/Bool", "sub"),
    ("use_gravity_compensation", "std_msgs/Bool", "sub"),
    ("trajectory_j/set_ratio", "std_msgs/Float64", "sub"),
    ("trajectory_j/ratio", "std_msgs/Float64", "pub"),
    ("jaw/measured_js", "sensor_msgs/JointState", "pub"),
    ("jaw/setpoint_js", "sensor_msgs/JointState", "pub"),
    ("jaw/servo_jp", "sensor_msgs/JointState", "sub"),
    ("jaw/move_jp", "sensor_msgs/JointState", "sub"),
    ("jaw/servo_jf", "sensor_msgs/JointState", "sub"),
    ("emulate_tool_present", "std_msgs/Bool", "sub"),
)
#: The topics that dvrk_python's ``dvrk.mtm(ral, 'MTMR')`` creates (``dvrk/arm.py`` and ``dvrk/mtm.py``), seen from the
#: MTM, as :data:`PSM_TOPICS`: the arm's (those of the PSM without the jaw and ``emulate_tool_present``), the gripper,
#: the orientation lock and the impedance gains.
MTM_TOPICS: tuple[tuple[str, str, str], ...] = (
    *(t for t in PSM_TOPICS if not t[0].startswith("jaw/") and t[0] != "emulate_tool_present"),
    ("gripper/measured_js", "sensor_msgs/JointState", "pub"),
    ("lock_orientation", "geometry_msgs/Quaternion", "sub"),
    ("unlock_orientation", "std_msgs/Empty", "sub"),
    ("servo_ci", "crtk_msgs/CartesianImpedance", "sub"),
)
#: What every dVRK arm also publishes (sawIntuitiveResearchKit wiki "API 2.x", Arms/All): its messages, the last
#: trajectory's outcome and its own state names.
ARM_EXTRA_TOPICS: tuple[tuple[str, str, str], ...] = (
    ("error", "std_msgs/String", "pub"),
    ("warning", "std_msgs/String", "pub"),
    ("status", "std_msgs/String", "pub"),
    ("goal_reached", "std_msgs/Bool", "pub"),
    ("current_state", "std_msgs/String", "pub"),
    ("desired_state", "std_msgs/String", "pub"),
)
#: The console's teleoperation topics (dVRK "API 2.x", Console/Tele-operation; dvrk_python ``dvrk/console.py``).
CONSOLE_TOPICS: tuple[tuple[str, str, str], ...] = (
    ("teleop/enable", "std_msgs/Bool", "sub"),
    ("teleop/enabled", "std_msgs/Bool", "pub"),
    ("teleop/set_scale", "std_msgs/Float64", "sub"),
    ("teleop/scale", "std_msgs/Float64", "pub"),
    ("operator_present", "sensor_msgs/Joy", "pub"),
    ("clutch", "sensor_msgs/Joy", "pub"),
    ("camera", "sensor_msgs/Joy", "pub"),
)
