#!/usr/bin/env python
"""Print a sweep's table as Markdown (docs/learning.md): per learner, successes counted the paper's way (placed
without a failure event) with placements beside, over the training seeds, in the env (the generalisation starts)
and deployed (alone in the 50 Hz loop), with mean, SD and Student-t 95 % interval over seeds, and the core-hours.

    python scripts/sweep-table.py out/sweep-tgail/sweep.json [more sweep.json ...]
"""

from __future__ import annotations

import json
import sys
from pathlib import Path


def _pct(x: float | None) -> str:
    return "-" if x is None else f"{100 * x:.1f}"


def _ci(row: dict) -> str:
    ci = row.get("ci95")
    return "-" if ci is None else f"{100 * ci[0]:.1f}–{100 * min(1.0, ci[1]):.1f}"


def main(paths: list[str]) -> None:
    print("| learner | where | successes per seed (placed) | mean % | SD % | 95 % interval % |")
    print("|---|---|---|---|---|---|")
    hours = 0.0
    for p in paths:
        rec = json.loads(Path(p).read_text())
        hours += rec["core_hours"]
        for name, row in rec["learners"].items():
            per = ", ".join(f"{s} ({pl})" for s, pl in zip(row["successes"], row["placed"], strict=True))
            where = f"env, {row['n']} generalisation starts"
            print(f"| {name} | {where} | {per} | {_pct(row['mean'])} | {_pct(row['sd'])} | {_ci(row)} |")
            for cond, d in row.get("deployed", {}).items():
                per = ", ".join(f"{s} ({pl})" for s, pl in zip(d["successes"], d["placed"], strict=True))
                where = f"deployed, {cond}, {d['n']} starts"
                print(f"| {name} | {where} | {per} | {_pct(d['mean'])} | {_pct(d['sd'])} | {_ci(d)} |")
    print(f"\n{hours:.2f} core-hours ({', '.join(paths)})")


if __name__ == "__main__":
    main(sys.argv[1:])
