"""A person's dVRK study and demonstrations over ROS against the virtual dVRK, with the inferred scene (no tracker)
and a scripted experimenter's console: the simulated surgeon stands in for the person (``--operator simulated``)."""

from __future__ import annotations

import os
import sqlite3
import subprocess
import sys
from pathlib import Path

import pytest

from tests.robots.conftest import REPO, Server, needs_ros

pytestmark = [needs_ros, pytest.mark.ros]


def _cli(*args: str, timeout: float = 240) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "cosurgeon.cli.main", *args],
        env=dict(os.environ),
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=timeout,
    )


def _trials(db: Path) -> list[tuple[int, str, str, int, str]]:
    with sqlite3.connect(db) as c:
        return c.execute(
            "SELECT trial_index, mode, status, placed, failures FROM trials ORDER BY trial_index"
        ).fetchall()


def test_a_person_study_over_ros_stores_a_trial_with_the_consoles_marks_and_resumes(
    server: Server, tmp_path: Path
) -> None:
    db, keys = tmp_path / "person.db", tmp_path / "keys.txt"
    # Start the trial, mark a collision 2 s in, confirm the placement, stop before the next trial.
    keys.write_text("start s\n2.0 c\npending y\nstart q\n")
    args = ["study", "run", "--protocol", "dvrk", "--robot", f"crtk:{server.arm}", "--operator", "simulated",
            "--participant", "3", "--db", str(db), "--time-limit", "90", "--console-keys", str(keys),
            "--agent", "expert"]  # fmt: skip
    first = _cli(*args)
    assert first.returncode == 0, first.stderr[-3000:]
    assert "stopped before trial 2; run the same command again" in first.stderr
    assert "1/13 trials" in first.stdout
    [(index, mode, status, placed, failures)] = _trials(db)
    assert (index, mode, status, placed) == (0, "fc", "success", 1) and "collision" in failures
    with sqlite3.connect(db) as c:
        kinds = [(k, d) for k, d in c.execute("SELECT kind, detail FROM events WHERE trial_index = 0")]
        config = c.execute("SELECT value FROM meta WHERE key = 'config'").fetchone()[0]
        success = c.execute("SELECT success FROM trials").fetchone()[0]
    assert success == 0  # placed, with a failure the experimenter marked
    names = [k for k, _ in kinds]
    assert "grasp" in names and "release" in names and "outcome" in names
    assert any(k == "collision" and '"experimenter"' in d for k, d in kinds)
    assert '"scene": "inferred"' in config and '"device": "simulated"' in config

    keys.write_text("start s\npending y\nstart q\n")
    second = _cli(*args)
    assert second.returncode == 0, second.stderr[-3000:]
    assert [t[0] for t in _trials(db)] == [0, 1]  # resumed at the next trial
    assert "2/13 trials" in second.stdout


def test_a_persons_demonstration_over_ros_loads_as_a_demo_set(server: Server, tmp_path: Path) -> None:
    from cosurgeon.data.demos import load_demos

    out, keys = tmp_path / "demos", tmp_path / "keys.txt"
    keys.write_text("start s\npending y\n")
    done = _cli("demos", "record", "--robot", f"crtk:{server.arm}", "--operator", "simulated", "--n", "1",
                "--target", "close", "--out", str(out), "--console-keys", str(keys), "--time-limit", "90")  # fmt: skip
    assert done.returncode == 0, done.stderr[-3000:]
    assert "recorded 1 demonstrations" in done.stdout
    [demo] = load_demos(out)
    assert demo.success and len(demo) > 100


def test_robot_only_options_are_refused_without_a_robot(tmp_path: Path) -> None:
    out = _cli("demos", "record", "--out", str(tmp_path / "d"), "--operator", "simulated", timeout=60)
    assert out.returncode == 2 and "--robot crtk:<ARM>" in out.stderr
    out = _cli("study", "run", "--protocol", "dvrk", "--db", str(tmp_path / "s.db"), "--console-keys", "k", timeout=60)
    assert out.returncode == 2 and "--console-keys is for a person on a crtk robot" in out.stderr
