"""The shared controller's per-tick logic, without a simulator: Table I, the pedal, the clutch, dropouts, the
arbiter seam, the wrist and jaw rules, and the safety bound."""

from __future__ import annotations

import dataclasses
import math
import subprocess
import sys

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from cosurgeon.control.controller import SharedControlConfig, SharedController
from cosurgeon.control.modes import mode_law
from cosurgeon.control.safety import SafetyLimits, bound_command
from cosurgeon.envs.observation import task_view
from cosurgeon.errors import ConfigError
from cosurgeon.operators.base import HumanCommand
from cosurgeon.robots.base import TipPose
from cosurgeon.task import TaskView

CFG = SharedControlConfig(tremor_filter="none")
STEP = CFG.max_speed * CFG.control_dt  # 1 mm per tick at full agent speed


def obs(tip=(0.0, 0.0, 0.05), tab=(0.05, 0.0, 0.01), goal=(-0.05, 0.0, 0.02), grasped=False) -> TaskView:
    o = np.zeros(19, dtype=np.float32)
    o[0:3] = tip
    o[12:15] = np.asarray(tab) - np.asarray(tip)
    o[15:18] = goal
    o[18] = 1.0 if grasped else 0.0
    return task_view(o)


def at(view: TaskView, tick: int, dt: float = CFG.control_dt) -> TaskView:
    """``view`` at the start of tick ``tick`` of the trial's clock."""
    return dataclasses.replace(view, time=tick * dt)


FAR = obs()  # 50 mm from the tab: approaching
NEAR = obs(tip=(0.045, 0.0, 0.02))  # 5 mm from the tab: pick and place
RIGHT = np.array([1.0, 0.0, 0.0, 0.0, 1.0])  # agent: +x at full speed, jaw open
HAND = HumanCommand(dpos=np.array([0.0, 0.005, 0.0]))  # 5 mm of hand motion in y -> 1 mm of tool motion


