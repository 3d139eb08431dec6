"""The dVRK's life cycle, the virtual PSM's strictness and the stream bound, without ROS: pure state machines and
maths, checked against the dVRK's sources (the tables in cosurgeon.robots.lifecycle) and independent references
(finite differences, closed forms)."""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from cosurgeon.errors import ConfigError
from cosurgeon.robots.lifecycle import ArmStateMachine, ArmStatus, fault_of, not_ready_warning
from cosurgeon.robots.setpoint import StreamLimits, bound_jaw, bound_setpoint, rotation_angle, rotation_toward
from cosurgeon.robots.virtual_arm import JointTrajectory, VirtualPSM, psm_jacobians
from cosurgeon.robots.wire import cp_type_of_version, fill_pose, operating_state_type_of_version, pose_of
from cosurgeon.sim.psm import JOINT_LOWER, JOINT_UPPER, forward_kinematics, tip_down_rotation
from cosurgeon.sim.scene import SceneLayout

RCM = np.array(SceneLayout().rcm)


# ------------------------------------------------------------------------------------------------- state machine
def _run(m: ArmStateMachine, t0: float, t1: float, dt: float = 0.01) -> tuple[float, list[tuple[str, str]]]:
    out: list[tuple[str, str]] = []
    t = t0
    while t < t1:
        t += dt
        out.extend(m.step(t))
    return t, out


def test_enable_then_home_passes_through_the_dvrk_states_with_their_crtk_status() -> None:
    m = ArmStateMachine("PSM1", power_time=0.2, calibrate_time=0.1, homing_time=0.5)
    assert m.status() == ArmStatus("DISABLED", False, False)
    assert m.command("home", 0.0) == [("warning", "PSM1: home, not valid in state DISABLED (enable first)")]
    m.command("enable", 0.0)
    seen: list[tuple[str, ArmStatus]] = []
    states: list[str] = []
    t = 0.0
    while t < 2.0:
        t += 0.01
        states += [text.rpartition(" ")[2] for _, text in m.step(t) if "current state" in text]
        if not seen or seen[-1] != (m.state, m.status()):
            seen.append((m.state, m.status()))
        if m.state == "ENABLED" and m.desired == "ENABLED":
            m.command("home", t)
    assert states == ["POWERING", "ENABLED", "CALIBRATING_ENCODERS_FROM_POTS", "ENCODERS_BIASED", "HOMING", "HOMED"]
    status = dict(seen)
    assert status["POWERING"] == ("DISABLED", False, True)
    assert status["ENABLED"] == ("ENABLED", False, False)
    assert status["HOMING"] == ("ENABLED", False, True)
    assert status["HOMED"] == ("ENABLED", True, False) and m.ready


def test_homing_takes_its_time_and_every_change_is_a_status_message() -> None:
    m = ArmStateMachine("PSM2", power_time=0.2, calibrate_time=0.1, homing_time=1.0)
    m.command("enable", 0.0)
    t, msgs = _run(m, 0.0, 0.5)
    assert ("status", "PSM2: current state ENABLED") in msgs
    m.command("home", t)
    t2, msgs = _run(m, t, t + 1.0)
    assert m.state == "HOMING" and m.status().is_busy  # 0.1 s calibrating + 1.0 s homing > 1.0 s
    _run(m, t2, t2 + 0.2)
    assert m.state == "HOMED"


def test_fault_is_left_only_by_disable_and_power_off_loses_the_homing() -> None:
    m = ArmStateMachine("PSM1", state="HOMED")
    msgs = m.fault("received [tracking error]", 1.0)
    assert msgs[0] == ("error", "PSM1: received [tracking error]")
    assert m.status().state == "FAULT"
    assert m.command("enable", 1.1)[0][0] == "warning"
    assert m.command("home", 1.1)[0][0] == "warning"
    m.command("disable", 1.2)
    assert m.status() == ("DISABLED", False, False)
    m.command("enable", 1.3)
    _run(m, 1.3, 2.0)
    assert m.status() == ("ENABLED", False, False)  # not homed any more


