"""The virtual dVRK and the CRTK client against a real roscore: rates, frames, motion, life cycle, watchdog, MTM.

One ``serve-sim`` subprocess serves the module (see conftest.py); the client is this process's rospy node.
"""

from __future__ import annotations

import math
import time
from collections.abc import Iterator
from typing import Any

import numpy as np
import pytest

from cosurgeon.errors import InvalidActionError, StartStateError
from cosurgeon.operators.base import OperatorContext
from cosurgeon.robots import ros
from cosurgeon.robots.base import Robot, RobotTimeoutError, TipPose
from cosurgeon.robots.crtk import CRTKConfig, CRTKRobot, RobotFaultError
from cosurgeon.sim.peg_transfer import PegTransferSim
from cosurgeon.sim.scene import SceneLayout, peg_positions
from tests.robots.conftest import Counter, Server, bring_up, needs_ros
from tests.robots.conftest import publish_once as _publish

pytestmark = [
    needs_ros,
    pytest.mark.ros,
    pytest.mark.filterwarnings("ignore:notifyAll:DeprecationWarning"),  # rospy 1.15's own, in its threads
]

START = {"tip_pos": [0.02, -0.01, 0.06], "tip_yaw": 0.4}


@pytest.fixture
def robot(server: Server) -> Iterator[CRTKRobot]:
    r = CRTKRobot(server.arm, target="far", obstacle="none", control_dt=0.02)
    if r.operating_state() == "FAULT":
        r.disable()
    yield r
    r.close()


def test_serve_sim_publishes_measured_cp_at_rate(server: Server) -> None:
    m = ros.ros_modules()
    ros.ensure_node()
    bring_up(server.arm)
    c = Counter(f"/{server.arm}/measured_cp", m["geometry_msgs"].PoseStamped)
    try:
        c.wait_connected()
        time.sleep(0.3)
        n0, t0 = len(c.times), time.perf_counter()
        time.sleep(1.5)
        rate = (len(c.times) - n0) / (time.perf_counter() - t0)
    finally:
        c.close()
    assert 90.0 <= rate <= 110.0, f"measured_cp at {rate:.0f} Hz (the dVRK's 100 Hz)"
    assert c.last.header.stamp.to_sec() > 0


def test_crtk_robot_is_a_robot_and_reads_the_sim_pose_in_the_task_frame(robot: CRTKRobot) -> None:
    assert isinstance(robot, Robot)
    status = robot.reset(options=START)
    assert robot.operating_state() == "ENABLED"  # enable_on_reset
    assert status.block_location == "peg3" and not status.grasped and status.stage == "approach"
    # The same start state in an in-process simulator: the pose on the wire, converted back, is the sim's.
    sim = PegTransferSim(SceneLayout())
    sim.reset(tip_pos=START["tip_pos"], tip_yaw=START["tip_yaw"])
    meas = robot.measured_cp()
    assert np.allclose(meas.value.position, sim.tip_position(), atol=5e-4)
    assert math.isclose(meas.value.yaw, sim.tip_yaw(), abs_tol=1e-2)
    assert meas.stamp > 0
    obs = robot.observation()
    assert obs.shape == (19,) and obs.dtype == np.float32
    assert np.allclose(obs[0:3], meas.value.position, atol=1e-3)
    layout = SceneLayout()
    goal = peg_positions(layout)[layout.far_peg]
    assert np.allclose(obs[15:17], goal[:2], atol=1e-6) and math.isclose(obs[17], layout.peg_height, abs_tol=1e-6)
    assert np.allclose(obs[5:8], sim.block_position(), atol=2e-3)
    assert robot.snapshot() is None
    jaw = robot.measured_jaw()
    assert math.isclose(jaw.value, math.radians(40.0), abs_tol=0.02)


def test_servo_cp_moves_the_virtual_tool(robot: CRTKRobot) -> None:
    robot.reset(options=START)
    p0 = robot.measured_cp().value.position.copy()
    goal = p0 + np.array([0.015, -0.005, 0.0])
    for k in range(60):  # 1.2 s at 50 Hz; 15 mm in 0.8 s is below the 5 cm/s the sim tracks
        frac = min(1.0, (k + 1) / 40)
        robot.servo_cp(TipPose(p0 + frac * (goal - p0), 0.4))
        robot.jaw_servo_jp(False)
        status = robot.tick()
        assert not status.extra["stale"]
    meas = robot.measured_cp().value
    assert np.linalg.norm(meas.position - goal) < 1.5e-3, meas.position - goal
    assert np.linalg.norm(robot.setpoint_cp().value.position - goal) < 1e-4
    assert status.extra["refused"] == {}
    assert len(robot.tick_times) >= 60
    assert robot.loop.missed <= 3  # loose: a shared 2-core CI machine
    for _ in range(20):  # 0.4 s; the jaw closes at 240 deg/s
        robot.jaw_servo_jp(True)
        robot.tick()
    assert robot.measured_jaw().value < math.radians(5.0)


