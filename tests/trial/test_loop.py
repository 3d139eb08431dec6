"""The trial loop against any Robot: a kinematic stand-in robot (no MuJoCo) for the loop's own rules, and the
simulated PSM for the in-process backend."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest

from cosurgeon.control.controller import SharedControlConfig, SharedController
from cosurgeon.errors import ConfigError
from cosurgeon.operators.base import HumanCommand, OperatorContext
from cosurgeon.robots.base import Robot, RobotTimeoutError, Stamped, TaskStatus, TipPose
from cosurgeon.trial.loop import run_shared_trial, run_trial

CFG = SharedControlConfig(tremor_filter="none", time_limit=2.0)


class PointRobot:
    """A kinematic tool tip that goes exactly where it is sent; the task succeeds when the tip reaches ``goal``."""

    control_dt = CFG.control_dt
    target, obstacle = "far", "none"
    workspace_box = ((-0.1, -0.065, 0.002), (0.1, 0.065, 0.09))
    max_yaw_rate = math.pi / 2

    def __init__(self, goal: tuple[float, float, float] = (0.03, 0.0, 0.05)) -> None:
        self.goal = np.array(goal)
        self.state = "ENABLED"
        self.sent: list[TipPose] = []
        self.fail_at: int | None = None
        self.disable_at: int | None = None

    def reset(self, seed: int | None = None, options: dict[str, Any] | None = None) -> TaskStatus:
        self.p, self.yaw, self.jaw, self.t = np.array([0.0, 0.0, 0.05]), 0.0, False, 0
        return TaskStatus(block_location="peg0")

    def operating_state(self) -> str:
        return "DISABLED" if self.disable_at is not None and self.t >= self.disable_at else self.state

    def measured_cp(self) -> Stamped:
        return Stamped(TipPose(self.p.copy(), self.yaw), self.t * self.control_dt)

    setpoint_cp = measured_cp

    def measured_jaw(self) -> Stamped:
        return Stamped(0.0 if self.jaw else 0.7, self.t * self.control_dt)

    def observation(self) -> np.ndarray:
        o = np.zeros(19, dtype=np.float32)
        o[0:3] = self.p
        o[12:15] = self.goal - self.p
        o[15:18] = self.goal
        return o

    def servo_cp(self, pose: TipPose) -> None:
        assert np.isfinite(pose.position).all()
        self.sent.append(pose)
        self.p, self.yaw = pose.position.copy(), pose.yaw

    def jaw_servo_jp(self, closed: bool) -> None:
        self.jaw = closed

    def hold(self) -> None: ...

    def tick(self) -> TaskStatus:
        self.t += 1
        if self.fail_at is not None and self.t >= self.fail_at:
            raise RobotTimeoutError("measured_cp is 0.5 s old")
        done = bool(np.linalg.norm(self.p - self.goal) < 1e-4)
        return TaskStatus(success=done, block_location="peg0")

    def snapshot(self) -> Any:
        return None

    def close(self) -> None: ...


class Hand:
    def __init__(self, fn: Any) -> None:
        self.fn = fn

    def connect(self) -> None: ...
    def disconnect(self) -> None: ...
    def reset(self, seed: int | None = None) -> None: ...

    def read(self, context: OperatorContext) -> HumanCommand:
        return self.fn(context)  # type: ignore[no-any-return]


def toward_goal(c: OperatorContext) -> HumanCommand:
    # 5 mm of hand per tick = 1 mm of tool at motion scale 0.2, straight at the goal.
    rel = c.obs[12:15].astype(float)
    n = float(np.linalg.norm(rel))
    return HumanCommand(dpos=rel / n * min(0.005, n / 0.2) if n > 0 else np.zeros(3))


def test_the_point_robot_satisfies_the_protocol() -> None:
    assert isinstance(PointRobot(), Robot)


def test_fc_drives_any_robot_to_the_goal_within_the_speed_bound() -> None:
    robot = PointRobot()
    r = run_shared_trial(robot, SharedController("fc", CFG), Hand(toward_goal), seed=0)
    assert r.status == "success" and r.completion_time == pytest.approx(0.6, abs=0.05)  # 30 mm at 1 mm per tick
    steps = np.diff([p.position for p in robot.sent], axis=0)
    assert np.linalg.norm(steps, axis=1).max() <= CFG.max_speed * CFG.control_dt + 1e-12


def test_a_robot_that_is_not_enabled_gets_no_command_and_the_trial_aborts() -> None:
    robot = PointRobot()
    robot.disable_at = 3
    r = run_shared_trial(robot, SharedController("fc", CFG), Hand(toward_goal), seed=0)
    assert r.status == "aborted" and len(robot.sent) == 3
    assert r.events[-1]["reason"].startswith("robot disabled")


def test_a_robot_timeout_aborts_the_trial_with_its_reason() -> None:
    robot = PointRobot()
    robot.fail_at = 5
    r = run_shared_trial(robot, SharedController("fc", CFG), Hand(toward_goal), seed=0)
    assert r.status == "aborted" and "measured_cp is 0.5 s old" in r.events[-1]["reason"]


def test_a_nan_from_the_device_never_reaches_the_robot() -> None:
    robot = PointRobot()
    r = run_shared_trial(
        robot, SharedController("fc", CFG), Hand(lambda c: HumanCommand(dpos=np.array([np.nan, 0, 0]))), seed=0
    )
    assert r.status == "aborted" and all(np.isfinite(p.position).all() for p in robot.sent)


def test_blended_modes_need_a_planner() -> None:
    with pytest.raises(ConfigError, match="needs a planner"):
        run_shared_trial(PointRobot(), SharedController("sup", CFG), Hand(toward_goal), agent=object())


def test_the_sim_robot_runs_the_same_loop_as_run_trial() -> None:
    from cosurgeon.experts import ScriptedExpert
    from cosurgeon.robots.sim import SimRobot
    from cosurgeon.trial.planner import RolloutPlanner

    cfg = SharedControlConfig(time_limit=20.0)

    def agent() -> ScriptedExpert:
        return ScriptedExpert(max_step=cfg.max_speed * cfg.control_dt, max_yaw_step=math.pi / 2 * cfg.control_dt)

    idle = Hand(lambda c: HumanCommand())
    a = run_trial(idle, agent(), "sup", "far", seed=3, config=cfg)
    robot = SimRobot("far", "none", cfg.control_dt, cfg.max_speed)
    kw = {"target": "far", "obstacle": "none", "control_dt": cfg.control_dt, "max_speed": cfg.max_speed}
    ag = agent()
    b = run_shared_trial(robot, SharedController("sup", cfg), idle, ag, RolloutPlanner(kw, ag, cfg.deviation), seed=3)
    assert a.status == b.status == "success"
    np.testing.assert_array_equal(np.asarray(a.log.tip), np.asarray(b.log.tip))
