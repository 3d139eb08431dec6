"""What the simulated surgeon sees: the perceived scene with its per-trial offsets, looking again after a miss, the
motion it attributes to the agent, and whether the tool is near its target.

The offsets are Gaussian in the endoscope's frame (``perception_sd`` across the view, ``depth_factor`` times that
along it), shrink to ``perception_residual`` as the tool comes within ``perception_range`` of its target, grow by
``occlusion_factor`` where the visual obstacle hides the close peg, and are drawn again ``relook_factor`` times
smaller after a miss (see :mod:`cosurgeon.operators.surgeon`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from cosurgeon.envs.observation import OBS_LAYOUT
from cosurgeon.geometry import inside_rectangle, nearest_equivalent_angle, yaw_from_quaternion
from cosurgeon.operators.base import OperatorContext
from cosurgeon.operators.surgeon.params import SurgeonParams
from cosurgeon.operators.surgeon.vectors import Vec, finite, norm, unit
from cosurgeon.sim.scene import SceneLayout, obstacle_pose

__all__ = ["Perception", "PerceptionState", "Scene", "Vision", "near_target"]

_S = OBS_LAYOUT
_V_MIN = 0.002  # [m/s] tool speed below which the surgeon sees no motion
_TOOL_RADIUS = 0.004  # [m] shaft radius (scene: 8 mm capsule)


class Perception(NamedTuple):
    """The surgeon's beliefs at one tick.

    Attributes:
        tab: perceived grasp tab (3,) [m].
        goal: perceived top of the goal peg (3,) [m].
        yaw_goal: the tool yaw it aims for to grasp [rad].
    """

    tab: Vec
    goal: Vec
    yaw_goal: float


@dataclass
class Scene:
    """What the surgeon sees at one tick (perceived positions carry the perception offsets)."""

    tip: Vec
    yaw: float
    jaw: float
    block: Vec
    tab: Vec  # true grasp tab
    tab_seen: Vec
    goal_seen: Vec  # perceived top of the goal peg
    grasped: bool
    yaw_goal: float
    tip_above_hole: float  # [m] tip height above the hole bottom (meaningful while holding)
    on_goal: bool


@dataclass
class PerceptionState:
    """What the surgeon has seen in this trial: its perception offsets, the obstacle, the last tick's tool."""

    seen_rng: np.random.Generator  # perception offsets (the first look and each new look)
    tab_unit: Vec
    goal_unit: Vec
    yaw_err: float  # [rad]
    tab_scale: float = 1.0
    goal_scale: float = 1.0
    obstacle: tuple[Vec, float] | None = None  # (centre (3,) [m], yaw [rad]) of the physical obstacle
    obstacle_known: bool = False
    tip_prev: Vec | None = None  # (3,) tool tip at the last tick [m]
    t_prev: float | None = None  # [s]

    @classmethod
    def draw(cls, seen_rng: np.random.Generator, params: SurgeonParams) -> PerceptionState:
        """The first look of a trial: the tab's offset, the goal's, then the yaw error, from ``seen_rng``."""
        return cls(
            seen_rng=seen_rng,
            tab_unit=seen_rng.standard_normal(3),
            goal_unit=seen_rng.standard_normal(3),
            yaw_err=float(seen_rng.normal(0.0, params.yaw_sd)) if params.yaw_sd > 0 else 0.0,
        )


def near_target(s: Scene, phase: str, takeover_distance: float) -> bool:
    """Whether the tool is within ``takeover_distance`` [m] of the surgeon's target, where it acts itself in the SEG
    modes: the block from the goal peg (holding), else the tool from the grasp tab (or the trial is at its end)."""
    d = takeover_distance
    if s.grasped:
        return float(np.hypot(*(s.block[:2] - s.goal_seen[:2]))) < d
    return norm(s.tab_seen - s.tip) < d or phase in ("release", "retreat", "done")


