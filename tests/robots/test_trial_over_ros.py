"""Whole shared-control trials through ROS against the virtual dVRK, as `cosurgeon trial --robot crtk:<ARM>` runs
them, compared with the same seeded trial in-process.

Over ROS the arm runs on the wall clock and the loop at 50 Hz beside it, so the two runs are not bit-identical: the
arm's 4 ms physics steps and the message latency (a few ms, `cosurgeon dvrk bench`) shift the tool by a fraction of a
tick. The stated tolerance: the same outcome, completion time within 15 % (or 1 s), human input within 20 %.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from typing import Any

import pytest

from cosurgeon.control.controller import SharedControlConfig
from cosurgeon.operators.simulated import SimulatedSurgeon
from cosurgeon.study.metrics import human_input
from cosurgeon.trial.loop import run_trial
from tests.robots.conftest import REPO, Server, needs_ros

pytestmark = [needs_ros, pytest.mark.ros]


def _cli_trial(server: Server, *args: str) -> dict[str, Any]:
    out = subprocess.run(
        [sys.executable, "-m", "cosurgeon.cli.main", "trial", "--robot", f"crtk:{server.arm}", "--json", *args],
        env=dict(os.environ),
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=180,
    )
    assert out.returncode == 0, out.stderr[-2000:]
    record: dict[str, Any] = json.loads(out.stdout)
    return record


@pytest.mark.parametrize(
    ("mode", "target", "obstacle", "seed"),
    [("sup", "far", "none", 3), ("fc", "close", "none", 1)],
)
def test_a_trial_over_ros_matches_the_in_process_trial(
    server: Server, mode: str, target: str, obstacle: str, seed: int
) -> None:
    args = ["--mode", mode, "--target", target, "--obstacle", obstacle, "--seed", str(seed), "--time-limit", "60"]
    over_ros = _cli_trial(server, *args)["metrics"]
    agent = None
    cfg = SharedControlConfig(time_limit=60.0)
    if mode != "fc":
        from cosurgeon.agents.registry import shared_control_agent

        agent = shared_control_agent("expert", cfg)
    local = run_trial(SimulatedSurgeon(), agent, mode, target, obstacle, seed=seed, config=cfg)
    assert over_ros["status"] == local.status == "success"
    t_ros, t_local = over_ros["completion_time_s"], local.completion_time
    assert abs(t_ros - t_local) <= max(1.0, 0.15 * t_local), (t_ros, t_local)
    h_ros, h_local = over_ros["human_input_m"], human_input(local)
    assert abs(h_ros - h_local) <= 0.2 * max(h_local, 0.005), (h_ros, h_local)


def test_a_bad_robot_spec_is_one_line() -> None:
    out = subprocess.run(
        [sys.executable, "-m", "cosurgeon.cli.main", "trial", "--robot", "crtk:"],
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert out.returncode == 2 and len(out.stderr.strip().splitlines()) == 1 and "crtk:<ARM>" in out.stderr
