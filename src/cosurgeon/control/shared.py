"""Shared control: one trial of an operator and an agent driving a robot in a control mode.

The pieces, each in its own module:

- :class:`~cosurgeon.control.controller.SharedController`: the per-tick logic (tremor filter, clutch, pedal, Table I,
  arbitration, wrist and jaw rules), with no simulator;
- :func:`~cosurgeon.control.safety.bound_command`: the speed, yaw-rate, workspace and finiteness bounds;
- a :class:`~cosurgeon.robots.base.Robot`: the MuJoCo PSM in-process (:class:`~cosurgeon.robots.sim.SimRobot`) or a
  dVRK over CRTK (:class:`~cosurgeon.robots.crtk.CRTKRobot`);
- a :class:`~cosurgeon.control.planner.PathPlanner`: the agent's reference path, for the deviation distance D.

:func:`run_shared_trial` is the loop that joins them; :func:`run_trial` builds them for a simulated trial. Per tick:
read the operator, ask the agent, measure D, step the controller, bound the command, send it, tick the robot, log.
Every authority switch is an event, and every tick is logged in :class:`TrialLog`.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Literal, cast, get_args

import numpy as np
from numpy.typing import NDArray

from cosurgeon.agents.policy import Policy, tell_scene
from cosurgeon.control.controller import SharedControlConfig, SharedController
from cosurgeon.control.modes import MODES, Mode, as_mode, mode_law
from cosurgeon.control.planner import PathPlanner, PathUpkeep, RolloutPlanner, ThreadedPlanner
from cosurgeon.control.safety import SafetyLimits, bound_command
from cosurgeon.errors import ConfigError
from cosurgeon.operators.base import HumanCommand, Operator, OperatorContext
from cosurgeon.robots.base import Robot, RobotTimeoutError

__all__ = [
    "K_ALPHA_LEVELS",
    "MODES",
    "TRIAL_STATUSES",
    "Mode",
    "SharedControlConfig",
    "TrialLog",
    "TrialResult",
    "TrialStatus",
    "k_alpha_level_times",
    "mode_law",
    "record_trials_as_demos",
    "run_shared_trial",
    "run_trial",
    "scene_obstacle_pose",
]

#: How a trial ended (:attr:`TrialResult.status`): the one definition; :data:`TRIAL_STATUSES` lists it.
TrialStatus = Literal["success", "timeout", "aborted"]
TRIAL_STATUSES: tuple[TrialStatus, ...] = get_args(TrialStatus)

#: k_alpha bins for "time spent at each level": agent-led, mostly agent, mostly human, human.
K_ALPHA_LEVELS: tuple[tuple[float, float], ...] = ((0.0, 0.01), (0.01, 0.5), (0.5, 0.99), (0.99, 1.01))


def k_alpha_level_times(k_alpha: Any, dt: float) -> dict[str, float]:
    """Time spent in each :data:`K_ALPHA_LEVELS` bin [s], from per-tick k_alpha values and the tick ``dt`` [s]."""
    k = np.asarray(k_alpha, dtype=float)
    return {f"{lo:.2f}-{hi:.2f}": float(((k >= lo) & (k < hi)).sum() * dt) for lo, hi in K_ALPHA_LEVELS}


@dataclass
class TrialLog:
    """Per-tick arrays of one trial (T ticks). Lengths [m], angles [rad], times [s]."""

    time: list[float] = field(default_factory=list)
    dx_h: list[NDArray[np.float64]] = field(default_factory=list)  # human command after scaling and filter
    dx_a: list[NDArray[np.float64]] = field(default_factory=list)  # agent command
    dx: list[NDArray[np.float64]] = field(default_factory=list)  # executed command (after the safety bounds)
    k_alpha: list[float] = field(default_factory=list)
    D: list[float] = field(default_factory=list)
    authority: list[str] = field(default_factory=list)  # "agent", "shared", "human"
    law: list[str] = field(default_factory=list)  # "blend", "human", "agent"
    clutch: list[bool] = field(default_factory=list)
    pedal: list[bool] = field(default_factory=list)
    hand_path: list[float] = field(default_factory=list)  # master-side hand path while coupled [m]
    human_contribution: list[float] = field(default_factory=list)  # tool motion contributed by the human [m]
    tip: list[NDArray[np.float32]] = field(default_factory=list)
    obs: list[NDArray[np.float32]] = field(default_factory=list)  # observation before each tick's action
    action: list[NDArray[np.float32]] = field(default_factory=list)  # the executed command as an env action (5,)
    final_obs: NDArray[np.float32] | None = None
    rewards: list[float] = field(default_factory=list)

    def arrays(self) -> dict[str, NDArray[Any]]:
        """The log as numpy arrays (for Parquet or NPZ)."""
        return {
            "time": np.asarray(self.time),
            "dx_h": np.asarray(self.dx_h).reshape(-1, 3),
            "dx_a": np.asarray(self.dx_a).reshape(-1, 3),
            "dx": np.asarray(self.dx).reshape(-1, 3),
            "k_alpha": np.asarray(self.k_alpha),
            "D": np.asarray(self.D),
            "authority": np.asarray(self.authority),
            "law": np.asarray(self.law),
            "clutch": np.asarray(self.clutch, dtype=bool),
            "pedal": np.asarray(self.pedal, dtype=bool),
            "hand_path": np.asarray(self.hand_path),
            "human_contribution": np.asarray(self.human_contribution),
            "tip": np.asarray(self.tip).reshape(-1, 3),
        }


@dataclass
class TrialResult:
    """Outcome and metrics of one trial.

    ``human_input`` is the path length of the human command in tool space [m]. ``clutch_time`` is the time with the
    clutch pressed [s], and ``clutch_count`` the number of presses. ``status`` (:data:`TrialStatus`) is
    ``"success"`` (the block reached the goal peg, failures or not), ``"timeout"`` (the time limit passed) or
    ``"aborted"`` (a dropout, the robot, or the user stopped it; ``events`` says why). There is no ``"failed"``: a
    failure (a drop, a collision) is an event of a trial, in ``failures``, not the way it ended.
    """

    mode: Mode
    target: str
    obstacle: str
    seed: int | None
    status: TrialStatus
    completion_time: float
    failures: list[str]
    events: list[dict[str, Any]]
    human_input: float
    human_input_rate: float
    clutch_time: float
    clutch_count: int
    path_length: float
    path_generations: int
    log: TrialLog

    @property
    def placed(self) -> bool:
        """The block reached the goal peg, failures or not. The paper's success (a transfer without failures) is
        :func:`cosurgeon.study.metrics.success`."""
        return self.status == "success"


def scene_obstacle_pose(robot: Any) -> tuple[NDArray[np.float64], float] | None:
    """Where the obstacle of ``robot``'s scene stands: (base centre (3,) [m], yaw [rad]), or None without one.

    The simulated robot knows (its simulator's pose, moved or not); a robot whose scene source publishes
    ``obstacle_pose`` ``[x, y, yaw]`` (the CRTK robot's ``scene()``) says so; otherwise it is the layout's nominal
    pose for ``robot.obstacle`` (:func:`~cosurgeon.sim.scene.obstacle_pose`).
    """
    from cosurgeon.sim.scene import SceneLayout, obstacle_pose

    own = getattr(robot, "obstacle_pose", None)
    if callable(own):  # the simulated robot (SimRobot.obstacle_pose)
        pose: tuple[NDArray[np.float64], float] | None = own()
        return pose
    scene = getattr(robot, "scene", None)
    given = scene().get("obstacle_pose") if callable(scene) else None
    if given is not None:
        try:
            x, y, yaw = (float(v) for v in given)
        except (TypeError, ValueError):
            x = y = yaw = math.nan
        if not all(math.isfinite(v) for v in (x, y, yaw)):
            raise ConfigError(
                f"the scene message's obstacle_pose {given!r} is not 3 finite numbers [x, y, yaw] (m, m, rad); "
                "fix the scene source, or leave the key out to use the layout's pose"
            )
        return np.array([x, y, 0.0]), yaw
    return obstacle_pose(getattr(robot, "layout", None) or SceneLayout(), robot.obstacle)


def run_shared_trial(
    robot: Robot,
    controller: SharedController,
    operator: Operator,
    agent: Policy | None = None,
    planner: PathPlanner | None = None,
    *,
    seed: int | None = None,
    options: dict[str, Any] | None = None,
    realtime: bool = False,
    on_tick: Callable[[Robot, dict[str, Any]], str | None] | None = None,
) -> TrialResult:
    """Run one trial: the loop that joins a robot, the controller, an operator, an agent and a path planner.

    Args:
        robot: the robot backend (it is reset to ``seed`` / ``options`` here, and not closed).
        controller: the shared controller; its mode and config apply (``config.time_limit`` ends the trial).
        operator: the human command source (a device, a replayed log, a simulated surgeon).
        agent: a Policy (``reset()``, ``act(obs)``); unused in ``fc``, may be None there.
        planner: the agent's reference path (needed by the blended law); None: D is NaN and only modes without a
            blend may run.
        seed: the robot's start seed and the operator's trial seed.
        options: an explicit start state for the robot.
        realtime: pace ticks to the wall clock (a simulated robot with a person at a device). A robot that waits for
            its own clock (CRTK) needs no pacing.
        on_tick: optional ``f(robot, tick_info) -> "stop" | None`` after each tick (viewer, HUD); ``"stop"`` ends the
            trial as ``"aborted"``.

    Returns:
        The trial's result, metrics and per-tick log.
    """
    cfg = controller.config
    mode = controller.mode
    if mode != "fc" and agent is None:
        raise ConfigError(f"mode {mode!r} needs an agent")
    if mode in ("sup", "seg-s") and planner is None:
        raise ConfigError(f"mode {mode!r} blends commands by the distance to the agent's path: it needs a planner")
    dt = cfg.control_dt
    step_len = cfg.max_speed * dt
    yaw_step = cfg.max_yaw_rate * dt
    limits = SafetyLimits(step_len, yaw_step, robot.workspace_box)
    task = robot.reset(seed, options)
    operator.reset(seed)
    if agent is not None:
        agent.reset()
        tell_scene(agent, robot.obstacle, scene_obstacle_pose(robot))
    controller.reset()
    obs = robot.observation()
    upkeep: PathUpkeep | None = None
    if planner is not None:
        planner.plan(robot.snapshot(), obs)
        upkeep = PathUpkeep(cfg.deviation, dt)
        upkeep.start(task.grasped, task.block_location)

    log = TrialLog()
    events: list[dict[str, Any]] = []
    failures: list[str] = []
    status: TrialStatus = "timeout"
    acting = agent if mode != "fc" else None
    max_ticks = math.ceil(cfg.time_limit / dt - 1e-9)
    wall0 = time.perf_counter()
    for tick in range(max_ticks):
        t = tick * dt
        state = robot.operating_state()
        if state != "ENABLED":
            status = "aborted"
            events.append({"kind": "abort", "time": t, "reason": f"robot {state.lower()}: no command sent"})
            break
        ctx = OperatorContext(
            time=t,
            dt=dt,
            obs=obs,
            mode=mode,
            authority=controller.authority or "human",
            agent_velocity=controller.agent_velocity,
            motion_scale=cfg.motion_scale,
            target=robot.target,
            obstacle=robot.obstacle,
        )
        try:
            cmd = operator.read(ctx)
        except Exception as exc:  # a device must never crash the control loop
            cmd = HumanCommand(valid=False)
            events.append({"kind": "device_error", "time": t, "error": f"{type(exc).__name__}: {exc}"})
        action_a = acting.act(obs) if acting is not None else None
        D = planner.distance(obs[:3]) if planner is not None else math.nan
        command, rec = controller.step(cmd, action_a, obs, D)
        events.extend(rec.events)
        if rec.abort is not None:
            status = "aborted"
            break

        action = np.zeros(5, dtype=np.float32)
        action[4] = -1.0 if command.jaw_closed else 1.0
        if command.hold:
            robot.hold()
            dx = np.zeros(3)
        else:
            setpoint = robot.setpoint_cp().value
            safe = bound_command(setpoint, command.dx, command.dyaw, limits)
            if "workspace" in safe.limited:
                target = [float(v) for v in setpoint.position + command.dx]
                events.append({"kind": "workspace", "time": t, "target": target})
                failures.append("workspace")
            robot.servo_cp(safe.pose)
            dx = safe.dx
            action[:3] = dx / step_len
            action[3] = safe.dyaw / yaw_step
        robot.jaw_servo_jp(command.jaw_closed)
        log.obs.append(obs.copy())
        log.action.append(action)
        try:
            task = robot.tick()
        except RobotTimeoutError as exc:
            status = "aborted"
            events.append({"kind": "abort", "time": t, "reason": f"robot: {exc}"})
            break
        obs = robot.observation()
        log.rewards.append(1.0 if task.success else 0.0)
        log.final_obs = obs.copy()
        failures.extend(task.failures)
        events.extend(task.events)

        log.time.append(t)
        log.dx_h.append(rec.dx_h)
        log.dx_a.append(rec.dx_a)
        log.dx.append(dx)
        log.k_alpha.append(rec.k_alpha)
        log.D.append(D)
        log.authority.append(rec.authority)
        log.law.append(rec.law)
        log.clutch.append(rec.clutch)
        log.pedal.append(rec.pedal)
        log.hand_path.append(rec.hand_path)
        log.human_contribution.append(rec.human_contribution)
        log.tip.append(obs[:3].copy())

        if planner is not None and upkeep is not None:
            speed = math.sqrt(float(rec.dx_h @ rec.dx_h)) / dt
            reason = upkeep.update(task.grasped, task.block_location, speed, obs[:3], planner, rec.clutch)
            if reason is not None:
                planner.plan(robot.snapshot(), obs)
                events.append({"kind": "path_regenerated", "time": t + dt, "reason": reason})
        if on_tick is not None:
            verdict = on_tick(
                robot,
                {
                    "time": t + dt,
                    "mode": mode,
                    "k_alpha": rec.k_alpha,
                    "D": D,
                    "authority": rec.authority,
                    "clutch": rec.clutch,
                    "pedal": controller.pedal_latched,
                    "stage": task.stage,
                },
            )
            if verdict == "stop":
                status = "aborted"
                events.append({"kind": "abort", "time": t + dt, "reason": "stopped by the user"})
                break
        if realtime:
            lag = (tick + 1) * dt - (time.perf_counter() - wall0)
            if lag > 0:
                time.sleep(lag)
        if task.success:
            status = "success"
            break

    return _result(robot, mode, seed, status, failures, events, log, dt, planner)


def _result(
    robot: Robot,
    mode: Mode,
    seed: int | None,
    status: TrialStatus,
    failures: list[str],
    events: list[dict[str, Any]],
    log: TrialLog,
    dt: float,
    planner: PathPlanner | None,
) -> TrialResult:
    arr = log.arrays()
    n_ticks = len(log.time)
    completion = n_ticks * dt
    human_input = float(np.linalg.norm(arr["dx_h"], axis=1).sum()) if n_ticks else 0.0
    clutch = arr["clutch"]
    presses = int(np.sum(clutch[1:] & ~clutch[:-1]) + clutch[0]) if n_ticks else 0
    return TrialResult(
        mode=mode,
        target=robot.target,
        obstacle=robot.obstacle,
        seed=seed,
        status=status,
        completion_time=completion,
        failures=failures,
        events=events,
        human_input=human_input,
        human_input_rate=human_input / completion if completion > 0 else 0.0,
        clutch_time=float(clutch.sum()) * dt,
        clutch_count=presses,
        path_length=float(np.linalg.norm(np.diff(arr["tip"], axis=0), axis=1).sum()) if n_ticks > 1 else 0.0,
        path_generations=planner.generations if planner is not None else 0,
        log=log,
    )


def run_trial(
    operator: Operator,
    agent: Policy | None,
    mode: Mode | str,
    target: str = "far",
    obstacle: str = "none",
    seed: int | None = None,
    options: dict[str, Any] | None = None,
    config: SharedControlConfig | None = None,
    realtime: bool = False,
    on_tick: Callable[[Robot, dict[str, Any]], str | None] | None = None,
    robot: Robot | None = None,
) -> TrialResult:
    """Run one trial: on a new simulated PSM (:class:`~cosurgeon.robots.sim.SimRobot`), or on ``robot``.

    It builds the controller and, for the blended modes, a :class:`~cosurgeon.control.planner.RolloutPlanner`
    for the agent's reference path, then calls :func:`run_shared_trial`.

    Args:
        operator: the human command source (a device or a simulated surgeon).
        agent: a Policy (``reset()``, ``act(obs)``); unused in ``fc``, may be None there.
        mode: a :data:`~cosurgeon.control.modes.Mode`: ``"sup"``, ``"seg-s"``, ``"seg-a"`` or ``"fc"`` (text, e.g.
            from a command line, is checked here).
        target, obstacle: the task variant (a given ``robot`` brings its own).
        seed: start seed and the operator's trial seed.
        options: explicit start state.
        config: shared-control settings.
        realtime: pace ticks to the wall clock (for a person at a device).
        on_tick: optional callback ``f(robot, tick_info)`` after each tick; ``"stop"`` aborts the trial.
        robot: drive this robot (e.g. a CRTK arm) instead of a new simulated one; it is not closed here. Its
            reference paths are then planned in a background thread (:class:`ThreadedPlanner`).

    Returns:
        The trial's result, metrics and per-tick log.
    """
    cfg = config or SharedControlConfig()
    mode = as_mode(mode)
    if mode != "fc" and agent is None:
        raise ConfigError(f"mode {mode!r} needs an agent")
    own = robot is None
    if robot is None:
        from cosurgeon.robots.sim import SimRobot

        robot = cast(Robot, SimRobot(target, obstacle, cfg.control_dt, cfg.max_speed, cfg.time_limit))
    planner: PathPlanner | None = None
    if mode in ("sup", "seg-s") and agent is not None:  # (an agent is there: checked above)
        env_kwargs = {
            "target": robot.target,
            "obstacle": robot.obstacle,
            "control_dt": cfg.control_dt,
            "max_speed": cfg.max_speed,
        }
        planner = RolloutPlanner(env_kwargs, agent, cfg.deviation)
        if not own:
            # A robot on its own clock must not wait for a rollout inside a tick: plan beside the loop.
            planner = ThreadedPlanner(planner)
    try:
        return run_shared_trial(
            robot,
            SharedController(mode, cfg),
            operator,
            agent,
            planner,
            seed=seed,
            options=options,
            realtime=realtime,
            on_tick=on_tick,
        )
    finally:
        if planner is not None:
            planner.close()
        if own:
            robot.close()


def record_trials_as_demos(out: Any, results: list[TrialResult], operator_name: str, overwrite: bool = False) -> Any:
    """Write shared-control trials as a demonstration set, through the same writer as the expert recorder.

    Each trial becomes one episode: the observations and the executed actions (the arbitrated command). All trials
    must share the target and obstacle. Returns the sidecar record.
    """
    from pathlib import Path

    from cosurgeon.data.demos import DemoFileError, write_demos
    from cosurgeon.errors import require

    episode_buffer = require("minari.data_collector.episode_buffer", "learn", what="recording trials as demos")
    EpisodeBuffer = episode_buffer.EpisodeBuffer

    out = Path(out)
    if not results:
        raise DemoFileError("no trials to record")
    if out.exists() and any(out.iterdir()) and not overwrite:
        raise DemoFileError(f"{out} already exists and is not empty; choose another directory")
    variants = {(r.target, r.obstacle) for r in results}
    if len(variants) != 1:
        raise DemoFileError(f"trials mix variants {sorted(variants)}; record one target/obstacle per set")
    buffers: list[Any] = []
    episodes: list[dict[str, Any]] = []
    for i, r in enumerate(results):
        if not r.log.action or r.log.final_obs is None:
            continue
        t = len(r.log.action)
        terminated = [False] * t
        terminated[-1] = r.status == "success"
        buffers.append(
            EpisodeBuffer(
                id=len(buffers),
                seed=r.seed,
                observations=[*r.log.obs, r.log.final_obs],
                actions=list(r.log.action),
                rewards=list(r.log.rewards),
                terminations=terminated,
                truncations=[False] * (t - 1) + [not terminated[-1]],
            )
        )
        episodes.append(
            {
                "seed": r.seed,
                "options": {},
                "success": r.placed,
                "steps": t,
                "mode": r.mode,
                "status": r.status,
                "failures": r.failures,
                "trial": i,
            }
        )
    target, obstacle = variants.pop()
    return write_demos(
        out,
        buffers,
        {"target": target, "obstacle": obstacle},
        f"shared control: {operator_name}",
        f"Shared-control trials by {operator_name}",
        "trial --record-demos",
        {"target": target, "obstacle": obstacle, "operator": operator_name},
        results[0].seed,
        episodes=episodes,
    )
