#!/usr/bin/env python3
"""Behaviour fingerprint: hashes of seeded trials, a study, demonstrations, training, calibration and every --help.

A refactoring that must keep behaviour bit-identical runs this before and after and compares the two JSON files::

    python scripts/fingerprint.py --out before.json            # on the old commit
    python scripts/fingerprint.py --out after.json --compare before.json

Each section hashes what a run produces (per-tick trial logs and metrics, the study's exported CSV, the demonstration
arrays, the trained weights, the calibration's draws and posterior, the --help texts), never wall-clock times or
provenance stamps. ``--only trials,help`` runs some sections. The whole run takes a few minutes on 2 cores.
``scripts/fingerprints/ea134ec.json`` is the fingerprint of the model before the structure pass (its behavioural hashes
still hold at that pass's end; a model revision changes them, by design).
"""

from __future__ import annotations

import argparse
import hashlib
import importlib
import json
import os
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from csv import DictReader
from pathlib import Path
from typing import Any

import numpy as np

CLI = [sys.executable, "-c", "from cosurgeon.cli.main import main; main()"]
# Keys of JSON records that are stamps of the run, not its behaviour.
STAMPS = {
    "provenance", "versions", "created", "created_at", "started_at", "finished_at", "wall_s", "elapsed_s",
    "duration_s", "timestamp", "commit", "host", "python", "platform", "seconds", "time_s", "wall_time", "cache",
    "out", "path", "db", "dir", "created_utc", "log_path", "argv", "figures", "command", "finished_utc", "started_utc",
}  # fmt: skip


def _digest(obj: Any) -> str:
    h = hashlib.sha256()
    _feed(h, obj)
    return h.hexdigest()[:16]


def _feed(h: Any, obj: Any) -> None:
    if isinstance(obj, dict):
        for k in sorted(obj, key=str):
            h.update(repr(k).encode())
            _feed(h, obj[k])
    elif isinstance(obj, list | tuple):
        h.update(b"[")
        for v in obj:
            _feed(h, v)
        h.update(b"]")
    elif isinstance(obj, np.ndarray):
        h.update(str(obj.dtype).encode() + str(obj.shape).encode())
        h.update(np.ascontiguousarray(obj).tobytes())
    elif isinstance(obj, float):
        h.update(np.float64(obj).tobytes())
    else:
        h.update(repr(obj).encode())


def _strip(obj: Any) -> Any:
    if isinstance(obj, dict):
        return {k: _strip(v) for k, v in obj.items() if k not in STAMPS}
    if isinstance(obj, list):
        return [_strip(v) for v in obj]
    return obj


def _cli(*args: str, cwd: Path | None = None) -> str:
    res = subprocess.run([*CLI, *args], capture_output=True, text=True, cwd=cwd, env={**os.environ, "COLUMNS": "120"})
    if res.returncode != 0:
        raise RuntimeError(f"cosurgeon {' '.join(args)} failed ({res.returncode}): {res.stderr.strip()[-600:]}")
    return res.stdout


def _first(*paths: str) -> Any:
    """The first importable ``module:attr`` (the refactor moves things; the fingerprint follows them)."""
    for p in paths:
        mod, attr = p.split(":")
        try:
            return getattr(importlib.import_module(mod), attr)
        except (ImportError, AttributeError):
            continue
    raise ImportError(f"none of {paths} importable")


def section_help(tmp: Path) -> dict[str, str]:
    import click

    from cosurgeon.cli.main import app

    out: dict[str, str] = {}

    def walk(cmd: click.Command, path: list[str]) -> None:
        out[" ".join(path) or "cosurgeon"] = _digest(_cli(*path, "--help"))
        if isinstance(cmd, click.Group):
            for name in sorted(cmd.commands):
                walk(cmd.commands[name], [*path, name])

    walk(app, [])
    return out


