"""The 19-D observation of ``cosurgeon/PegTransfer-v0``, as data: its layout and a pure builder.

The environment, the in-process robot and the CRTK robot (which assembles it from what a dVRK publishes plus a
declared scene) all use this one definition, and none of it needs MuJoCo.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from cosurgeon.task import TaskView

__all__ = [
    "OBSTACLE_DIM",
    "OBS_DIM",
    "OBS_DIMS",
    "OBS_HIGH",
    "OBS_LAYOUT",
    "OBS_LAYOUT_V2",
    "OBS_LOW",
    "build_observation",
    "extend_observation",
    "obs_bounds",
    "obstacle_descriptor",
    "task_view",
]

#: Slices of the observation vector. Positions are world (task-frame) coordinates [m], angles [rad].
OBS_LAYOUT: dict[str, slice] = {
    "tip_pos": slice(0, 3),  # measured tool-tip position
    "tip_yaw": slice(3, 4),  # tool-tip yaw, angle of the tip x axis in the xy plane, in [-pi, pi]
    "jaw": slice(4, 5),  # measured jaw opening angle
    "block_pos": slice(5, 8),  # block centre
    "block_quat": slice(8, 12),  # block orientation (w, x, y, z)
    "block_rel": slice(12, 15),  # block grasp tab minus tool tip
    "goal_pos": slice(15, 18),  # top centre of the goal peg
    "grasped": slice(18, 19),  # 1.0 while the block is held, else 0.0
}
OBS_DIM = 19

OBS_LOW = np.full(OBS_DIM, -1.0, dtype=np.float32)
OBS_HIGH = np.full(OBS_DIM, 1.0, dtype=np.float32)
OBS_LOW[3], OBS_HIGH[3] = -math.pi, math.pi
OBS_LOW[4], OBS_HIGH[4] = 0.0, 1.5
OBS_LOW[18], OBS_HIGH[18] = 0.0, 1.0


#: Observation version 2 (``PegTransferEnv(obs_version=2)``): version 1's 19 values, then the obstacle. An agent
#: trained on it knows where the obstacle stands; version 1 agents read the first 19 values and ignore the rest.
OBS_LAYOUT_V2: dict[str, slice] = {
    **OBS_LAYOUT,
    "obstacle_pos": slice(19, 22),  # centre of the obstacle's base on the board [m] (zeros without an obstacle)
    "obstacle_yaw": slice(22, 23),  # obstacle yaw [rad], wrapped to [-pi/2, pi/2) (the box is symmetric)
    "obstacle_kind": slice(23, 25),  # (physical, visual) flags: (1, 0), (0, 1), or (0, 0) for none
}
OBSTACLE_DIM = 6
#: Size of each observation version.
OBS_DIMS: dict[int, int] = {1: OBS_DIM, 2: OBS_DIM + OBSTACLE_DIM}


def obs_bounds(version: int) -> tuple[NDArray[np.float32], NDArray[np.float32]]:
    """(low, high) of the observation space of ``version`` (1 or 2)."""
    if version == 1:
        return OBS_LOW.copy(), OBS_HIGH.copy()
    low = np.concatenate([OBS_LOW, np.full(OBSTACLE_DIM, -1.0, dtype=np.float32)])
    high = np.concatenate([OBS_HIGH, np.full(OBSTACLE_DIM, 1.0, dtype=np.float32)])
    low[22], high[22] = -math.pi / 2, math.pi / 2
    low[23:25], high[23:25] = 0.0, 1.0
    return low, high


def obstacle_descriptor(kind: str, pose: tuple[ArrayLike, float] | None) -> NDArray[np.float32]:
    """The obstacle part (6,) of a version 2 observation.

    Args:
        kind: ``"none"``, ``"visual"`` or ``"physical"``.
        pose: (base centre (3,) [m], yaw [rad]) of the obstacle, or None (then the part is zeros but for the flags).
    """
    out = np.zeros(OBSTACLE_DIM, dtype=np.float32)
    if kind != "none" and pose is not None:
        centre, yaw = pose
        out[0:3] = np.asarray(centre, dtype=np.float64)
        out[3] = (float(yaw) + math.pi / 2) % math.pi - math.pi / 2
    out[4] = 1.0 if kind == "physical" else 0.0
    out[5] = 1.0 if kind == "visual" else 0.0
    return out


def extend_observation(obs: NDArray[np.floating], descriptor: NDArray[np.floating]) -> NDArray[np.float32]:
    """A version 2 observation (25,) from a version 1 observation (19,) and an :func:`obstacle_descriptor`."""
    return np.concatenate([np.asarray(obs, dtype=np.float32)[:OBS_DIM], np.asarray(descriptor, dtype=np.float32)])


def build_observation(
    tip_pos: ArrayLike,
    tip_yaw: float,
    jaw: float,
    block_pos: ArrayLike,
    block_quat: ArrayLike,
    grasp_point: ArrayLike,
    goal_pos: ArrayLike,
    grasped: bool,
) -> NDArray[np.float32]:
    """The observation (19,) from its parts, clipped to the observation space.

    Args:
        tip_pos: tool-tip position (3,) [m]. tip_yaw: tool yaw [rad]. jaw: jaw opening [rad].
        block_pos: block centre (3,) [m]. block_quat: block orientation (w, x, y, z).
        grasp_point: centre of the block's grasp tab (3,) [m]. goal_pos: top centre of the goal peg (3,) [m].
        grasped: whether the tool holds the block.
    """
    obs = np.empty(OBS_DIM, dtype=np.float32)
    tip = np.asarray(tip_pos, dtype=np.float64)
    obs[0:3] = tip
    obs[3] = tip_yaw
    obs[4] = jaw
    obs[5:8] = np.asarray(block_pos, dtype=np.float64)
    obs[8:12] = np.asarray(block_quat, dtype=np.float64)
    obs[12:15] = np.asarray(grasp_point, dtype=np.float64) - tip
    obs[15:18] = np.asarray(goal_pos, dtype=np.float64)
    obs[18] = 1.0 if grasped else 0.0
    return np.clip(obs, OBS_LOW, OBS_HIGH, out=obs)


def task_view(obs: NDArray[np.floating], tip: ArrayLike | None = None, time: float = 0.0) -> TaskView:
    """The :class:`~cosurgeon.task.view.TaskView` of an observation (19,) or longer.

    Args:
        obs: the observation.
        tip: the measured tool-tip position (3,) [m] (a robot's ``measured_cp``); None: the observation's. It is kept
            at the observation's float32 precision, so the controller, the agent and D see one tip.
        time: the tick's start on the trial's clock [s].
    """
    ox, oy, oz = float(obs[0]), float(obs[1]), float(obs[2])
    t32 = (ox, oy, oz) if tip is None else tuple(float(v) for v in np.asarray(tip, dtype=np.float32)[:3])
    grasp = (ox + float(obs[12]), oy + float(obs[13]), oz + float(obs[14]))  # block_rel is tab minus the observed tip
    return TaskView(
        tip=(t32[0], t32[1], t32[2]),
        yaw=float(obs[3]),
        grasp_point=grasp,
        goal=(float(obs[15]), float(obs[16]), float(obs[17])),
        grasped=float(obs[18]) > 0.5,
        time=time,
    )
