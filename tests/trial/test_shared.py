"""Shared-control trials: Table I's authority per mode, pedal, clutch, motion scaling, dropout and logging."""

from __future__ import annotations

import math

import numpy as np
import pytest

from cosurgeon.control.controller import SharedControlConfig
from cosurgeon.control.modes import mode_law
from cosurgeon.errors import ConfigError
from cosurgeon.experts import ScriptedExpert
from cosurgeon.operators.base import HumanCommand, OperatorContext
from cosurgeon.study import metrics
from cosurgeon.trial.loop import run_trial

CFG = SharedControlConfig(control_dt=0.02, time_limit=20.0)


def agent(obstacle: str = "none") -> ScriptedExpert:
    return ScriptedExpert(
        obstacle=obstacle, max_step=CFG.max_speed * CFG.control_dt, max_yaw_step=math.pi / 2 * CFG.control_dt
    )


class Scripted:
    """A test operator: a fixed command per tick from a function of the context."""

    def __init__(self, fn) -> None:
        self.fn = fn
        self.contexts: list[OperatorContext] = []

    def connect(self) -> None: ...
    def disconnect(self) -> None: ...
    def reset(self, seed: int | None = None) -> None: ...

    def read(self, context: OperatorContext) -> HumanCommand:
        self.contexts.append(context)
        return self.fn(context)


def idle() -> Scripted:
    return Scripted(lambda c: HumanCommand())


def test_mode_table() -> None:
    assert mode_law("sup", near=False, pedal_latched=False) == "blend"
    assert mode_law("sup", near=True, pedal_latched=False) == "blend"
    assert mode_law("seg-s", near=False, pedal_latched=False) == "blend"
    assert mode_law("seg-s", near=True, pedal_latched=False) == "human"
    assert mode_law("seg-a", near=False, pedal_latched=False) == "agent"
    assert mode_law("seg-a", near=True, pedal_latched=False) == "human"
    assert mode_law("fc", near=False, pedal_latched=False) == "human"
    assert all(mode_law(m, False, True) == "human" for m in ("sup", "seg-s", "seg-a"))
    with pytest.raises(ConfigError, match="unknown mode"):
        mode_law("auto", False, False)


def test_sup_with_a_passive_operator_is_the_agent_alone() -> None:
    r = run_trial(idle(), agent(), "sup", "far", seed=3, config=CFG)
    assert r.placed and metrics.human_input(r) == 0.0
    assert set(r.log.authority) == {"agent"} and max(r.log.k_alpha) == 0.0
    assert r.path_generations >= 2  # the start, then the grasp (a new stage)
    assert max(r.log.D) < CFG.d_min  # the agent follows its own reference path


def test_seg_modes_hand_over_near_the_target() -> None:
    for mode in ("seg-a", "seg-s"):
        r = run_trial(idle(), agent(), mode, "far", seed=3, config=CFG)
        switches = [e["to"] for e in r.events if e["kind"] == "authority"]
        assert switches[:2] == ["agent", "human"]
        assert not r.placed  # the passive operator never grasps
        tip_final = r.log.tip[-1]
        assert tip_final[2] > 0.02  # parked above the block where the agent handed over


def test_fc_moves_only_with_the_operator_and_scales_the_hand() -> None:
    push = Scripted(lambda c: HumanCommand(dpos=np.array([0.004, 0.0, 0.0])))  # 4 mm of hand per tick
    r = run_trial(
        push,
        None,
        "fc",
        "far",
        seed=0,
        options={"tip_pos": [-0.05, -0.04, 0.05]},
        config=SharedControlConfig(control_dt=0.02, time_limit=0.8, tremor_filter="none"),
    )
    dx = np.asarray(r.log.dx)
    np.testing.assert_allclose(dx[:, 0], 0.0008, atol=1e-12)  # x 0.2 motion scale -> 0.8 mm of tool per tick
    assert r.log.tip[-1][0] - (-0.05) == pytest.approx(0.0008 * len(dx), abs=0.0015)
    assert set(r.log.authority) == {"human"}


