"""The registration over a real roscore, against a virtual dVRK that passes for a real arm (``serve-sim --unmarked``)
with a rotated and offset base frame (``--base-frame``): a real arm refuses a trial without ``--registration``,
``cosurgeon dvrk register --script`` recovers the base frame, a wrong touch is refused, and the registered client
moves to the trial's start in the task frame (and refuses to move with a wrong registration)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from cosurgeon.robots.frames import Registration
from cosurgeon.robots.registration import board_points, load_registration
from tests.robots.conftest import REPO, Server, needs_ros, start_server

pytestmark = [
    needs_ros,
    pytest.mark.ros,
    pytest.mark.filterwarnings("ignore:notifyAll:DeprecationWarning"),  # rospy 1.15's own, in its threads
]

BASE = (0.01, -0.02, 0.03, 5.0, -4.0, 30.0)  # --base-frame: translation [m], xyz Euler [deg]
RCM = np.array([0.0, 0.0, 0.16])


def _base_frame() -> np.ndarray:
    t = np.eye(4)
    t[:3, :3] = Rotation.from_euler("xyz", BASE[3:], degrees=True).as_matrix()
    t[:3, 3] = BASE[:3]
    return t


def _truth() -> Registration:
    """The true base-to-task transform: task = inv(base_frame) @ base + the RCM's place."""
    inv = np.linalg.inv(_base_frame())
    return Registration(rotation=tuple(map(tuple, inv[:3, :3])), translation=tuple(inv[:3, 3] + RCM))  # type: ignore[arg-type]


def _script(tmp: Path, n: int, miss: float = 0.0) -> Path:
    """Base-frame positions of the first ``n`` peg tops (the third one missed by ``miss`` [m] in x)."""
    t = _base_frame()
    pts = []
    for k, (_, p) in enumerate(board_points(n=n)):
        b = t[:3, :3] @ (p - RCM) + t[:3, 3]
        pts.append((b + (np.array([miss, 0.0, 0.0]) if k == 2 else 0.0)).tolist())
    path = tmp / f"touch-{n}-{miss}.json"
    path.write_text(json.dumps(pts))
    return path


def _cli(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "cosurgeon.cli.main", *args],
        env=dict(os.environ),
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=180,
    )


@pytest.fixture(scope="module")
def real_arm(ros_master: Any) -> Iterator[Server]:
    """A virtual dVRK without its mark (clients take it for a real arm), homed, its base frame rotated and offset."""
    s = start_server(
        dict(os.environ), "--unmarked", "--start-state", "HOMED", "--base-frame", ",".join(map(str, BASE)), mtm=False
    )
    yield s
    s.stop()


def test_a_real_arm_refuses_a_trial_without_a_registration(real_arm: Server) -> None:
    out = _cli("trial", "--robot", f"crtk:{real_arm.arm}", "--time-limit", "2")
    assert out.returncode == 2, out.stdout + out.stderr
    line = out.stderr.strip()
    assert len(line.splitlines()) == 1 and "real dVRK arm" in line and "--registration" in line


def test_register_recovers_the_base_frame_and_drives_the_task_frame(real_arm: Server, tmp_path: Path) -> None:
    board = tmp_path / "board.json"
    out = _cli("dvrk", "register", "--robot", f"crtk:{real_arm.arm}", "--out", str(board), "--script",
               str(_script(tmp_path, 6)))  # fmt: skip
    assert out.returncode == 0, out.stdout + out.stderr
    assert "RMS" in out.stdout and f"--registration {board}" in out.stdout
    f = load_registration(board, real_arm.arm)
    truth = _truth()
    angle = Rotation.from_matrix(f.registration.matrix @ truth.matrix.T).magnitude()
    assert np.degrees(angle) < 0.01, np.degrees(angle)
    # Over the board and the workspace, the fit maps the base frame within a fraction of a millimetre.
    probe = np.array([[0.1, 0.065, 0.0], [-0.1, -0.065, 0.09], [0.0, 0.0, 0.05], [0.07, -0.06, 0.02]])
    base = (probe - np.asarray(truth.translation)) @ truth.matrix
    mapped = base @ f.registration.matrix.T + np.asarray(f.registration.translation)
    assert np.max(np.linalg.norm(mapped - probe, axis=1)) < 2e-4
    assert f.rms < 2e-4 and len(f.names) == 6

    from cosurgeon.robots.crtk import CRTKConfig, CRTKRobot
    from cosurgeon.robots.lifecycle import ArmStateError

    with CRTKRobot(real_arm.arm, registration=f.registration) as robot:
        assert robot.virtual is None  # unmarked: a real arm to the client
        robot.reset(seed=2)
        start = np.asarray(robot.scene()["start_tip"])
        assert np.linalg.norm(robot.measured_cp().value.position - start) < 5e-4
    # A registration 15 cm off puts the tool outside the workspace: refused before anything moves, in one line.
    off = Registration(rotation=f.registration.rotation, translation=tuple(np.add(f.registration.translation, 0.15)))  # type: ignore[arg-type]
    with CRTKRobot(real_arm.arm, registration=off, config=CRTKConfig(reset_timeout=5.0)) as robot:
        with pytest.raises(ArmStateError, match=r"outside the workspace.*holds.*registration") as e:
            robot.reset(seed=2)
        assert len(str(e.value).splitlines()) == 1


def test_a_wrong_touch_is_refused_and_nothing_is_written(real_arm: Server, tmp_path: Path) -> None:
    board = tmp_path / "bad.json"
    out = _cli("dvrk", "register", "--robot", f"crtk:{real_arm.arm}", "--out", str(board), "--points", "5",
               "--script", str(_script(tmp_path, 5, miss=0.005)))  # fmt: skip
    assert out.returncode == 2, out.stdout + out.stderr
    line = out.stderr.strip()
    assert len(line.splitlines()) == 1 and "over the 2.00 mm threshold" in line and "touch the points again" in line
    assert not board.exists()


def test_the_real_arm_allows_bring_up_without_a_registration(real_arm: Server) -> None:
    from cosurgeon.robots.crtk import CRTKRobot
    from cosurgeon.robots.registration import RegistrationRequiredError

    with pytest.raises(RegistrationRequiredError, match="--registration"):
        CRTKRobot(real_arm.arm)
    with CRTKRobot(real_arm.arm, task_frame=False) as robot:
        assert robot.virtual is None and robot.status().ready
