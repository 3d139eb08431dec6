"""The simulated surgeon's hand: sub-movements towards what it aims for, and the motion it reports each tick.

Each decision plans one sub-movement of the hand: the tool error divided by the motion scale and the gain the
surgeon plans with. It follows a minimum-jerk profile (Flash & Hogan 1985) whose duration is Fitts' law,
``a + b log2(2 D / W)`` with D the tool distance and W twice the tolerance of the waypoint, and no shorter than the
peak hand speed ``max_hand_speed`` [m/s] (or the wrist's ``max_wrist_rate`` [rad/s]) allows. The next decision comes
one reaction time after a sub-movement ends. A sub-movement that would leave the hand workspace (radius
``workspace_radius`` [m] around home) is cut short at 90 % of the way to the boundary, or replaced by a clutched
re-centring move (:class:`~cosurgeon.operators.surgeon.pedal.Clutch`) when little of it would be left.

On top of the plan: physiological tremor (three sinusoids per axis in 8-12 Hz) and signal-dependent noise, a velocity
noise with SD ``noise_cv`` times the planned hand speed coloured by an Ornstein-Uhlenbeck process (``noise_tau``
[s]); both from :mod:`cosurgeon.operators.motor`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np

from cosurgeon.operators.motor import (
    TremorComponents,
    fitts_movement_time,
    minimum_jerk,
    ou_step,
    tremor_displacement,
)
from cosurgeon.operators.surgeon.params import SurgeonParams
from cosurgeon.operators.surgeon.pedal import Clutch
from cosurgeon.operators.surgeon.perception import Scene
from cosurgeon.operators.surgeon.planning import Aim
from cosurgeon.operators.surgeon.stats import SurgeonStats
from cosurgeon.operators.surgeon.stroke import Stroke
from cosurgeon.operators.surgeon.vectors import Vec, fraction_inside, norm

__all__ = ["HandMotion", "Servo", "ServoState"]


@dataclass
class ServoState:
    """The hand of a trial: its noise sources, the sub-movement under way and where the hand is."""

    rng: np.random.Generator  # motor noise
    tremor: TremorComponents
    t0: float | None = None  # [s] the trial's first tick (the tremor's time origin)
    stroke: Stroke | None = None
    next_decision: float = 0.0  # [s]
    plan: Vec = field(default_factory=lambda: np.zeros(3))  # planned hand position (home = 0) [m]
    noise_pos: Vec = field(default_factory=lambda: np.zeros(3))  # integrated motor noise [m]
    ou: Vec = field(default_factory=lambda: np.zeros(3))
    hand_prev: Vec = field(default_factory=lambda: np.zeros(3))  # the hand at the last tick [m]


class HandMotion(NamedTuple):
    """What the hand did in one tick.

    Attributes:
        dpos: hand displacement since the last tick (3,) [m].
        dyaw: wrist yaw increment [rad].
        clutch: the clutch is held.
        finished: the sub-movement that ended this tick, if one did.
    """

    dpos: Vec
    dyaw: float
    clutch: bool
    finished: Stroke | None


class Servo:
    """Hand motion (see the module docstring).

    Args:
        params: the participant.
        clutch: the clutch, for re-centring moves.
    """

    state: ServoState
    stats: SurgeonStats

    def __init__(self, params: SurgeonParams, clutch: Clutch) -> None:
        self.params = params
        self.clutch = clutch

    def reset(self, rng: np.random.Generator, tremor: TremorComponents, stats: SurgeonStats) -> None:
        """Start a trial with the motor noise of ``rng`` and the tremor ``tremor``, counting into ``stats``."""
        self.state = ServoState(rng=rng, tremor=tremor)
        self.stats = stats

    def start(self, t: float) -> None:
        """The trial's first tick at ``t`` [s]: the first decision comes one reaction time later."""
        st = self.state
        st.t0 = t
        st.next_decision = t + self.params.reaction_time
        st.hand_prev = tremor_displacement(0.0, st.tremor)

    def ready(self, t: float, wait_until: float) -> bool:
        """Whether at ``t`` [s] the hand is free for a new decision (none before ``wait_until`` [s])."""
        st = self.state
        return st.stroke is None and t >= max(st.next_decision, wait_until) - 1e-9

    def engage(self, t: float, immediate: bool) -> None:
        """The surgeon takes the tool at ``t`` [s]: decide now (``immediate``) or after a reaction time."""
        st = self.state
        if st.stroke is None:
            st.next_decision = max(st.next_decision, t if immediate else t + self.params.reaction_time)

    def _look_again(self, t: float) -> None:
        self.state.next_decision = t + self.params.reaction_time

    def decide(self, aim: Aim | None, s: Scene, t: float, scale: float, gain: float) -> bool:
        """Plan the next sub-movement (or a clutch cycle) towards ``aim``, at motion scale ``scale`` [-] and gain
        ``gain`` [-]. True when it is a whole sub-movement to the aim's waypoint (an attempt at it)."""
        st, p = self.state, self.params
        if aim is None:
            self._look_again(t)  # nothing to move: look again later
            return False
        err = aim.waypoint - s.tip
        dist = norm(err)
        if dist < 0.5 * aim.tolerance and aim.yaw == 0.0:
            self._look_again(t)
            return False
        hand_d = err / (scale * gain)
        h = st.plan + st.noise_pos
        frac = fraction_inside(h, hand_d, p.workspace_radius)
        hand_len = norm(hand_d)
        if frac < 1.0 and frac * hand_len < p.min_stroke_fraction * p.workspace_radius:
            st.stroke = self.clutch.recentre(h, hand_d, st.plan, t)
            return False
        whole = frac >= 1.0
        if not whole:
            frac *= 0.9  # stop short of the boundary: motor noise would carry the hand out
        disp = hand_d * frac
        d_hand = norm(disp)
        duration = max(
            fitts_movement_time(dist * frac, 2.0 * aim.tolerance, p.fitts_a, p.fitts_b),
            1.875 * d_hand / p.max_hand_speed,  # the peak speed of a minimum-jerk move is 1.875 D / T
            1.875 * abs(aim.yaw) / p.max_wrist_rate,
            0.1,
        )
        st.stroke = Stroke(
            t, duration, st.plan.copy(), disp, aim.yaw, False, t + duration, tip_from=s.tip.copy(), tool_disp=err * frac
        )
        self.stats.strokes += 1
        self.stats.voluntary_path += d_hand
        return whole

    def move(self, t: float, dt: float) -> HandMotion:
        """Advance the hand to ``t`` [s] over the tick ``dt`` [s]: the sub-movement, the noise, the tremor."""
        hs, p = self.state, self.params
        st = hs.stroke
        speed = 0.0
        dyaw = 0.0
        clutch = False
        finished = None
        if st is not None:
            if t >= st.t_start:
                sv, dsv, _ = minimum_jerk((t - st.t_start) / st.duration)
                hs.plan = st.h_from + sv * st.disp
                speed = norm(st.disp) * dsv / st.duration
                dyaw = st.yaw_total * (sv - st.s_prev)
                st.s_prev = sv
            clutch = st.clutched and t < st.t_release - 1e-9
            if t >= st.t_start + st.duration - 1e-9 and t >= st.t_release - 1e-9:
                hs.stroke = None
                hs.next_decision = t + p.reaction_time
                finished = st
        if p.noise_cv > 0:
            hs.ou = ou_step(hs.ou, dt, p.noise_tau, hs.rng)
            hs.noise_pos = hs.noise_pos + p.noise_cv * speed * dt * hs.ou
        t0 = hs.t0 if hs.t0 is not None else t
        hand = hs.plan + hs.noise_pos + tremor_displacement(t - t0, hs.tremor)
        dpos = hand - hs.hand_prev
        hs.hand_prev = hand
        return HandMotion(dpos, dyaw, clutch, finished)
