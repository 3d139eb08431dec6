"""bench/*: what each benchmark measures and reports, on small budgets (the timings themselves are not asserted)."""

from __future__ import annotations

import functools
import os

import mujoco
import pytest

from cosurgeon.agents.registry import shared_control_agent
from cosurgeon.bench.backend import bench_backend
from cosurgeon.bench.control import STAGES, bench_control
from cosurgeon.bench.env import bench_env
from cosurgeon.bench.ros import bench_ros_loopback
from cosurgeon.envs.peg_transfer import PegTransferEnv
from cosurgeon.envs.rollout import rollout
from cosurgeon.errors import ConfigError
from cosurgeon.experts import ScriptedExpert
from cosurgeon.operators.simulated import SimulatedSurgeon
from cosurgeon.trial.log import TRIAL_STATUSES


def test_bench_env_replays_the_expert_and_reports_consistent_ratios() -> None:
    real_step = mujoco.mj_step
    res = bench_env(episodes=2, rounds=1, seed=4, pin=False)
    assert mujoco.mj_step is real_step  # the recording hook is gone
    env = PegTransferEnv()
    expert = ScriptedExpert.for_env(env)
    steps = sum(rollout(env, expert, seed=4 + i).steps for i in range(2))
    env.close()
    assert res["steps_per_round"] == steps and res["expert_successes"] == 2 and res["pinned_core"] is None
    assert res["substeps"] == round(res["control_dt"] / res["timestep"]) == 25
    # The reported numbers are one measurement seen several ways.
    assert res["env_steps_per_s"] == pytest.approx(1e6 / res["env_step_us"])
    assert res["mj_step_per_s"] == pytest.approx(1e6 / res["mj_step_us"])
    assert res["real_time_factor"] == pytest.approx(res["control_dt"] * res["env_steps_per_s"])
    assert res["overhead_ratio"] == pytest.approx(res["env_step_us"] / (res["substeps"] * res["mj_step_us"]))
    assert res["reset_ms"] > 0 and res["scene"] == {"target": "close", "obstacle": "none", "render_mode": None}


def test_bench_control_times_each_stage_of_every_tick() -> None:
    res = bench_control(
        SimulatedSurgeon, functools.partial(shared_control_agent, "expert"), target="close", obstacle="none", repeats=1
    )
    assert set(res["stages"]) == set(STAGES) and res["trial_status"] in TRIAL_STATUSES
    assert res["ticks"] > 50 and res["path_generations_in_trial"] >= 1 and res["path_regeneration_ms"] > 0
    # A tick is the sum of its stages, tick by tick: the means add up exactly, and no stage is slower than a tick.
    assert res["tick_mean_ms"] == pytest.approx(sum(s["mean_ms"] for s in res["stages"].values()))
    assert all(s["p50_ms"] <= s["p99_ms"] for s in res["stages"].values())
    assert res["controller_step_p50_ms"] == res["stages"]["controller"]["p50_ms"] <= res["tick_p50_ms"]
    assert res["scene"] == {"mode": "sup", "target": "close", "obstacle": "none", "seed": 0}


def test_bench_backend_on_the_local_backend_alone() -> None:
    res = bench_backend(n_starts=3, workers=1, agent="expert", backends=("local",))
    local = res["backends"]["local"]
    assert local["n"] == 3 and local["successes"] == 3
    assert local["worker_processes"] == 1  # one worker: the items ran in this process
    assert local["total_s"] >= local["startup_s"] + local["test_s"]
    assert "ratio_test" not in res and "identical" not in res  # the ratios need both backends
    assert res["cpu_count"] == os.cpu_count() and len(res["load_average_before"]) == 3


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"arm": "PSM 1"}, "names no valid arm"),
        ({"seconds": 0.0}, "seconds must be positive"),
        ({"rates": ()}, "rates must be within"),
        ({"rates": (100.0, 5000.0)}, "rates must be within"),
    ],
)
def test_bench_ros_checks_its_arguments_before_touching_ros(kwargs: dict[str, object], message: str) -> None:
    with pytest.raises(ConfigError, match=message):
        bench_ros_loopback(**kwargs)  # type: ignore[arg-type]
