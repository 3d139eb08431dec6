"""Where each training episode starts: :class:`StartStates` and the selectors of the variants (:class:`DemoStarts`
for GAIL, :class:`UniformStarts` for Random GAIL, :class:`TransverseStarts` for tGAIL), the Gymnasium wrapper that
asks them, and :data:`SELECTORS` / :func:`make_selector`, which build the selector of a run."""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import gymnasium as gym
import numpy as np
from numpy.typing import NDArray

from cosurgeon.agents.gail.config import GAILConfig
from cosurgeon.data.demos import Trajectory
from cosurgeon.envs.observation import OBS_DIM, OBS_LAYOUT

if TYPE_CHECKING:
    from cosurgeon.sim.scene import SceneLayout

__all__ = [
    "SELECTORS",
    "DemoStarts",
    "SelectorContext",
    "StartStateWrapper",
    "StartStates",
    "TransverseStarts",
    "UniformStarts",
    "make_selector",
    "tgail_obstacle_poses",
]


def _start_from_obs(
    obs: NDArray[np.floating], target_of: Callable[[NDArray[np.floating]], str] | None = None
) -> dict[str, Any]:
    """Reset options that recreate the state of observation ``obs`` (tool pose, and the block held or on its peg);
    with ``target_of`` (an env with ``target="random"``), also the target peg the observation's goal shows."""
    tip = [float(v) for v in obs[OBS_LAYOUT["tip_pos"]]]
    opts: dict[str, Any] = {"tip_pos": tip, "tip_yaw": float(obs[OBS_LAYOUT["tip_yaw"]][0])}
    if target_of is not None:
        opts["target"] = target_of(obs)
    if obs[OBS_LAYOUT["grasped"]][0] > 0.5:
        opts["grasped"] = True
    if len(obs) > OBS_DIM and obs[23] > 0.5:  # a version 2 observation with a physical obstacle: keep its pose
        opts["obstacle_pose"] = [float(obs[19]), float(obs[20]), float(obs[22])]
    return opts


class StartStates:
    """Chooses the start state of each training episode. Subclasses override :meth:`sample` and may learn."""

    name = "base"

    def sample(self, rng: np.random.Generator) -> tuple[int, dict[str, Any] | None]:
        """(candidate id, reset options) of the next episode; options None means the env's random start."""
        raise NotImplementedError

    def begin_iteration(self, rng: np.random.Generator) -> None:
        """Called once before each rollout."""

    def record(self, start_id: int, success: bool) -> None:
        """Called with the outcome of each finished training episode."""

    def state_dict(self) -> dict[str, Any]:
        """JSON-ready state for checkpoints."""
        return {}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore :meth:`state_dict`."""


class DemoStarts(StartStates):
    """GAIL: every episode starts where a demonstration started (chosen uniformly among them)."""

    name = "demo"

    def __init__(self, trajectories: Sequence[Trajectory]) -> None:
        self.starts = [t.options or _start_from_obs(t.observations[0]) for t in trajectories]

    def sample(self, rng: np.random.Generator) -> tuple[int, dict[str, Any] | None]:
        i = int(rng.integers(len(self.starts)))
        return i, dict(self.starts[i])


class UniformStarts(StartStates):
    """Random GAIL: every episode starts from the env's uniformly random start state."""

    name = "uniform"

    def sample(self, rng: np.random.Generator) -> tuple[int, dict[str, Any] | None]:
        return -1, None