class Vision:
    """The surgeon's perception: the scene as it sees it (see the module docstring).

    Args:
        params: the participant.
        layout: the scene layout (the endoscope pose, the obstacle, the block).
    """

    state: PerceptionState

    def __init__(self, params: SurgeonParams, layout: SceneLayout) -> None:
        self.params = params
        self.layout = layout
        cam = np.array(layout.endoscope_pos, dtype=np.float64)
        view = unit(np.array(layout.endoscope_target, dtype=np.float64) - cam)
        lat1 = unit(np.cross(view, np.array([0.0, 0.0, 1.0])))
        lat2 = np.cross(lat1, view)
        # offset = sd * M @ n, n standard normal: lateral SD sd across the view, depth_factor * sd along it
        self._basis: Vec = np.column_stack([lat1, lat2, params.depth_factor * view])  # (3, 3)

    def reset(self, seen_rng: np.random.Generator) -> None:
        """Start a trial: draw its first look from ``seen_rng``."""
        self.state = PerceptionState.draw(seen_rng, self.params)

    def know_obstacle(self, context: OperatorContext) -> None:
        """Note where the physical obstacle stands (once per trial)."""
        st = self.state
        if not st.obstacle_known:
            st.obstacle = obstacle_pose(self.layout, "physical") if context.obstacle == "physical" else None
            st.obstacle_known = True

    def _seen(self, true: Vec, offset_unit: Vec, sd: float, distance: float) -> Vec:
        """``true`` (3,) [m] seen with the offset ``offset_unit`` of SD ``sd`` [m], from ``distance`` [m] away."""
        p = self.params
        g = p.perception_residual + (1.0 - p.perception_residual) * min(1.0, distance / p.perception_range)
        out: Vec = true + sd * g * (self._basis @ offset_unit)
        return out

    def scene(self, obs: Vec, context: OperatorContext) -> Scene:
        """The scene as seen in the observation ``obs`` (19,), with this trial's perception offsets."""
        p, st, lay = self.params, self.state, self.layout
        tip = obs[_S["tip_pos"]].copy()
        yaw = float(obs[_S["tip_yaw"]][0])
        block = obs[_S["block_pos"]].copy()
        tab = tip + obs[_S["block_rel"]]
        goal = obs[_S["goal_pos"]].copy()
        grasped = bool(obs[_S["grasped"]][0] > 0.5)
        block_yaw = yaw_from_quaternion(obs[_S["block_quat"]])
        yaw_goal = nearest_equivalent_angle(yaw, block_yaw) + st.yaw_err
        yaw_goal = min(math.pi, max(-math.pi, yaw_goal))
        hole_bottom = block[2] - lay.block_half_height
        hidden = context.obstacle == "visual" and context.target == "close"
        goal_sd = p.perception_sd * st.goal_scale * (p.occlusion_factor if hidden else 1.0)
        d_goal = norm(goal - np.array([block[0], block[1], hole_bottom]))
        on_goal = (
            float(np.hypot(block[0] - goal[0], block[1] - goal[1])) < lay.hole_half_width - lay.peg_radius
            and hole_bottom < goal[2] - 0.002
        )
        return Scene(
            tip=tip,
            yaw=yaw,
            jaw=float(obs[_S["jaw"]][0]),
            block=block,
            tab=tab,
            tab_seen=self._seen(tab, st.tab_unit, p.perception_sd * st.tab_scale, norm(tab - tip)),
            goal_seen=self._seen(goal, st.goal_unit, goal_sd, d_goal),
            grasped=grasped,
            yaw_goal=yaw_goal,
            tip_above_hole=float(tip[2] - hole_bottom),
            on_goal=on_goal,
        )

    def relook(self, which: str) -> None:
        """Look again at ``which`` (``"tab"`` or the goal): a new offset, ``relook_factor`` times smaller."""
        st, p = self.state, self.params
        if which == "tab":
            st.tab_scale *= p.relook_factor
            st.tab_unit = st.seen_rng.standard_normal(3)
        else:
            st.goal_scale *= p.relook_factor
            st.goal_unit = st.seen_rng.standard_normal(3)

    def remember(self, s: Scene, t: float) -> None:
        """Keep this tick's tool tip and time [s], for the motion seen at the next tick."""
        self.state.tip_prev = s.tip
        self.state.t_prev = t

    def motion_seen(self, s: Scene, context: OperatorContext, dt: float) -> Vec | None:
        """The tool motion the surgeon attributes to the agent [m/s], or None if nothing moves."""
        v = np.asarray(context.agent_velocity, dtype=np.float64).reshape(-1)
        if v.shape == (3,) and finite(v) and norm(v) > _V_MIN:
            return v
        st = self.state
        if st.tip_prev is not None and st.t_prev is not None and context.time > st.t_prev:
            vt: Vec = (s.tip - st.tip_prev) / (context.time - st.t_prev)
            if norm(vt) > _V_MIN:
                return vt
        return None

    def heads_into_obstacle(self, s: Scene, v: Vec | None) -> bool:
        """Whether the motion ``v`` [m/s], extrapolated ``sup_lookahead`` ahead, enters the physical obstacle
        (inflated by the tool radius, or the block's half width while holding it)."""
        st = self.state
        if st.obstacle is None or v is None:
            return False
        centre, yaw = st.obstacle
        ht, hw = self.layout.obstacle_half
        r = self.layout.block_half_width if s.grasped else _TOOL_RADIUS
        half = (ht + r, hw + r)
        drop = s.tip_above_hole if s.grasped else 0.0  # the held block hangs below the tip
        top = self.layout.obstacle_height + r
        for tau in np.linspace(0.0, self.params.sup_lookahead, 7)[1:]:
            q = s.tip + tau * v
            if q[2] - drop < top and inside_rectangle(q, centre, yaw, half):
                return True
        return False
