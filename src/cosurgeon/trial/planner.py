"""Reference-path planners: where the agent would take the tool, for the deviation distance D of eq. (2).

A :class:`PathPlanner` keeps the agent's current reference path and answers ``distance(tip)``; ``plan(...)`` asks it
for a new path from the current state. Two planners:

- :class:`RolloutPlanner`: rolls the agent out in a private clone of the simulation, synchronously. In simulation it
  starts from the robot's exact snapshot; on a real robot (no snapshot) from a start state built from the
  observation (tip pose, jaw, block pose, grasp), which is all a real setup can know.
- :class:`ThreadedPlanner`: runs any planner in a background thread, so that a slow rollout runs beside a real-time
  loop instead of inside one tick. Until the new path is ready, D is measured to the previous one.

:class:`PathUpkeep` decides when to re-plan (:mod:`cosurgeon.control.deviation` gives the rule).
"""

from __future__ import annotations

import copy
import math
import threading
from typing import TYPE_CHECKING, Any, Protocol, runtime_checkable

import numpy as np
from numpy.typing import NDArray

from cosurgeon.control.deviation import DeviationConfig, Polyline
from cosurgeon.envs.observation import OBS_LAYOUT
from cosurgeon.envs.policy import Policy
from cosurgeon.geometry import yaw_from_quaternion

if TYPE_CHECKING:  # the simulator (MuJoCo) is imported by the planner that rolls out, not by this module
    from cosurgeon.sim.peg_transfer import SimState

__all__ = ["PathPlanner", "PathUpkeep", "RolloutPlanner", "ThreadedPlanner", "start_options_from_observation"]


@runtime_checkable
class PathPlanner(Protocol):
    """Keeps the agent's reference path (a polyline of tool-tip positions [m])."""

    generations: int
    """Paths made so far."""

    def plan(self, snapshot: SimState | None, observation: NDArray[np.floating]) -> None:
        """Make a new path from this state: an exact simulator snapshot, or None and the observation (19,)."""
        ...

    def distance(self, tip: NDArray[np.floating]) -> float:
        """D: distance from the tool tip (3,) to the current path [m]."""
        ...

    def at_end(self, tip: NDArray[np.floating]) -> bool:
        """Whether the tool has reached the end of a path that its horizon cut short (the agent had more to do)."""
        ...

    def close(self) -> None:
        """Release the planner's resources."""
        ...


def start_options_from_observation(observation: NDArray[np.floating]) -> dict[str, Any]:
    """``PegTransferEnv.reset`` options that recreate the scene an observation (19,) describes.

    Velocities are not observed, so the block starts at rest; a held block is re-grasped at the tip.
    """
    o = np.asarray(observation, dtype=np.float64)
    opts: dict[str, Any] = {
        "tip_pos": o[OBS_LAYOUT["tip_pos"]].tolist(),
        "tip_yaw": float(o[OBS_LAYOUT["tip_yaw"]][0]),
        "grasped": bool(o[OBS_LAYOUT["grasped"]][0] > 0.5),
    }
    if not opts["grasped"]:
        opts["block_pos"] = o[OBS_LAYOUT["block_pos"]].tolist()
        opts["block_yaw"] = yaw_from_quaternion(o[OBS_LAYOUT["block_quat"]])
        opts["jaw_angle"] = float(o[OBS_LAYOUT["jaw"]][0])
    return opts


def _at_end(tip: NDArray[np.floating], path: Polyline, truncated: bool, margin: float) -> bool:
    """Whether the tip has come to the end of a horizon-cut path: its closest path point lies within ``margin`` of
    the path's end *along* the path [m]. (Measured as a distance to the end point instead, a path that comes back to
    its start would count as finished while the tool is still at its start, and be re-planned at every tick.)"""
    points = path.points
    if not truncated or len(points) < 2:
        return False
    if path.length < 4.0 * margin:
        return False
    _, _, along = path.closest_along(tip)
    return path.length - along <= margin