def test_pause_and_resume_return_to_the_state_before() -> None:
    m = ArmStateMachine("PSM1", state="HOMED")
    m.command("pause", 0.0)
    assert m.status().state == "PAUSED"
    m.command("resume", 0.1)
    assert m.state == "HOMED" and m.ready
    assert m.command("fly", 0.2) == [("warning", "PSM1: fly doesn't seem to be a valid state_command")]


def test_state_machine_validates() -> None:
    with pytest.raises(ConfigError, match="homing_time"):
        ArmStateMachine(homing_time=-1.0)
    with pytest.raises(ConfigError, match="starts DISABLED"):
        ArmStateMachine(state="HOMING")


def test_fault_classification_and_the_not_ready_text() -> None:
    assert not_ready_warning("PSM1", "servo_cp", 0) == "PSM1: servo_cp, arm not ready"
    assert not_ready_warning("PSM1", "servo_cp", 7) == "PSM1: servo_cp, arm not ready (7 errors)"
    assert fault_of("warning", "PSM1: servo_cp, arm not ready (7 errors)") == "arm not ready"
    assert fault_of("error", "PSM1: unable to solve inverse kinematics (out of reach)") == "inverse kinematics failed"
    assert (
        fault_of("warning", "PSM1: tool/endoscope needs to be inserted past the cannula") == "tool not past the cannula"
    )
    assert fault_of("warning", "PSM1: PID position limit") is None
    assert fault_of("status", "PSM1: current state HOMED") is None
    assert fault_of("error", "PSM1: detected power loss (actuators)") == "error"


# ----------------------------------------------------------------------------------------------- the virtual PSM
@pytest.fixture
def arm() -> VirtualPSM:
    from cosurgeon.envs.peg_transfer import PegTransferEnv

    env = PegTransferEnv(target="far", obstacle="none", control_dt=0.02, max_speed=0.05, time_limit=1e9)
    env.reset(seed=0, options={"tip_pos": [0.02, -0.01, 0.06], "tip_yaw": 0.4})
    a = VirtualPSM("PSM1", env.sim, SceneLayout().rcm, start_state="DISABLED")
    a.clock = 0.0  # type: ignore[attr-defined]
    return a


def _advance(a: VirtualPSM, seconds: float, dt: float = 0.004) -> list[tuple[str, str]]:
    out: list[tuple[str, str]] = []
    for _ in range(round(seconds / dt)):
        a.clock += dt  # type: ignore[attr-defined]
        out.extend(a.advance(dt, a.clock)[1])  # type: ignore[attr-defined]
    return out


def _home(a: VirtualPSM) -> None:
    a.state_command("enable", a.clock)  # type: ignore[attr-defined]
    _advance(a, 0.4)
    a.state_command("home", a.clock)  # type: ignore[attr-defined]
    _advance(a, 1.3)
    assert a.machine.ready


def _tip(a: VirtualPSM) -> np.ndarray:
    return np.asarray(a.sim.tip_position() - RCM)


def test_every_command_is_refused_until_homed_with_the_dvrk_warning(arm: VirtualPSM) -> None:
    p0 = _tip(arm)
    goal = p0 + np.array([0.005, 0.0, 0.0])
    assert arm.servo_cp(goal, tip_down_rotation(0.4), 0.0) == [("warning", "PSM1: servo_cp, arm not ready")]
    assert arm.servo_cp(goal, tip_down_rotation(0.4), 0.5) == []  # throttled: one warning per 2 s
    assert arm.move_jp(arm.measured_jp(), 1.0) == []
    assert arm.servo_cp(goal, tip_down_rotation(0.4), 2.1) == [("warning", "PSM1: servo_cp, arm not ready (3 errors)")]
    arm.state_command("enable", 2.1)
    arm.clock = 2.1  # type: ignore[attr-defined]
    _advance(arm, 0.4)
    assert arm.status() == ("ENABLED", False, False)
    assert arm.servo_cp(goal, tip_down_rotation(0.4), 5.0)[0] == ("warning", "PSM1: servo_cp, arm not ready (4 errors)")
    _advance(arm, 0.2)
    assert np.linalg.norm(_tip(arm) - p0) < 1e-4  # an enabled arm that is not homed does not follow
    assert not arm.cartesian_valid and arm.joint_valid


