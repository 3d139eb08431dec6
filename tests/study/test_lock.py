"""One study database, one running process (cosurgeon.study.lock): a second one refuses with one line naming the first;
the lock dies with its process."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from cosurgeon.study.lock import StudyLockedError, lock_path, study_lock


def test_a_second_holder_is_refused_with_the_owner_and_the_lock_is_freed_after(tmp_path: Path) -> None:
    db = tmp_path / "s.db"
    with study_lock(db, "cosurgeon study run --db s.db") as owner:
        assert owner["pid"] == os.getpid()
        assert json.loads(lock_path(db).read_text())["command"] == "cosurgeon study run --db s.db"
        with pytest.raises(StudyLockedError) as exc, study_lock(db, "second"):
            pass
        msg = str(exc.value)
        assert "\n" not in msg and f"pid {os.getpid()}" in msg and "(cosurgeon study run --db s.db) since " in msg
    with study_lock(db, "third"):  # released: the next one gets it
        pass


def _study_run(db: Path, *extra: str) -> subprocess.Popen[str]:
    cmd = [sys.executable, "-m", "cosurgeon.cli.main", "study", "run", "--protocol", "dvrk", "--participants", "1",
           "--db", str(db), "--no-agent-alone", "--agent", "expert", "--surgeons", "documented", *extra]  # fmt: skip
    return subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def _wait_for_owner(db: Path, proc: subprocess.Popen[str]) -> dict[str, object]:
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline:
        assert proc.poll() is None, proc.communicate()
        text = lock_path(db).read_text() if lock_path(db).exists() else ""
        if text:
            owner: dict[str, object] = json.loads(text)
            return owner
        time.sleep(0.05)
    raise AssertionError("the first study run never took the lock")


def test_two_study_runs_on_one_database_the_second_refuses_naming_the_first(tmp_path: Path) -> None:
    db = tmp_path / "s.db"
    first = _study_run(db)
    try:
        owner = _wait_for_owner(db, first)
        second = _study_run(db)
        _, err = second.communicate(timeout=120)
        assert second.returncode != 0
        lines = err.strip().splitlines()
        assert len(lines) == 1, err
        assert lines[0].startswith(f"error: {db} is in use by pid {owner['pid']} on ") and "study run" in lines[0]
        assert first.poll() is None  # the first goes on
    finally:
        first.send_signal(signal.SIGKILL)  # kill -9: the OS drops the lock with the process
        first.wait(timeout=30)
    # The stale lock file is no obstacle: the next run takes over.
    third = _study_run(db, "--max-trials", "1")
    _, err = third.communicate(timeout=300)
    assert third.returncode == 0, err
