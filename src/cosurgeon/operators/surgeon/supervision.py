"""Who moves the tool under shared control: the simulated surgeon's supervision rules and its mode decisions.

In SUP it watches the agent and stays passive while the agent's motion agrees with its plan; it *disagrees* when
(1) the motion heads more than ``sup_angle`` [rad] away from both its next waypoint and its stage goal while that
goal is farther than ``sup_deviation`` [m], (2) the motion, extrapolated ``sup_lookahead`` [s] ahead, enters the
physical obstacle, or (3) the tool has come no closer to the stage goal (by 2 mm) for ``sup_patience`` [s]. A
disagreement that lasts a reaction time starts an intervention. A tool off its intended path that breaks no rule is
another acceptable route: it re-plans from where the tool is. In the SEG modes it acts itself near the targets or
when it has the authority, supervises in between (SEG-S) or keeps its hands off with the pedal ready (SEG-A). See
:mod:`cosurgeon.operators.surgeon`.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass
from typing import NamedTuple

from cosurgeon.geometry import point_segment_distance
from cosurgeon.operators.base import OperatorContext
from cosurgeon.operators.surgeon.params import SurgeonParams
from cosurgeon.operators.surgeon.pedal import Pedal
from cosurgeon.operators.surgeon.perception import Scene, Vision, near_target
from cosurgeon.operators.surgeon.planning import Planner
from cosurgeon.operators.surgeon.stats import SurgeonStats
from cosurgeon.operators.surgeon.vectors import angle_between, norm

__all__ = ["ModeDecision", "SupervisionState", "Supervisor"]

_PROGRESS = 0.002  # [m] a gain towards the stage goal that counts as progress under supervision


@dataclass
class SupervisionState:
    """Whether the surgeon acts, and the timers of its supervision rules."""

    active: bool = False
    disagree_since: float | None = None  # [s]
    progress_key: bool = False  # holding the block, when the progress below was measured
    best_dist: float | None = None  # closest the tool has come to the stage goal [m] ...
    best_time: float = 0.0  # ... and when [s]
    danger_since: float | None = None  # [s]


class ModeDecision(NamedTuple):
    """What the surgeon wants at one tick.

    Attributes:
        want: to move the tool itself.
        immediate: at once, without a further reaction delay.
        handover: the tool comes back to it from where the agent alone left it (plan from there).
    """

    want: bool
    immediate: bool
    handover: bool


class Supervisor:
    """The supervision rules and the mode decisions (see the module docstring).

    Args:
        params: the participant.
        vision: what it sees (the agent's motion, the obstacle ahead).
        planner: its plan (waypoint, stage goal, path), re-planned when the agent takes another route.
        pedal: the take-over pedal (pressed from SEG-A).
    """

    state: SupervisionState
    stats: SurgeonStats

    def __init__(self, params: SurgeonParams, vision: Vision, planner: Planner, pedal: Pedal) -> None:
        self.params = params
        self.vision = vision
        self.planner = planner
        self.pedal = pedal

    def reset(self, stats: SurgeonStats) -> None:
        """Start a trial, passive, counting into ``stats``."""
        self.state = SupervisionState()
        self.stats = stats

    def disagrees(self, s: Scene, context: OperatorContext, t: float, dt: float) -> bool:
        """The supervision rules of the module docstring; True when the agent's motion is not acceptable."""
        sv, p, planner = self.state, self.params, self.planner
        target = planner.waypoint(s)
        if target is None or planner.state.phase in ("grasp", "release", "done"):
            sv.best_dist = None
            return False
        wp, _ = target
        goal = planner.stage_goal(s)
        dist = norm(goal - s.tip)
        if dist < 3.0 * p.tolerance:
            sv.best_dist = None
            return False
        v = self.vision.motion_seen(s, context, dt)
        if self.vision.heads_into_obstacle(s, v):  # rule 2: into the obstacle
            return True
        if sv.best_dist is None or sv.progress_key != s.grasped:
            sv.progress_key, sv.best_dist, sv.best_time = s.grasped, dist, t
        elif dist < sv.best_dist - _PROGRESS:
            sv.best_dist, sv.best_time = dist, t
        if t - sv.best_time > p.sup_patience:  # rule 3: no progress
            return True
        if v is None:
            return False
        far = dist > p.sup_deviation  # near the goal, fine moves go any way
        if far and angle_between(v, wp - s.tip) > p.sup_angle and angle_between(v, goal - s.tip) > p.sup_angle:
            return True  # rule 1: astray
        pl = planner.state
        start = pl.path_start if pl.path_start is not None else s.tip
        path = [start, *pl.path, goal] if pl.path else [start, wp, goal]
        dev = min(point_segment_distance(s.tip, a, b) for a, b in itertools.pairwise(path))
        if dev > p.sup_deviation:  # another route, breaking no rule: adopt it, plan on from here
            planner.replan_from(s)
        return False

    def _supervise(self, s: Scene, context: OperatorContext, t: float, dt: float, moving: bool) -> tuple[bool, bool]:
        """(act, now without a further reaction delay) under supervision; ``moving``: a sub-movement is under way."""
        sv, p = self.state, self.params
        disagree = self.disagrees(s, context, t, dt)
        sv.disagree_since = (sv.disagree_since if sv.disagree_since is not None else t) if disagree else None
        if sv.active:  # intervening: finish the sub-movement, then stop once the agent agrees again
            return (moving or disagree), True
        if disagree and sv.disagree_since is not None and t - sv.disagree_since >= p.reaction_time - 1e-9:
            self.stats.interventions += 1
            return True, True
        return False, False

    def _hands_off(self, s: Scene, context: OperatorContext, t: float, dt: float) -> bool:
        """SEG-A: hands off, but the pedal is there. True when the surgeon presses it at ``t`` [s]."""
        sv = self.state
        danger = self.vision.heads_into_obstacle(s, self.vision.motion_seen(s, context, dt))
        astray = self.disagrees(s, context, t, dt)
        sv.danger_since = (sv.danger_since if sv.danger_since is not None else t) if danger else None
        sv.disagree_since = (sv.disagree_since if sv.disagree_since is not None else t) if astray else None
        if self.pedal.presses_in_seg_a(sv.danger_since, sv.disagree_since, t):
            self.pedal.press(t)
            return True
        return False

    def decide(self, s: Scene, context: OperatorContext, t: float, dt: float, moving: bool) -> ModeDecision:
        """Whether the surgeon wants the tool at ``t`` [s], by mode; ``moving``: a sub-movement is under way."""
        mode = context.mode
        immediate = False
        handover = False  # the tool comes back to the surgeon from where the agent alone left it
        if mode not in ("sup", "seg-s", "seg-a") or self.pedal.state.took_over:
            want = True
        elif mode == "sup":
            want, immediate = self._supervise(s, context, t, dt, moving)
        elif context.authority == "human" or near_target(s, self.planner.state.phase, self.params.takeover_distance):
            want = handover = True
        elif mode == "seg-s":
            want, immediate = self._supervise(s, context, t, dt, moving)
        else:
            want = handover = self._hands_off(s, context, t, dt)
        return ModeDecision(want, immediate, handover)