def test_task_events_reach_the_tick_status(robot: CRTKRobot) -> None:
    status = robot.reset(options={"tip_pos": [0.0, 0.0, 0.05], "tip_yaw": 0.0, "grasped": True})
    assert status.grasped and status.block_location == "held"
    events: list[dict[str, Any]] = []
    failures: list[str] = []
    for _ in range(150):  # open the jaws: the block is released, falls onto the board and comes to rest off the pegs
        robot.jaw_servo_jp(False)
        st = robot.tick()
        events.extend(st.events)
        failures.extend(st.failures)
        if "drop" in failures:
            break
    kinds = [e["kind"] for e in events]
    assert kinds.count("release") == 1  # each event once, however many scene messages carried it
    assert not st.grasped
    assert "drop" in failures, kinds


def test_states_and_no_command_unless_enabled(robot: CRTKRobot, server: Server) -> None:
    m = ros.ros_modules()
    robot.reset(options=START)
    sent = Counter(f"/{server.arm}/servo_cp", m["geometry_msgs"].PoseStamped)
    try:
        sent.wait_connected()
        robot.disable()
        assert robot.operating_state() == "DISABLED"
        p0 = robot.measured_cp().value.position.copy()
        for _ in range(10):
            robot.servo_cp(TipPose(p0 + np.array([0.01, 0.0, 0.0]), 0.4))
            robot.jaw_servo_jp(True)
            robot.hold()
            status = robot.tick()
        time.sleep(0.1)
        assert sent.times == []  # nothing on the wire
        assert status.extra["enabled"] is False and status.extra["operating_state"] == "DISABLED"
        assert status.extra["refused"].get("not_enabled", 0) >= 2
        assert np.linalg.norm(robot.measured_cp().value.position - p0) < 2e-4

        robot.enable()
        assert robot.status() == ("ENABLED", False, False)  # powered; a disabled arm loses its homing
        robot.servo_cp(TipPose(p0, 0.4))  # refused: not homed (and no measured_cp until homed, as on a dVRK)
        robot.home()
        assert robot.status() == ("ENABLED", True, False)
        robot.bring_up()  # (already up) waits for a fresh measured_cp
        status = robot.tick()
        assert status.extra["refused"] == {"not_homed": 1}
        robot.servo_cp(TipPose(p0, 0.4))
        robot.tick()
        time.sleep(0.1)
        assert len(sent.times) == 1

        _publish(f"/{server.arm}/cosurgeon/inject_fault", m["std_msgs"].String, m["std_msgs"].String(data="test"))
        end = time.monotonic() + 3.0
        while robot.operating_state() != "FAULT" and time.monotonic() < end:
            time.sleep(0.01)
        assert robot.operating_state() == "FAULT"
        robot.servo_cp(TipPose(p0, 0.4))
        status = robot.tick()
        assert status.extra["operating_state"] == "FAULT" and status.extra["refused"] == {"not_enabled": 1}
        with pytest.raises(RobotFaultError, match="FAULT"):
            robot.enable()
        with pytest.raises(RobotFaultError):
            robot.reset(options=START)
        assert "test" in robot.scene().get("fault", "")
        robot.disable()  # FAULT -> DISABLED -> ENABLED -> homed, as on the dVRK console
        assert robot.operating_state() == "DISABLED"
        robot.bring_up()
        assert robot.status() == ("ENABLED", True, False)
        time.sleep(0.05)
        assert len(sent.times) == 1
    finally:
        sent.close()


def test_nan_is_refused_and_never_published(robot: CRTKRobot, server: Server) -> None:
    m = ros.ros_modules()
    robot.reset(options=START)
    sent = Counter(f"/{server.arm}/servo_cp", m["geometry_msgs"].PoseStamped)
    try:
        sent.wait_connected()
        for pose in (TipPose(np.array([math.nan, 0.0, 0.05]), 0.0), TipPose(np.array([0.0, 0.0, 0.05]), math.inf)):
            with pytest.raises(InvalidActionError, match="finite"):
                robot.servo_cp(pose)
        time.sleep(0.1)
        assert sent.times == []
    finally:
        sent.close()


def test_stale_measured_cp_holds_then_times_out(server: Server) -> None:
    m = ros.ros_modules()
    cfg = CRTKConfig(stale_after=0.05, abort_after=0.3)
    with CRTKRobot(server.arm, control_dt=0.02, config=cfg) as r:
        if r.operating_state() == "FAULT":
            r.disable()
        r.reset(options=START)
        p0 = r.measured_cp().value.position.copy()
        r.servo_cp(TipPose(p0, 0.4))
        r.tick()
        t_mute = _publish(f"/{server.arm}/cosurgeon/mute", m["std_msgs"].Float64, m["std_msgs"].Float64(data=1.5))
        stale_seen = False
        with pytest.raises(RobotTimeoutError, match="measured_cp is"):
            for _ in range(100):
                r.servo_cp(TipPose(p0 + np.array([0.005, 0.0, 0.0]), 0.4))
                status = r.tick()
                if status.extra["stale"]:
                    stale_seen = True
                    assert status.extra["refused"].get("stale", 0) >= 1  # no new setpoint from stale data
        waited = time.perf_counter() - t_mute
        assert stale_seen
        assert 0.25 < waited < 1.0, waited