def test_move_jp_is_busy_then_arrives(arm: VirtualPSM) -> None:
    _home(arm)
    q0 = arm.measured_jp()
    goal = q0 + np.array([0.1, -0.1, 0.0, 0.0, 0.0, 0.0])
    assert arm.move_jp(goal, arm.clock) == []  # type: ignore[attr-defined]
    assert arm.status() == ("ENABLED", True, True)
    _advance(arm, 0.05)
    assert arm.status().is_busy and 0.0 < np.abs(arm.measured_jp() - q0).max() < 0.1
    _advance(arm, 1.0)
    assert arm.status() == ("ENABLED", True, False) and arm.goal_reached is True
    assert np.abs(arm.measured_jp() - goal).max() < 1e-3


def test_move_cp_solves_the_ik_and_a_pose_out_of_reach_is_an_error(arm: VirtualPSM) -> None:
    _home(arm)
    p0 = _tip(arm)
    arm.move_cp(p0 + np.array([0.02, 0.0, 0.0]), tip_down_rotation(0.4), arm.clock)  # type: ignore[attr-defined]
    _advance(arm, 1.5)
    assert np.linalg.norm(_tip(arm) - p0 - np.array([0.02, 0.0, 0.0])) < 1e-3 and not arm.status().is_busy
    msgs = arm.move_cp(np.array([0.5, 0.0, -0.1]), tip_down_rotation(0.0), arm.clock)  # type: ignore[attr-defined]
    assert msgs[0][0] == "error" and "unable to solve inverse kinematics" in msgs[0][1]
    assert fault_of(*msgs[0]) == "inverse kinematics failed"


def test_a_servo_goal_out_of_reach_in_one_tick_is_a_tracking_error(arm: VirtualPSM) -> None:
    _home(arm)
    p0 = _tip(arm)
    assert arm.servo_cp(p0 + np.array([0.004, 0.0, 0.0]), tip_down_rotation(0.4), arm.clock) == []  # type: ignore[attr-defined]
    msgs = arm.servo_cp(p0 + np.array([0.03, 0.0, 0.0]), tip_down_rotation(0.4), arm.clock)  # type: ignore[attr-defined]
    assert msgs[0][0] == "error" and "tracking error" in msgs[0][1]
    assert arm.status().state == "FAULT"


def test_joint_goals_are_clipped_to_the_limits_and_the_jaw_to_its_range(arm: VirtualPSM) -> None:
    _home(arm)
    q = arm.measured_jp()
    q[0] = JOINT_UPPER[0] + 0.5
    assert ("warning", "PSM1: PID position limit") in arm.move_jp(q, arm.clock)  # type: ignore[attr-defined]
    msgs = arm.jaw_servo_jp(math.radians(120.0), arm.clock)  # type: ignore[attr-defined]
    assert msgs == [("warning", "PSM1: PID position limit")]
    _advance(arm, 0.5)
    _, jaw_sp = arm.jaw_measured()
    assert math.isclose(jaw_sp, math.radians(80.0), abs_tol=1e-6)


def test_cartesian_commands_need_the_tool_past_the_cannula(arm: VirtualPSM) -> None:
    _home(arm)
    q = arm.measured_jp()
    q[2] = 0.03  # insertion: 3 cm, inside the cannula
    arm.move_jp(q, arm.clock)  # type: ignore[attr-defined]
    _advance(arm, 2.0)
    msgs = arm.servo_cp(_tip(arm), arm.local_measured()[:3, :3], arm.clock)  # type: ignore[attr-defined]
    assert msgs and "inserted past the cannula" in msgs[0][1]


