"""The simulated surgeon's plan: the task phases, the via-points around the physical obstacle, the waypoint of each
phase and what it aims for next, and what it does after too many tries at one waypoint.

The task decomposition is the scripted expert's (:mod:`cosurgeon.experts.scripted`, whose heights it reuses; both
plan with :mod:`cosurgeon.geometry`): above the grasp tab (around the obstacle), descend, close the jaws, lift, above
the goal peg (around the obstacle), align over the peg, lower it into the hole, open the jaws, back off
(:data:`PHASES`). Phases progress from what is seen, every tick, whoever moves the tool.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from cosurgeon.experts.scripted import ExpertConfig
from cosurgeon.geometry import obstacle_route
from cosurgeon.operators.surgeon.grasp import HOLDING, Grasp
from cosurgeon.operators.surgeon.params import SurgeonParams
from cosurgeon.operators.surgeon.perception import Scene, Vision
from cosurgeon.operators.surgeon.stats import SurgeonStats
from cosurgeon.operators.surgeon.vectors import Vec, norm
from cosurgeon.sim.scene import SceneLayout

__all__ = ["PHASES", "Aim", "PlanState", "Planner"]

PHASES: tuple[str, ...] = (
    "approach",
    "descend",
    "grasp",
    "lift",
    "transfer",
    "align",
    "lower",
    "release",
    "retreat",
    "done",
)
_RETREAT = 0.01  # [m] how far the tool backs off upwards after the release


@dataclass
class PlanState:
    """Where the surgeon is in the task, and the route it plans."""

    phase: str = "approach"
    t_phase: float = 0.0  # [s] when the phase began
    route: list[Vec] = field(default_factory=list)  # via-points still ahead
    path: list[Vec] = field(default_factory=list)  # the whole planned route of the phase, for the deviation test
    path_start: Vec | None = None
    lift_target: Vec | None = None
    retreat_target: Vec | None = None
    attempt_key: tuple[str, int] | None = None  # the waypoint being tried ...
    attempts: int = 0  # ... and how many sub-movements went to it
    wait_until: float = -math.inf  # planning / re-look pause: no new sub-movement before this [s]


@dataclass(frozen=True)
class Aim:
    """What the next sub-movement goes for.

    Attributes:
        waypoint: tool position (3,) [m].
        tolerance: distance at which it counts as reached [m].
        yaw: wrist yaw increment [rad] (0: none).
        key: the waypoint, for counting the attempts at it; None when only the wrist turns.
    """

    waypoint: Vec
    tolerance: float
    yaw: float
    key: tuple[str, int] | None


class Planner:
    """The phases and waypoints of the task (see the module docstring).

    Args:
        params: the participant.
        layout: the scene layout (obstacle, peg height, block size).
        cfg: heights and clearances of the plan, shared with the scripted expert.
        vision: what the surgeon sees (the obstacle; looking again after a miss).
        grasp: its jaws and grasp history.
    """

    state: PlanState
    stats: SurgeonStats

    def __init__(
        self, params: SurgeonParams, layout: SceneLayout, cfg: ExpertConfig, vision: Vision, grasp: Grasp
    ) -> None:
        self.params = params
        self.layout = layout
        self.cfg = cfg
        self.vision = vision
        self.grasp = grasp

    def reset(self, stats: SurgeonStats) -> None:
        """Start a trial in the approach, counting into ``stats``."""
        self.state = PlanState()
        self.stats = stats

    # ---------------------------------------------------------- waypoints
    def _route(self, tip: Vec, dest: Vec, height: float, clearance: float) -> list[Vec]:
        """Via-points from ``tip`` to above ``dest`` at ``height`` [m], around the physical obstacle (the expert's
        :func:`~cosurgeon.geometry.obstacle_route`)."""
        return obstacle_route(tip, dest, height, self.vision.state.obstacle, self.layout.obstacle_half, clearance)

    def above_tab(self, s: Scene) -> Vec:
        """Above the perceived grasp tab, at transit height (3,) [m]."""
        h = max(self.cfg.transit_height, float(s.tab_seen[2]) + 0.015)
        return np.array([s.tab_seen[0], s.tab_seen[1], h])

    def grasp_point(self, s: Scene) -> Vec:
        """Where the jaws close on the perceived tab (3,) [m]."""
        point: Vec = s.tab_seen - np.array([0.0, 0.0, self.cfg.grasp_depth])
        return point

    def over_goal(self, s: Scene, height_above_peg: float) -> Vec:
        """The tool position (3,) [m] that puts the held block ``height_above_peg`` [m] above the perceived peg."""
        off = s.tip[:2] - s.block[:2]
        z = self.layout.peg_height + height_above_peg + s.tip_above_hole
        return np.array([s.goal_seen[0] + off[0], s.goal_seen[1] + off[1], z])

    def stage_goal(self, s: Scene) -> Vec:
        """Where this stage ends: the grasp point (empty tool) or the insertion point (holding)."""
        return self.over_goal(s, -self.cfg.insert_depth) if s.grasped else self.grasp_point(s)

    def waypoint(self, s: Scene) -> tuple[Vec, float] | None:
        """(waypoint (3,) [m], tolerance [m]) of the current phase; None when only the jaws act."""
        pl, p = self.state, self.params
        ph = pl.phase
        if ph in ("approach", "transfer"):
            if not pl.route:
                return None
            last = len(pl.route) == 1
            tol = 2.0 * p.tolerance if last else p.via_tolerance
            return pl.route[0], tol
        if ph == "descend":
            return self.grasp_point(s), p.tolerance
        if ph == "lift" and pl.lift_target is not None:
            return pl.lift_target, p.via_tolerance
        if ph == "align":
            return self.over_goal(s, 0.004), p.tolerance
        if ph == "lower":
            return self.over_goal(s, -self.cfg.insert_depth), p.tolerance
        if ph == "retreat" and pl.retreat_target is not None:
            return pl.retreat_target, p.via_tolerance
        return None

    def intended(self, s: Scene) -> tuple[Vec, float] | None:
        """:meth:`waypoint`, with the route planned if it is not yet, without keeping that route."""
        pl = self.state
        saved = list(pl.route), list(pl.path)
        self.ensure_route(s)  # before the first tick the route is not planned yet: plan it, then forget it
        target = self.waypoint(s)
        pl.route, pl.path = saved
        return target

    def aim(self, s: Scene, t: float) -> Aim | None:
        """What the next sub-movement at ``t`` [s] goes for; None when there is nothing to move. After
        ``max_attempts`` tries at one waypoint it gives up on it first (:meth:`give_up`)."""
        pl, p = self.state, self.params
        target = self.waypoint(s)
        key = (pl.phase, len(pl.route))
        if target is not None and key == pl.attempt_key and pl.attempts >= p.max_attempts:
            self.give_up(s, t)
            target = self.waypoint(s)
            key = (pl.phase, len(pl.route))
        yaw_d = s.yaw_goal - s.yaw if (pl.phase in ("approach", "descend") and not s.grasped) else 0.0
        if abs(yaw_d) < 0.5 * p.yaw_tolerance:
            yaw_d = 0.0
        if target is None:
            if yaw_d == 0.0:
                return None
            return Aim(s.tip.copy(), p.tolerance, yaw_d, None)
        wp, tol = target
        return Aim(wp, tol, yaw_d, key)

    def count_attempt(self, key: tuple[str, int]) -> None:
        """A whole sub-movement went to the waypoint ``key``: a first try, or a correction."""
        pl = self.state
        if key == pl.attempt_key:
            pl.attempts += 1
            self.stats.corrections += 1
        else:
            pl.attempt_key, pl.attempts = key, 1

    # -------------------------------------------------------------- route
    def ensure_route(self, s: Scene) -> None:
        """Plan the route of an approach or transfer if there is none; its final point follows the perception."""
        pl, cfg, lay = self.state, self.cfg, self.layout
        if pl.phase == "approach":
            if not pl.route:
                clearance = self.params.obstacle_margin + 0.004
                pl.route = self._route(s.tip, s.tab_seen, float(self.above_tab(s)[2]), clearance)
                pl.path = list(pl.route)
            pl.route[-1] = pl.path[-1] = self.above_tab(s)  # the final point follows the perception as it sharpens
        elif pl.phase == "transfer":
            dest = self.over_goal(s, 0.0)
            height = lay.peg_height + cfg.lift_clearance + s.tip_above_hole
            if not pl.route:
                pl.route = self._route(s.tip, dest, height, self.params.obstacle_margin + lay.block_half_width)[1:]
                pl.path = list(pl.route)
            pl.route[-1] = pl.path[-1] = np.array([dest[0], dest[1], pl.route[-1][2]])

    def replan_from(self, s: Scene) -> None:
        """Forget the route and plan it again from where the tool is."""
        pl = self.state
        pl.route, pl.path = [], []
        pl.path_start = s.tip.copy()
        self.ensure_route(s)

    # ------------------------------------------------------------- phases
    def relook(self, which: str, t: float) -> None:
        """After a miss at ``t`` [s]: pause ``relook_time`` and look again at ``which`` (``"tab"`` or the goal)."""
        pl, p = self.state, self.params
        pl.wait_until = max(pl.wait_until, t + p.relook_time)
        self.vision.relook(which)
        self.stats.relooks += 1

    def enter(self, phase: str, s: Scene, t: float) -> None:
        """Begin ``phase`` at ``t`` [s] (a planning pause first, where it moves)."""
        pl = self.state
        pl.phase, pl.t_phase = phase, t
        if phase not in ("grasp", "release", "done"):
            pl.wait_until = max(pl.wait_until, t + self.params.planning_time)
        pl.route, pl.path = [], []
        pl.attempt_key, pl.attempts = None, 0
        pl.path_start = s.tip.copy()
        if phase == "lift":
            h = self.layout.peg_height + self.cfg.lift_clearance + s.tip_above_hole
            pl.lift_target = np.array([s.tip[0], s.tip[1], h])
        if phase == "retreat":
            pl.retreat_target = s.tip + np.array([0.0, 0.0, _RETREAT])
        self.ensure_route(s)

    def update_phase(self, s: Scene, t: float) -> None:
        """Phase progress from what is seen (every tick, whoever moves the tool)."""
        pl, p, grasp = self.state, self.params, self.grasp
        if s.grasped and pl.phase in ("approach", "descend", "grasp"):
            self.enter("lift", s, t)
        elif not s.grasped and pl.phase in HOLDING:
            if pl.phase == "lift":
                grasp.missed()  # it slipped out of the jaws before it was clear of the peg
            self.enter("approach", s, t)  # dropped: start over
        self.ensure_route(s)
        ph = pl.phase
        if ph in ("approach", "transfer"):
            while len(pl.route) > 1 and norm(pl.route[0] - s.tip) < p.via_tolerance:
                pl.route.pop(0)
            final_ok = len(pl.route) == 1 and norm(pl.route[0] - s.tip) < 2.0 * p.tolerance
            if ph == "approach":
                tab_xy = float(np.hypot(*(s.tab_seen[:2] - s.tip[:2])))
                # After two missed grasps in a row it backs off: up to above the tab, and down again from there.
                over_tab = (
                    grasp.retries_in_place()
                    and tab_xy < p.via_tolerance
                    and s.tip[2] < self.above_tab(s)[2] + p.via_tolerance
                )
                if (final_ok or over_tab) and abs(s.yaw_goal - s.yaw) < p.yaw_tolerance:
                    self.enter("descend", s, t)
            elif final_ok:
                self.enter("align", s, t)
        elif ph == "descend":
            if norm(self.grasp_point(s) - s.tip) < p.tolerance:
                self.enter("grasp", s, t)
                grasp.attempt_grasp()
        elif ph == "grasp":
            if grasp.jaws_judged(t, pl.t_phase):  # closed, waited, looked: missed
                grasp.missed()
                self.relook("tab", t)
                self.enter("approach", s, t)
        elif ph == "lift":
            if pl.lift_target is not None and abs(float(s.tip[2] - pl.lift_target[2])) < p.via_tolerance:
                grasp.lifted()
                self.enter("transfer", s, t)
        elif ph == "align":
            if norm(self.over_goal(s, 0.004) - s.tip) < p.tolerance:
                self.enter("lower", s, t)
        elif ph == "lower":
            if norm(self.over_goal(s, -self.cfg.insert_depth) - s.tip) < p.tolerance:
                self.enter("release", s, t)
                grasp.attempt_place()
        elif ph == "release":
            if grasp.jaws_judged(t, pl.t_phase):
                if s.on_goal:
                    self.enter("retreat", s, t)
                else:  # the block is not on the peg: pick it up again and look harder at the peg
                    self.relook("goal", t)
                    self.enter("approach", s, t)
        elif ph == "retreat" and pl.retreat_target is not None and norm(pl.retreat_target - s.tip) < p.via_tolerance:
            self.enter("done", s, t)

    def give_up(self, s: Scene, t: float) -> None:
        """After ``max_attempts`` sub-movements at one waypoint: settle for it, or look again."""
        pl, p, grasp = self.state, self.params, self.grasp
        ph = pl.phase
        if ph in ("approach", "transfer") and len(pl.route) > 1:
            pl.route.pop(0)
        elif ph == "approach":
            self.enter("descend", s, t)
        elif ph == "transfer":
            self.enter("align", s, t)
        elif ph == "descend":
            if norm(self.grasp_point(s) - s.tip) < 0.003:  # blocked by the block: close the jaws here
                self.enter("grasp", s, t)
                grasp.attempt_grasp()
            else:
                self.relook("tab", t)
                self.enter("approach", s, t)
        elif ph == "lift":
            self.enter("transfer", s, t)
        elif ph == "align":
            off = self.over_goal(s, 0.004) - s.tip
            if float(np.hypot(off[0], off[1])) < 2.0 * p.tolerance:
                self.enter("lower", s, t)
            else:
                pl.attempts = 0
        elif ph == "lower":
            if float(s.tip[2] - self.over_goal(s, -self.cfg.insert_depth)[2]) > 0.002:  # resting on the peg top
                self.relook("goal", t)
                self.enter("align", s, t)
            else:
                self.enter("release", s, t)
                grasp.attempt_place()
        elif ph == "retreat":
            self.enter("done", s, t)
