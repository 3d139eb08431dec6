"""The Ray backend on a local Ray with 2 CPUs: the same results as in-process, errors named by item, a killed worker
retried (or reported with retries off), a tiny CLI job, and no orphans after ``kill -9`` of the driver."""

from __future__ import annotations

import functools
import json
import os
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

pytest.importorskip("ray")

from cosurgeon.backend import BackendError, RayBackend
from tests.backend import jobs
from tests.backend.orphans import session_members, start_parent, wait_empty

pytestmark = pytest.mark.ray


@pytest.fixture(scope="module")
def ray2() -> Iterator[RayBackend]:
    be = RayBackend(num_cpus=2)
    yield be
    be.close()


def test_ray_results_equal_in_process_generalization(ray2: RayBackend) -> None:
    from cosurgeon.agents.evaluation import evaluate_generalization, generalization_starts, run_generalization
    from cosurgeon.agents.registry import load_policy

    assert ray2.workers == 2
    starts = generalization_starts(20, seed=11)
    reference = evaluate_generalization({"expert": load_policy("expert")}, starts)["expert"]
    got_starts, res = run_generalization(["expert"], 20, 11, backend=ray2)
    assert got_starts == starts
    assert res["expert"]["success"] == reference["success"] and res["expert"]["steps"] == reference["steps"]
    seen: list[int] = []
    assert ray2.map(jobs.square, range(6), on_result=lambda i, r: seen.append(i)) == [k * k for k in range(6)]
    assert sorted(seen) == list(range(6))


def test_ray_raising_item_is_one_line_naming_it(ray2: RayBackend) -> None:
    with pytest.raises(BackendError) as err:
        ray2.map(jobs.fail_on_two, range(4), desc="unit test", label=lambda i, x: f"x={x}")
    msg = str(err.value)
    assert "\n" not in msg and msg.startswith("unit test: item 2 (x=2) failed: ValueError: two is not allowed")
    assert err.value.index == 2


def test_ray_killed_worker_is_retried_or_reported(ray2: RayBackend, tmp_path: Path) -> None:
    assert ray2.map(functools.partial(jobs.die_once, str(tmp_path / "died")), range(4)) == [0, 10, 20, 30]
    no_retry = RayBackend(retries=0)  # joins the Ray this process already runs
    with pytest.raises(BackendError) as err:
        no_retry.map(jobs.die_on_two, range(4), desc="unit test")
    no_retry.close()  # not its Ray: left running
    msg = str(err.value)
    assert "\n" not in msg and "item 2 was lost" in msg and "retries off" in msg
    assert ray2.map(jobs.square, [3]) == [9]


def test_cli_generalization_on_a_local_ray(tmp_path: Path) -> None:
    cmd = [sys.executable, "-m", "cosurgeon.cli.main", "evaluate", "generalization", "--agents", "expert"]
    cmd += ["--n-starts", "4", "--backend", "ray", "--workers", "2", "--out", str(tmp_path), "--json"]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    rec = json.loads(proc.stdout)
    assert rec["agents"]["expert"]["successes"] == 4 and rec["backend"]["name"] == "ray"


@pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="reads /proc")
def test_no_ray_process_left_after_kill_9_of_the_driver(tmp_path: Path) -> None:
    proc, workers = start_parent(tmp_path, "ray", "idle")
    try:
        before = session_members(proc.pid)
        assert len(workers) >= 1 and set(workers) <= set(before), before
        assert any("raylet" in name for name in before.values()), before
        t0 = time.monotonic()
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(timeout=10)
        left = wait_empty(proc.pid, 5.0)
        assert not left, f"still alive {time.monotonic() - t0:.1f} s after kill -9 of the driver: {left}"
    finally:
        for pid in session_members(proc.pid):
            os.kill(pid, signal.SIGKILL)
        proc.kill()
        proc.wait(timeout=10)


def test_cli_bench_backend_side_by_side() -> None:
    cmd = [sys.executable, "-m", "cosurgeon.cli.main", "bench", "backend", "--n-starts", "4", "--json"]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    rec = json.loads(proc.stdout)
    assert set(rec["backends"]) == {"local", "ray"} and rec["identical"] is True and rec["ratio_total"] > 0


def _children(pid: int) -> dict[int, str]:
    """Every process below ``pid``: pid -> command line, found from each process's parent in ``/proc/N/stat``.
    (The per-thread ``children`` lists miss processes whose forking thread has gone; the parent field does not.)"""
    parent: dict[int, int] = {}
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            text = stat.read_text()
        except OSError:
            continue
        # The command name is in parentheses and may hold spaces: the fields after its closing one are fixed.
        fields = text[text.rindex(")") + 2 :].split()
        parent[int(stat.parent.name)] = int(fields[1])
    below: set[int] = set()
    todo = [pid]
    while todo:
        p = todo.pop()
        for child, ppid in parent.items():
            if ppid == p and child not in below:
                below.add(child)
                todo.append(child)
    out: dict[int, str] = {}
    for k in below:
        try:
            out[k] = Path(f"/proc/{k}/cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
        except OSError:
            continue
    return out


@pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="reads /proc")
def test_a_dead_raylet_leaves_nothing_of_ray_on_stdout_under_json(tmp_path: Path) -> None:
    """With --json, stdout holds the one JSON object and nothing else: when the raylet dies mid-run, Ray's own log
    lines go to stderr, stdout stays empty, and the error is one line that says how to resume."""
    cmd = [sys.executable, "-m", "cosurgeon.cli.main", "evaluate", "generalization", "--agents", "expert"]
    # Enough starts that the run is still going when the raylet is killed (the expert takes about 20 ms a start).
    cmd += ["--n-starts", "20000", "--backend", "ray", "--workers", "2", "--out", str(tmp_path), "--json"]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 240
        raylet = None
        kids: dict[int, str] = {}
        while raylet is None and time.monotonic() < deadline and proc.poll() is None:
            kids = _children(proc.pid)
            workers = [p for p, c in kids.items() if "default_worker" in c or c.startswith("ray::")]
            raylet = next((p for p, c in kids.items() if "raylet" in c and "default_worker" not in c), None)
            if raylet is not None and not workers:
                raylet = None  # not working yet
            time.sleep(0.5)
        if raylet is None:
            proc.kill()
            _, err = proc.communicate(timeout=30)
            seen = "; ".join(c[:80] for c in kids.values())
            pytest.fail(
                f"no raylet with workers appeared (exit {proc.returncode}); seen: {seen}; stderr: {err[-1500:]}"
            )
        os.kill(raylet, signal.SIGKILL)
        out, err = proc.communicate(timeout=180)
    finally:
        proc.kill()
    assert proc.returncode != 0
    assert out.strip() == "", out[:2000]
    last = err.strip().splitlines()[-1]
    assert last.startswith("error:"), err[-2000:]