class TransverseStarts(StartStates):
    """tGAIL: candidates along the expert trajectories plus a grid; the worst one is trained on (see module doc)."""

    name = "transverse"

    def __init__(
        self,
        trajectories: Sequence[Trajectory],
        start_low: Sequence[float],
        start_high: Sequence[float],
        grid: tuple[int, int, int, int] = (4, 3, 2, 4),
        stride: int = 6,
        beta: float = 0.3,
        rule: str = "argmax",
        is_clear: Callable[..., bool] | None = None,
        batch: int = 1,
        obstacle_poses: Sequence[Sequence[float]] = (),
        target_of: Callable[[NDArray[np.floating]], str] | None = None,
        targets: Sequence[str] = (),
    ) -> None:
        self.candidates: list[dict[str, Any]] = []
        for t in trajectories:
            for k in range(0, len(t), max(1, stride)):
                self.candidates.append(_start_from_obs(t.observations[k], target_of))
        lo, hi = np.asarray(start_low, dtype=np.float64), np.asarray(start_high, dtype=np.float64)
        axes = [np.linspace(lo[i], hi[i], grid[i]) for i in range(3)]
        n_yaw = grid[3] if len(grid) > 3 else 1
        yaws = -math.pi / 2 + (np.arange(n_yaw) + 0.5) * math.pi / n_yaw
        for x, y, z in itertools.product(*axes):
            p = np.array([x, y, z])
            if not obstacle_poses:
                if is_clear is None or is_clear(p):
                    grid_point = [{"tip_pos": p.tolist(), "tip_yaw": float(w)} for w in yaws]
                    if targets:  # a goal-conditioned run: every grid point at every target
                        grid_point = [dict(c, target=g) for g in targets for c in grid_point]
                    self.candidates.extend(grid_point)
                continue
            for pose in obstacle_poses:  # obstacle_poses: the worst-start set spans obstacle configurations
                if is_clear is None or is_clear(p, pose):
                    self.candidates.extend(
                        {"tip_pos": p.tolist(), "tip_yaw": float(w), "obstacle_pose": list(pose)} for w in yaws
                    )
        self.failure = np.ones(len(self.candidates))
        self.tries = np.zeros(len(self.candidates), dtype=np.int64)
        self.beta, self.rule, self.batch = float(beta), rule, int(batch)
        self.current = 0
        self._worst, self._cursor = [0], 0

    def ranking(self) -> NDArray[np.int64]:
        """Candidate indices from worst to best: highest failure rate first, then least tried, then lowest index."""
        return np.lexsort((np.arange(len(self.failure)), self.tries, -self.failure))

    def begin_iteration(self, rng: np.random.Generator) -> None:
        order = self.ranking()
        self.current = int(order[0])
        self._worst = [int(i) for i in order[: max(1, self.batch)]]
        self._cursor = 0

    def sample(self, rng: np.random.Generator) -> tuple[int, dict[str, Any] | None]:
        if self.rule == "prioritised":
            p = self.failure + 0.05
            i = int(rng.choice(len(p), p=p / p.sum()))
        elif self.rule == "argmax-batch":
            i = self._worst[self._cursor % len(self._worst)]
            self._cursor += 1
        else:
            i = self.current
        return i, dict(self.candidates[i])

    def record(self, start_id: int, success: bool) -> None:
        if 0 <= start_id < len(self.failure):
            self.tries[start_id] += 1
            self.failure[start_id] += self.beta * ((0.0 if success else 1.0) - self.failure[start_id])

    def state_dict(self) -> dict[str, Any]:
        return {"failure": self.failure.tolist(), "tries": self.tries.tolist(), "current": self.current}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        if len(state.get("failure", [])) == len(self.failure):
            self.failure = np.asarray(state["failure"], dtype=np.float64)
            self.tries = np.asarray(state["tries"], dtype=np.int64)
            self.current = int(state.get("current", 0))


class StartStateWrapper(gym.Wrapper):
    """On a reset without options, draws the start from a :class:`StartStates` selector and tags the episode."""

    def __init__(self, env: gym.Env[Any, Any], selector: StartStates, seed: int) -> None:
        super().__init__(env)
        self.selector = selector
        self.rng = np.random.default_rng(seed)
        self.start_id = -1

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[Any, dict[str, Any]]:
        if options is None:
            self.start_id, options = self.selector.sample(self.rng)
        obs, info = self.env.reset(seed=seed, options=options)
        info["start_id"] = self.start_id
        return obs, info

    def step(self, action: Any) -> tuple[Any, Any, bool, bool, dict[str, Any]]:
        obs, reward, terminated, truncated, info = self.env.step(action)
        info["start_id"] = self.start_id
        return obs, reward, terminated, truncated, info


@dataclass(frozen=True)
class SelectorContext:
    """What a start selector is built from (see :data:`SELECTORS`)."""

    trajectories: Sequence[Trajectory]
    """The expert demonstrations."""
    config: GAILConfig
    """The run's settings (tGAIL reads its ``tgail_*`` fields and ``n_envs``)."""
    start_low: list[float]
    """Low corner of the env's random-start box [m]."""
    start_high: list[float]
    """High corner of the env's random-start box [m]."""
    is_clear: Callable[..., bool]
    """Whether a tool-tip position [m] keeps clear of the obstacle, where it stands or at an obstacle pose
    ``(x, y, yaw)`` given as a second argument (valid only while the selector is built)."""
    obstacle_poses: list[list[float]] = field(default_factory=list)
    """Obstacle poses ``(x, y, yaw)`` that tGAIL's grid candidates span; empty when the obstacle does not move."""
    target_of: Callable[[NDArray[np.floating]], str] | None = None
    """For an env with ``target="random"`` (a goal-conditioned agent): the target peg an observation's goal shows,
    so that a start taken from a trajectory keeps its target; None otherwise."""
    targets: tuple[str, ...] = ()
    """The targets tGAIL's grid candidates span (both pegs for a goal-conditioned agent); empty: the env's own."""


