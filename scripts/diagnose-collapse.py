#!/usr/bin/env python3
"""Why does a GAIL-family run's last policy fail where its training episodes succeed? (docs/learning.md)

For each training run directory (one of `cosurgeon train` / `cosurgeon sweep`; it reads the run's own SB3
`model.zip`, the last policy, so use it on runs you trained), the policy runs from 40 seeded random starts
(evaluation seeds 10000+, as in training) four ways:

- `det`: the Gaussian's mean, as the kept agent acts and as it is deployed;
- `stoch`: sampled from the Gaussian with the run's learned standard deviation, as PPO trains it;
- `jaw-stoch`: the mean, with noise on the jaw command only;
- `move-stoch`: the mean, with noise on the translation and yaw commands only.

It prints each success rate and, for the failures, the stage they end in. For the mean policy it also prints where
the block ends (the hole's bottom against the goal peg's top) and the last command.

Usage: .venv/bin/python scripts/diagnose-collapse.py RUN_DIR [RUN_DIR ...]
"""

from __future__ import annotations

import json
import sys
from collections import Counter
from pathlib import Path

import numpy as np


def diagnose(run_dir: Path, n: int = 40) -> dict[str, float]:
    from stable_baselines3 import PPO

    from cosurgeon.agents.gail import ObsNormalizer, _eval_seeds
    from cosurgeon.envs.peg_transfer import PegTransferEnv

    model = PPO.load(run_dir / "model.zip", device="cpu")
    norm = ObsNormalizer.from_json(json.loads((run_dir / "normalizer.json").read_text()))
    meta = json.loads((run_dir / "checkpoint.json").read_text())
    env = PegTransferEnv(**dict(meta["env"], time_limit=float(meta["config"]["time_limit"])))
    std = np.exp(model.policy.log_std.detach().numpy())
    rates: dict[str, float] = {}
    for mode in ("det", "stoch", "jaw-stoch", "move-stoch"):
        ok, where, ends = 0, Counter(), []
        rng = np.random.default_rng(123)
        for s in _eval_seeds(0, n):
            obs, info = env.reset(seed=s)
            for _ in range(env.max_steps):
                mean, _ = model.predict(norm(obs), deterministic=True)
                noise = rng.normal(0.0, std)
                a = mean.copy()
                if mode == "stoch":
                    a = mean + noise
                elif mode == "jaw-stoch":
                    a[4] += noise[4]
                elif mode == "move-stoch":
                    a[:4] += noise[:4]
                obs, _, term, trunc, info = env.step(np.clip(a, -1.0, 1.0))
                if term or trunc:
                    break
            ok += bool(info["is_success"])
            if not info["is_success"]:
                where[f"{info['stage']}, block {info['block_location']}"] += 1
                if mode == "det":
                    d = env.sim.hole_bottom() - env.goal_pos
                    off = 1000 * float(np.hypot(d[0], d[1]))
                    ends.append((off, 1000 * float(d[2]), float(mean[2]), float(mean[4])))
        rates[mode] = ok / n
        print(f"{run_dir} {mode}: {ok}/{n} succeed; failures end in {dict(where.most_common(3))}")
        if ends:
            e = np.array(ends)
            print(
                f"  mean policy's failures: hole bottom {np.median(e[:, 0]):.1f} mm off the peg's axis and "
                f"{np.median(e[:, 1]):.1f} mm from its top (median); last vz command {np.median(e[:, 2]):+.2f}, "
                f"jaw command {np.median(e[:, 3]):+.2f} (< 0 keeps the jaws closed)"
            )
    print(f"  policy standard deviation: {np.round(std, 3).tolist()}")
    return rates


if __name__ == "__main__":
    if len(sys.argv) < 2:
        sys.exit(__doc__)
    for arg in sys.argv[1:]:
        diagnose(Path(arg))
