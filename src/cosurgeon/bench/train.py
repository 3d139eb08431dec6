"""``cosurgeon bench train``: the wall time and core time of training runs, against the 10-minute budget per seed.

Method. The demonstrations are recorded first (not timed). Then ``runs`` training runs of one learner, seeds
``0 .. runs - 1``, go to the local backend with ``parallel`` processes at a time (two on the 2-core reference
machine: a 5-seed sweep runs so), each exactly as ``cosurgeon train`` trains (``train_gail_job``, one PyTorch thread).
Per run: the wall time of its training [s], as the run itself records it (``train_seconds``), and the CPU time of
its process [s] (user + system, ``resource.getrusage``). ``budget_ratio`` is the slowest run's wall time over the
budget (600 s): at most 1 meets it. The machine's load average before and after is recorded beside them: other jobs
on the same cores stretch the wall time, and the core time tells how much of it was this run's own work.
"""

from __future__ import annotations

import os
import resource
import tempfile
import time
from pathlib import Path
from typing import Any

__all__ = ["BUDGET_S", "bench_train"]

#: The training budget per seed on 2 cores [s] (issue 21).
BUDGET_S = 600.0


def _one(learner: str, demos: str, out: str, seed: int, timesteps: int | None) -> dict[str, Any]:
    """Worker: one training run; its recorded wall time and this process's CPU time [s]."""
    import json

    from cosurgeon.agents.gail import GAILConfig, train_gail_job
    from cosurgeon.data.demos import demos_env_kwargs, load_demos

    cfg = GAILConfig(variant=learner)
    if timesteps is not None:
        cfg = GAILConfig(variant=learner, total_timesteps=timesteps)
    before = resource.getrusage(resource.RUSAGE_SELF)
    t0 = time.perf_counter()
    train_gail_job(load_demos(demos), cfg, seed, Path(out), demos_env_kwargs(demos))
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_SELF)
    meta = json.loads((Path(out) / "checkpoint.json").read_text())
    return {
        "seed": seed,
        "wall_s": wall,
        "train_seconds": float(meta["train_seconds"]),
        "cpu_s": (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime),
        "timesteps": int(meta["timesteps"]),
        "best_score": float(meta["best_score"]),
    }


def bench_train(
    learner: str = "tgail",
    demos_args: dict[str, Any] | None = None,
    runs: int = 2,
    parallel: int = 2,
    timesteps: int | None = None,
    work: Path | None = None,
) -> dict[str, Any]:
    """Time ``runs`` training runs of ``learner`` with ``parallel`` at a time.

    Args:
        learner: ``gail``, ``random-gail`` or ``tgail``.
        demos_args: :func:`~cosurgeon.data.demos.record_demos` keyword arguments; default the shipped ``tgail``'s
            (60 random-start demonstrations to both pegs at the loop's rate, seed 0).
        runs: training seeds ``0 .. runs - 1``.
        parallel: local processes at a time.
        timesteps: a smaller budget (a quick check); None: the default budget, the one the budget is about.
        work: where the demonstrations and runs go (default: a temporary folder, removed after).

    Returns:
        The runs' times, their maximum against :data:`BUDGET_S`, the core-hours, and the load before and after.
    """
    import functools

    from cosurgeon.backend import LocalBackend
    from cosurgeon.data.demos import record_demos

    args = demos_args or {"n": 60, "target": "random", "random_starts": True, "rate": "loop", "seed": 0}
    tmp = None if work is not None else tempfile.TemporaryDirectory(prefix="cosurgeon-bench-train-")
    root = Path(work) if work is not None else Path(tmp.name)  # type: ignore[union-attr]
    try:
        demos = root / "demos"
        if not (demos / "demos.json").is_file():
            record_demos(demos, **args)
        load_before = list(os.getloadavg())
        t0 = time.perf_counter()
        with LocalBackend(parallel) as be:
            rows = be.starmap(
                functools.partial(_one, learner, str(demos)),
                [(str(root / f"run-{s}"), s, timesteps) for s in range(runs)],
                desc="training benchmark",
            )
        total = time.perf_counter() - t0
    finally:
        if tmp is not None:
            tmp.cleanup()
    slowest = max(r["train_seconds"] for r in rows)
    return {
        "learner": learner,
        "demos": args,
        "runs": runs,
        "parallel": parallel,
        "timesteps": rows[0]["timesteps"],
        "budget_s": BUDGET_S,
        "per_run": rows,
        "slowest_train_s": slowest,
        "budget_ratio": slowest / BUDGET_S,
        "wall_s": total,
        "core_hours": sum(r["cpu_s"] for r in rows) / 3600.0,
        "cpu_count": os.cpu_count(),
        "load_average_before": load_before,
        "load_average_after": list(os.getloadavg()),
    }
