"""A dVRK user's first PSM script, unchanged, against ``cosurgeon dvrk serve-sim`` as a dVRK starts (DISABLED): all of
its 16 steps pass (the issue found 9 of 16 before the virtual dVRK was made strict and complete)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from tests.robots.conftest import REPO, needs_ros, start_server

pytestmark = [needs_ros, pytest.mark.ros]


@pytest.mark.parametrize("version", ["2.2"])
def test_a_dvrk_users_script_runs_against_serve_sim_unchanged(ros_master: object, version: str) -> None:
    s = start_server(dict(os.environ), "--dvrk-version", version, "--homing-time", "0.5", mtm=False)
    try:
        out = subprocess.run(
            [sys.executable, str(Path(__file__).with_name("_dvrk_user_script.py")), s.arm],
            env=dict(os.environ),
            cwd=REPO,
            capture_output=True,
            text=True,
            timeout=120,
        )
    finally:
        s.stop()
    assert out.returncode == 0, out.stderr[-3000:]
    result = json.loads(out.stdout.strip().splitlines()[-1])
    assert result["failed"] == [], result
    assert len(result["passed"]) == 16, result
