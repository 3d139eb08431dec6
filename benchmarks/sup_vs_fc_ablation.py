"""What moved the simulated dVRK study's SUP-against-FC verdict: one change at a time, on the same participants and
seeds (issue 9).

Each step keeps every earlier change and adds one. Steps that change only how the trials are counted (the success
definition, the censoring) reuse the previous step's database; the others run the whole 20-participant dVRK study
again (`cosurgeon.study.runner.run_study`, the code path of `cosurgeon study run`), with the same study seed, so
every participant has the same parameters, block order and trial seeds in every step.

Run: ``.venv/bin/python benchmarks/sup_vs_fc_ablation.py --out out/ablation [--participants 20] [--workers 2]``.
It resumes (each step's database is kept) and writes ``ablation.json`` and a Markdown table, ``ablation.md``.
"""

from __future__ import annotations

import argparse
import dataclasses
import functools
import json
import math
import time
from pathlib import Path
from typing import Any

import numpy as np
from scipy import stats

from cosurgeon.agents.registry import shared_control_agent
from cosurgeon.control.controller import SharedControlConfig
from cosurgeon.control.deviation import DeviationConfig
from cosurgeon.operators.simulated import SurgeonFactory
from cosurgeon.provenance import package_versions
from cosurgeon.study.metrics import kaplan_meier
from cosurgeon.study.protocol import get_protocol
from cosurgeon.study.runner import StudyRunConfig, run_study
from cosurgeon.study.storage import StudyDB

#: The earlier surgeon: no pauses, open loop, the pedal only in SEG-A and only when willing.
OLD_SURGEON = (
    ("planning_time", 0.0),
    ("hesitation", 0.0),
    ("relook_time", 0.0),
    ("gain_adaptation", 0.0),
    ("reluctant_pedal_s", 1e9),
)
OLD_CONTROL = SharedControlConfig(
    time_limit=120.0,
    deviation=DeviationConfig(regenerate_at_end=False),
    jaw_rule="leader",
    yaw_rule="leader",
    clutch_pauses=False,
)


def _without(overrides: tuple[tuple[str, float], ...], *names: str) -> tuple[tuple[str, float], ...]:
    return tuple((k, v) for k, v in overrides if k not in names)


def steps() -> list[dict[str, Any]]:
    """The ablation, in order: (name, what changed, control config, surgeon factory, how trials are counted)."""
    control = OLD_CONTROL
    surgeon = SurgeonFactory(overrides=OLD_SURGEON, pedal_modes=("seg-a",))
    out: list[dict[str, Any]] = []

    def add(name: str, change: str, success: str = "paper", time_summary: str = "censored", rerun: bool = True) -> None:
        out.append(
            {
                "name": name,
                "change": change,
                "control": control,
                "surgeon": surgeon,
                "success": success,
                "time": time_summary,
                "rerun": rerun,
            }
        )

    add("baseline", "the earlier metrics and model", success="placed", time_summary="mean-with-cap")
    add("success", "success = placed without a failure event (the paper's definition)", time_summary="mean-with-cap",
        rerun=False)  # fmt: skip
    add("censoring", "completion time of placed trials only; timeouts counted, Kaplan-Meier median", rerun=False)
    control = dataclasses.replace(control, deviation=DeviationConfig(regenerate_at_end=True))
    add("horizon", "the reference path is re-planned when the tool reaches the end of a horizon-cut path")
    control = dataclasses.replace(control, jaw_rule="last-change", yaw_rule="blend")
    add("jaw", "jaw: whoever asked for a change last; yaw blended by eq. (1)")
    control = dataclasses.replace(control, clutch_pauses=True)
    add("clutch", "the clutch pauses the robot, agent included")
    surgeon = SurgeonFactory(overrides=_without(OLD_SURGEON, "reluctant_pedal_s"))
    add("pedal", "the pedal in every mode (willing: after unfollowed interventions; reluctant: after 30 s stuck)")
    surgeon = SurgeonFactory(overrides=_without(surgeon.overrides, "gain_adaptation"))
    add("closed-loop", "the surgeon estimates the tool-per-hand gain it sees (eq. (1) and the agent) and adapts")
    surgeon = SurgeonFactory(overrides=())
    add("timing", "the surgeon pauses to plan, hesitates at the jaws and re-looks after a miss")
    control = dataclasses.replace(control, time_limit=get_protocol("dvrk").time_limit)
    add("time-limit", f"the dVRK protocol's trial limit, {get_protocol('dvrk').time_limit:.0f} s instead of 120 s")
    return out


