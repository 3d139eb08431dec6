"""A simulated-participant study over ROS against the virtual dVRK, and the ROS master dying mid-study: a one-line
error, the stored trials untouched, and a resume that goes on from the first unfinished trial."""

from __future__ import annotations

import os
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

import pytest

from tests.robots.conftest import REPO, needs_ros, start_roscore, start_server

pytestmark = [needs_ros, pytest.mark.ros]


def _stored(db: Path) -> list[tuple[int, int, str]]:
    if not db.exists():
        return []
    with sqlite3.connect(db) as c:
        try:
            return c.execute("SELECT participant, trial_index, status FROM trials ORDER BY trial_index").fetchall()
        except sqlite3.OperationalError:  # the study has created the file but not its tables yet
            return []


def _study(env: dict[str, str], arm: str, db: Path, *extra: str) -> subprocess.Popen[str]:
    cmd = [sys.executable, "-m", "cosurgeon.cli.main", "study", "run", "--protocol", "dvrk", "--participants", "1",
           "--robot", f"crtk:{arm}", "--db", str(db), "--time-limit", "4", "--no-agent-alone",
           "--agent", "expert", "--surgeons", "documented", *extra]  # fmt: skip
    return subprocess.Popen(cmd, env=env, cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def test_master_loss_mid_study_is_one_line_and_resumable(tmp_path: Path) -> None:
    core = start_roscore(tmp_path / "ros")
    env = dict(core.env, COSURGEON_ROS_MSG_DIR=os.environ.get("COSURGEON_ROS_MSG_DIR", str(tmp_path / "msgs")))
    server = start_server(env, "--rate", "250", mtm=False)
    db = tmp_path / "over_ros.db"
    proc = _study(env, server.arm, db)
    try:
        deadline = time.monotonic() + 90
        while time.monotonic() < deadline and len(_stored(db)) < 2:
            time.sleep(0.2)
        before = _stored(db)
        assert len(before) >= 2, proc.stderr.read() if proc.poll() is not None and proc.stderr else before
        core.crash()
        out, err = proc.communicate(timeout=60)
        assert proc.returncode == 2, (out, err)
        lines = [ln for ln in err.strip().splitlines() if ln.strip()]
        # The master may die inside a trial (the trial is aborted and not stored) or between two (connecting the next
        # trial's arm fails): either way one line that says what to do.
        assert len(lines) == 1 and "ROS master" in lines[0], err
        assert "run the same command again" in lines[0] or "restart roscore" in lines[0], err
        after = _stored(db)
        assert after[: len(before)] == before and len(after) <= len(before) + 1  # nothing lost, nothing half-written
    finally:
        if proc.poll() is None:
            proc.kill()
        server.stop()
        core.stop()

    # A new master and arm: the same command resumes at the first unfinished trial.
    core = start_roscore(tmp_path / "ros2")
    env = dict(core.env, COSURGEON_ROS_MSG_DIR=os.environ.get("COSURGEON_ROS_MSG_DIR", str(tmp_path / "msgs")))
    server2 = start_server(env, "--rate", "250", mtm=False)
    try:
        done = len(_stored(db))
        # The arm's namespace differs (each virtual dVRK gets a unique one); the study is bound to its protocol and
        # seed, not to the arm, so it resumes on the new one.
        out = _study(env, server2.arm, db, "--max-trials", "1")
        _, stderr = out.communicate(timeout=90)
        assert out.returncode == 0, stderr
        resumed = _stored(db)
        assert len(resumed) == done + 1 and [r[1] for r in resumed] == list(range(done + 1))
    finally:
        server2.stop()
        core.stop()
