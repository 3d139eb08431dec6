"""One sub-movement of the simulated surgeon's hand: :class:`Stroke`, planned by the servo or by the clutch."""

from __future__ import annotations

from dataclasses import dataclass

from cosurgeon.operators.surgeon.vectors import Vec

__all__ = ["Stroke"]


@dataclass
class Stroke:
    """A minimum-jerk sub-movement of the hand, voluntary or clutched (a re-centring move)."""

    t_start: float  # [s]
    duration: float  # [s]
    h_from: Vec  # (3,) planned hand position at the start [m]
    disp: Vec  # (3,) hand displacement [m]
    yaw_total: float  # [rad]
    clutched: bool
    t_release: float  # [s] end of the clutch hold (== t_start + duration when not clutched)
    s_prev: float = 0.0
    tip_from: Vec | None = None  # (3,) tool tip at the start [m], for the gain estimate
    tool_disp: Vec | None = None  # (3,) tool displacement the stroke was planned to make [m]
