"""What the simulated surgeon did in a trial: :class:`SurgeonStats`, counted by the parts of the surgeon."""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["SurgeonStats"]


@dataclass
class SurgeonStats:
    """What the simulated surgeon did in the current trial."""

    strokes: int = 0
    """Voluntary sub-movements (clutched re-centring excluded)."""
    corrections: int = 0
    """Sub-movements at a waypoint already tried (the closed loop's corrections)."""
    clutch_presses: int = 0
    """Clutch presses (one per re-centring)."""
    interventions: int = 0
    """Starts of an intervention in SUP / SEG-S."""
    pedal_presses: int = 0
    """Take-over pedal presses."""
    grasp_attempts: int = 0
    """Jaw closures on the block."""
    place_attempts: int = 0
    """Releases over the goal peg."""
    relooks: int = 0
    """New perceptions after a miss."""
    voluntary_path: float = 0.0
    """Planned hand path of the voluntary sub-movements [m]."""
    unfollowed: int = 0
    """Intervention sub-movements that the tool did not follow (under half the planned way)."""