def summarise(rows: list[dict[str, Any]], success: str, time_summary: str, limit: float) -> dict[str, Any]:
    """Per mode: success rate, timeouts, time (as the step counts it), human contribution; SUP vs FC."""
    test = [r for r in rows if r["phase"] == "test"]
    out: dict[str, Any] = {}
    per_participant: dict[str, dict[int, float]] = {}
    for mode in ("sup", "seg-a", "fc"):
        rs = [r for r in test if r["mode"] == mode]
        ok = [int(r["placed"] if success == "placed" else r["success"]) for r in rs]
        done = [r for r in rs if r["placed"]]
        km = kaplan_meier([r["completion_time"] for r in rs], [r["placed"] for r in rs])
        times: dict[int, list[float]] = {}
        for r in rs if time_summary == "mean-with-cap" else done:
            times.setdefault(int(r["participant"]), []).append(float(r["completion_time"]))
        per_participant[mode] = {p: float(np.mean(v)) for p, v in times.items()}
        out[mode] = {
            "trials": len(rs),
            "success_rate": float(np.mean(ok)) if ok else math.nan,
            "placed_rate": float(np.mean([r["placed"] for r in rs])) if rs else math.nan,
            "timeouts": sum(r["status"] == "timeout" for r in rs),
            "time_mean_s": float(np.mean(list(per_participant[mode].values()))) if per_participant[mode] else None,
            "km_median_s": km.median,
            "human_contribution_m": float(np.mean([r["human_contribution"] for r in rs])) if rs else None,
            "obstacle_contacts": int(sum(r["obstacle_contacts"] for r in rs)),
        }
    both = sorted(set(per_participant["sup"]) & set(per_participant["fc"]))
    diff = [per_participant["sup"][p] - per_participant["fc"][p] for p in both]
    p_value = float(stats.wilcoxon(diff).pvalue) if len(diff) >= 6 and any(diff) else None
    out["sup_vs_fc"] = {
        "participants": len(both),
        "time_ratio": (out["sup"]["time_mean_s"] / out["fc"]["time_mean_s"]) if out["fc"]["time_mean_s"] else None,
        "median_paired_difference_s": float(np.median(diff)) if diff else None,
        "wilcoxon_p": p_value,
        "verdict": None if not diff else ("SUP faster" if np.median(diff) < 0 else "SUP slower"),
    }
    out["time_counted_as"] = time_summary
    out["success_counted_as"] = success
    out["time_limit_s"] = limit
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--out", type=Path, default=Path("out/ablation"))
    ap.add_argument("--participants", type=int, default=20)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--agent", default="tgail")
    ap.add_argument("--workers", type=int, default=2)
    args = ap.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    proto = get_protocol("dvrk")
    results: list[dict[str, Any]] = []
    db_path: Path | None = None
    for i, st in enumerate(steps()):
        if st["rerun"] or db_path is None:
            db_path = args.out / f"{i:02d}_{st['name']}.db"
            t0 = time.perf_counter()
            study = StudyRunConfig(
                proto,
                args.participants,
                args.seed,
                functools.partial(shared_control_agent, args.agent),
                st["control"],
                agent_name=args.agent,
                progress=True,
                workers=args.workers,
                surgeons=st["surgeon"],
                agent_alone=False,
            )
            run_study(db_path, study)
            wall = time.perf_counter() - t0
        else:
            wall = 0.0
        with StudyDB.open(db_path, create=False) as db:
            rows = db.trials()
        summary = summarise(rows, st["success"], st["time"], st["control"].time_limit)
        results.append({"step": st["name"], "change": st["change"], "db": db_path.name, "wall_s": wall, **summary})
        s, f = summary["sup"], summary["fc"]
        print(
            f"{st['name']:12s} SUP success {s['success_rate']:.2f} time {s['time_mean_s']} (KM {s['km_median_s']}, "
            f"{s['timeouts']} timeouts) | FC success {f['success_rate']:.2f} time {f['time_mean_s']} | "
            f"{summary['sup_vs_fc']}",
            flush=True,
        )
    record = {
        "config": {"participants": args.participants, "seed": args.seed, "agent": args.agent, "protocol": "dvrk"},
        "versions": package_versions(),
        "steps": results,
    }
    (args.out / "ablation.json").write_text(json.dumps(record, indent=1, default=str))
    lines = [
        "| step | change | SUP success | FC success | SUP time [s] | FC time [s] | SUP KM median [s] | "
        "FC KM median [s] | SUP timeouts | SUP/FC time | Wilcoxon p |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in results:
        s, f, v = r["sup"], r["fc"], r["sup_vs_fc"]

        def fmt(x: Any, d: int = 1) -> str:
            return "–" if x is None else f"{x:.{d}f}"

        lines.append(
            f"| {r['step']} | {r['change']} | {s['success_rate']:.2f} | {f['success_rate']:.2f} | "
            f"{fmt(s['time_mean_s'])} | {fmt(f['time_mean_s'])} | {fmt(s['km_median_s'])} | {fmt(f['km_median_s'])} | "
            f"{s['timeouts']} | {fmt(v['time_ratio'], 2)} | "
            f"{fmt(v['wilcoxon_p'], 3)} |"
        )
    (args.out / "ablation.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