TRIALS = [("sup", "far", "physical", 0), ("seg-s", "close", "none", 1), ("seg-a", "far", "none", 2),
          ("fc", "close", "visual", 3), ("sup", "close", "visual", 4), ("seg-a", "far", "physical", 5)]  # fmt: skip


def section_trials(tmp: Path) -> dict[str, str]:
    run_trial = _first("cosurgeon.trial:run_trial", "cosurgeon.trial.loop:run_trial", "cosurgeon.trial.loop:run_trial")
    config_cls = _first("cosurgeon.control.controller:SharedControlConfig")
    metrics = _first("cosurgeon.study.metrics:trial_metrics")
    from cosurgeon.agents.registry import shared_control_agent
    from cosurgeon.operators.registry import make_operator

    out: dict[str, str] = {}
    cfg = config_cls(time_limit=60.0)
    for agent in ("tgail", "expert"):
        for mode, target, obstacle, seed in TRIALS:
            op = make_operator("population", seed)
            pol = None if mode == "fc" else shared_control_agent(agent, cfg)
            r = run_trial(op, pol, mode, target, obstacle, seed=seed, config=cfg)
            m = metrics(r) if hasattr(r, "dt") else metrics(r, cfg.control_dt)
            m = m.as_json()
            log = r.log.arrays()
            log["obs"] = np.asarray(r.log.obs)
            log["action"] = np.asarray(r.log.action)
            log["rewards"] = np.asarray(r.log.rewards)
            out[f"{agent}/{mode}/{target}/{obstacle}/{seed}"] = _digest(
                {"log": log, "metrics": m, "events": r.events, "failures": r.failures, "status": r.status}
            )
    return out


def section_study(tmp: Path) -> dict[str, str]:
    out: dict[str, str] = {}
    runs = (("dvrk", "tgail", 14, "--no-agent-alone"), ("simulation", "maxent-irl", 8, "--no-agent-alone"),
            ("alone", "tgail", 6, "--agent-alone"))  # fmt: skip
    for protocol, agent, n, alone in runs:
        db = tmp / f"{protocol}.db"
        csv = tmp / f"{protocol}.csv"
        _cli("study", "run", "--protocol", "dvrk" if protocol == "alone" else protocol, "--participants", "2",
             "--db", str(db), "--seed", "3", "--agent", agent, "--surgeons", "calibrated", "--max-trials", str(n),
             alone)  # fmt: skip
        _cli("study", "export", "--db", str(db), "--csv", str(csv))
        with csv.open(newline="") as f:
            rows = [{k: v for k, v in row.items() if k not in STAMPS} for row in DictReader(f)]
        out[protocol] = _digest(rows)
        import pyarrow.parquet as pq

        logs = sorted(tmp.glob(f"{protocol}_logs/*.parquet")) or sorted(tmp.rglob("*.parquet"))
        out[f"{protocol}/logs"] = _digest([pq.read_table(f).to_pydict() for f in logs])
        status = json.loads(_cli("study", "status", "--db", str(db), "--json"))
        out[f"{protocol}/status"] = _digest(_strip(status))
    return out


def section_demos(tmp: Path) -> dict[str, str]:
    from cosurgeon.data.demos import load_demos

    out: dict[str, str] = {}
    for target, obstacle, extra in (("far", "none", []), ("close", "physical", ["--random-starts"])):
        d = tmp / f"demos-{target}-{obstacle}"
        _cli("demos", "record", "--n", "3", "--target", target, "--obstacle", obstacle, "--seed", "5", "--out",
             str(d), *extra)  # fmt: skip
        trajs = load_demos(d)
        out[f"{target}/{obstacle}"] = _digest([[np.asarray(t.observations), np.asarray(t.actions)] for t in trajs])
    return out