def test_the_controller_needs_no_simulator() -> None:
    code = (
        "import sys, numpy as np\n"
        "from cosurgeon.control.controller import SharedController\n"
        "from cosurgeon.control.safety import bound_command\n"
        "from cosurgeon.operators.base import HumanCommand\n"
        "from cosurgeon.task import TaskView\n"
        "v = TaskView((0.0, 0.0, 0.0), 0.0, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), False)\n"
        "c = SharedController('sup'); c.step(HumanCommand(), np.zeros(5), v, 0.0)\n"
        "print('mujoco' in sys.modules)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


@pytest.mark.parametrize(
    ("mode", "o", "law"),
    [
        ("sup", FAR, "blend"),
        ("sup", NEAR, "blend"),
        ("seg-s", FAR, "blend"),
        ("seg-s", NEAR, "human"),
        ("seg-a", FAR, "agent"),
        ("seg-a", NEAR, "human"),
        ("fc", FAR, "human"),
    ],
)
def test_table_one(mode: str, o: TaskView, law: str) -> None:
    c = SharedController(mode, CFG)
    cmd, rec = c.step(HAND, RIGHT, o, D=0.0)
    assert rec.law == law == mode_law(mode, o is NEAR, False)
    expected = {
        "blend": np.array([STEP, 0.001, 0.0]),  # eq. (1) at k = 0: dx_h + dx_a
        "human": np.array([0.0, 0.001, 0.0]),
        "agent": np.array([STEP, 0.0, 0.0]),
    }[law]
    np.testing.assert_allclose(cmd.dx, expected, atol=1e-12)


def test_eq1_weights_follow_the_deviation() -> None:
    c = SharedController("sup", CFG)
    _, near = c.step(HAND, RIGHT, FAR, D=0.0)
    _, mid = c.step(HAND, RIGHT, FAR, D=0.5 * (CFG.d_min + CFG.d_max))
    cmd, far = c.step(HAND, RIGHT, FAR, D=1.0)
    assert (near.k_alpha, far.k_alpha) == (0.0, 1.0) and mid.k_alpha == pytest.approx(0.5)
    np.testing.assert_allclose(cmd.dx, 2.0 * np.array([0.0, 0.001, 0.0]))  # (1 + 1) dx_h + 0 dx_a
    assert far.human_contribution == pytest.approx(0.002)


def test_the_arbiter_seam_selects_the_law() -> None:
    switch = SharedController("sup", SharedControlConfig(tremor_filter="none", arbiter="switch"))
    cmd, _ = switch.step(HAND, RIGHT, FAR, D=0.013)  # past the 12.5 mm mid-point: the human alone
    np.testing.assert_allclose(cmd.dx, [0.0, 0.001, 0.0])
    fixed = SharedController("sup", SharedControlConfig(tremor_filter="none", arbiter="fixed", arbiter_alpha=0.25))
    cmd, _ = fixed.step(HAND, RIGHT, FAR, D=0.0)
    np.testing.assert_allclose(cmd.dx, [0.75 * STEP, 0.25 * 0.001, 0.0])
    with pytest.raises(ConfigError, match="unknown arbiter"):
        SharedControlConfig(arbiter="vote")
    with pytest.raises(ConfigError, match="alpha"):
        SharedControlConfig(arbiter="fixed", arbiter_alpha=2.0)


def test_the_pedal_takes_over_for_good() -> None:
    c = SharedController("sup", CFG)
    _, rec = c.step(HumanCommand(pedal=True), RIGHT, FAR, D=0.0)
    assert rec.law == "human" and rec.pedal_latched and [e["kind"] for e in rec.events].count("pedal") == 1
    cmd, rec = c.step(HumanCommand(), RIGHT, FAR, D=0.0)  # pedal released: still manual
    assert rec.law == "human" and not cmd.dx.any()


def test_clutch_decouples_the_hand_and_pauses_the_robot() -> None:
    pausing = SharedController("sup", SharedControlConfig(tremor_filter="none", clutch_pauses=True))
    cmd, rec = pausing.step(HumanCommand(dpos=np.array([0.01, 0, 0]), clutch=True), RIGHT, FAR, D=0.0)
    assert cmd.hold and not cmd.dx.any() and rec.hand_path == 0.0 and rec.human_contribution == 0.0
    going_on = SharedController("sup", SharedControlConfig(tremor_filter="none", clutch_pauses=False))
    cmd, rec = going_on.step(HumanCommand(dpos=np.array([0.01, 0, 0]), clutch=True), RIGHT, FAR, D=0.0)
    assert not cmd.hold
    np.testing.assert_allclose(cmd.dx, [STEP, 0, 0])  # the agent goes on; the hand moved nothing


def test_a_dropout_holds_and_aborts_after_the_limit() -> None:
    cfg = SharedControlConfig(tremor_filter="none", dropout_abort_s=0.1)  # 5 ticks at 50 Hz
    c = SharedController("sup", cfg)
    bad = HumanCommand(dpos=np.array([math.nan, 0, 0]))
    aborts = []
    for i in range(6):
        cmd, rec = c.step(bad if i < 5 else HumanCommand(valid=False), RIGHT, at(FAR, i), D=0.0)
        assert cmd.hold and not cmd.dx.any()
        aborts.append(rec.abort)
    assert aborts[:5] == [None] * 5 and aborts[5] == "device dropout"
    c.reset()
    c.step(HumanCommand(valid=False), RIGHT, at(FAR, 0), D=0.0)
    _, rec = c.step(HAND, RIGHT, at(FAR, 1), D=0.0)
    assert [e["kind"] for e in rec.events] == ["device_restored"]


def test_jaw_rules() -> None:
    closed_agent = np.array([0.0, 0.0, 0.0, 0.0, -1.0])
    open_agent = np.array([0.0, 0.0, 0.0, 0.0, 1.0])

    def run(rule: str, script: list[tuple[bool, np.ndarray, float]]) -> list[tuple[bool, str]]:
        c = SharedController("sup", SharedControlConfig(tremor_filter="none", jaw_rule=rule))
        out = []
        for jaw_h, a, d in script:
            _, rec = c.step(HumanCommand(jaw_closed=jaw_h), a, FAR, D=d)
            out.append((rec.jaw_closed, rec.jaw_by))
        return out

    # The agent closes; the operator (k = 0) then opens its gripper: under "leader" the agent keeps it closed, under
    # "last-change" the operator's request wins until the agent asks for a change itself.
    script = [
        (False, open_agent, 0.0),
        (False, closed_agent, 0.0),
        (True, closed_agent, 0.0),
        (False, closed_agent, 0.0),
    ]
    assert [j for j, _ in run("leader", script)] == [False, True, True, True]
    assert run("last-change", script) == [(False, "agent"), (True, "agent"), (True, "agent"), (False, "human")]
    assert [j for j, _ in run("human", script)] == [False, False, True, False]


def test_in_the_seg_modes_the_jaw_is_the_operators_near_the_target_and_held_during_a_movement() -> None:
    """SEG-S and SEG-A give picking up and placing down to the operator near the target (Sec. III-A). ``hold``: while
    the agent drives (SEG-A's carrying segment) or blends (SEG-S's), neither an agent nor a hands-off operator that
    opens the gripper opens the jaws; near the target the operator's jaw is executed. ``operator`` (r4-r5) executes
    the operator's throughout, ``law`` (r3) the agent's where it drives. SUP keeps its jaw rule."""
    carried = obs(tip=(0.0, 0.0, 0.05), grasped=True)  # holding the block, 50 mm from the goal peg: a movement
    at_goal = obs(tip=(-0.045, 0.0, 0.05), grasped=True)  # 5 mm from the goal peg: the operator's
    closed_agent, open_agent = np.array([0.0, 0.0, 0.0, 0.0, -1.0]), np.array([0.0, 0.0, 0.0, 0.0, 1.0])
    grasp = HumanCommand(jaw_closed=True)
    hands_off_open = HumanCommand(jaw_closed=False)

    def run(mode: str, seg_jaw: str) -> list[tuple[str, bool, str]]:
        c = SharedController(mode, SharedControlConfig(tremor_filter="none", seg_jaw=seg_jaw))
        out = []
        # The operator closes on the block near the tab; the agent takes the movement and asks to open, and so does
        # the operator's gripper; near the goal the operator opens.
        for human, agent, view in [
            (grasp, closed_agent, NEAR),
            (hands_off_open, open_agent, carried),
            (hands_off_open, open_agent, carried),
            (hands_off_open, closed_agent, at_goal),
        ]:
            _, rec = c.step(human, agent, view, D=0.0)
            out.append((rec.law, rec.jaw_closed, rec.jaw_by))
        return out

    assert run("seg-a", "hold") == [
        ("human", True, "human"),
        ("agent", True, "human"),
        ("agent", True, "human"),
        ("human", False, "human"),
    ]
    assert [j for _, j, _ in run("seg-s", "hold")] == [True, True, True, False]
    assert [j for _, j, _ in run("seg-a", "operator")] == [True, False, False, False]
    assert run("seg-a", "law")[1] == ("agent", False, "agent")
    assert run("sup", "hold") == run("sup", "law")
    with pytest.raises(ConfigError, match="unknown SEG jaw rule"):
        SharedControlConfig(seg_jaw="agent")


def test_yaw_blends_or_follows_the_leader() -> None:
    a = np.array([0.0, 0.0, 0.0, 1.0, 1.0])  # agent: full yaw rate
    h = HumanCommand(dyaw=0.01)
    blend = SharedController("sup", SharedControlConfig(tremor_filter="none", yaw_rule="blend"))
    cmd, _ = blend.step(h, a, FAR, D=0.0)
    assert cmd.dyaw == pytest.approx(0.01 + CFG.max_yaw_rate * CFG.control_dt)
    leader = SharedController("sup", SharedControlConfig(tremor_filter="none", yaw_rule="leader"))
    cmd, _ = leader.step(h, a, FAR, D=0.0)
    assert cmd.dyaw == pytest.approx(CFG.max_yaw_rate * CFG.control_dt)


def test_config_errors_are_one_line() -> None:
    for kwargs, match in [
        ({"d_min": 0.02, "d_max": 0.01}, "d_min < d_max"),
        ({"jaw_rule": "vote"}, "unknown jaw rule"),
        ({"yaw_rule": "x"}, "unknown yaw rule"),
        ({"tremor_filter": "kalman"}, "unknown tremor filter"),
        ({"control_dt": 0.0}, "control_dt"),
    ]:
        with pytest.raises(ConfigError, match=match) as exc:
            SharedControlConfig(**kwargs)  # type: ignore[arg-type]
        assert "\n" not in str(exc.value)
    with pytest.raises(ConfigError, match="unknown mode"):
        SharedController("auto")


LIM = SafetyLimits(0.001, 0.03, ((-0.1, -0.065, 0.002), (0.1, 0.065, 0.09)))
vec = st.tuples(*[st.floats(-1.0, 1.0, allow_nan=False)] * 3).map(np.array)


@settings(max_examples=300, deadline=None)
@given(vec, vec, st.floats(-1, 1))
def test_safety_bounds_every_command(p: np.ndarray, dx: np.ndarray, dyaw: float) -> None:
    sp = TipPose(np.clip(p * 0.05, LIM.workspace[0], LIM.workspace[1]), 0.0)
    out = bound_command(sp, dx * 0.01, dyaw, LIM)
    assert np.linalg.norm(out.pose.position - sp.position) <= LIM.max_step + 1e-12
    assert abs(out.pose.yaw - sp.yaw) <= LIM.max_yaw_step + 1e-12
    lo, hi = np.array(LIM.workspace[0]), np.array(LIM.workspace[1])
    assert np.all(out.pose.position >= lo) and np.all(out.pose.position <= hi)
    np.testing.assert_allclose(out.pose.position - sp.position, out.dx, atol=1e-15)


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_safety_never_passes_a_nonfinite_command(bad: float) -> None:
    sp = TipPose(np.array([0.0, 0.0, 0.05]), 0.2)
    out = bound_command(sp, np.array([bad, 0.0, 0.0]), 0.0, LIM)
    assert out.limited == ("nonfinite",) and np.isfinite(out.pose.position).all()
    np.testing.assert_array_equal(out.pose.position, sp.position)
    assert bound_command(sp, np.zeros(3), bad, LIM).pose.yaw == 0.2


def test_safety_limits_are_validated() -> None:
    with pytest.raises(ConfigError, match="low < high"):
        SafetyLimits(0.001, 0.03, ((0.0, 0.0, 0.0), (0.1, -0.1, 0.1)))
    with pytest.raises(ConfigError, match="max_step"):
        SafetyLimits(0.0, 0.03, LIM.workspace)