def test_jaw_move_keeps_the_arm_busy_until_the_jaw_arrives(arm: VirtualPSM) -> None:
    _home(arm)
    arm.jaw_servo_jp(math.radians(60.0), arm.clock, move=True)  # type: ignore[attr-defined]
    assert arm.status().is_busy
    _advance(arm, 0.05)
    assert arm.status().is_busy
    _advance(arm, 0.5)
    assert not arm.status().is_busy
    assert math.isclose(arm.jaw_measured()[0], math.radians(60.0), abs_tol=0.02)


joint_vectors = st.tuples(
    *(st.floats(float(lo) * 0.9, float(hi) * 0.9) for lo, hi in zip(JOINT_LOWER, JOINT_UPPER, strict=True))
)


@settings(max_examples=60, deadline=None)
@given(joint_vectors)
def test_jacobians_match_finite_differences_of_the_dh_model(q: tuple[float, ...]) -> None:
    qa = np.array(q)
    qa[2] = max(qa[2], 0.05)
    spatial, body = psm_jacobians(qa)
    t0 = forward_kinematics(qa)
    eps = 1e-6
    for i in range(6):
        dq = np.zeros(6)
        dq[i] = eps
        t1 = forward_kinematics(qa + dq)
        v = (t1[:3, 3] - t0[:3, 3]) / eps
        w_hat = (t1[:3, :3] @ t0[:3, :3].T - np.eye(3)) / eps
        w = np.array([w_hat[2, 1], w_hat[0, 2], w_hat[1, 0]])
        assert np.allclose(spatial[:3, i], v, atol=1e-5) and np.allclose(spatial[3:, i], w, atol=1e-5)
    r = t0[:3, :3]
    assert np.allclose(body[:3], r.T @ spatial[:3]) and np.allclose(body[3:], r.T @ spatial[3:])


def test_a_trajectory_is_quintic_and_respects_the_speeds() -> None:
    tr = JointTrajectory(np.zeros(6), np.array([0.5, 0, 0.02, 0, 0, 0]), 1.0, np.ones(6) * 0.5, 0.05)
    ts = np.linspace(1.0, 1.0 + tr.duration, 400)
    qs = np.array([tr.sample(t) for t in ts])
    speed = np.abs(np.diff(qs, axis=0)) / np.diff(ts)[:, None]
    assert speed.max() <= 0.5 + 1e-3 and np.allclose(qs[-1], tr.goal) and np.allclose(qs[0], 0.0)
    assert tr.done(1.0 + tr.duration) and not tr.done(1.0 + tr.duration / 2)


# ----------------------------------------------------------------------------------------------- the stream bound
BOX = ((-0.1, -0.065, 0.002), (0.1, 0.065, 0.09))
LIM = StreamLimits.checked(BOX, 0.001, 0.0314, 0.08)
points = st.tuples(*(st.floats(-0.3, 0.3) for _ in range(3)))
angles = st.floats(-math.pi, math.pi)


def _rot(a: float, b: float, c: float) -> np.ndarray:
    rx = np.array([[1, 0, 0], [0, math.cos(a), -math.sin(a)], [0, math.sin(a), math.cos(a)]])
    ry = np.array([[math.cos(b), 0, math.sin(b)], [0, 1, 0], [-math.sin(b), 0, math.cos(b)]])
    return tip_down_rotation(c) @ rx @ ry