def _polyline(cache: Polyline | None, points: NDArray[np.floating]) -> Polyline:
    """``cache`` if it was made from ``points`` (the same array), else a new :class:`Polyline` of ``points``."""
    return cache if cache is not None and cache.source is points else Polyline(points)


class RolloutPlanner:
    """The agent's reference path, rolled out in a private clone of the environment.

    Args:
        env_kwargs: keyword arguments of ``PegTransferEnv`` matching the live task (target, obstacle, control_dt,
            max_speed).
        agent: the agent's policy. Unless it is ``stateless`` (:class:`~cosurgeon.agents.policy.Policy`) it is
            deep-copied for each rollout, so the live agent's internal state is not disturbed.
        config: horizon and regeneration rule.
    """

    def __init__(self, env_kwargs: dict[str, Any], agent: Policy, config: DeviationConfig | None = None) -> None:
        from cosurgeon.envs.peg_transfer import PegTransferEnv

        self.config = config or DeviationConfig()
        kwargs: dict[str, Any] = {**env_kwargs, "time_limit": 1e6}
        self.clone = PegTransferEnv(**kwargs)
        self.agent = agent
        self.max_steps = max(1, math.ceil(self.config.horizon_s / self.clone.control_dt - 1e-9))
        self.points: NDArray[np.float64] = np.zeros((0, 3))
        self.truncated = False
        self.generations = 0
        self._path: Polyline | None = None  # self.points, prepared for the per-tick queries

    def plan(self, snapshot: SimState | None, observation: NDArray[np.floating]) -> None:
        """Roll the agent out from ``snapshot`` (``PegTransferSim.get_state()``), or from ``observation``."""
        env = self.clone
        if snapshot is not None:
            env.sim.set_state(snapshot)
            obs = env.observation()
        else:
            obs, _ = env.reset(options=start_options_from_observation(observation))
        policy = self.agent if self.agent.stateless else copy.deepcopy(self.agent)
        policy.reset()
        pts = [obs[:3].astype(np.float64)]
        terminated = False
        for _ in range(self.max_steps):
            obs, _, terminated, _, _ = env.step(policy.act(obs))
            pts.append(obs[:3].astype(np.float64))
            if terminated:
                break
        self.points = np.array(pts)
        self.truncated = not terminated
        self.generations += 1

    def distance(self, tip: NDArray[np.floating]) -> float:
        """D: distance from the tool tip (3,) to the current reference path [m]."""
        self._path = path = _polyline(self._path, self.points)
        return path.closest(tip)[0]

    def at_end(self, tip: NDArray[np.floating]) -> bool:
        """Whether the tip's closest path point is the end of a horizon-cut path (within ``end_margin`` of it, along
        the path).

        A path shorter than four margins (the agent barely moves in its own rollout) has no end to reach: re-planning
        it would give the same path again. Nor has a path that returns to its start while the tip is still there.
        """
        self._path = path = _polyline(self._path, self.points)
        return _at_end(tip, path, self.truncated, self.config.end_margin)

    def close(self) -> None:
        """Release the clone."""
        self.clone.close()


