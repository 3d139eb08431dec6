"""The EG MaxEnt IRL agent in the continuous environment: a q-table on the grid, executed by waypoint servoing.

:class:`MaxEntIRLPolicy` holds what training produced (the grid model, the q-table, the reward weights and the
:class:`KeyPoses` read off the demonstrations) and acts in ``cosurgeon/PegTransfer-v0``. Its checkpoint format is in
:mod:`cosurgeon.agents.maxent.checkpoint`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import ClassVar

import numpy as np
from numpy.typing import NDArray

from cosurgeon.agents.maxent.checkpoint import read_checkpoint, save_checkpoint
from cosurgeon.agents.maxent.config import MaxEntIRLConfig
from cosurgeon.agents.maxent.poses import KeyPoses
from cosurgeon.envs.grid import ACTIONS, CLOSE, MOVES, OPEN, PegTransferMDP
from cosurgeon.envs.observation import OBS_LAYOUT
from cosurgeon.errors import ConfigError
from cosurgeon.geometry import nearest_equivalent_angle, yaw_from_quaternion

__all__ = ["KeyPoses", "MaxEntIRLPolicy", "load_checkpoint"]


def _norm(v: NDArray[np.float64]) -> float:
    """``float(np.linalg.norm(v))`` of a float64 vector, bit for bit (numpy computes ``sqrt(v.dot(v))``)."""
    if v.dtype == np.float64 and v.ndim == 1:
        return math.sqrt(v.dot(v))
    return float(np.linalg.norm(v))


@dataclass(eq=False)
class MaxEntIRLPolicy:
    """A q-table executed in the continuous ``cosurgeon/PegTransfer-v0`` (the :class:`~cosurgeon.agents.Policy`
    protocol).

    Each decision discretises the observation (tool-tip cell, holding or not) and takes the q-table's greedy action
    (epsilon = 0). Execution:

    - A move or stay latches a waypoint, the centre of the target cell, and servos there with a proportional law at
      up to full speed (``max_step`` per step); the next decision comes when the tip is within ``waypoint_tol`` of it
      (or after ``stall_steps``, from the measured cell). The discrete state at a decision is the waypoint's cell, so
      a tip near a cell boundary does not flicker between states.
    - Sub-cell refinement: when the target cell is the grasp cell (not holding) or the place cell (holding), the
      waypoint is the precise pose instead of the cell centre: the live grasp tab plus the demonstrations' grasp
      offset, or the goal peg (offset by the live tip-to-block offset) at the demonstrations' release height. The tool
      keeps ``hover_height`` above that pose until it is within ``align_tol`` horizontally (and, for the grasp, within
      ``yaw_tol`` in yaw), so the hole comes down over the 1.5 mm peg with its ~2 mm clearance and the jaws come down
      astride the tab.
    - ``close`` in the grasp cell closes the jaws once at the precise pose (reopening to retry after 8 steps);
      ``open`` while holding opens them, at the precise pose in the place cell. Anywhere else they act as the model
      says: closing grasps nothing, opening drops the block.
    - While not holding, the yaw turns towards the block's yaw (or that plus or minus pi, whichever is nearer), so the
      jaws open across the thin side of the tab; while holding it is kept.

    It knows the scene only through the observation, the grid and the key poses learned from the demonstrations; the
    q-table is only as good as Q-learning's coverage of the cells (it generalises poorly, as in the paper).
    """

    #: It latches a waypoint and times the jaws between calls, so it is not stateless.
    stateless: ClassVar[bool] = False

    mdp: PegTransferMDP
    q_table: NDArray[np.float64]  # (S, A)
    theta: NDArray[np.float64]  # (K,)
    key_poses: KeyPoses
    config: MaxEntIRLConfig = field(default_factory=MaxEntIRLConfig)
    seed: int | None = None
    curve: list[dict[str, float]] = field(default_factory=list)
    train_time_s: float | None = None
    horizon: int | None = None
    n_demos: int | None = None

    def __post_init__(self) -> None:
        q = np.asarray(self.q_table, dtype=np.float64)
        if q.shape != (self.mdp.n_states, len(ACTIONS)):
            raise ConfigError(f"q-table must have shape ({self.mdp.n_states}, {len(ACTIONS)}), got {q.shape}")
        self.q_table = q
        self.reset()

    # ------------------------------------------------------------------ Policy
    def reset(self) -> None:
        """Forget the latched waypoint and the jaw timers."""
        self._action = -1  # none chosen yet
        self._cell = -1
        self._holding = False
        self._steps = 0
        self._closed_steps = 0

    def greedy_action(self, holding: bool, cell: int) -> int:
        """Index into :data:`ACTIONS` of the q-table's greedy action in a cell and stage."""
        return int(np.argmax(self.q_table[self.mdp.state(holding, cell)]))

    def _decide(self, holding: bool, cell: int) -> None:
        a = self.greedy_action(holding, cell)
        self._action, self._holding, self._steps, self._closed_steps = a, holding, 0, 0
        self._cell = self.mdp.grid.neighbour(cell, *MOVES[a]) if a < len(MOVES) else cell

    def _waypoint(self, o: NDArray[np.float64], holding: bool) -> tuple[NDArray[np.float64], bool]:
        """The continuous target of the latched cell [m] and whether it is a precise (grasp or release) pose."""
        cfg, kp, mdp = self.config, self.key_poses, self.mdp
        tip = o[OBS_LAYOUT["tip_pos"]]
        if not holding and self._cell == mdp.grasp_cell:
            pose = tip + o[OBS_LAYOUT["block_rel"]] + np.array(kp.grasp_offset)
        elif holding and self._cell == mdp.place_cell:
            goal = o[OBS_LAYOUT["goal_pos"]]
            xy = goal[:2] + (tip[:2] - o[OBS_LAYOUT["block_pos"]][:2])
            pose = np.array([xy[0], xy[1], goal[2] + kp.release_height])
        else:
            return mdp.grid.centre(self._cell), False
        if _norm(pose[:2] - tip[:2]) > cfg.align_tol:
            pose[2] += cfg.hover_height
        return pose, True

    def act(self, obs: NDArray[np.floating]) -> NDArray[np.float32]:
        """Action (5,) for an observation (19,) of ``cosurgeon/PegTransfer-v0``."""
        cfg, grid = self.config, self.mdp.grid
        o = np.asarray(obs, dtype=np.float64)
        tip, yaw = o[OBS_LAYOUT["tip_pos"]], float(o[OBS_LAYOUT["tip_yaw"]][0])
        holding = bool(o[OBS_LAYOUT["grasped"]][0] > 0.5)
        # The jaws open across the tab when the tip's x axis is along the block's, either way round (a half turn).
        yaw_goal = nearest_equivalent_angle(yaw, yaw_from_quaternion(o[OBS_LAYOUT["block_quat"]]))
        yaw_ok = abs(yaw_goal - yaw) < cfg.yaw_tol

        # A new episode, a grasp or a drop, or a waypoint not reached in time: decide from the measured cell.
        if self._action < 0 or holding != self._holding or self._steps >= cfg.stall_steps:
            self._decide(holding, grid.cell_of(tip))
        target, precise = self._waypoint(o, holding)
        if self._action < CLOSE:
            tol = cfg.precise_tol if precise else cfg.waypoint_tol
            if _norm(target - tip) < tol and (yaw_ok or holding or not precise):
                self._decide(holding, self._cell)
                target, precise = self._waypoint(o, holding)
        self._steps += 1

        at_pose = precise and _norm(target - tip) < cfg.precise_tol
        close = holding
        if self._action == CLOSE and not holding:
            if self._cell != self.mdp.grasp_cell or (at_pose and yaw_ok) or self._closed_steps > 0:
                self._closed_steps += 1
                close = True
            if self._closed_steps > 8:  # jaws shut on nothing: reopen and come back
                self._closed_steps, close = 0, False
        elif self._action == OPEN and holding:
            close = not (at_pose or self._cell != self.mdp.place_cell)
        a = np.zeros(5, dtype=np.float32)
        d = (target - tip) / cfg.max_step
        n = _norm(d)
        a[:3] = d / n if n > 1.0 else d
        a[3] = 0.0 if holding else min(max((yaw_goal - yaw) / cfg.max_yaw_step, -1.0), 1.0)  # = np.clip, NaN kept
        a[4] = -1.0 if close else 1.0
        return a

    # ------------------------------------------------------------- checkpoints
    def save(self, directory: str | Path) -> Path:
        """Write the checkpoint (:func:`~cosurgeon.agents.maxent.checkpoint.save_checkpoint`); returns the directory."""
        return save_checkpoint(self, directory)

    @classmethod
    def load(cls, directory: str | Path) -> MaxEntIRLPolicy:
        """Restore a policy written by :meth:`save` (:func:`~cosurgeon.agents.maxent.checkpoint.read_checkpoint`).

        Raises:
            ConfigError: ``checkpoint.json`` or ``policy.npz`` is missing, unreadable or inconsistent.
        """
        return read_checkpoint(directory, cls)


def load_checkpoint(directory: str | Path) -> MaxEntIRLPolicy:
    """Restore a policy written by :func:`~cosurgeon.agents.maxent.checkpoint.save_checkpoint` (as
    :meth:`MaxEntIRLPolicy.load`).

    Raises:
        ConfigError: ``checkpoint.json`` or ``policy.npz`` is missing, unreadable, of another format or inconsistent
            (one line that names the file and how to fix it).
    """
    return read_checkpoint(directory, MaxEntIRLPolicy)
