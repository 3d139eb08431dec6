"""``--operator mtm`` over a real roscore against the virtual dVRK's emulated MTM, console and pedals: the MTM is homed
and freed at the start and held at the end, the console's teleoperation (left on) is turned off, the trial ends
cleanly; turned back on mid-trial, the trial aborts with one line."""

from __future__ import annotations

import os
import subprocess
import sys
import time
from collections.abc import Iterator
from typing import Any

import pytest

from cosurgeon.robots import ros
from tests.robots.conftest import REPO, Counter, Server, needs_ros, publish_once, start_server

pytestmark = [
    needs_ros,
    pytest.mark.ros,
    pytest.mark.filterwarnings("ignore:notifyAll:DeprecationWarning"),  # rospy 1.15's own, in its threads
]


@pytest.fixture(scope="module")
def console(ros_master: Any) -> Iterator[Server]:
    """A virtual dVRK as a dVRK starts (DISABLED, MTM too), with the console's own teleoperation left on."""
    s = start_server(dict(os.environ), "--homing-time", "0.3", "--console-teleop")
    yield s
    s.stop()


def _trial(server: Server, *args: str) -> subprocess.Popen[str]:
    mtm = "mtm:" + server.mtm
    cmd = [sys.executable, "-m", "cosurgeon.cli.main", "trial", "--operator", mtm, *args]
    return subprocess.Popen(cmd, env=dict(os.environ), cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)  # fmt: skip


class _Watch:
    """The MTM's and the console's topics as this process sees them."""

    def __init__(self, server: Server) -> None:
        m = ros.ros_modules()
        ros.ensure_node()
        stdm, crtk = m["std_msgs"], m["crtk_msgs"]
        self.gravity = Counter(f"/{server.mtm}/use_gravity_compensation", stdm.Bool)
        self.hold = Counter(f"/{server.mtm}/hold", stdm.Empty)
        self.state = Counter(f"/{server.mtm}/operating_state", crtk.OperatingState)
        self.teleop = Counter(f"{server.console}/teleop/enabled", stdm.Bool)
        for c in (self.state, self.teleop):
            c.wait_connected()

    def close(self) -> None:
        for c in (self.gravity, self.hold, self.state, self.teleop):
            c.close()


def test_an_mtm_trial_frees_the_mtm_turns_the_teleop_off_and_ends_cleanly(console: Server) -> None:
    watch = _Watch(console)
    try:
        time.sleep(0.3)
        assert watch.teleop.last is not None and watch.teleop.last.data is True  # left on by the console
        proc = _trial(console, "--robot", f"crtk:{console.arm}", "--mode", "sup", "--time-limit", "4")
        out, err = proc.communicate(timeout=180)
        assert proc.returncode == 0, out + err
        assert "sup far/none:" in out and "aborted" not in out, out
        states = [(m.state, m.is_homed) for m in watch.state.msgs]
        assert ("ENABLED", True) in states  # the MTM was homed...
        assert any(m.data for m in watch.gravity.msgs)  # ...then freed (gravity compensation, a zero wrench)
        freed_at = next(t for t, m in zip(watch.gravity.times, watch.gravity.msgs, strict=True) if m.data)
        assert watch.hold.times and watch.hold.times[-1] > freed_at  # and held at the end
        assert watch.teleop.last.data is False  # the console's teleoperation was turned off
    finally:
        watch.close()


def test_the_console_teleop_turned_back_on_aborts_in_one_line(console: Server) -> None:
    m = ros.ros_modules()
    watch = _Watch(console)
    try:
        # The simulator as the robot: the MTM operator's own watch (a crtk: robot would abort at its next tick).
        proc = _trial(console, "--mode", "fc", "--time-limit", "30")
        end = time.monotonic() + 60
        while not any(msg.data for msg in watch.gravity.msgs) and time.monotonic() < end:
            time.sleep(0.05)
        time.sleep(1.0)  # mid-trial
        publish_once(f"{console.console}/teleop/enable", m["std_msgs"].Bool, m["std_msgs"].Bool(data=True))
        out, err = proc.communicate(timeout=120)
        assert proc.returncode == 0, out + err
        line = out.strip()
        assert len(line.splitlines()) == 1, out
        assert "aborted (device dropout: ConsoleTeleopError" in line and "teleoperation was turned on" in line
        assert "in 30.0 s" not in line
    finally:
        watch.close()
        publish_once(f"{console.console}/teleop/enable", m["std_msgs"].Bool, m["std_msgs"].Bool(data=False))


def test_the_virtual_dvrk_is_known_by_its_mark(console: Server) -> None:
    from cosurgeon.robots.crtk import CRTKRobot
    from cosurgeon.robots.frames import Registration

    with CRTKRobot(console.arm, task_frame=False) as robot:
        assert robot.virtual is not None and robot.virtual["virtual"] == "cosurgeon virtual dVRK"
        assert robot.registration == Registration.virtual()  # its true frame, from the mark
