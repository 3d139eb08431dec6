"""The dVRK 2.x behaviours the issue lists, over a real roscore against the strict virtual dVRK: an arm that is not
homed gets homed (or a one-line error names where it stuck), servo before homing is refused with the dVRK's warning,
move_cp is busy then arrives, the first command never jumps, a FAULT mid-trial holds and aborts, the console's
teleoperation left on is refused (or turned off), dVRK 2.1's message types connect, and every topic of dvrk_python's
psm has its peer."""

from __future__ import annotations

import itertools
import math
import os
import time
import xmlrpc.client
from collections.abc import Iterator
from typing import Any

import numpy as np
import pytest

from cosurgeon.robots import ros
from cosurgeon.robots.base import TipPose
from cosurgeon.robots.crtk import ArmFaultError, ArmStateError, ConsoleTeleopError, CRTKConfig, CRTKRobot
from cosurgeon.robots.wire import PSM_TOPICS
from tests.robots.conftest import Counter, Server, needs_ros, publish_once, start_server

pytestmark = [
    needs_ros,
    pytest.mark.ros,
    pytest.mark.filterwarnings("ignore:notifyAll:DeprecationWarning"),  # rospy 1.15's own, in its threads
]

START = {"tip_pos": [0.02, -0.01, 0.06], "tip_yaw": 0.4}


@pytest.fixture(scope="module")
def enabled_server(ros_master: Any) -> Iterator[Server]:
    """A virtual dVRK powered but not homed (as after the console's power-on), homing in 0.6 s, with MTM and console."""
    s = start_server(dict(os.environ), "--start-state", "ENABLED", "--homing-time", "0.6")
    yield s
    s.stop()


class Messages:
    """The arm's status/warning/error messages as this process receives them."""

    def __init__(self, arm: str) -> None:
        m = ros.ros_modules()
        rospy = ros.ensure_node()
        self.got: list[tuple[str, str]] = []
        self._subs = [
            rospy.Subscriber(f"/{arm}/{lvl}", m["std_msgs"].String, self._cb, lvl, queue_size=100)
            for lvl in ("status", "warning", "error")
        ]
        end = time.monotonic() + 5.0
        while any(s.get_num_connections() == 0 for s in self._subs) and time.monotonic() < end:
            time.sleep(0.01)

    def _cb(self, msg: Any, level: str) -> None:
        self.got.append((level, str(msg.data)))

    def close(self) -> None:
        for s in self._subs:
            s.unregister()


def test_servo_before_homing_is_refused_with_the_dvrk_warning(enabled_server: Server) -> None:
    m = ros.ros_modules()
    with CRTKRobot(enabled_server.arm) as r:
        if r.status().is_homed:
            r.state_command("unhome")
            r._wait(lambda: not r.status().is_homed, 2.0, "unhome")
    msgs = Messages(enabled_server.arm)
    gm = m["geometry_msgs"]
    try:
        goal = gm.PoseStamped()
        goal.pose.position.z = -0.1
        goal.pose.orientation.w = 1.0
        publish_once(f"/{enabled_server.arm}/servo_cp", gm.PoseStamped, goal)
        end = time.monotonic() + 2.0
        while not msgs.got and time.monotonic() < end:
            time.sleep(0.01)
    finally:
        msgs.close()
    assert ("warning", "PSM1: servo_cp, arm not ready") in msgs.got or any(
        lvl == "warning" and t.startswith("PSM1: servo_cp, arm not ready") for lvl, t in msgs.got
    ), msgs.got


def test_an_arm_that_is_not_homed_gets_homed(enabled_server: Server) -> None:
    m = ros.ros_modules()
    states = Counter(f"/{enabled_server.arm}/operating_state", m["crtk_msgs"].OperatingState)
    try:
        with CRTKRobot(enabled_server.arm) as r:
            assert r.status() == ("ENABLED", False, False)
            assert r._meas.msg is None  # a dVRK publishes no measured_cp before it is homed
            with pytest.raises(
                ros.RosTimeoutError, match=r"no measured_cp received from /\S+ within 0.3 s.*home the arm"
            ):
                r.wait_for_measured_cp(0.3)
            r.reset(options=START)
            r.wait_for_measured_cp(0.3)  # homed: it publishes
            assert r.status() == ("ENABLED", True, False)
            assert r.timings["enable_home"] >= 0.6  # homing took its time
            assert r.measured_cp().stamp > 0
        time.sleep(0.1)
    finally:
        states.close()
    seen = [(m.state, m.is_homed, m.is_busy) for m in states.msgs]
    assert ("ENABLED", False, True) in seen  # homing: busy
    assert seen[-1] == ("ENABLED", True, False)  # homed and idle
    assert r.timings["move_to_start"] > 0.0


