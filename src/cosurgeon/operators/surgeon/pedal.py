"""The simulated surgeon's feet: the clutch (re-centring the hand in its workspace) and the take-over pedal, with the
closed loop on the tool that leads to it.

**Clutch.** When a sub-movement cut at the hand workspace's boundary would be too short, the surgeon presses the
clutch, moves the hand back through home to ``recentre_fraction`` of the radius behind it (along the coming
movement), holding the clutch ``clutch_dwell`` [s] before and after.

**Take-over.** After each voluntary sub-movement in SUP or SEG-S the surgeon compares how far the tool followed with
the plan and moves its estimate of the tool-per-hand gain towards what it saw (rate ``gain_adaptation``). After
``pedal_after`` unfollowed sub-movements in a row a willing surgeon presses the pedal; an unwilling one does once it
has been stuck ``reluctant_pedal_s`` [s]. In SEG-A it presses when the agent heads into the obstacle for a reaction
time or breaks a supervision rule for ``sup_patience`` [s]. The pedal is held ``pedal_hold`` [s]; from then on the
surgeon does the rest of the trial itself (see :mod:`cosurgeon.operators.surgeon`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from cosurgeon.operators.motor import fitts_movement_time
from cosurgeon.operators.surgeon.params import SurgeonParams
from cosurgeon.operators.surgeon.stats import SurgeonStats
from cosurgeon.operators.surgeon.stroke import Stroke
from cosurgeon.operators.surgeon.vectors import Vec, norm, unit

__all__ = ["Clutch", "Pedal", "PedalState"]

_RECENTRE_WIDTH = 0.04  # [m] "target width" of a re-centring move of the hand: it only has to land roughly


class Clutch:
    """Clutched re-centring moves of the hand.

    Args:
        params: the participant.
    """

    stats: SurgeonStats

    def __init__(self, params: SurgeonParams) -> None:
        self.params = params

    def reset(self, stats: SurgeonStats) -> None:
        """Start a trial, counting into ``stats``."""
        self.stats = stats

    def recentre(self, h: Vec, hand_d: Vec, plan: Vec, t: float) -> Stroke:
        """The clutched stroke at ``t`` [s] that takes the hand from ``h`` (3,) [m] (planned: ``plan``) to behind
        home, along the coming movement ``hand_d`` (3,) [m]."""
        p = self.params
        home_target = -p.recentre_fraction * p.workspace_radius * unit(hand_d)
        disp = home_target - h
        d = norm(disp)
        duration = max(fitts_movement_time(d, _RECENTRE_WIDTH, p.fitts_a, p.fitts_b), 1.875 * d / p.max_hand_speed, 0.1)
        start = t + p.clutch_dwell
        stroke = Stroke(start, duration, plan.copy(), disp, 0.0, True, start + duration + p.clutch_dwell)
        self.stats.clutch_presses += 1
        return stroke


@dataclass
class PedalState:
    """The take-over of a trial: the surgeon's willingness, the pedal, and how well the tool follows it."""

    pedal_willing: bool
    took_over: bool = False
    pedal_until: float = -math.inf  # [s]
    gain: float = 1.0  # the surgeon's estimate of tool motion per (scaled) hand motion [-]
    unfollowed: int = 0  # intervention strokes in a row the tool did not follow
    unfollowed_since: float | None = None  # when that streak began [s]


class Pedal:
    """The take-over pedal (see the module docstring).

    Args:
        params: the participant.
        pedal_modes: the modes in which the surgeon uses the pedal.
    """

    state: PedalState
    stats: SurgeonStats

    def __init__(self, params: SurgeonParams, pedal_modes: tuple[str, ...]) -> None:
        self.params = params
        self.pedal_modes = pedal_modes

    def reset(self, willing: bool, stats: SurgeonStats) -> None:
        """Start a trial, willing this trial to press the pedal or not, counting into ``stats``."""
        self.state = PedalState(pedal_willing=willing)
        self.stats = stats

    def press(self, t: float) -> None:
        """Press the pedal at ``t`` [s]: the surgeon takes over for the rest of the trial."""
        st = self.state
        st.took_over = True
        st.pedal_until = t + self.params.pedal_hold
        st.gain = 1.0
        self.stats.pedal_presses += 1

    def pressed(self, t: float) -> bool:
        """Whether the pedal is down at ``t`` [s]."""
        return t < self.state.pedal_until

    def gain_for(self, mode: str) -> float:
        """The tool-per-hand gain [-] the surgeon plans with in ``mode``: its estimate under a blended law (SUP,
        SEG-S) until it takes over, else 1."""
        st = self.state
        return st.gain if (mode in ("sup", "seg-s") and not st.took_over) else 1.0

    def observe(self, stroke: Stroke, tip: Vec, mode: str, t: float) -> None:
        """After a voluntary sub-movement, ending at ``t`` [s] with the tool at ``tip`` (3,) [m]: how far did the
        tool follow? Update the gain estimate; escalate to the pedal."""
        st, p = self.state, self.params
        if stroke.tip_from is None or stroke.tool_disp is None or mode not in ("sup", "seg-s") or st.took_over:
            return
        planned = norm(stroke.tool_disp)
        if planned < 1e-4:
            return
        ratio = float((tip - stroke.tip_from) @ stroke.tool_disp) / (planned * planned)
        if p.gain_adaptation > 0:
            seen = min(3.0, max(0.2, ratio))
            st.gain = (1.0 - p.gain_adaptation) * st.gain + p.gain_adaptation * seen
        if ratio < 0.5:
            st.unfollowed += 1
            self.stats.unfollowed += 1
            if st.unfollowed_since is None:
                st.unfollowed_since = stroke.t_start
        else:
            st.unfollowed, st.unfollowed_since = 0, None
        if mode not in self.pedal_modes or st.unfollowed == 0:
            return
        stuck = t - (st.unfollowed_since if st.unfollowed_since is not None else t)
        if (st.pedal_willing and st.unfollowed >= p.pedal_after) or stuck >= p.reluctant_pedal_s:
            self.press(t)

    def presses_in_seg_a(self, danger_since: float | None, astray_since: float | None, t: float) -> bool:
        """Whether, hands off in SEG-A at ``t`` [s], the surgeon presses the pedal: the agent has headed into the
        obstacle since ``danger_since`` [s], or broken a supervision rule since ``astray_since`` [s] (None: not)."""
        st, p = self.state, self.params
        since = min(x for x in (danger_since, astray_since, math.inf) if x is not None)
        willing_now = st.pedal_willing and (
            (danger_since is not None and t - danger_since >= p.reaction_time - 1e-9)
            or (astray_since is not None and t - astray_since >= p.sup_patience - 1e-9)
        )
        return "seg-a" in self.pedal_modes and (willing_now or t - since >= p.reluctant_pedal_s - 1e-9)
