"""The trial loop: one operator and one agent driving a robot in a control mode, tick by tick.

The pieces, each in its own module:

- :class:`~cosurgeon.control.controller.SharedController`: the per-tick logic (tremor filter, clutch, pedal, Table I,
  arbitration, wrist and jaw rules), with no simulator;
- :func:`~cosurgeon.control.safety.bound_command`: the speed, yaw-rate, workspace and finiteness bounds;
- a :class:`~cosurgeon.robots.base.Robot`: the MuJoCo PSM in-process (:class:`~cosurgeon.robots.sim.SimRobot`) or a
  dVRK over CRTK (:class:`~cosurgeon.robots.crtk.CRTKRobot`);
- a :class:`~cosurgeon.trial.planner.PathPlanner`: the agent's reference path, for the deviation distance D.

:func:`run_shared_trial` is the loop that joins them; :func:`run_trial` builds them for a simulated trial. Per tick:
build the task view from the robot, read the operator, ask the agent, measure D, step the controller, bound the
command, send it, tick the robot, log. The loop's tick counter is the trial's one clock and ``config.time_limit`` its
one time limit. Every authority switch is an event, and every tick is logged in :class:`~cosurgeon.trial.log.TrialLog`.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from typing import Any, cast

import numpy as np
from numpy.typing import NDArray

from cosurgeon.control.controller import RobotCommand, SharedControlConfig, SharedController, TickRecord
from cosurgeon.control.modes import Mode, as_mode
from cosurgeon.control.safety import SafetyLimits, bound_command
from cosurgeon.envs.observation import task_view
from cosurgeon.envs.policy import Policy, tell_scene
from cosurgeon.errors import ConfigError
from cosurgeon.operators.base import HumanCommand, Operator, OperatorContext
from cosurgeon.robots.base import Robot, RobotTimeoutError, TaskStatus
from cosurgeon.task import TaskView
from cosurgeon.trial.log import TrialLog, TrialResult, TrialStatus
from cosurgeon.trial.planner import PathPlanner, PathUpkeep, RolloutPlanner, ThreadedPlanner

__all__ = ["OnTick", "run_shared_trial", "run_trial", "scene_obstacle_pose"]

#: ``f(robot, tick_info) -> "stop" | None``, called after each tick (viewer, HUD); ``"stop"`` aborts the trial.
OnTick = Callable[[Robot, dict[str, Any]], str | None]


def scene_obstacle_pose(robot: Robot) -> tuple[NDArray[np.float64], float] | None:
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
    on_tick: OnTick | None = None,
    limits: SafetyLimits | None = None,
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
        limits: the safety bound's limits; None (default): the config's speed and yaw-rate caps per tick and the
            robot's workspace. Other limits are for diagnostics (docs/learning.md, "Why the loop breaks them").

    Returns:
        The trial's result, events and per-tick log.
    """
    mode = controller.mode
    if mode != "fc" and agent is None:
        raise ConfigError(f"mode {mode!r} needs an agent")
    if mode in ("sup", "seg-s") and planner is None:
        raise ConfigError(f"mode {mode!r} blends commands by the distance to the agent's path: it needs a planner")
    run = _TrialRun(robot, controller, operator, agent, planner, on_tick, limits)
    run.start(seed, options)
    dt = controller.config.control_dt
    status: TrialStatus = "timeout"
    wall0 = time.perf_counter()
    for tick in range(math.ceil(controller.config.time_limit / dt - 1e-9)):
        ended = run.tick(tick * dt)
        if ended is None and realtime:
            lag = (tick + 1) * dt - (time.perf_counter() - wall0)
            if lag > 0:
                time.sleep(lag)
        if ended is None and run.task.success:
            ended = "success"
        if ended is not None:
            status = ended
            break
    return TrialResult(
        mode=mode,
        target=robot.target,
        obstacle=robot.obstacle,
        seed=seed,
        status=status,
        dt=dt,
        events=run.events,
        path_generations=planner.generations if planner is not None else 0,
        log=run.log,
    )