def test_a_homing_that_does_not_finish_is_one_line_naming_the_state(ros_master: Any) -> None:
    s = start_server(dict(os.environ), "--start-state", "ENABLED", "--homing-time", "30", mtm=False)
    try:
        with CRTKRobot(s.arm, config=CRTKConfig(home_timeout=0.5)) as r, pytest.raises(ArmStateError) as info:
            r.reset(options=START)
        msg = str(info.value)
        assert "\n" not in msg
        assert "did not finish homing within 0.5 s: stuck in ENABLED (not homed, busy)" in msg
        assert "current state HOMING" in msg and "Home" in msg
    finally:
        s.stop()


def test_move_cp_is_busy_then_arrives(enabled_server: Server) -> None:
    m = ros.ros_modules()
    states = Counter(f"/{enabled_server.arm}/operating_state", m["crtk_msgs"].OperatingState)
    seen: list[tuple[bool, bool]] = []
    orig = states._cb

    def record(msg: Any) -> None:
        seen.append((bool(msg.is_homed), bool(msg.is_busy)))
        orig(msg)

    states._sub.unregister()
    states._sub = ros.import_rospy().Subscriber(
        f"/{enabled_server.arm}/operating_state", m["crtk_msgs"].OperatingState, record, queue_size=100
    )
    try:
        with CRTKRobot(enabled_server.arm) as r:
            r.reset(options=START)
            p0 = r.measured_cp().value.position.copy()
            seen.clear()
            goal = TipPose(p0 + np.array([0.03, -0.01, 0.0]), 0.6)
            t0 = time.perf_counter()
            r.move_cp(goal)
            took = time.perf_counter() - t0
            here = r.measured_cp().value
    finally:
        states.close()
    assert (True, True) in seen and seen[-1] == (True, False), seen  # busy while moving, then idle
    assert np.linalg.norm(here.position - goal.position) < 1e-3 and math.isclose(here.yaw, 0.6, abs_tol=1e-2)
    assert took > 0.05


def test_the_first_command_never_jumps(enabled_server: Server) -> None:
    m = ros.ros_modules()
    gm = m["geometry_msgs"]
    sent = Counter(f"/{enabled_server.arm}/servo_cp", gm.PoseStamped)
    try:
        with CRTKRobot(enabled_server.arm, control_dt=0.02, max_speed=0.05) as r:
            r.reset(options=START)
            sent.wait_connected()
            p0 = r.setpoint_cp().value.position.copy()
            far = TipPose(np.array([0.5, 0.3, 0.2]), 0.4)  # outside the workspace, 0.5 m away
            steps = []
            for _ in range(5):
                r.servo_cp(far)
                status = r.tick()
                steps.append(status.extra["limited"])
            time.sleep(0.05)
            assert r.status() == ("ENABLED", True, False)  # no tracking error: the arm was never asked to jump
            got = [np.array([msg.pose.position.x, msg.pose.position.y, msg.pose.position.z]) for msg in sent.msgs]
    finally:
        sent.close()
    assert len(got) == 5 and all(s.get("step") == 1 and s.get("workspace") == 1 for s in steps)
    rcm = np.array([0.0, 0.0, 0.16])
    path = [p0 - rcm, *got]
    assert max(float(np.linalg.norm(b - a)) for a, b in itertools.pairwise(path)) <= 0.001 * (1 + 1e-5)

    # The same target sent raw, as the shared bound alone would let through after its clamp: a tracking error.
    raw = gm.PoseStamped()
    raw.pose.position.x, raw.pose.position.y, raw.pose.position.z = 0.1, 0.065, 0.09 - 0.16
    raw.pose.orientation.x, raw.pose.orientation.y = math.cos(0.2), math.sin(0.2)  # tip down, yaw 0.4
    msgs = Messages(enabled_server.arm)
    try:
        publish_once(f"/{enabled_server.arm}/servo_cp", gm.PoseStamped, raw)
        with CRTKRobot(enabled_server.arm) as r:
            end = time.monotonic() + 2.0
            while r.operating_state() != "FAULT" and time.monotonic() < end:
                time.sleep(0.01)
            assert r.operating_state() == "FAULT"
            r.disable()
    finally:
        msgs.close()
    assert any(lvl == "error" and "tracking error" in text for lvl, text in msgs.got), msgs.got


