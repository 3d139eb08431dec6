#!/usr/bin/env bash
# Trains the agents shipped in src/cosurgeon/agents/pretrained/ with the project's own commands, the current defaults
# and seed 0, and copies the files an agent needs (not the resume state) into the package. Usage:
#   scripts/train-shipped-agents.sh [WORKDIR] [NAME ...]    (default runs/shipped and every agent; about 25 minutes
#                                                            on 2 cores for all seven)
# `cosurgeon train` is deterministic for a given machine and package versions: rerunning a line below reproduces
# the shipped actor.npz bit for bit (tests/agents/test_shipped_reproduce.py checks it, marked slow).
set -euo pipefail
cd "$(dirname "$0")/.."
W="${1:-runs/shipped}"
shift || true
C=".venv/bin/cosurgeon"
DEST="src/cosurgeon/agents/pretrained"
mkdir -p "$W"

# name | demonstrations (cosurgeon demos record arguments) | learner
MANIFEST=(
  # The studies' agent: goal-conditioned tGAIL, both pegs, random starts, at the loop's rate (docs/learning.md).
  "tgail|--n 60 --target random --random-starts --rate loop --seed 0|tgail"
  # The obstacle-aware ablation, at the loop's rate: random starts around a physical obstacle at random poses.
  "tgail-obstacle|--n 60 --obstacle physical --obstacle-poses random --random-starts --rate loop --seed 0|tgail"
  # The paper's four learners as the paper trains them: 10 demonstrations to the far peg from one start, 10 Hz env.
  "maxent-irl|--n 10 --seed 0|maxent-irl"
  "gail|--n 10 --seed 0|gail"
  "random-gail|--n 10 --seed 0|random-gail"
  "tgail-paper|--n 10 --seed 0|tgail"
  # The paper's procedure for the close peg (the pair tgail-paper stands for in shared control).
  "tgail-close|--n 10 --target close --seed 0|tgail"
)

SELECTED=("$@")
# Whether NAME is to be trained: every agent when no NAME was given.
selected() {
  [ ${#SELECTED[@]} -eq 0 ] && return 0
  local x
  for x in "${SELECTED[@]}"; do [ "$x" = "$1" ] && return 0; done
  return 1
}

demos_dir() { echo "$W/demos-$(echo "$1" | tr -c 'a-z0-9' '_' | cut -c1-60)"; }
train_one() {
  local name="$1" demos_args="$2" learner="$3"
  # --resume: an interrupted run goes on, a finished one is kept as it is.
  $C train "$learner" --demos "$(demos_dir "$demos_args")" --out "$W/$name" --seed 0 --resume > "$W/$name.log" 2>&1
}

# The demonstrations first, one set at a time (several agents share a set).
for entry in "${MANIFEST[@]}"; do
  IFS='|' read -r name demos_args learner <<< "$entry"
  selected "$name" || continue
  d="$(demos_dir "$demos_args")"
  [ -f "$d/demos.json" ] || $C demos record $demos_args --out "$d" > /dev/null
done
# Then the training, two at a time (one PyTorch thread each) on the 2 cores.
running=0
for entry in "${MANIFEST[@]}"; do
  IFS='|' read -r name demos_args learner <<< "$entry"
  selected "$name" || continue
  train_one "$name" "$demos_args" "$learner" &
  running=$((running + 1))
  if [ "$running" -ge 2 ]; then wait -n; running=$((running - 1)); fi
done
wait

# Only plain weights and JSON are shipped (actor.npz, policy.npz, *.json): SB3's zips are pickles and stay in the run
# directory for --resume.
for entry in "${MANIFEST[@]}"; do
  IFS='|' read -r name demos_args learner <<< "$entry"
  [ -f "$W/$name/checkpoint.json" ] || continue
  selected "$name" || continue
  mkdir -p "$DEST/$name"
  rm -f "$DEST/$name"/*.npz "$DEST/$name"/*.json
  for f in checkpoint.json normalizer.json actor.json actor.npz policy.npz; do
    if [ -f "$W/$name/$f" ]; then cp "$W/$name/$f" "$DEST/$name/"; fi
  done
  printf '%s\n' "$demos_args" > "$DEST/$name/.demos-args"
done
.venv/bin/python - "$DEST" <<'PY'
import json, sys
from pathlib import Path
for d in sorted(Path(sys.argv[1]).iterdir()):
    args = d / ".demos-args"
    if not (d / "checkpoint.json").is_file() or not args.is_file():
        continue
    m = json.loads((d / "checkpoint.json").read_text())
    secs = m.get("train_seconds", m.get("train_time_s", 0.0))
    lines = [
        f"# Shipped agent: {d.name}",
        "",
        "Trained by the project's own commands (scripts/train-shipped-agents.sh), with the defaults of the commit",
        "that shipped it, on the 2-core development machine:",
        "",
        "```bash",
        f"cosurgeon demos record {args.read_text().strip()} --out DEMOS",
        "cosurgeon " + " ".join(
            {"--demos": "DEMOS", "--out": "OUT"}.get(prev, a) for prev, a in zip(["", *m["argv"]], m["argv"])
        ),
        "```",
        "",
        f"- seed: {m['seed']}; created {m['created_utc']}; training time {secs:.0f} s",
        f"- env: {json.dumps(m.get('env', {}))}",
    ]
    if "best_score" in m:
        rule = m.get("config", {}).get("success", "placed")
        lines.append(f"- kept policy: actor.npz, the best evaluated policy; its success ({rule}) on 40 seeded random "
                     f"starts: {m['best_score']:.3f}; steps trained: {m.get('timesteps')}")
    lines.append(f"- versions: {', '.join(f'{k} {v}' for k, v in m['versions'].items())}")
    (d / "README.md").write_text("\n".join(lines) + "\n")
    args.unlink()
    print("wrote", d / "README.md")
PY