def _demo_starts(ctx: SelectorContext) -> StartStates:
    return DemoStarts(ctx.trajectories)


def _uniform_starts(ctx: SelectorContext) -> StartStates:
    return UniformStarts()


def _transverse_starts(ctx: SelectorContext) -> StartStates:
    c = ctx.config
    return TransverseStarts(
        ctx.trajectories,
        ctx.start_low,
        ctx.start_high,
        c.tgail_grid,
        c.tgail_stride,
        c.tgail_beta,
        c.tgail_rule,
        is_clear=ctx.is_clear,
        batch=c.n_envs,
        obstacle_poses=ctx.obstacle_poses,
        target_of=ctx.target_of,
        targets=ctx.targets,
    )


#: variant -> the factory of its start selector: where each training episode starts. One entry per :data:`VARIANTS`.
SELECTORS: dict[str, Callable[[SelectorContext], StartStates]] = {
    "gail": _demo_starts,
    "random-gail": _uniform_starts,
    "tgail": _transverse_starts,
}


def tgail_obstacle_poses(layout: SceneLayout, n: int) -> list[list[float]]:
    """``n`` obstacle poses ``[x, y, yaw]`` [m, m, rad] for tGAIL's grid: the nominal pose, then the corners of
    :data:`~cosurgeon.sim.scene.OBSTACLE_POSE_RANGE` (along, across, yaw each at plus or minus its half range) in a
    fixed order, opposite corners first."""
    from cosurgeon.sim.scene import OBSTACLE_POSE_RANGE, shifted_obstacle_pose

    a, b, w = OBSTACLE_POSE_RANGE
    corners = [(-1, 1, 1), (1, -1, -1), (1, 1, -1), (-1, -1, 1), (1, 1, 1), (-1, -1, -1), (1, -1, 1), (-1, 1, -1)]
    shifts = [(0, 0, 0), *corners]
    out = []
    for k in range(n):
        sa, sb, sw = shifts[k % len(shifts)]
        centre, yaw = shifted_obstacle_pose(layout, sa * a, sb * b, sw * w)
        out.append([float(centre[0]), float(centre[1]), float(yaw)])
    return out


def make_selector(trajectories: Sequence[Trajectory], config: GAILConfig, env_kwargs: dict[str, Any]) -> StartStates:
    """The start selector of ``config.variant`` (:data:`SELECTORS`), built against a probe ``PegTransferEnv``."""
    from cosurgeon.envs.peg_transfer import PegTransferEnv

    probe = PegTransferEnv(**env_kwargs)

    def is_clear(p: NDArray[np.float64], pose: Sequence[float] | None = None) -> bool:
        if pose is not None:
            probe.sim.set_obstacle_pose(pose[:2], pose[2])
        return not probe.sim.obstacle_blocks(p, 0.012)

    poses: list[list[float]] = []
    if probe.obstacle_poses == "random":
        poses = tgail_obstacle_poses(probe.layout, config.tgail_obstacle_poses)
    target_of: Callable[[NDArray[np.floating]], str] | None = None
    targets: tuple[str, ...] = ()
    if probe.target_choice == "random":
        from cosurgeon.envs.peg_transfer import TARGETS

        goals = {t: probe.goal_position(t) for t in TARGETS}

        def target_of(obs: NDArray[np.floating]) -> str:
            goal = np.asarray(obs[OBS_LAYOUT["goal_pos"]], dtype=np.float64)
            return min(goals, key=lambda t: float(np.linalg.norm(goals[t] - goal)))

        targets = TARGETS
    try:
        ctx = SelectorContext(
            trajectories,
            config,
            probe.start_low.tolist(),
            probe.start_high.tolist(),
            is_clear=is_clear,
            obstacle_poses=poses,
            target_of=target_of,
            targets=targets,
        )
        return SELECTORS[config.variant](ctx)
    finally:
        probe.close()
