"""Killing the ROS master mid-trial: the client's tick raises RobotTimeoutError with a one-line message.

A private roscore, a serve-sim and a client process (one rospy node per process, and this one is on the session's
master) are started for this test alone; the master process is then killed with SIGKILL (a crash, not a shutdown). The
arm's topics keep flowing over their established peer-to-peer connections, so only the client's master watchdog can
notice.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

from tests.robots.conftest import REPO, needs_ros, start_roscore, start_server

pytestmark = [needs_ros, pytest.mark.ros]


def test_killing_roscore_mid_run_gives_robot_timeout(tmp_path: Path) -> None:
    core = start_roscore(tmp_path / "ros")
    env = dict(core.env, COSURGEON_ROS_MSG_DIR=os.environ.get("COSURGEON_ROS_MSG_DIR", str(tmp_path / "msgs")))
    server = start_server(env, "--rate", "250", mtm=False)
    client = subprocess.Popen(
        [sys.executable, str(Path(__file__).with_name("_crtk_client.py")), server.arm, "20"],
        env=env,
        cwd=REPO,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        assert client.stdout is not None
        line = client.stdout.readline()
        assert line.strip() == "READY", line + (client.stderr.read() if client.stderr else "")
        time.sleep(0.3)
        t_kill = time.perf_counter()
        core.crash()
        out, err = client.communicate(timeout=15)
        elapsed = time.perf_counter() - t_kill
        result = json.loads(out.strip().splitlines()[-1])
        assert result["error"] == "RosTimeoutError", (out, err)
        assert "ROS master" in result["message"] and "stopped answering" in result["message"]
        assert "\n" not in result["message"]
        assert elapsed < 5.0  # master_timeout is 1 s
    finally:
        if client.poll() is None:
            client.kill()
            client.wait(5)
        server.stop()
        core.stop()


_CONNECT_AFTER_CRASH = r"""
import json, os, signal, sys, time
from cosurgeon.robots import ros
from cosurgeon.robots.crtk import CRTKConfig, CRTKRobot
ros.ensure_node("cosurgeon_test_connect")
os.kill(int(sys.argv[1]), signal.SIGKILL)  # the master dies after this node registered, before the arm connects
time.sleep(0.2)
t0 = time.monotonic()
try:
    CRTKRobot(arm="nobody/PSM1", config=CRTKConfig(connect_timeout=20.0))
    print(json.dumps({"error": None}))
except Exception as e:
    print(json.dumps({"error": type(e).__name__, "message": str(e), "elapsed": time.monotonic() - t0}))
"""


def test_connecting_an_arm_after_the_master_died_raises_instead_of_hanging(tmp_path: Path) -> None:
    """rospy retries a topic registration forever when the master is gone; connecting must give up in seconds (this
    hung a study in CI when the master died between two trials)."""
    core = start_roscore(tmp_path / "ros")
    env = dict(core.env, COSURGEON_ROS_MSG_DIR=os.environ.get("COSURGEON_ROS_MSG_DIR", str(tmp_path / "msgs")))
    assert core.master is not None
    client = subprocess.run(
        [sys.executable, "-c", _CONNECT_AFTER_CRASH, str(core.master)],
        env=env, cwd=REPO, capture_output=True, text=True, timeout=60,
    )  # fmt: skip
    try:
        result = json.loads(client.stdout.strip().splitlines()[-1])
        assert result["error"] == "RosTimeoutError", (client.stdout, client.stderr)
        assert "ROS master" in result["message"] and "run the same command again" in result["message"]
        assert result["elapsed"] < 5.0  # well inside connect_timeout: the dead master is noticed, not waited out
    finally:
        core.stop()


def test_a_master_that_stops_answering_while_connecting_is_not_a_real_arm() -> None:
    """Connecting to an arm asks the master which node publishes it (the virtual dVRK's mark). A master that stops
    answering at that moment (a crash between two trials) used to read as "no mark: a real arm", and the study
    ended asking for a peg-board registration; it is the master's one line now."""
    from types import SimpleNamespace

    from cosurgeon.robots import ros
    from cosurgeon.robots.crtk import CRTKRobot

    dead = SimpleNamespace(topic_publishers=lambda uri, timeout: {}, master_online=lambda uri, timeout: False,
                           RosTimeoutError=ros.RosTimeoutError)  # fmt: skip
    robot = object.__new__(CRTKRobot)
    robot._ros, robot._master_uri, robot.arm = dead, "http://127.0.0.1:1", "PSM1"  # type: ignore[attr-defined]
    with pytest.raises(
        ros.RosTimeoutError, match=r"ROS master at http://127\.0\.0\.1:1 stopped answering.*restart roscore"
    ):
        robot._find_mark(0.1)
    alive = SimpleNamespace(topic_publishers=lambda uri, timeout: {}, master_online=lambda uri, timeout: True,
                            RosTimeoutError=ros.RosTimeoutError)  # fmt: skip
    robot._ros = alive  # type: ignore[attr-defined]
    robot.topics = {"virtual": "/PSM1/cosurgeon/virtual", "operating_state": "/PSM1/operating_state"}  # type: ignore[misc]
    assert robot._find_mark(0.1) is None  # a master that answers and lists no mark: a real arm, as before
