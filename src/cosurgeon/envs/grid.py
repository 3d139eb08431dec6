"""The peg-transfer task on a grid: a discretisation of ``cosurgeon/PegTransfer-v0`` into a finite MDP.

:class:`GridSpec` tiles the workspace box with cells; :class:`PegTransferMDP` is a tool-tip cell times a task stage
(not holding, holding, done, dropped) with the discrete :data:`ACTIONS` (one-cell moves, stay, close, open). It gives
the transition model and the features that the tabular learner (:mod:`cosurgeon.agents.maxent`) works on, and turns a
continuous demonstration into a state path the model allows (:meth:`PegTransferMDP.demo_states`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy import sparse

from cosurgeon.envs.observation import OBS_LAYOUT
from cosurgeon.errors import ConfigError

__all__ = [
    "ACTIONS",
    "CLOSE",
    "MOVES",
    "OPEN",
    "STAY",
    "GridSpec",
    "PegTransferMDP",
    "grasp_release_indices",
]

#: Discrete actions: one-cell moves along the world axes, stay, close and open the jaws.
ACTIONS: tuple[str, ...] = ("+x", "-x", "+y", "-y", "+z", "-z", "stay", "close", "open")
#: The one-cell moves of the first six actions, as ``(axis, sign)``.
MOVES: tuple[tuple[int, int], ...] = ((0, 1), (0, -1), (1, 1), (1, -1), (2, 1), (2, -1))
#: Indices into :data:`ACTIONS` of stay, close and open.
STAY, CLOSE, OPEN = 6, 7, 8


@dataclass(frozen=True)
class GridSpec:
    """A regular grid of ``shape`` cells tiling the box ``low .. high`` [m]; cell ``(i, j, k)`` has index
    ``(i * ny + j) * nz + k``."""

    low: tuple[float, float, float]
    high: tuple[float, float, float]
    shape: tuple[int, int, int]

    def __post_init__(self) -> None:
        if any(h <= lo for lo, h in zip(self.low, self.high, strict=True)) or any(n < 1 for n in self.shape):
            raise ConfigError("a grid needs high > low on every axis and at least one cell per axis")

    @classmethod
    def from_cell_size(
        cls, low: Sequence[float], high: Sequence[float], cell_size: float | Sequence[float]
    ) -> GridSpec:
        """The grid whose cells are as close to ``cell_size`` [m] (one number, or one per axis) as tiles the box."""
        lo, hi = np.asarray(low, dtype=np.float64), np.asarray(high, dtype=np.float64)
        size = np.broadcast_to(np.asarray(cell_size, dtype=np.float64), (3,))
        if lo.shape != (3,) or hi.shape != (3,) or np.any(size <= 0.0):
            raise ConfigError("a grid needs 3-D low and high corners and a positive cell size [m]")
        shape = np.maximum(1, np.round((hi - lo) / size)).astype(int)
        return cls(
            tuple(float(v) for v in lo),  # type: ignore[arg-type]
            tuple(float(v) for v in hi),  # type: ignore[arg-type]
            tuple(int(v) for v in shape),  # type: ignore[arg-type]
        )

    @property
    def n_cells(self) -> int:
        """Number of cells."""
        nx, ny, nz = self.shape
        return nx * ny * nz

    @property
    def cell_size(self) -> NDArray[np.float64]:
        """Edge lengths of a cell (3,) [m]."""
        return np.asarray((np.array(self.high) - np.array(self.low)) / np.array(self.shape), dtype=np.float64)

    def coords(self, cell: int) -> tuple[int, int, int]:
        """Integer coordinates ``(i, j, k)`` of a cell."""
        _, ny, nz = self.shape
        return cell // (ny * nz), (cell // nz) % ny, cell % nz

    def index(self, ijk: Sequence[int]) -> int:
        """Cell index of integer coordinates (clamped to the grid)."""
        i, j, k = (min(max(int(v), 0), n - 1) for v, n in zip(ijk, self.shape, strict=True))
        _, ny, nz = self.shape
        return (i * ny + j) * nz + k

    def _sizes(self) -> list[float]:
        # cell_size on plain floats (the same division): the per-call helpers below run every control tick
        return [(h - lo) / n for lo, h, n in zip(self.low, self.high, self.shape, strict=True)]

    def cell_of(self, pos: ArrayLike) -> int:
        """Index of the cell containing ``pos`` (3,) [m]; points outside the box go to the nearest cell."""
        p = np.asarray(pos, dtype=np.float64)
        if p.shape == (3,):
            xyz = p.tolist()
            if all(math.isfinite(v) for v in xyz):
                return self.index(
                    [math.floor((v - lo) / c) for v, lo, c in zip(xyz, self.low, self._sizes(), strict=True)]
                )
        ijk = np.floor((p - np.array(self.low)) / self.cell_size).astype(int)
        return self.index(ijk.tolist())

    def centre(self, cell: int) -> NDArray[np.float64]:
        """Centre of a cell (3,) [m]."""
        return np.array(
            [lo + (i + 0.5) * c for lo, i, c in zip(self.low, self.coords(cell), self._sizes(), strict=True)]
        )

    def neighbour(self, cell: int, axis: int, sign: int) -> int:
        """The adjacent cell along ``axis`` in direction ``sign`` (the same cell at the grid's boundary)."""
        ijk = list(self.coords(cell))
        ijk[axis] += sign
        return self.index(ijk)


@dataclass(frozen=True)
class PegTransferMDP:
    """The tabular peg-transfer model: a tool-tip cell times a task stage.

    States: ``cell`` (not holding), ``N + cell`` (holding), ``2N`` (done: released onto the goal peg) and ``2N + 1``
    (dropped: released elsewhere), with ``N`` cells; the last two are absorbing. Actions are :data:`ACTIONS`. Moves go
    one cell along an axis (or stay at the grid's boundary); ``close`` in the grasp cell without the block grasps it
    (same cell, holding), elsewhere it changes nothing; ``open`` while holding releases the block: in the place cell
    that is ``done``, elsewhere ``dropped``. The dynamics are deterministic. The block starts on the start peg and the
    goal peg is fixed per target, as in the demonstrations, so the grasp and place cells are constants of the model.
    """

    grid: GridSpec
    grasp_cell: int
    place_cell: int

    @property
    def n_cells(self) -> int:
        """Number of grid cells ``N``."""
        return self.grid.n_cells

    @property
    def n_states(self) -> int:
        """Number of states ``2N + 2``."""
        return 2 * self.n_cells + 2

    @property
    def done(self) -> int:
        """The absorbing success state."""
        return 2 * self.n_cells

    @property
    def dropped(self) -> int:
        """The absorbing state after releasing the block off the goal."""
        return 2 * self.n_cells + 1

    def state(self, holding: bool, cell: int) -> int:
        """State index of a cell and stage."""
        return cell + (self.n_cells if holding else 0)

    def split(self, state: int) -> tuple[bool, int]:
        """``(holding, cell)`` of a grid state."""
        if not 0 <= state < 2 * self.n_cells:
            raise ValueError(f"state {state} is not a grid state")
        return state >= self.n_cells, state % self.n_cells

    def next_states(self) -> NDArray[np.int64]:
        """The deterministic successor of every state and action (S, A)."""
        N, A = self.n_cells, len(ACTIONS)
        nxt = np.empty((self.n_states, A), dtype=np.int64)
        for cell in range(N):
            moves = [self.grid.neighbour(cell, axis, sign) for axis, sign in MOVES]
            for holding in (False, True):
                s = self.state(holding, cell)
                nxt[s, : len(MOVES)] = [self.state(holding, c) for c in moves]
                nxt[s, STAY] = s
                nxt[s, CLOSE] = self.state(True, cell) if (not holding and cell == self.grasp_cell) else s
                if holding:
                    nxt[s, OPEN] = self.done if cell == self.place_cell else self.dropped
                else:
                    nxt[s, OPEN] = s
        nxt[self.done] = self.done
        nxt[self.dropped] = self.dropped
        return nxt

    def transitions(self) -> sparse.csr_array:
        """The transition model as a sparse ``(S * A, S)`` matrix: row ``s * A + a`` is ``P[s, a, :]`` (the layout of
        :mod:`cosurgeon.agents.maxent.mdp`)."""
        nxt = self.next_states().ravel()
        n = nxt.size
        return sparse.csr_array((np.ones(n), (np.arange(n), nxt)), shape=(n, self.n_states))

    def features(self) -> sparse.csr_array:
        """Reward features ``(S, K = S)``: one-hot indicators of the state (cell x stage, done, dropped).

        Why one-hot. It is the tabular reward, one weight per state, that matches a q-table agent. It can express
        whatever the demonstrations do (the transit height, the order of the moves, where they descend) without a
        hand-made feature, such as the distance to the tab or the goal, that would hand the learner the answer. It is
        learnable from ten demonstrations that all start and end at the same places because MaxEnt IRL only has to
        rank the states on their path (and the done state they wait in until the horizon) above the states the soft
        policy would otherwise visit: the gradient ``f_demo - E_pi[f]`` raises the first and lowers the second. States
        that neither visits keep reward 0, so away from the demonstrations it is Q-learning's exploration on this
        reward that decides what the q-table does there.
        """
        return sparse.identity(self.n_states, format="csr")

    def walk(self, holding: bool, start: int, end: int) -> list[int]:
        """States of a one-axis-at-a-time path from cell ``start`` to cell ``end`` (excluding ``start``).

        Rising moves come first and falling moves last, the way a surgeon clears the pegs before moving across.
        """
        a, b = self.grid.coords(start), self.grid.coords(end)
        cur = list(a)
        out: list[int] = []

        def go(axis: int) -> None:
            while cur[axis] != b[axis]:
                cur[axis] += 1 if b[axis] > cur[axis] else -1
                out.append(self.state(holding, self.grid.index(cur)))

        if b[2] > a[2]:
            go(2)
        go(0)
        go(1)
        go(2)
        return out

    def demo_states(self, observations: NDArray[np.floating]) -> list[int]:
        """A successful demonstration's observations (T + 1, 19) as a state path that the model allows.

        The tip's cell is tracked step by step (jumps across several cells are split with :meth:`walk`); the grasp is
        taken from the grasp cell and the release from the place cell, walking there first if the demonstration's tip
        was in a neighbouring cell (a pose near a cell boundary).
        """
        obs = np.asarray(observations, dtype=np.float64)
        g = obs[:, OBS_LAYOUT["grasped"].start] > 0.5
        i_grasp, i_release = grasp_release_indices(g)
        tips = obs[:, OBS_LAYOUT["tip_pos"]]
        cur = self.grid.cell_of(tips[0])
        states = [self.state(False, cur)]
        for t in range(1, i_grasp):
            c = self.grid.cell_of(tips[t])
            states += self.walk(False, cur, c)
            cur = c
        states += self.walk(False, cur, self.grasp_cell)
        cur = self.grasp_cell
        states.append(self.state(True, cur))
        for t in range(i_grasp + 1, i_release + 1):
            c = self.grid.cell_of(tips[t])
            states += self.walk(True, cur, c)
            cur = c
        states += self.walk(True, cur, self.place_cell)
        states.append(self.done)
        return states


def grasp_release_indices(grasped: NDArray[np.bool_]) -> tuple[int, int]:
    """Indices of the first held observation and of the last held one before the release.

    Raises:
        ConfigError: the episode starts holding the block, or does not grasp and release it exactly once.
    """
    flips = np.flatnonzero(np.diff(grasped.astype(np.int8)))
    if grasped[0] or len(flips) != 2:
        raise ConfigError(
            "each demonstration must start without the block and grasp and release it exactly once; "
            "record clean, successful demonstrations"
        )
    return int(flips[0] + 1), int(flips[1])
