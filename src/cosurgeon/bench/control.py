"""``cosurgeon bench control``: the per-tick cost of shared control, physics excluded.

Method. A SUP trial with a simulated surgeon and the agent is run once through
:func:`cosurgeon.trial.loop.run_shared_trial`, untimed, recording every tick's operator context, observation and
deviation distance D. Then each tick's non-physics stages are replayed in order, against fresh copies of the operator,
the agent and the :class:`~cosurgeon.control.controller.SharedController` (the very component the loop runs, not a
copy of its logic), and each stage is timed per tick:

- ``operator``: ``operator.read(context)``;
- ``agent``: ``agent.act(obs)``;
- ``deviation``: D, the distance to the agent's reference path (``planner.distance``);
- ``controller``: ``SharedController.step(human, agent_action, obs, D)`` (tremor filter, clutch, pedal, Table I,
  arbitration, wrist and jaw rules);
- ``safety``: :func:`~cosurgeon.control.safety.bound_command`.

``tick`` is their sum, per tick. Re-planning the reference path is simulation, not per-tick work; it happens on stage
changes (in a background thread with :class:`~cosurgeon.trial.planner.ThreadedPlanner`) and is reported separately
as ``path_regeneration_ms``.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

import numpy as np

from cosurgeon.control.controller import SharedControlConfig, SharedController
from cosurgeon.control.safety import SafetyLimits, bound_command
from cosurgeon.envs.observation import task_view
from cosurgeon.operators.base import HumanCommand, Operator, OperatorContext
from cosurgeon.robots.base import TipPose
from cosurgeon.trial.loop import run_shared_trial
from cosurgeon.trial.planner import RolloutPlanner

__all__ = ["bench_control"]


class _Recorder:
    def __init__(self, inner: Operator) -> None:
        self.inner = inner
        self.contexts: list[OperatorContext] = []

    def connect(self) -> None:
        self.inner.connect()

    def disconnect(self) -> None:
        self.inner.disconnect()

    def reset(self, seed: int | None = None) -> None:
        self.inner.reset(seed)

    def read(self, context: OperatorContext) -> HumanCommand:
        self.contexts.append(context)
        return self.inner.read(context)


def _stats(ns: np.ndarray) -> dict[str, float]:
    ms = ns / 1e6
    return {"p50_ms": float(np.percentile(ms, 50)), "p99_ms": float(np.percentile(ms, 99)), "mean_ms": float(ms.mean())}


STAGES: tuple[str, ...] = ("operator", "agent", "deviation", "controller", "safety")


def bench_control(
    make_operator: Callable[[], Any],
    make_agent: Callable[[SharedControlConfig], Any],
    target: str = "far",
    obstacle: str = "physical",
    seed: int = 0,
    repeats: int = 3,
) -> dict[str, Any]:
    """Measure the per-tick cost of shared control.

    Args:
        make_operator: ``() -> Operator``, a fresh operator each call.
        make_agent: ``(config) -> Policy``, a fresh agent matched to the control period.
        target, obstacle: the trial variant.
        seed: trial seed.
        repeats: replays; the per-tick minimum over the replays is kept (it filters scheduler noise).

    Returns:
        ``tick_*`` and ``controller_step_*`` percentiles [ms], per-stage statistics, and the scene.
    """
    from cosurgeon.robots.sim import SimRobot

    cfg = SharedControlConfig(time_limit=60.0)
    rec = _Recorder(make_operator())
    robot = SimRobot(target, obstacle, cfg.control_dt, cfg.max_speed)
    env_kwargs: dict[str, Any] = {
        "target": target,
        "obstacle": obstacle,
        "control_dt": cfg.control_dt,
        "max_speed": cfg.max_speed,
    }
    agent0 = make_agent(cfg)
    planner = RolloutPlanner(env_kwargs, agent0, cfg.deviation)
    result = run_shared_trial(robot, SharedController("sup", cfg), rec, agent0, planner, seed=seed)
    contexts = rec.contexts[: len(result.log.time)]
    n = len(contexts)
    d_log = np.asarray(result.log.D)
    robot.reset(seed)
    t0 = time.perf_counter()
    planner.plan(robot.snapshot(), robot.observation())
    regen_ms = 1000 * (time.perf_counter() - t0)
    best = _replay(contexts, d_log, make_operator, make_agent, planner, robot, cfg, seed, repeats)
    planner.close()
    robot.close()
    tick = np.sum([best[s] for s in STAGES], axis=0)
    out = _stats(tick)
    step = _stats(best["controller"])
    return {
        "tick_p50_ms": out["p50_ms"],
        "tick_p99_ms": out["p99_ms"],
        "tick_mean_ms": out["mean_ms"],
        "controller_step_p50_ms": step["p50_ms"],
        "controller_step_p99_ms": step["p99_ms"],
        "stages": {s: _stats(best[s]) for s in STAGES},
        "ticks": n,
        "repeats": repeats,
        "control_dt": cfg.control_dt,
        "trial_status": result.status,
        "path_regeneration_ms": regen_ms,
        "path_generations_in_trial": result.path_generations,
        "scene": {"mode": "sup", "target": target, "obstacle": obstacle, "seed": seed},
    }


def _replay(
    contexts: list[OperatorContext],
    d_log: np.ndarray,
    make_operator: Callable[[], Any],
    make_agent: Callable[[SharedControlConfig], Any],
    planner: RolloutPlanner,
    robot: Any,
    cfg: SharedControlConfig,
    seed: int,
    repeats: int,
) -> dict[str, np.ndarray]:
    """Replay a recorded trial's ticks ``repeats`` times; the best time [ns] of each stage at each tick."""
    best = {s: np.full(len(contexts), np.inf) for s in STAGES}
    limits = SafetyLimits(cfg.step_len, cfg.yaw_step, robot.workspace_box)
    setpoints = [TipPose(np.asarray(c.obs[:3], dtype=np.float64), float(c.obs[3])) for c in contexts]
    for _ in range(repeats):
        op, agent = make_operator(), make_agent(cfg)
        op.reset(seed)
        agent.reset()
        controller = SharedController("sup", cfg)
        for i, ctx in enumerate(contexts):
            c0 = time.perf_counter_ns()
            cmd = op.read(ctx)
            c1 = time.perf_counter_ns()
            act = agent.act(ctx.obs)
            c2 = time.perf_counter_ns()
            planner.distance(ctx.obs[:3])
            c3 = time.perf_counter_ns()
            command, _ = controller.step(cmd, act, task_view(ctx.obs, time=ctx.time), float(d_log[i]))
            c4 = time.perf_counter_ns()
            bound_command(setpoints[i], command.dx, command.dyaw, limits)
            c5 = time.perf_counter_ns()
            for s, v in zip(STAGES, (c1 - c0, c2 - c1, c3 - c2, c4 - c3, c5 - c4), strict=True):
                best[s][i] = min(best[s][i], v)
    return best
