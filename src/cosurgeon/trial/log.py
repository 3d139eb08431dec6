"""What one trial leaves behind: its per-tick log and its result.

:class:`TrialLog` holds the per-tick arrays; :class:`TrialResult` says how the trial ended, carries its events, its
failures, its log and the tick period ``dt`` the log was taken at. Every metric of a trial is computed from a result
by :mod:`cosurgeon.study.metrics`, the one place they are defined.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Literal, get_args

import numpy as np
from numpy.typing import NDArray

from cosurgeon.control.modes import Mode
from cosurgeon.sim.events import FAILURE_KINDS

__all__ = ["TRIAL_STATUSES", "TrialLog", "TrialResult", "TrialStatus", "failure_kinds", "placed", "success"]

#: How a trial ended (:attr:`TrialResult.status`): the one definition; :data:`TRIAL_STATUSES` lists it.
TrialStatus = Literal["success", "timeout", "aborted"]
TRIAL_STATUSES: tuple[TrialStatus, ...] = get_args(TrialStatus)


@dataclass
class TrialLog:
    """Per-tick arrays of one trial (T ticks). Lengths [m], angles [rad], times [s]."""

    time: list[float] = field(default_factory=list)
    dx_h: list[NDArray[np.float64]] = field(default_factory=list)  # human command after scaling and filter
    dx_a: list[NDArray[np.float64]] = field(default_factory=list)  # agent command
    dx: list[NDArray[np.float64]] = field(default_factory=list)  # executed command (after the safety bounds)
    k_alpha: list[float] = field(default_factory=list)
    D: list[float] = field(default_factory=list)
    authority: list[str] = field(default_factory=list)  # "agent", "shared", "human"
    law: list[str] = field(default_factory=list)  # "blend", "human", "agent"
    clutch: list[bool] = field(default_factory=list)
    pedal: list[bool] = field(default_factory=list)
    hand_path: list[float] = field(default_factory=list)  # master-side hand path while coupled [m]
    human_contribution: list[float] = field(default_factory=list)  # tool motion contributed by the human [m]
    tip: list[NDArray[np.float32]] = field(default_factory=list)
    obs: list[NDArray[np.float32]] = field(default_factory=list)  # observation before each tick's action
    action: list[NDArray[np.float32]] = field(default_factory=list)  # the executed command as an env action (5,)
    final_obs: NDArray[np.float32] | None = None
    rewards: list[float] = field(default_factory=list)

    def arrays(self) -> dict[str, NDArray[Any]]:
        """The log as numpy arrays (for Parquet or NPZ)."""
        return {
            "time": np.asarray(self.time),
            "dx_h": np.asarray(self.dx_h).reshape(-1, 3),
            "dx_a": np.asarray(self.dx_a).reshape(-1, 3),
            "dx": np.asarray(self.dx).reshape(-1, 3),
            "k_alpha": np.asarray(self.k_alpha),
            "D": np.asarray(self.D),
            "authority": np.asarray(self.authority),
            "law": np.asarray(self.law),
            "clutch": np.asarray(self.clutch, dtype=bool),
            "pedal": np.asarray(self.pedal, dtype=bool),
            "hand_path": np.asarray(self.hand_path),
            "human_contribution": np.asarray(self.human_contribution),
            "tip": np.asarray(self.tip).reshape(-1, 3),
        }


@dataclass
class TrialResult:
    """How one trial ended, what happened in it, and its per-tick log.

    ``status`` (:data:`TrialStatus`) is ``"success"`` (the block reached the goal peg, failures or not), ``"timeout"``
    (the time limit passed) or ``"aborted"`` (a dropout, the robot, or the user stopped it; ``events`` says why).
    There is no ``"failed"``: a failure (a drop, a collision) is an event of a trial, not the way it ended;
    :attr:`failures` lists those events' kinds. ``completion_time`` is the number of ticks run times ``dt`` [s];
    ``path_generations`` counts the agent's reference paths. The paper's metrics (human input, clutch time, success)
    are :mod:`cosurgeon.study.metrics`.
    """

    mode: Mode
    target: str
    obstacle: str
    seed: int | None
    status: TrialStatus
    dt: float
    events: list[dict[str, Any]]
    path_generations: int
    log: TrialLog

    @property
    def failures(self) -> list[str]:
        """The kinds of the trial's failure events (:data:`~cosurgeon.sim.events.FAILURE_KINDS`), in order, repeats
        kept: derived from :attr:`events`, where each failure is stored once."""
        return [str(e.get("kind")) for e in self.events if e.get("kind") in FAILURE_KINDS]

    @property
    def completion_time(self) -> float:
        """The trial's duration [s]: ticks run times ``dt`` (a completion time only when placed)."""
        return len(self.log.time) * self.dt

    @property
    def placed(self) -> bool:
        """The block reached the goal peg, failures or not. The paper's success (a transfer without failures) is
        :func:`success`."""
        return self.status == "success"


def failure_kinds(result: TrialResult) -> tuple[str, ...]:
    """The kinds of failure events in a trial, sorted and without repeats (a subset of :data:`FAILURE_KINDS`)."""
    return tuple(sorted(set(result.failures)))


def placed(result: TrialResult) -> bool:
    """The block ended on the goal peg (``status == "success"``), whatever happened on the way."""
    return result.status == "success"


def success(result: TrialResult) -> bool:
    """A successful peg transfer as the paper defines it: the block on the goal peg and no failure event.

    The paper (II-C): "successful peg transfers are defined as the relocation of the block from the starting peg to the
    goal peg without failures, which are events such as peg dropping or collisions with the environment". A trial that
    placed the block after a drop or a collision is not a success.
    """
    return placed(result) and not failure_kinds(result)
