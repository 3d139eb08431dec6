#!/usr/bin/env python3
"""Per mode and condition, two study databases of the same people side by side (docs/learning.md).

For the paired variants of `cosurgeon study predict` (the same participants, the same trial seeds): success (the
paper's, a transfer without failures), the trials with a collision, completion time of the placed trials and the
human input ratio (human input over the FC mean of the same participant and condition is not needed here; the
ratio is to the study's own human input). Test trials only.

Usage: .venv/bin/python scripts/compare-agents-in-study.py A.db B.db [--mode sup,seg-a]
"""

from __future__ import annotations

import json
import sys
from collections import defaultdict

import numpy as np


def summary(path: str) -> dict[tuple[str, str, str], dict[str, float]]:
    from cosurgeon.study.storage import StudyDB

    with StudyDB.open(path, create=False) as db:
        rows = [r for r in db.trials() if r.get("phase") == "test"]
    by: dict[tuple[str, str, str], list[dict]] = defaultdict(list)
    for r in rows:
        by[(r["mode"], r["target"], r["obstacle"])].append(r)
    out = {}
    for key, rs in sorted(by.items()):
        placed = [r for r in rs if r["placed"]]
        out[key] = {
            "trials": len(rs),
            "participants": len({r["participant"] for r in rs}),
            "success": float(np.mean([r["success"] for r in rs])),
            "with_collision": float(np.mean(["collision" in json.loads(r["failures"] or "[]") for r in rs])),
            "time_placed_s": float(np.mean([r["completion_time"] for r in placed])) if placed else float("nan"),
            "human_input": float(np.mean([r["human_input"] for r in rs])),
        }
    return out


if __name__ == "__main__":
    args = [a for a in sys.argv[1:] if not a.startswith("--")]
    modes = None
    if "--mode" in sys.argv:
        modes = set(sys.argv[sys.argv.index("--mode") + 1].split(","))
        args = [a for a in args if a != sys.argv[sys.argv.index("--mode") + 1]]
    if len(args) != 2:
        sys.exit(__doc__)
    a, b = summary(args[0]), summary(args[1])
    print("| mode | condition | n | success A | success B | collision A | collision B | time A [s] | time B [s] |")
    print("|---|---|---|---|---|---|---|---|---|")
    for key in a:
        if key not in b or (modes and key[0] not in modes):
            continue
        x, y = a[key], b[key]
        print(
            f"| {key[0]} | {key[1]}, {key[2]} | {x['trials']} | {x['success']:.2f} | {y['success']:.2f} | "
            f"{x['with_collision']:.2f} | {y['with_collision']:.2f} | {x['time_placed_s']:.1f} | "
            f"{y['time_placed_s']:.1f} |"
        )