def test_a_fault_mid_trial_holds_and_aborts_with_one_line(enabled_server: Server) -> None:
    from cosurgeon.control.controller import SharedControlConfig
    from cosurgeon.operators.simulated import SimulatedSurgeon
    from cosurgeon.trial.loop import run_trial

    m = ros.ros_modules()
    sent = Counter(f"/{enabled_server.arm}/servo_cp", m["geometry_msgs"].PoseStamped)
    fault_at: list[float] = []

    def inject(robot: Any, info: dict[str, Any]) -> None:
        if info["time"] >= 1.0 and not fault_at:
            fault_at.append(time.perf_counter())
            publish_once(
                f"/{enabled_server.arm}/cosurgeon/inject_fault",
                m["std_msgs"].String,
                m["std_msgs"].String(data="encoder error"),
            )

    try:
        with CRTKRobot(enabled_server.arm, target="far", control_dt=0.02) as r:
            if r.operating_state() == "FAULT":
                r.disable()
            cfg = SharedControlConfig(time_limit=20.0)
            result = run_trial(SimulatedSurgeon(), None, "fc", seed=1, config=cfg, robot=r, on_tick=inject)
            after = [t for t in sent.times if fault_at and t > fault_at[0] + 0.5]
            errors = [m for m in r.link.messages if m.level == "error"]
            r.disable()
    finally:
        sent.close()
    assert result.status == "aborted"
    reason = next(e["reason"] for e in result.events if e.get("kind") == "abort")
    # The client's own line when the FAULT arrives during its tick (it names the arm's error); the trial loop's when
    # it arrives between ticks (it checks operating_state first). Either way one line, and the arm's error is logged.
    assert "\n" not in reason and "fault" in reason.lower(), reason
    assert "encoder error" in reason or "robot fault" in reason, reason
    assert any("encoder error" in m.text for m in errors), errors
    assert after == []  # held: no servo_cp once the fault was seen


def test_a_console_teleoperation_left_on_is_refused_or_turned_off(ros_master: Any) -> None:
    s = start_server(dict(os.environ), "--start-state", "HOMED", "--console-teleop", "--homing-time", "0.2")
    try:
        with CRTKRobot(s.arm, config=CRTKConfig(console_teleop="refuse")) as r:
            time.sleep(0.3)
            with pytest.raises(ConsoleTeleopError) as info:
                r.reset(options=START)
            assert "\n" not in str(info.value) and "teleop/enabled" in str(info.value)
        with CRTKRobot(s.arm) as r:  # the default: turn it off, then go
            r.reset(options=START)
            assert r._teleop.msg is not None and r._teleop.msg.data is False
            m = ros.ros_modules()
            p0 = r.measured_cp().value.position
            r.servo_cp(TipPose(p0, START["tip_yaw"]))
            r.tick()
            # someone turns it back on mid-trial: abort
            publish_once(f"{s.console}/teleop/enable", m["std_msgs"].Bool, m["std_msgs"].Bool(data=True))
            with pytest.raises(ArmFaultError, match="teleoperation was turned on mid-trial"):
                for _ in range(50):
                    r.servo_cp(TipPose(p0, START["tip_yaw"]))
                    r.tick()
    finally:
        out = s.stop()
    assert "written by the console's teleoperation" in out


def test_dvrk_2_1_message_types_connect(ros_master: Any) -> None:
    s = start_server(dict(os.environ), "--dvrk-version", "2.1", "--homing-time", "0.2", mtm=False)
    try:
        types = dict(xmlrpc.client.ServerProxy(os.environ["ROS_MASTER_URI"]).getTopicTypes("/t")[2])
        assert types[f"/{s.arm}/measured_cp"] == "geometry_msgs/TransformStamped"
        assert types[f"/{s.arm}/operating_state"] == "crtk_msgs/operating_state"
        with CRTKRobot(s.arm) as r:
            assert r.cp_type == "TransformStamped"
            r.reset(options=START)
            p0 = r.measured_cp().value.position.copy()
            goal = p0 + np.array([0.005, 0.0, 0.0])
            for _ in range(20):
                r.servo_cp(TipPose(goal, START["tip_yaw"]))
                r.tick()
            assert np.linalg.norm(r.measured_cp().value.position - goal) < 1e-3
    finally:
        s.stop()


