"""The simulated surgeon's jaws: when it closes and opens them, its grasp and placement attempts, and the back-off
after missed grasps.

It hesitates ``hesitation`` [s] (after a reaction time) before closing or opening the jaws on the block, and judges
a grasp or a release after the jaws have settled and it has looked (a second reaction time). After two grasps in a
row that did not lift the block clear, it backs off to above the tab before it descends again, instead of closing
the jaws again where it is (measured: a calibrated SEG-A trial repeated the same missed grasp every 4 s for 200 s
until it timed out).
"""

from __future__ import annotations

from dataclasses import dataclass

from cosurgeon.operators.surgeon.params import SurgeonParams
from cosurgeon.operators.surgeon.stats import SurgeonStats

__all__ = ["HOLDING", "Grasp", "GraspState"]

HOLDING: tuple[str, ...] = ("lift", "transfer", "align", "lower")
"""The phases in which the surgeon holds the block."""
_JAW_SETTLE = 0.3  # [s] jaw slew, 40 deg at 240 deg/s = 0.17 s, plus margin (docs/environment.md)
_JAW_SEEN_CLOSED = 0.35  # [rad] measured opening below which the jaws look closed (open is 40 deg = 0.70 rad)


@dataclass
class GraspState:
    """The grasp history of a trial."""

    missed_grasps: int = 0  # grasps in a row that did not lift the block (reset once it is lifted clear)


class Grasp:
    """Jaw decisions and grasp attempts (see the module docstring).

    Args:
        params: the participant.
    """

    state: GraspState
    stats: SurgeonStats

    def __init__(self, params: SurgeonParams) -> None:
        self.params = params

    def reset(self, stats: SurgeonStats) -> None:
        """Start a trial, counting into ``stats``."""
        self.state = GraspState()
        self.stats = stats

    def attempt_grasp(self) -> None:
        """The jaws are about to close on the block."""
        self.stats.grasp_attempts += 1

    def attempt_place(self) -> None:
        """The jaws are about to open over the goal peg."""
        self.stats.place_attempts += 1

    def missed(self) -> None:
        """A grasp did not lift the block clear (the jaws closed on nothing, or it slipped out while lifting)."""
        self.state.missed_grasps += 1

    def lifted(self) -> None:
        """The block is lifted clear of the peg."""
        self.state.missed_grasps = 0

    def retries_in_place(self) -> bool:
        """Whether, back in the approach, it may descend again from where it is (False after two missed grasps in
        a row: then it backs off to above the tab first)."""
        return self.state.missed_grasps < 2

    def jaws_judged(self, t: float, t_phase: float) -> bool:
        """Whether, ``t`` [s] into a grasp or release phase begun at ``t_phase`` [s], the jaws have closed (or
        opened), settled and been looked at."""
        p = self.params
        return t >= t_phase + 2.0 * p.reaction_time + p.hesitation + _JAW_SETTLE

    def jaw_closed(self, acting: bool, phase: str, t_phase: float, jaw_seen: float, t: float) -> bool:
        """The jaw command at ``t`` [s]: when ``acting``, by its phase (closing after a reaction time and its
        hesitation in the grasp, opening likewise in the release); hands off, as the jaws are seen (``jaw_seen``
        [rad])."""
        p = self.params
        if acting:
            if phase == "grasp":
                return t >= t_phase + p.reaction_time + p.hesitation
            if phase == "release":
                return t < t_phase + p.reaction_time + p.hesitation
            return phase in HOLDING
        return jaw_seen < _JAW_SEEN_CLOSED  # hands off: the gripper follows what the jaws do