def test_clutch_decouples_the_hand() -> None:
    def fn(c: OperatorContext) -> HumanCommand:
        return HumanCommand(dpos=np.array([0.01, 0, 0]), clutch=True)

    r = run_trial(
        Scripted(fn),
        None,
        "fc",
        "far",
        seed=0,
        options={"tip_pos": [-0.05, -0.04, 0.05]},
        config=SharedControlConfig(control_dt=0.02, time_limit=0.8),
    )
    assert np.abs(np.asarray(r.log.dx)).max() < 1e-9
    assert abs(r.log.tip[-1][0] + 0.05) < 5e-4
    assert metrics.clutch_count(r) == 1 and metrics.clutch_time(r) == pytest.approx(0.8)


def test_tremor_filter_removes_hand_tremor_in_fc() -> None:
    rate = 50.0

    def fn(c: OperatorContext) -> HumanCommand:  # 10 Hz, 0.5 mm hand tremor around a still hand
        amp = 5e-4
        t = c.time
        return HumanCommand(
            dpos=np.array([amp * (math.sin(2 * math.pi * 10 * (t + 1 / rate)) - math.sin(2 * math.pi * 10 * t)), 0, 0])
        )

    cfg = SharedControlConfig(control_dt=1 / rate, time_limit=3.0)
    r = run_trial(Scripted(fn), None, "fc", "far", seed=0, options={"tip_pos": [0.0, -0.04, 0.05]}, config=cfg)
    raw = 0.2 * 5e-4  # tool-space tremor amplitude without the filter
    tips = np.asarray(r.log.tip)[int(rate) :, 0]  # after one second of transient
    assert np.ptp(tips) / 2 < 0.2 * raw


def test_pedal_takes_over_at_once() -> None:
    op = Scripted(lambda c: HumanCommand(pedal=c.time >= 1.0))
    r = run_trial(op, agent(), "sup", "far", seed=3, config=CFG)
    pedal = [e for e in r.events if e["kind"] == "pedal"]
    assert len(pedal) == 1 and pedal[0]["time"] == pytest.approx(1.0, abs=CFG.control_dt)
    i = round(1.0 / CFG.control_dt)
    assert set(r.log.authority[i:]) == {"human"} and not r.placed


def test_device_dropout_holds_then_aborts() -> None:
    def fn(c: OperatorContext) -> HumanCommand:
        if c.time < 0.4:
            return HumanCommand(dpos=np.array([0.004, 0, 0]))
        return HumanCommand(dpos=np.array([np.nan, 0, 0]), valid=True)  # garbage from the device

    r = run_trial(
        Scripted(fn),
        None,
        "fc",
        "far",
        seed=0,
        options={"tip_pos": [-0.05, -0.04, 0.05]},
        config=SharedControlConfig(control_dt=0.02, time_limit=5.0, dropout_abort_s=0.5, tremor_filter="none"),
    )
    kinds = [e["kind"] for e in r.events]
    assert "device_dropout" in kinds and kinds[-1] == "abort" and r.status == "aborted"
    assert np.all(np.isfinite(np.asarray(r.log.dx)))
    i = round(0.4 / 0.02)
    np.testing.assert_array_equal(np.asarray(r.log.dx)[i:], 0.0)  # held from the first bad reading on


def test_device_exception_is_caught() -> None:
    def fn(c: OperatorContext) -> HumanCommand:
        raise OSError("USB unplugged")

    r = run_trial(
        Scripted(fn), None, "fc", "far", seed=0, config=SharedControlConfig(control_dt=0.02, dropout_abort_s=0.2)
    )
    assert r.status == "aborted" and r.events[0]["kind"] == "device_error" and "USB" in r.events[0]["error"]


