"""The scripted expert: a closed-loop waypoint oracle for peg transfer.

Phases: ``approach`` (above the grasp tab, around the obstacle), ``descend`` (jaw tips just below the tab), ``grasp``
(close the jaws), ``lift`` (block clear of the pegs), ``transfer`` (above the goal peg, around the obstacle),
``lower`` (the goal peg inside the hole), ``release`` (open the jaws). Each step it re-reads the observation, so it
recovers from a dropped block (back to ``approach``) and from disturbances.

The expert knows the scene (layout and obstacle), as an oracle does; it never reads the simulator itself.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from cosurgeon.envs.observation import OBS_DIMS, OBS_LAYOUT
from cosurgeon.geometry import nearest_equivalent_angle, obstacle_route, yaw_from_quaternion
from cosurgeon.sim.scene import SceneLayout, obstacle_pose

__all__ = ["ExpertConfig", "ScriptedExpert"]

_S = OBS_LAYOUT
_V2_DIM = OBS_DIMS[2]


@dataclass(frozen=True)
class ExpertConfig:
    """Tuning of the scripted expert (lengths [m], angles [rad])."""

    transit_height: float = 0.034
    """Tool-tip height for moves with an empty tool."""
    lift_clearance: float = 0.009
    """Height of the block's bottom above the peg tops while carrying it."""
    grasp_depth: float = 0.003
    """How far the jaw tips go below the tab centre before closing."""
    insert_depth: float = 0.006
    """How far the goal peg is inside the hole before releasing."""
    obstacle_margin: float = 0.009
    """Clearance kept from the obstacle by the tool tip or the block's edge."""
    tol: float = 0.0008
    """Distance at which a precise waypoint counts as reached."""
    pass_tol: float = 0.003
    """Distance at which a via-point counts as passed."""
    yaw_tol: float = math.radians(4.0)
    """Yaw error below which the tool descends onto the tab."""