class _TrialRun:
    """The state of one trial in progress: the latest observation and status, the log, the events (failures are the
    events of a failure kind: :attr:`TrialResult.failures`)."""

    def __init__(
        self,
        robot: Robot,
        controller: SharedController,
        operator: Operator,
        agent: Policy | None,
        planner: PathPlanner | None,
        on_tick: OnTick | None,
        limits: SafetyLimits | None = None,
    ) -> None:
        self.robot, self.controller, self.operator, self.agent = robot, controller, operator, agent
        self.planner, self.on_tick = planner, on_tick
        self.cfg = controller.config
        self.acting = agent if controller.mode != "fc" else None
        self.limits = limits or SafetyLimits(self.cfg.step_len, self.cfg.yaw_step, robot.workspace_box)
        self.log = TrialLog()
        self.events: list[dict[str, Any]] = []
        self.upkeep: PathUpkeep | None = None

    def start(self, seed: int | None, options: dict[str, Any] | None) -> None:
        """Reset the robot, the operator, the agent and the controller; plan the first reference path."""
        robot = self.robot
        self.task: TaskStatus = robot.reset(seed, options)
        self.operator.reset(seed)
        if self.agent is not None:
            self.agent.reset()
            tell_scene(self.agent, robot.obstacle, scene_obstacle_pose(robot))
        self.controller.reset()
        self.obs: NDArray[np.float32] = robot.observation()
        if self.planner is not None:
            self.planner.plan(robot.snapshot(), self.obs)
            self.upkeep = PathUpkeep(self.cfg.deviation, self.cfg.control_dt)
            self.upkeep.start(self.task.grasped, self.task.block_location)

    def _view(self, t: float) -> tuple[TaskView, NDArray[np.float32]]:
        """The tick's task view at time ``t`` [s] (its tip from ``measured_cp``), and that tip as float32 (3,)."""
        view = task_view(self.obs, self.robot.measured_cp().value.position, t)
        return view, np.array(view.tip, dtype=np.float32)

    def tick(self, t: float) -> TrialStatus | None:
        """One control tick starting at ``t`` [s]; returns how the trial ended, or None while it goes on."""
        robot, log = self.robot, self.log
        state = robot.operating_state()
        if state != "ENABLED":
            self.events.append({"kind": "abort", "time": t, "reason": f"robot {state.lower()}: no command sent"})
            return "aborted"
        view, tip = self._view(t)
        cmd = self._read_operator(t)
        action_a = self.acting.act(self.obs) if self.acting is not None else None
        D = self.planner.distance(tip) if self.planner is not None else math.nan
        command, rec = self.controller.step(cmd, action_a, view, D)
        self.events.extend(rec.events)
        if rec.abort is not None:
            return "aborted"
        dx, action = self._send(command, t)
        robot.jaw_servo_jp(command.jaw_closed)
        log.obs.append(self.obs.copy())
        log.action.append(action)
        try:
            self.task = task = robot.tick()
        except RobotTimeoutError as exc:
            self.events.append({"kind": "abort", "time": t, "reason": f"robot: {exc}"})
            return "aborted"
        self.obs = robot.observation()
        log.rewards.append(1.0 if task.success else 0.0)
        log.final_obs = self.obs.copy()
        self.events.extend(task.events)
        self._log(t, rec, D, dx)
        self._keep_path(t, rec)
        if self.on_tick is not None and self._tell(t, rec, D) == "stop":
            self.events.append({"kind": "abort", "time": t + self.cfg.control_dt, "reason": "stopped by the user"})
            return "aborted"
        return None

    def _read_operator(self, t: float) -> HumanCommand:
        cfg, controller = self.cfg, self.controller
        ctx = OperatorContext(
            time=t,
            dt=cfg.control_dt,
            obs=self.obs,
            mode=controller.mode,
            authority=controller.authority or "human",
            agent_velocity=controller.agent_velocity,
            motion_scale=cfg.motion_scale,
            target=self.robot.target,
            obstacle=self.robot.obstacle,
        )
        try:
            return self.operator.read(ctx)
        except Exception as exc:  # a device must never crash the control loop
            self.events.append({"kind": "device_error", "time": t, "error": f"{type(exc).__name__}: {exc}"})
            return HumanCommand(valid=False)

    def _send(self, command: RobotCommand, t: float) -> tuple[NDArray[np.float64], NDArray[np.float32]]:
        """Bound the command and send it; returns the executed increment [m] and the command as an env action."""
        robot = self.robot
        if command.hold:
            robot.hold()
            return np.zeros(3), self.cfg.codec.encode(np.zeros(3), 0.0, command.jaw_closed)
        setpoint = robot.setpoint_cp().value
        safe = bound_command(setpoint, command.dx, command.dyaw, self.limits)
        if "workspace" in safe.limited:
            target = [float(v) for v in setpoint.position + command.dx]
            self.events.append({"kind": "workspace", "time": t, "target": target})
        robot.servo_cp(safe.pose)
        return safe.dx, self.cfg.codec.encode(safe.dx, safe.dyaw, command.jaw_closed)

    def _log(self, t: float, rec: TickRecord, D: float, dx: NDArray[np.float64]) -> None:
        log = self.log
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
        log.tip.append(self.obs[:3].copy())

    def _keep_path(self, t: float, rec: TickRecord) -> None:
        """Re-plan the agent's reference path when the upkeep rule asks for it (a new stage, a stale path)."""
        if self.planner is None or self.upkeep is None:
            return
        speed = math.sqrt(float(rec.dx_h @ rec.dx_h)) / self.cfg.control_dt
        task = self.task
        reason = self.upkeep.update(task.grasped, task.block_location, speed, self.obs[:3], self.planner, rec.clutch)
        if reason is not None:
            self.planner.plan(self.robot.snapshot(), self.obs)
            self.events.append({"kind": "path_regenerated", "time": t + self.cfg.control_dt, "reason": reason})

    def _tell(self, t: float, rec: TickRecord, D: float) -> str | None:
        assert self.on_tick is not None
        info = {
            "time": t + self.cfg.control_dt,
            "mode": self.controller.mode,
            "k_alpha": rec.k_alpha,
            "D": D,
            "authority": rec.authority,
            "clutch": rec.clutch,
            "pedal": self.controller.pedal_latched,
            "stage": self.task.stage,
        }
        return self.on_tick(self.robot, info)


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
    on_tick: OnTick | None = None,
    robot: Robot | None = None,
    sim_kwargs: dict[str, Any] | None = None,
    limits: SafetyLimits | None = None,
) -> TrialResult:
    """Run one trial: on a new simulated PSM (:class:`~cosurgeon.robots.sim.SimRobot`), or on ``robot``.

    It builds the controller and, for the blended modes, a :class:`~cosurgeon.trial.planner.RolloutPlanner`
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
        sim_kwargs: further ``PegTransferEnv`` arguments for the new simulated robot and for the reference path's
            clone of it (e.g. ``max_tracking_error``); None (default): none. Not with ``robot``.
        limits: the safety bound's limits (:func:`run_shared_trial`); None (default): the config's.

    Returns:
        The trial's result, metrics and per-tick log.
    """
    cfg = config or SharedControlConfig()
    mode = as_mode(mode)
    if mode != "fc" and agent is None:
        raise ConfigError(f"mode {mode!r} needs an agent")
    own = robot is None
    extra = dict(sim_kwargs or {})
    if extra and not own:
        raise ConfigError("sim_kwargs configure the simulated robot run_trial builds; a given robot brings its own")
    if robot is None:
        from cosurgeon.robots.sim import SimRobot

        robot = cast(Robot, SimRobot(target, obstacle, cfg.control_dt, cfg.max_speed, **extra))
    planner: PathPlanner | None = None
    if mode in ("sup", "seg-s") and agent is not None:  # (an agent is there: checked above)
        env_kwargs = {
            "target": robot.target,
            "obstacle": robot.obstacle,
            "control_dt": cfg.control_dt,
            "max_speed": cfg.max_speed,
            **extra,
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
            limits=limits,
        )
    finally:
        if planner is not None:
            planner.close()
        if own:
            robot.close()