def test_reset_rebuilds_the_scene_and_rejects_bad_starts(server: Server) -> None:
    with CRTKRobot(server.arm, target="close", obstacle="physical", control_dt=0.02) as r:
        if r.operating_state() == "FAULT":
            r.disable()
        status = r.reset(seed=3)
        sc = r.scene()
        assert (sc["target"], sc["obstacle"]) == ("close", "physical")
        layout = SceneLayout()
        assert np.allclose(sc["goal_pos"][:2], peg_positions(layout)[layout.close_peg][:2])
        assert status.block_location == "peg3"
        with pytest.raises(StartStateError, match="outside the workspace"):
            r.reset(options={"tip_pos": [0.5, 0.0, 0.05]})
    with CRTKRobot(server.arm, target="far", obstacle="none", control_dt=0.02) as r:
        r.reset(options=START)
        assert r.scene()["obstacle"] == "none"


def test_mtm_operator_reads_the_simulated_mtm_and_drops_out(server: Server) -> None:
    from cosurgeon.operators.mtm import MTMMap, MTMOperator

    m = ros.ros_modules()
    op = MTMOperator(
        MTMMap(mtm=server.mtm, clutch_topic=f"{server.pedals}/clutch", pedal_topic=f"{server.pedals}/camera")
    )
    ctx = OperatorContext(time=0.0, dt=0.02, obs=np.zeros(19, dtype=np.float32))
    with op:
        end = time.monotonic() + 5.0
        while not op.read(ctx).valid and time.monotonic() < end:
            time.sleep(0.02)
        cmds = []
        for _ in range(25):
            time.sleep(0.02)
            cmds.append(op.read(ctx))
        assert all(c.valid for c in cmds)
        path = sum(float(np.linalg.norm(c.dpos)) for c in cmds)
        assert 1e-3 < path < 0.05  # the scripted hand moves a few cm/s; 0.5 s of it
        assert all(np.all(np.isfinite(c.dpos)) and math.isfinite(c.dyaw) for c in cmds)
        assert not any(c.pedal for c in cmds)  # the scripted hand never presses CAMERA
        pause = f"/{server.mtm}/cosurgeon/pause"
        _publish(pause, m["std_msgs"].Bool, m["std_msgs"].Bool(data=True))
        time.sleep(0.25)
        dropped = op.read(ctx)
        assert dropped.valid is False and not np.any(dropped.dpos)
        _publish(pause, m["std_msgs"].Bool, m["std_msgs"].Bool(data=False))
        end = time.monotonic() + 3.0
        while not op.read(ctx).valid and time.monotonic() < end:
            time.sleep(0.02)
        back = op.read(ctx)
        assert back.valid and np.linalg.norm(back.dpos) < 0.01  # re-based: no jump after the dropout


def test_bench_ros_loopback(server: Server) -> None:
    from cosurgeon.bench.ros import bench_ros_loopback

    bring_up(server.arm)  # the benchmark only enables; a dVRK arm streams only once homed
    res = bench_ros_loopback(server.arm, rates=(100.0,), seconds=0.5)
    r = res["rates"]["100"]
    # The arm reports its setpoint at 100 Hz, as often as the probes go out: about every other probe is superseded by
    # the next before the arm's next report.
    assert r["probes"] == 50 and r["lost"] < 40
    assert 0.0 < r["rtt_p50_ms"] < 50.0
    assert res["measured_cp_hz"] > 90.0


def test_serve_sim_cli_smoke(ros_master: Any) -> None:
    import os
    import subprocess
    import sys

    from tests.robots.conftest import REPO, unique_ns

    res = subprocess.run(
        [sys.executable, "-m", "cosurgeon.cli.main", "dvrk", "serve-sim", "--arm", f"{unique_ns()}/PSM1"]
        + ["--duration", "0.5", "--enabled"],
        env=dict(os.environ),
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert res.returncode == 0, res.stderr
    assert "virtual dVRK" in res.stdout and "served" in res.stdout


def test_no_master_is_a_one_line_error() -> None:
    import os
    import subprocess
    import sys

    from tests.robots.conftest import REPO, free_port

    env = dict(os.environ, ROS_MASTER_URI=f"http://127.0.0.1:{free_port()}")
    res = subprocess.run(
        [sys.executable, "-m", "cosurgeon.cli.main", "dvrk", "serve-sim", "--duration", "0.5"],
        env=env,
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert res.returncode == 2
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and "no ROS master answers" in lines[0] and "roscore.sh start" in lines[0]