class ScriptedExpert:
    """Waypoint oracle implementing the :class:`~cosurgeon.agents.policy.Policy` protocol.

    Args:
        layout: the scene layout the environment uses.
        obstacle: the environment's obstacle variant; ``"physical"`` makes the expert plan around it.
        max_step: tool-tip travel per step at action magnitude 1 [m] (``max_speed * control_dt``).
        max_yaw_step: yaw change per step at action magnitude 1 [rad] (``max_yaw_rate * control_dt``).
        config: tuning.

    Example:
        >>> import gymnasium as gym, cosurgeon
        >>> env = gym.make("cosurgeon/PegTransfer-v0", target="far", obstacle="physical")
        >>> expert = ScriptedExpert.for_env(env)
        >>> obs, _ = env.reset(seed=1); expert.reset()
        >>> for _ in range(200):
        ...     obs, r, terminated, truncated, info = env.step(expert.act(obs))
        ...     if terminated or truncated:
        ...         break
        >>> info["is_success"]
        True
    """

    stateless = False
    """It keeps a phase and a route between calls (:class:`~cosurgeon.agents.policy.Policy`)."""

    def __init__(
        self,
        layout: SceneLayout | None = None,
        obstacle: str = "none",
        max_step: float = 0.005,
        max_yaw_step: float = math.pi / 20,
        config: ExpertConfig | None = None,
    ) -> None:
        self.layout = layout or SceneLayout()
        self.obstacle = obstacle
        self.max_step = float(max_step)
        self.max_yaw_step = float(max_yaw_step)
        self.cfg = config or ExpertConfig()
        pose = obstacle_pose(self.layout, obstacle) if obstacle == "physical" else None
        self._obstacle = pose
        self.reset()

    @classmethod
    def for_env(cls, env: object, config: ExpertConfig | None = None) -> ScriptedExpert:
        """An expert matched to a ``PegTransferEnv`` (wrapped or not): its layout, obstacle and speed scaling."""
        base = getattr(env, "unwrapped", env)
        # One action lasts a decision: ``decision_ticks`` control ticks in an env at the loop's rate, else one.
        period = base.control_dt * (getattr(base, "decision_ticks", None) or 1)  # type: ignore[attr-defined]
        return cls(
            layout=base.layout,  # type: ignore[attr-defined]
            obstacle=base.obstacle,  # type: ignore[attr-defined]
            max_step=base.max_speed * period,  # type: ignore[attr-defined]
            max_yaw_step=base.max_yaw_rate * period,  # type: ignore[attr-defined]
            config=config,
        )

    def reset(self) -> None:
        """Start a new episode."""
        self.phase = "approach"
        self._route: list[NDArray[np.float64]] = []
        self._wait = 0

    # ------------------------------------------------------------------
    def _route_to(
        self, tip: NDArray[np.float64], dest: NDArray[np.float64], height: float, clearance: float
    ) -> list[NDArray[np.float64]]:
        """3-D via-points from ``tip`` to above ``dest`` at ``height``, around the physical obstacle."""
        return obstacle_route(tip, dest, height, self._obstacle, self.layout.obstacle_half, clearance)

    def _toward(self, tip: NDArray[np.float64], wp: NDArray[np.float64]) -> NDArray[np.float64]:
        d = (wp - tip) / self.max_step
        n = float(np.linalg.norm(d))
        return d / n if n > 1.0 else d

    def act(self, obs: NDArray[np.floating]) -> NDArray[np.float32]:
        """Action (5,) for observation ``obs`` of ``cosurgeon/PegTransfer-v0``.

        A version 2 observation (25,) carries the obstacle's pose, and the expert then detours around the obstacle
        where it actually stands (a moved one too); a version 1 observation leaves it with the pose it was built with.
        """
        o = np.asarray(obs, dtype=np.float64)
        if o.shape[0] >= _V2_DIM:  # a version 2 observation says where the obstacle stands: plan around that
            self._obstacle = (o[19:22].copy(), float(o[22])) if o[23] > 0.5 else None
        cfg, lay = self.cfg, self.layout
        tip, yaw = o[_S["tip_pos"]], float(o[_S["tip_yaw"]][0])
        block, tab = o[_S["block_pos"]], o[_S["tip_pos"]] + o[_S["block_rel"]]
        goal, grasped = o[_S["goal_pos"]], bool(o[_S["grasped"]][0] > 0.5)
        block_yaw = yaw_from_quaternion(o[_S["block_quat"]])
        # Jaws open along the tip's y axis = (sin yaw, -cos yaw); the tab is thin along the block's y axis.
        yaw_goal = nearest_equivalent_angle(yaw, block_yaw)

        if grasped and self.phase in ("approach", "descend", "grasp"):
            self.phase, self._route = "lift", []
        if not grasped and self.phase in ("lift", "transfer", "lower"):
            self.phase, self._route = "approach", []  # dropped: start over

        jaw = 1.0
        target = tip.copy()
        tip_above_hole = tip[2] - (block[2] - lay.block_half_height)
        if self.phase == "approach":
            if not self._route:
                self._route = self._route_to(
                    tip, tab, max(cfg.transit_height, tab[2] + 0.015), cfg.obstacle_margin + 0.004
                )
            target = self._follow(tip)
            if not self._route and abs(yaw_goal - yaw) < cfg.yaw_tol:
                self.phase = "descend"
        if self.phase == "descend":
            target = tab - np.array([0.0, 0.0, cfg.grasp_depth])
            if np.linalg.norm(target - tip) < cfg.tol:
                self.phase, self._wait = "grasp", 0
        if self.phase == "grasp":
            target = tab - np.array([0.0, 0.0, cfg.grasp_depth])
            jaw = -1.0
            self._wait += 1
            if self._wait > 6:  # jaws shut on nothing: reopen and retry
                self.phase = "approach"
        if self.phase == "lift":
            jaw = -1.0
            height = lay.peg_height + cfg.lift_clearance + tip_above_hole
            target = np.array([tip[0], tip[1], height])
            if tip[2] >= height - cfg.pass_tol:
                self.phase = "transfer"
                self._route = self._route_to(
                    tip, goal + (tip - block), height, cfg.obstacle_margin + lay.block_half_width
                )[1:]
        if self.phase == "transfer":
            jaw = -1.0
            target = self._follow(tip)
            if not self._route:
                self.phase = "lower"
        if self.phase == "lower":
            jaw = -1.0
            over = goal[:2] + (tip[:2] - block[:2])
            # A funnel: the further the hole is from the peg axis, the higher the block is held; it sinks onto the
            # peg as it comes into line (fully at <= 0.5 mm, not at all beyond 2 mm). Smooth, so it can be imitated.
            err_xy = float(np.linalg.norm(over - tip[:2]))
            low = lay.peg_height - cfg.insert_depth + tip_above_hole
            high = lay.peg_height + 0.004 + tip_above_hole
            height = low + (high - low) * min(1.0, max(0.0, (err_xy - 0.0005) / 0.0015))
            target = np.array([over[0], over[1], height])
            if np.linalg.norm(target - tip) < cfg.tol:
                self.phase, self._wait = "release", 0
        if self.phase == "release":
            jaw = 1.0
            target = tip.copy()
            self._wait += 1
            if self._wait > 2 and not grasped:
                target = tip + np.array([0.0, 0.0, self.max_step])  # back off upwards
        a = np.zeros(5, dtype=np.float32)
        a[:3] = self._toward(tip, target)
        a[3] = float(np.clip((yaw_goal - yaw) / self.max_yaw_step, -1.0, 1.0)) if not grasped else 0.0
        a[4] = jaw
        return a

    def _follow(self, tip: NDArray[np.float64]) -> NDArray[np.float64]:
        while self._route:
            wp = self._route[0]
            last = len(self._route) == 1
            if np.linalg.norm(wp - tip) < (self.cfg.tol if last else self.cfg.pass_tol):
                self._route.pop(0)
                continue
            return wp
        return tip.copy()
