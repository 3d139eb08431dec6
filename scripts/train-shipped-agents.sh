#!/usr/bin/env bash
# Trains the default agents shipped in src/cosurgeon/agents/pretrained/, with the project's own commands and seed 0,
# and copies the files an agent needs (not the resume state) into the package. Usage:
#   scripts/train-shipped-agents.sh [WORKDIR]        (default runs/shipped; about 15 minutes on 2 cores)
set -euo pipefail
cd "$(dirname "$0")/.."
W="${1:-runs/shipped}"
C=".venv/bin/cosurgeon"
DEST="src/cosurgeon/agents/pretrained"
mkdir -p "$W"
[ -f "$W/demos/demos.json" ] || $C demos record --n 10 --out "$W/demos" --seed 0
[ -f "$W/demos-close/demos.json" ] || $C demos record --n 10 --target close --out "$W/demos-close" --seed 0
[ -f "$W/demos-obstacle/demos.json" ] || \
  $C demos record --n 10 --obstacle physical --obstacle-poses random --out "$W/demos-obstacle" --seed 0
$C train maxent-irl --demos "$W/demos" --out "$W/maxent-irl" --seed 0
# The shipped agents were trained with 4 BC steps per PPO update, the default before 2026-12-17 (now 64, which fixes
# the late collapse; docs/learning.md); B keeps their setting so that this script reproduces their procedure.
B="--set bc_reg_steps=4"
# The three GAIL variants share the 2 cores; each is well under its 20-minute budget even so.
for a in gail random-gail tgail; do
  $C train "$a" --demos "$W/demos" --out "$W/$a" --seed 0 $B --resume > "$W/$a.log" 2>&1 &
done
wait
# tGAIL for the close peg, which the dVRK study's close-peg trials use, and the obstacle-aware tGAIL (the ablation of
# docs/learning.md: version 2 observations, demonstrations around a physical obstacle at random poses), side by side.
$C train tgail --demos "$W/demos-close" --out "$W/tgail-close" --seed 0 $B --resume > "$W/tgail-close.log" 2>&1 &
$C train tgail --demos "$W/demos-obstacle" --out "$W/tgail-obstacle" --seed 0 $B --resume > "$W/tgail-obstacle.log" 2>&1 &
wait
# Only plain weights and JSON are shipped (actor.npz, policy.npz, *.json): SB3's zips are pickles and stay in the run
# directory for --resume. A run trained before `cosurgeon train` wrote actor.npz is converted first (our own run).
for a in gail random-gail tgail tgail-close tgail-obstacle; do
  [ -f "$W/$a/actor.json" ] || .venv/bin/python -m cosurgeon.agents.export "$W/$a"
done
for a in maxent-irl gail random-gail tgail tgail-close tgail-obstacle; do
  mkdir -p "$DEST/$a"
  rm -f "$DEST/$a/policy.zip"
  for f in checkpoint.json normalizer.json actor.json actor.npz policy.npz; do
    if [ -f "$W/$a/$f" ]; then cp "$W/$a/$f" "$DEST/$a/"; fi
  done
done
.venv/bin/python - "$DEST" <<'PY'
import json, sys
from pathlib import Path
for d in sorted(Path(sys.argv[1]).iterdir()):
    if not (d / "checkpoint.json").is_file():
        continue
    m = json.loads((d / "checkpoint.json").read_text())
    secs = m.get("train_seconds", m.get("train_time_s", 0.0))
    lines = [
        f"# Shipped agent: {d.name}",
        "",
        "Trained by the project's own command (scripts/train-shipped-agents.sh), on the 2-core development machine:",
        "",
        "```bash",
        "cosurgeon demos record --n 10 --out DEMOS --seed 0"
        + (" --target close" if d.name.endswith("-close") else "")
        + (" --obstacle physical --obstacle-poses random" if d.name.endswith("-obstacle") else ""),
        "cosurgeon " + " ".join(
            {"--demos": "DEMOS", "--out": "OUT"}.get(prev, a) for prev, a in zip(["", *m["argv"]], m["argv"])
        ),
        "```",
        "",
        f"- seed: {m['seed']}; created {m['created_utc']}; training time {secs:.0f} s",
    ]
    if "best_score" in m:
        kept = m.get("agent", "").replace("policy.zip", "actor.npz")  # runs from before actor.npz named the zip
        lines.append(f"- kept policy: {kept}; its evaluation success on 40 seeded random starts: "
                     f"{m['best_score']:.3f}; steps trained: {m.get('timesteps')}")
    lines.append(f"- versions: {', '.join(f'{k} {v}' for k, v in m['versions'].items())}")
    (d / "README.md").write_text("\n".join(lines) + "\n")
    print("wrote", d / "README.md")
PY