@settings(max_examples=200, deadline=None)
@given(points, points, angles, angles, angles)
def test_the_bound_clamps_first_then_limits_step_and_rotation(
    base: tuple[float, ...], target: tuple[float, ...], a: float, b: float, c: float
) -> None:
    r_base, r_target = tip_down_rotation(0.1), _rot(a, b, c)
    out = bound_setpoint(base, r_base, target, r_target, LIM)
    assert np.linalg.norm(out.position - np.array(base)) <= LIM.max_step + 1e-12
    assert rotation_angle(r_base.T @ out.rotation) <= LIM.max_rotation + 1e-9
    assert np.allclose(out.rotation @ out.rotation.T, np.eye(3), atol=1e-9)
    clamped = np.clip(target, BOX[0], BOX[1])
    # the step goes towards the clamped target, never towards the raw one
    d_out = out.position - np.array(base)
    d_clamped = clamped - np.array(base)
    if np.linalg.norm(d_clamped) > 1e-9:
        assert float(d_out @ d_clamped) >= -1e-12
    if np.all((np.array(base) >= BOX[0]) & (np.array(base) <= BOX[1])):
        lo, hi = np.array(BOX[0]) - 1e-12, np.array(BOX[1]) + 1e-12
        assert np.all(out.position >= lo) and np.all(out.position <= hi)  # from inside, it stays inside


def test_a_bounded_command_passes_unchanged() -> None:
    base = np.array([0.01, 0.0, 0.05])
    target = base + np.array([0.0006, 0.0, -0.0005])
    out = bound_setpoint(base, tip_down_rotation(0.2), target, tip_down_rotation(0.21), LIM)
    assert out.limited == () and np.array_equal(out.position, target)
    assert np.array_equal(out.rotation, tip_down_rotation(0.21))


def test_a_far_clamped_target_is_approached_one_step_at_a_time() -> None:
    """The order matters: the shared bound limits the step before the clamp, so a clamped target can be far; this
    bound clamps first, so the arm never gets a goal more than one step away."""
    base = np.array([0.0, 0.0, 0.05])
    out = bound_setpoint(base, np.eye(3), [0.4, 0.0, 0.05], np.eye(3), LIM)
    assert out.limited == ("workspace", "step") and np.allclose(out.position, [0.001, 0.0, 0.05])


def test_rotation_toward_handles_half_turns_and_jaw_steps() -> None:
    r, limited = rotation_toward(np.eye(3), np.diag([1.0, -1.0, -1.0]), 0.1)  # pi about x
    assert limited and math.isclose(rotation_angle(r), 0.1, abs_tol=1e-9)
    assert math.isclose(bound_jaw(0.7, -0.17, 0.08), 0.62) and bound_jaw(0.1, 0.12, 0.08) == 0.12
    with pytest.raises(ConfigError, match="max_step"):
        StreamLimits.checked(BOX, 0.0, 0.1, 0.1)


# --------------------------------------------------------------------------------------------------- the wire
def _pose_msg() -> SimpleNamespace:
    return SimpleNamespace(
        pose=SimpleNamespace(
            position=SimpleNamespace(x=0.0, y=0.0, z=0.0), orientation=SimpleNamespace(x=0.0, y=0.0, z=0.0, w=1.0)
        )
    )


def _transform_msg() -> SimpleNamespace:
    return SimpleNamespace(
        transform=SimpleNamespace(
            translation=SimpleNamespace(x=0.0, y=0.0, z=0.0), rotation=SimpleNamespace(x=0.0, y=0.0, z=0.0, w=1.0)
        )
    )


@pytest.mark.parametrize("make", [_pose_msg, _transform_msg])
def test_both_cp_types_round_trip(make: object) -> None:
    p, r = np.array([0.01, -0.02, -0.1]), tip_down_rotation(0.7)
    msg = fill_pose(make(), p, r)  # type: ignore[operator]
    p2, r2 = pose_of(msg)
    assert np.allclose(p2, p) and np.allclose(r2, r)


def test_message_types_per_dvrk_version() -> None:
    assert cp_type_of_version("2.1") == "TransformStamped" and cp_type_of_version("2.2") == "PoseStamped"
    assert operating_state_type_of_version("2.0") == "operating_state"
    assert operating_state_type_of_version("2.3") == "OperatingState"
    with pytest.raises(ConfigError, match="dVRK version"):
        cp_type_of_version("1.7")