def section_train(tmp: Path) -> dict[str, str]:
    out: dict[str, str] = {}
    demos = tmp / "demos-train"
    _cli("demos", "record", "--n", "3", "--target", "far", "--seed", "0", "--out", str(demos))
    tiny = ["--set", "total_timesteps=600", "--set", "n_envs=2", "--set", "n_steps=150", "--set", "batch_size=150",
            "--set", "eval_every=1", "--set", "eval_episodes=1", "--set", "bc_epochs=2"]  # fmt: skip
    for learner in ("gail", "random-gail", "tgail"):
        run = tmp / f"run-{learner}"
        _cli("train", learner, "--demos", str(demos), "--out", str(run), "--seed", "1", *tiny)
        arrays = {}
        for f in sorted(run.rglob("*.npz")):
            with np.load(f) as z:
                arrays[str(f.relative_to(run))] = {k: z[k] for k in sorted(z.files)}
        out[learner] = _digest(arrays)
    run = tmp / "run-maxent"
    _cli("train", "maxent-irl", "--demos", str(demos), "--out", str(run), "--seed", "1")
    files = {}
    for f in sorted(run.rglob("*")):
        if f.suffix == ".npz":
            with np.load(f) as z:
                files[str(f.relative_to(run))] = {k: z[k] for k in sorted(z.files)}
    out["maxent-irl"] = _digest(files)
    return out


def section_calibrate(tmp: Path) -> dict[str, str]:
    out: dict[str, str] = {}
    simulate_fc = _first("cosurgeon.study.calibration:simulate_fc")
    knobs = _first("cosurgeon.study.calibration:KNOBS")
    theta = {k.name: float(np.sqrt(k.low * k.high)) for k in knobs}
    for protocol in ("dvrk", "simulation"):
        out[f"simulate_fc/{protocol}"] = _digest(simulate_fc(protocol, theta, seed=2, people=2, attempts=2))
    cal = tmp / "cal-dvrk.json"
    _cli("calibrate", "--protocol", "dvrk", "--quick", "--seed", "4", "--out", str(cal))
    out["calibrate/dvrk"] = _digest(_strip(json.loads(cal.read_text())))
    return out


def section_evaluate(tmp: Path) -> dict[str, str]:
    gen = json.loads(_cli("evaluate", "generalization", "--agents", "expert,maxent-irl,tgail", "--n-starts", "12",
                          "--seed", "2", "--json", "--out", str(tmp / "gen")))  # fmt: skip
    dep = json.loads(_cli("evaluate", "deployed", "--agents", "tgail", "--n-starts", "2", "--json"))
    return {"generalization": _digest(_strip(gen)), "deployed": _digest(_strip(dep))}


SECTIONS: dict[str, Callable[[Path], dict[str, str]]] = {
    "help": section_help,
    "trials": section_trials,
    "demos": section_demos,
    "study": section_study,
    "train": section_train,
    "calibrate": section_calibrate,
    "evaluate": section_evaluate,
}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--only", default=",".join(SECTIONS), help="comma-separated sections")
    ap.add_argument("--compare", type=Path, default=None, help="a previous fingerprint: report every difference")
    args = ap.parse_args()
    result: dict[str, Any] = {}
    with tempfile.TemporaryDirectory() as d:
        for name in args.only.split(","):
            t0 = time.perf_counter()
            result[name] = SECTIONS[name](Path(d))
            print(f"{name}: {len(result[name])} hashes in {time.perf_counter() - t0:.0f} s", file=sys.stderr)
    args.out.write_text(json.dumps(result, indent=1, sort_keys=True) + "\n")
    if args.compare is None:
        return 0
    before = json.loads(args.compare.read_text())
    diffs = [
        f"{s}/{k}: {before.get(s, {}).get(k)} -> {v}"
        for s, sec in result.items()
        for k, v in sec.items()
        if before.get(s, {}).get(k) != v
    ]
    print("\n".join(diffs) if diffs else f"identical: {sum(len(s) for s in result.values())} hashes", file=sys.stderr)
    return 1 if diffs else 0


if __name__ == "__main__":
    raise SystemExit(main())