def test_sup_operator_correction_raises_k_and_the_path_regenerates() -> None:
    """The operator pushes the tool sideways for a while, then lets go: k rises with D, then the agent resumes."""

    def fn(c: OperatorContext) -> HumanCommand:
        if 1.0 <= c.time < 2.0:
            return HumanCommand(dpos=np.array([0.0, 0.02, 0.0]))  # 4 mm/tick of tool motion after scaling
        return HumanCommand()

    r = run_trial(Scripted(fn), agent(), "sup", "far", seed=3, config=CFG)
    k = np.asarray(r.log.k_alpha)
    assert k.max() > 0.5 and k[: int(0.9 / CFG.control_dt)].max() == 0.0
    regen = [e for e in r.events if e["kind"] == "path_regenerated" and e["reason"] == "idle"]
    assert regen and regen[0]["time"] >= 2.0 + CFG.deviation.idle_regenerate_s - CFG.control_dt
    assert r.placed and metrics.human_input(r) > 0.01


def test_agent_context_is_passed_to_the_operator() -> None:
    op = idle()
    run_trial(op, agent(), "sup", "close", seed=1, config=SharedControlConfig(control_dt=0.02, time_limit=1.0))
    moving = [c for c in op.contexts if np.linalg.norm(c.agent_velocity) > 0]
    assert moving and all(c.mode == "sup" and c.target == "close" for c in op.contexts)


def test_config_errors() -> None:
    with pytest.raises(ConfigError):
        SharedControlConfig(d_min=0.02, d_max=0.01)
    with pytest.raises(ConfigError, match="needs an agent"):
        run_trial(idle(), None, "sup")


def test_the_hand_over_has_hysteresis_and_does_not_chatter_on_the_near_circle() -> None:
    """A tool that wobbles across the 20 mm circle keeps the operator in charge; beyond 30 mm the agent takes over;
    a new target (the grasp flag changes) starts from the entry radius again. Without hysteresis it chatters."""
    from cosurgeon.control.controller import SharedController
    from cosurgeon.envs.observation import OBS_LAYOUT, task_view

    def obs(dist: float, grasped: bool = False) -> np.ndarray:
        o = np.zeros(19, dtype=np.float32)
        o[OBS_LAYOUT["tip_pos"]] = (0.0, 0.0, 0.03)
        o[OBS_LAYOUT["block_rel"]] = (dist, 0.0, -0.02)  # the tab is dist [m] away horizontally
        o[OBS_LAYOUT["goal_pos"]] = (0.025, 0.0, 0.0)  # 25 mm from the tip
        o[OBS_LAYOUT["grasped"]] = 1.0 if grasped else 0.0
        return o

    wobble = [0.021, 0.019, 0.021, 0.025, 0.029, 0.021, 0.019, 0.022]
    act = np.zeros(5)

    def laws(cfg: SharedControlConfig, dists: list[float], grasped: list[bool] | None = None) -> list[str]:
        c = SharedController("seg-a", cfg)
        flags = grasped or [False] * len(dists)
        views = [task_view(obs(d, g)) for d, g in zip(dists, flags, strict=True)]
        return [c.step(HumanCommand(), act, v, D=0.0)[1].law for v in views]

    with_h = laws(CFG, wobble + [0.031])
    assert with_h == ["agent"] + ["human"] * 7 + ["agent"]
    without = laws(SharedControlConfig(control_dt=0.02, near_exit_radius=0.02), wobble)
    assert without == ["agent", "human", "agent", "agent", "agent", "agent", "human", "agent"]
    # Near the tab, then the block is grasped: the goal 25 mm away is a new target, not near until 20 mm.
    assert laws(CFG, [0.01, 0.01], [False, True]) == ["human", "agent"]
    with pytest.raises(ConfigError, match="near_exit_radius"):
        SharedControlConfig(near_radius=0.02, near_exit_radius=0.01)
