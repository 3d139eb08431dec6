"""The mode table of docs/shared-control.md: every mode x variant with the typical simulated surgeon.

Run: ``.venv/bin/python benchmarks/shared_control_modes.py [aware|unaware] [--seeds N]``. ``unaware`` gives the agent
(the scripted expert) no knowledge of the obstacle, standing in for an agent trained without obstacles.
"""

from __future__ import annotations

import argparse
import math

import numpy as np

import cosurgeon  # noqa: F401  (registers the environment)
from cosurgeon.control.controller import SharedControlConfig
from cosurgeon.control.modes import MODES
from cosurgeon.experts.scripted import ScriptedExpert
from cosurgeon.operators.simulated import SimulatedSurgeon
from cosurgeon.study import metrics
from cosurgeon.trial.loop import run_trial


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("agent", choices=["aware", "unaware"], nargs="?", default="aware")
    ap.add_argument("--seeds", type=int, default=2)
    args = ap.parse_args()
    cfg = SharedControlConfig(time_limit=120)
    for target, obstacle in [("far", "none"), ("far", "physical"), ("close", "visual")]:
        for mode in MODES:
            for seed in range(args.seeds):
                agent = ScriptedExpert(
                    obstacle=obstacle if args.agent == "aware" else "none",
                    max_step=cfg.max_speed * cfg.control_dt,
                    max_yaw_step=math.pi / 2 * cfg.control_dt,
                )
                r = run_trial(
                    SimulatedSurgeon(), None if mode == "fc" else agent, mode, target, obstacle, seed=seed, config=cfg
                )
                k = np.asarray(r.log.k_alpha)
                print(
                    f"{target:5s} {obstacle:8s} {mode:5s} seed {seed}: {r.status:7s} {r.completion_time:6.1f} s  "
                    f"input {metrics.human_input(r):.3f} m  clutch {metrics.clutch_count(r):2d}  "
                    f"k_mean {k.mean():.2f}  "
                    f"failures {sorted(set(r.failures))}",
                    flush=True,
                )


if __name__ == "__main__":
    main()