class ThreadedPlanner:
    """Runs a planner's ``plan`` in a background thread; ``distance`` answers from the last finished path.

    The first ``plan`` call waits for its path (there must always be one). A request made while a rollout runs
    replaces any request still waiting; the newest state wins.

    Args:
        inner: the rollout planner to run (its ``points`` are the path). It is used from the worker thread only.
    """

    def __init__(self, inner: RolloutPlanner) -> None:
        self.inner = inner
        self._lock = threading.Lock()
        self._wake = threading.Condition(self._lock)
        self._request: tuple[SimState | None, NDArray[np.floating]] | None = None
        self._points: NDArray[np.float64] = np.zeros((0, 3))
        self._path: Polyline | None = None  # the loop thread's prepared copy of the last finished path
        self._truncated = False
        self._done = 0
        self._stop = False
        self._error: BaseException | None = None
        self.generations = 0
        self._thread = threading.Thread(target=self._run, name="cosurgeon-planner", daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while True:
            with self._wake:
                while self._request is None and not self._stop:
                    self._wake.wait()
                if self._stop:
                    return
                snapshot, obs = self._request  # type: ignore[misc]
                self._request = None
            try:
                self.inner.plan(snapshot, obs)
            except BaseException as exc:  # surfaced on the loop thread by distance()
                with self._wake:
                    self._error = exc
                    self._wake.notify_all()
                return
            with self._wake:
                self._points = np.array(self.inner.points)
                self._truncated = bool(getattr(self.inner, "truncated", False))
                self._done += 1
                self.generations = self._done
                self._wake.notify_all()

    def plan(self, snapshot: SimState | None, observation: NDArray[np.floating]) -> None:
        """Queue a rollout from this state (waits only for the very first path)."""
        with self._wake:
            self._request = (snapshot, np.array(observation))
            self._wake.notify_all()
            if self._done == 0:
                while self._done == 0 and self._error is None:
                    self._wake.wait()
        self._raise()

    def _raise(self) -> None:
        if self._error is not None:
            raise self._error

    def distance(self, tip: NDArray[np.floating]) -> float:
        """D to the last finished path [m]."""
        self._raise()
        self._path = path = _polyline(self._path, self._points)
        return path.closest(tip)[0]

    def at_end(self, tip: NDArray[np.floating]) -> bool:
        """As :meth:`RolloutPlanner.at_end`, on the last finished path."""
        margin = getattr(getattr(self.inner, "config", None), "end_margin", 0.002)
        self._path = path = _polyline(self._path, self._points)
        return _at_end(tip, path, self._truncated, margin)

    def close(self) -> None:
        """Stop the worker thread and close the inner planner."""
        with self._wake:
            self._stop = True
            self._wake.notify_all()
        self._thread.join(timeout=5.0)
        self.inner.close()


class PathUpkeep:
    """When to re-plan: a new task stage (grasp, release, a drop), idle after a correction, or the end of a cut path.

    Args:
        config: the regeneration rule.
        dt: control period [s].
    """

    def __init__(self, config: DeviationConfig, dt: float) -> None:
        self.config = config
        self.dt = dt
        self._idle = 0.0
        self._corrected = False
        self._grasped: bool | None = None
        self._location: str | None = None

    def start(self, grasped: bool, block_location: str) -> None:
        """Note the state the first path was planned from."""
        self._grasped, self._location = grasped, block_location
        self._idle, self._corrected = 0.0, False

    def update(
        self,
        grasped: bool,
        block_location: str,
        human_speed: float,
        tip: NDArray[np.floating],
        planner: PathPlanner,
        clutch: bool = False,
    ) -> str | None:
        """Account one tick; returns why to re-plan now (``"stage"``, ``"idle"``, ``"end"``) or None.

        Args:
            grasped, block_location: the task state after the tick.
            human_speed: the human command's speed this tick [m/s].
            tip: the tool tip after the tick (3,) [m].
            planner: the planner (for ``at_end``).
            clutch: the clutch is pressed: the operator is repositioning the hand, which is not being idle.
        """
        reason: str | None = None
        if grasped != self._grasped or block_location != self._location:
            reason = "stage"
        else:
            if clutch:
                self._idle = 0.0
            elif human_speed <= self.config.idle_speed:
                self._idle += self.dt
            else:
                self._idle = 0.0
                self._corrected = True
            if self._corrected and self._idle >= self.config.idle_regenerate_s:
                reason = "idle"
            elif self.config.regenerate_at_end and planner.at_end(tip):
                reason = "end"
        self._grasped, self._location = grasped, block_location
        if reason is not None:
            self._idle, self._corrected = 0.0, False
        return reason