def test_every_topic_of_dvrk_pythons_psm_has_its_peer(enabled_server: Server) -> None:
    master = xmlrpc.client.ServerProxy(os.environ["ROS_MASTER_URI"])
    pubs, subs, _ = master.getSystemState("/t")[2]
    types = dict(master.getTopicTypes("/t")[2])
    publishers = {t for t, nodes in pubs if any("virtual_dvrk" in n for n in nodes)}
    subscribers = {t for t, nodes in subs if any("virtual_dvrk" in n for n in nodes)}
    expect = {"cp": "geometry_msgs/PoseStamped", "operating_state": "crtk_msgs/OperatingState"}
    missing = []
    for name, kind, direction in PSM_TOPICS:
        topic = f"/{enabled_server.arm}/{name}"
        have = publishers if direction == "pub" else subscribers
        if topic not in have or types.get(topic) != expect.get(kind, kind):
            missing.append((name, direction, types.get(topic)))
    assert missing == [] and len(PSM_TOPICS) == 34


def test_time_from_enable_to_the_first_accepted_servo(enabled_server: Server) -> None:
    """Enable, home (0.2 s powering, 0.1 s calibrating, 0.6 s homing), then the first servo_cp the arm accepts."""
    from cosurgeon.robots.crtk import time_to_first_servo

    with CRTKRobot(enabled_server.arm) as r:
        t = time_to_first_servo(r)
        assert r.status() == ("ENABLED", True, False)
    assert 0.9 < t["enable_home"] < 5.0 and 0.0 < t["first_servo"] < 0.5, t


def test_the_mtm_stays_rigid_until_it_is_freed(enabled_server: Server) -> None:
    from cosurgeon.operators.base import OperatorContext
    from cosurgeon.operators.mtm import MTMMap, MTMOperator

    ctx = OperatorContext(time=0.0, dt=0.02, obs=np.zeros(19, dtype=np.float32))
    mapping = MTMMap(
        mtm=enabled_server.mtm,
        clutch_topic=f"{enabled_server.pedals}/clutch",
        pedal_topic=f"{enabled_server.pedals}/camera",
        free=False,
    )
    op = MTMOperator(mapping)
    op.connect()
    try:
        assert op.link is not None
        end = time.monotonic() + 5.0
        while op.link.state.count == 0 and time.monotonic() < end:
            time.sleep(0.01)
        assert op.link.status() == ("ENABLED", False, False)
        assert op.read(ctx).valid is False  # an MTM that is not homed publishes no measured_cp
        op.link.bring_up(5.0, 20.0)

        def path(seconds: float) -> float:
            end = time.monotonic() + 5.0
            while not op.read(ctx).valid and time.monotonic() < end:
                time.sleep(0.02)
            total = 0.0
            for _ in range(round(seconds / 0.02)):
                time.sleep(0.02)
                total += float(np.linalg.norm(op.read(ctx).dpos))
            return total

        assert path(0.5) < 1e-6  # homed: held by its joint controller, the hand cannot move it
        op._free()  # gravity compensation and a zero body wrench, as MTMOperator.connect does
        time.sleep(0.1)
        assert path(0.5) > 1e-3  # freed: it follows the hand
        op.hold_mtm()
        time.sleep(0.1)
        assert path(0.3) < 1e-6  # held again
    finally:
        op.disconnect()


def test_dvrk_start_cli_brings_the_arm_up_and_times_it(enabled_server: Server) -> None:
    import json
    import subprocess
    import sys

    from tests.robots.conftest import REPO

    out = subprocess.run(
        [sys.executable, "-m", "cosurgeon.cli.main", "dvrk", "start", "--arm", enabled_server.arm, "--json"],
        env=dict(os.environ),
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert out.returncode == 0, out.stderr[-2000:]
    res = json.loads(out.stdout)
    assert res["status"] == "ENABLED (homed, idle)" and res["cp_type"] == "PoseStamped"
    assert 0.9 < res["enable_home_s"] < 5.0 and res["total_s"] >= res["enable_home_s"]
