"""Task-frame features of a ``cosurgeon/PegTransfer-v0`` observation, for the continuous learners.

The raw observation holds world positions. A policy that imitates ten demonstrations from one start sees those
positions only along the demonstrations' path, so it cannot tell what to do from a start elsewhere. The task-frame
features are the quantities the task is defined by, so that they look the same wherever the tool starts:

==============  =====  ==========================================================================================
slice           size   meaning
==============  =====  ==========================================================================================
``0:3``         3      grasp tab minus tool tip, divided by 0.05 m (coarse)
``3:6``         3      ``tanh`` of the same vector divided by 4 mm (fine: millimetre precision near the tab)
``6:9``         3      goal-peg top minus block centre, divided by 0.05 m
``9:12``        3      ``tanh`` of the same vector divided by 4 mm
``12``          1      yaw error of the jaws against the tab, modulo pi, divided by pi/2 (in [-1, 1))
``13``          1      jaw opening angle [rad]
``14``          1      grasped flag (0 or 1)
``15``          1      tool-tip height above 3 cm, divided by 3 cm
``16``          1      block-centre height above 3 cm, divided by 3 cm
==============  =====  ==========================================================================================

Version 2 observations (25,, with the obstacle; ``PegTransferEnv(obs_version=2)``) map through
:func:`obstacle_task_features` to these 17 followed by 8 obstacle features (``TASK_OBSTACLE_FEATURE_DIM = 25``):

==============  =====  ==========================================================================================
``17:20``       3      obstacle base centre minus tool tip, divided by 0.05 m; z is the obstacle's top minus the tip
``20:22``       2      obstacle centre minus goal peg (x, y), divided by 0.05 m
``22:24``       2      ``cos 2 psi``, ``sin 2 psi`` of the obstacle yaw ``psi`` (the box is symmetric under a half turn)
``24``          1      physical-obstacle flag (0 or 1); without a physical obstacle the eight are zeros
==============  =====  ==========================================================================================

The jaws are symmetric, so a yaw error of ``e`` and ``e + pi`` grasp alike; the error is wrapped to
``[-pi/2, pi/2)``. The map is a pure function of one observation and is the same for every learner that uses it
(GAIL, Random GAIL and tGAIL, their discriminators included), so their comparison is unaffected.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from cosurgeon.envs.observation import OBS_LAYOUT

__all__ = ["TASK_FEATURE_DIM", "TASK_OBSTACLE_FEATURE_DIM", "block_yaw", "obstacle_task_features", "task_features"]

TASK_FEATURE_DIM = 17
TASK_OBSTACLE_FEATURE_DIM = 25
_OBSTACLE_TOP = 0.05  # [m], SceneLayout's obstacle height (base 0.03 + soft top 0.02)

_COARSE = 0.05  # [m]
_FINE = 0.004  # [m]
_HEIGHT0 = 0.03  # [m]


def block_yaw(quat: NDArray[np.floating]) -> NDArray[np.float64]:
    """Yaw [rad] of (..., 4) quaternions ``(w, x, y, z)`` about the world z axis."""
    q = np.asarray(quat, dtype=np.float64)
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    return np.asarray(np.arctan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z)))


def task_features(obs: NDArray[np.floating]) -> NDArray[np.float32]:
    """Task-frame features (see the module table) of one (19,) observation or a batch (N, 19).

    Returns:
        (17,) or (N, 17) float32.
    """
    o = np.asarray(obs, dtype=np.float64)
    if o.shape == (19,):
        return _task_features_one(o)
    if o.shape == (25,):  # a version 2 observation: its first 19 values are version 1's
        return _task_features_one(o[:19])
    single = o.ndim == 1
    o = np.atleast_2d(o)
    if o.shape[1] not in (19, 25):
        raise ValueError(f"task_features expects observations of size 19 (or 25), got {o.shape[1]}")
    rel_tab = o[:, OBS_LAYOUT["block_rel"]]
    block = o[:, OBS_LAYOUT["block_pos"]]
    rel_goal = o[:, OBS_LAYOUT["goal_pos"]] - block
    tip_z = o[:, OBS_LAYOUT["tip_pos"]][:, 2:3]
    yaw_err = block_yaw(o[:, OBS_LAYOUT["block_quat"]]) - o[:, OBS_LAYOUT["tip_yaw"]][:, 0]
    yaw_err = (yaw_err + math.pi / 2) % math.pi - math.pi / 2
    f = np.concatenate(
        [
            rel_tab / _COARSE,
            np.tanh(rel_tab / _FINE),
            rel_goal / _COARSE,
            np.tanh(rel_goal / _FINE),
            yaw_err[:, None] / (math.pi / 2),
            o[:, OBS_LAYOUT["jaw"]],
            o[:, OBS_LAYOUT["grasped"]],
            (tip_z - _HEIGHT0) / _HEIGHT0,
            (block[:, 2:3] - _HEIGHT0) / _HEIGHT0,
        ],
        axis=1,
    ).astype(np.float32)
    return f[0] if single else f


_TIP_Z = OBS_LAYOUT["tip_pos"].start + 2
_TIP_YAW = OBS_LAYOUT["tip_yaw"].start
_JAW = OBS_LAYOUT["jaw"].start
_BLOCK = OBS_LAYOUT["block_pos"].start
_QUAT = OBS_LAYOUT["block_quat"].start
_TAB = OBS_LAYOUT["block_rel"].start
_GOAL = OBS_LAYOUT["goal_pos"].start
_GRASPED = OBS_LAYOUT["grasped"].start


def _task_features_one(o: NDArray[np.float64]) -> NDArray[np.float32]:
    """:func:`task_features` of one (19,) float64 observation, on plain floats (once per control tick).

    The same operations in the same order as the batch path: the arithmetic is IEEE double either way, and the
    transcendental functions (``tanh``, ``arctan2``) are still numpy's, so the result is bit-identical.
    """
    v = o.tolist()
    tab = v[_TAB : _TAB + 3]
    bx, by, bz = v[_BLOCK : _BLOCK + 3]
    gx, gy, gz = v[_GOAL : _GOAL + 3]
    goal = [gx - bx, gy - by, gz - bz]
    w, x, y, z = v[_QUAT : _QUAT + 4]
    yaw_err = float(np.arctan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))) - v[_TIP_YAW]
    yaw_err = (yaw_err + math.pi / 2) % math.pi - math.pi / 2
    fine = np.tanh(np.array([c / _FINE for c in tab + goal])).tolist()
    return np.array(
        [
            *(c / _COARSE for c in tab),
            *fine[:3],
            *(c / _COARSE for c in goal),
            *fine[3:],
            yaw_err / (math.pi / 2),
            v[_JAW],
            v[_GRASPED],
            (v[_TIP_Z] - _HEIGHT0) / _HEIGHT0,
            (bz - _HEIGHT0) / _HEIGHT0,
        ],
        dtype=np.float32,
    )


def obstacle_task_features(obs: NDArray[np.floating]) -> NDArray[np.float32]:
    """Task-frame features with the obstacle (see the module's second table) of one (25,) version 2 observation or
    a batch (N, 25).

    Returns:
        (25,) or (N, 25) float32: :func:`task_features` followed by the 8 obstacle features.
    """
    o = np.asarray(obs, dtype=np.float64)
    single = o.ndim == 1
    o = np.atleast_2d(o)
    if o.shape[1] != 25:
        raise ValueError(
            f"an obstacle-aware agent needs version 2 observations (size 25, with the obstacle), got size {o.shape[1]}"
        )
    base = np.atleast_2d(task_features(o))
    phys = o[:, 23:24]
    centre = o[:, 19:22]
    tip = o[:, OBS_LAYOUT["tip_pos"]]
    rel_tip = np.concatenate([centre[:, :2] - tip[:, :2], centre[:, 2:3] + _OBSTACLE_TOP - tip[:, 2:3]], axis=1)
    rel_goal = centre[:, :2] - o[:, OBS_LAYOUT["goal_pos"]][:, :2]
    psi = o[:, 22:23]
    extra = np.concatenate(
        [rel_tip / _COARSE, rel_goal / _COARSE, np.cos(2 * psi), np.sin(2 * psi), np.ones_like(psi)], axis=1
    ) * (phys > 0.5)
    f = np.concatenate([base, extra], axis=1).astype(np.float32)
    return f[0] if single else f
