#!/usr/bin/env python3
"""Why agents that work in their 10 Hz env fail alone in the 50 Hz loop: one factor at a time, on the same starts.

Every agent runs alone (SUP, idle operator, as ``cosurgeon evaluate deployed``) from the same seeded starts (start
seed ``seed * 100003 + i``, the env's own random start, as ``evaluate deployed`` draws them) under each factor:

- ``env-10Hz``     the agent in its training env (``PegTransferEnv``, 10 Hz, tracking bound 10 mm), the reference;
- ``env-50Hz``     the same env at 50 Hz (the rate alone; its tracking bound follows: 2 mm);
- ``env-50Hz-track10``  the env at 50 Hz with the 10 Hz env's tracking bound (10 mm);
- ``loop-50Hz``    the shared-control loop as deployed (the default of every setting);
- ``loop-10Hz``    the loop at 10 Hz (control_dt 0.1: the loop's caps, tracking bound and path rollouts follow; no
                   tremor filter, which needs 30 Hz and filters the idle operator's zeros anyway);
- ``loop-track10`` the 50 Hz loop with the 10 Hz tracking bound (``sim_kwargs={"max_tracking_error": 0.01}``);
- ``loop-axis-cap``  the 50 Hz loop, the safety bound capping each component, not the length (as the env clips);
- ``loop-no-yaw-cap`` the 50 Hz loop without the safety bound's yaw-rate cap;
- ``loop-k0``      the 50 Hz loop with k_alpha forced to 0 (the ``fixed`` arbiter at alpha 0: the agent alone acts,
                   the reference path is rolled out but not used);
- ``loop-hold5``   the 50 Hz loop, the agent asked every 5th tick and its command held (``HeldPolicy``: its
                   trained 10 Hz);
- ``loop-hold5-track10`` both: the agent at its trained rate and the arm's tracking bound of its training env;
- ``loop-10Hz-axis-cap``  the loop at 10 Hz with the per-component cap: every setting the env has, in the loop;
- ``loop-hold5-axis-cap`` the 50 Hz loop, the agent held for 5 ticks, the per-component cap.

The scripted expert's step sizes follow the rate its decisions are made at (``shared_control_agent``); the learned
agents are the shipped weights. A success is a placement without a failure event (the paper's); placements are
counted beside. Each count has a Wilson 95 % interval. ``--obs-check`` also compares, at every 25th tick of the first
loop trial per condition, the loop's observation with the env's observation of the same simulator state (the robot's
snapshot set into a fresh env of the same settings) and the agent's action on each.

Example::

    PYTHONPATH=src python scripts/deployed-factors.py --agents tgail,random-gail,expert --n-starts 20 \\
        --factors env-10Hz,loop-50Hz,loop-hold5 --conditions close-none,far-none --json --out out/factors.json
"""

from __future__ import annotations

import argparse
import functools
import json
import math
import sys
import time
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from types import SimpleNamespace
from typing import Any

FACTORS: dict[str, dict[str, Any]] = {
    "env-10Hz": {"where": "env", "dt": 0.1},
    "env-50Hz": {"where": "env", "dt": 0.02},
    "env-50Hz-track10": {"where": "env", "dt": 0.02, "track": 0.01},
    "loop-50Hz": {"where": "loop", "dt": 0.02},
    "loop-10Hz": {"where": "loop", "dt": 0.1},
    "loop-track10": {"where": "loop", "dt": 0.02, "track": 0.01},
    "loop-axis-cap": {"where": "loop", "dt": 0.02, "per_axis": True},
    "loop-no-yaw-cap": {"where": "loop", "dt": 0.02, "yaw_cap": False},
    "loop-k0": {"where": "loop", "dt": 0.02, "k0": True},
    "loop-hold5": {"where": "loop", "dt": 0.02, "hold": 5},
    "loop-hold5-track10": {"where": "loop", "dt": 0.02, "hold": 5, "track": 0.01},
    "loop-10Hz-axis-cap": {"where": "loop", "dt": 0.1, "per_axis": True},
    "loop-hold5-axis-cap": {"where": "loop", "dt": 0.02, "hold": 5, "per_axis": True},
}
CONDITIONS = ("close-none", "close-visual", "far-none", "far-physical")


def wilson(k: int, n: int, z: float = 1.96) -> tuple[float, float]:
    """Wilson score interval of the proportion k / n (95 % by default)."""
    if n == 0:
        return (math.nan, math.nan)
    p = k / n
    d = 1 + z * z / n
    c = (p + z * z / (2 * n)) / d
    h = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / d
    return (max(0.0, c - h), min(1.0, c + h))


def make_agent(spec: str, decision_dt: float) -> Any:
    """A fresh agent: the shipped weights (``tgail`` is the per-peg pair), or the expert stepped for ``decision_dt``."""
    from cosurgeon.agents.registry import shared_control_agent

    return shared_control_agent(spec, SimpleNamespace(max_speed=0.05, control_dt=decision_dt))  # type: ignore[arg-type]


def run_one(spec: str, factor: str, condition: str, seed: int, time_limit: float, obs_check: bool) -> dict[str, Any]:
    """One start of one agent under one factor; a JSON-ready row."""
    from cosurgeon.trial.log import success

    f = FACTORS[factor]
    target, obstacle = condition.split("-")
    hold = int(f.get("hold", 1))
    dt = float(f["dt"])
    agent = make_agent(spec, dt * hold)
    sim_kwargs = {"max_tracking_error": f["track"]} if "track" in f else None
    row: dict[str, Any] = {"seed": seed}
    if f["where"] == "env":
        from cosurgeon.envs.peg_transfer import PegTransferEnv
        from cosurgeon.envs.rollout import rollout

        env = PegTransferEnv(target=target, obstacle=obstacle, control_dt=dt, time_limit=time_limit,
                             **(sim_kwargs or {}))  # fmt: skip
        res = rollout(env, agent, seed=seed)
        env.close()
        row.update(placed=bool(res.success), clean=bool(res.clean), time=res.steps * dt if res.success else None,
                   failures=sorted(set(res.failures)), status="success" if res.success else "timeout")  # fmt: skip
        return row
    from cosurgeon.control.controller import SharedControlConfig
    from cosurgeon.control.safety import SafetyLimits
    from cosurgeon.envs.policy import HeldPolicy
    from cosurgeon.operators.base import IdleOperator
    from cosurgeon.sim.peg_transfer import Workspace
    from cosurgeon.trial.loop import run_trial

    kw: dict[str, Any] = {"control_dt": dt, "time_limit": time_limit}
    if dt > 1 / 30:  # the tremor filter needs >= 30 Hz; the idle operator's command is zero either way
        kw["tremor_filter"] = "none"
    if f.get("k0"):
        kw.update(arbiter="fixed", arbiter_alpha=0.0)
    cfg = SharedControlConfig(**kw)
    limits = None
    if f.get("per_axis") or f.get("yaw_cap") is False:
        ws = Workspace()
        limits = SafetyLimits(cfg.step_len, 1e3 if f.get("yaw_cap") is False else cfg.yaw_step, (ws.low, ws.high),
                              per_axis=bool(f.get("per_axis")))  # fmt: skip
    policy = HeldPolicy(agent, hold) if hold > 1 else agent
    check = _ObsCheck(target, obstacle, dt, sim_kwargs, make_agent(spec, dt * hold)) if obs_check else None
    # agent_alone_trial is run_trial(IdleOperator(), agent, "sup", ...); called here to pass the obs check's hook.
    r = run_trial(IdleOperator(), policy, "sup", target, obstacle, seed=seed, config=cfg, sim_kwargs=sim_kwargs,
                  limits=limits, on_tick=check)  # fmt: skip
    row.update(placed=bool(r.placed), clean=bool(success(r)), time=r.completion_time if r.placed else None,
               failures=sorted(set(r.failures)), status=r.status)  # fmt: skip
    if check is not None:
        row["obs_check"] = check.result()
    return row


class _ObsCheck:
    """An ``on_tick`` hook: every 25th tick, the robot's simulator state set into a fresh env of the same settings;
    the largest difference between the loop's observation and the env's, and between a stateless agent's actions on
    the two."""

    def __init__(self, target: str, obstacle: str, dt: float, sim_kwargs: dict[str, Any] | None, agent: Any) -> None:
        from cosurgeon.envs.peg_transfer import PegTransferEnv

        self.env = PegTransferEnv(target=target, obstacle=obstacle, control_dt=dt, **(sim_kwargs or {}))
        self.env.reset(seed=0)
        self.agent = agent if agent.stateless else None
        self.ticks = 0
        self.obs_diff = self.act_diff = 0.0

    def __call__(self, robot: Any, info: dict[str, Any]) -> None:
        import numpy as np

        self.ticks += 1
        if self.ticks % 25:
            return
        self.env.sim.set_state(robot.snapshot())
        mine, theirs = self.env.observation(), robot.observation()
        self.obs_diff = max(self.obs_diff, float(np.max(np.abs(mine - theirs))))
        if self.agent is not None:
            d = np.max(np.abs(self.agent.act(mine) - self.agent.act(theirs)))
            self.act_diff = max(self.act_diff, float(d))

    def result(self) -> dict[str, Any]:
        self.env.close()
        return {"max_abs_obs_diff": self.obs_diff, "max_abs_action_diff": self.act_diff, "ticks": self.ticks}


def summarise(rows: list[dict[str, Any]]) -> dict[str, Any]:
    n = len(rows)
    k = sum(r["clean"] for r in rows)
    p = sum(r["placed"] for r in rows)
    times = sorted(r["time"] for r in rows if r["clean"])
    kinds: dict[str, int] = {}
    for r in rows:
        for kind in r["failures"]:
            kinds[kind] = kinds.get(kind, 0) + 1
    out = {"n": n, "success": k, "placed": p, "success_ci95": wilson(k, n), "placed_ci95": wilson(p, n),
           "timeouts": sum(r["status"] == "timeout" for r in rows), "failure_kinds": kinds,
           "median_time_s": times[len(times) // 2] if times else None}  # fmt: skip
    checks = [r["obs_check"] for r in rows if "obs_check" in r]
    if checks:
        out["obs_check"] = {k: max(c[k] for c in checks) for k in ("max_abs_obs_diff", "max_abs_action_diff")}
    return out


def _fail(msg: str) -> None:
    print(f"deployed-factors: error: {msg}", file=sys.stderr)
    raise SystemExit(2)


def _split(text: str, known: tuple[str, ...] | None, what: str) -> list[str]:
    items = [t.strip() for t in text.split(",") if t.strip()]
    if not items:
        _fail(f"--{what} is empty")
    bad = [t for t in items if known is not None and t not in known]
    if bad:
        _fail(f"unknown {what} {', '.join(bad)}; use any of {', '.join(known or ())}")
    return items


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--agents", default="tgail,random-gail,expert",
                    help="comma-separated shipped names or 'expert' (tgail is tgail+tgail-close)")  # fmt: skip
    ap.add_argument("--n-starts", type=int, default=20, help="starts per condition")
    ap.add_argument("--seed", type=int, default=0, help="start seeds are seed * 100003 + i, as in evaluate deployed")
    ap.add_argument("--factors", default=",".join(FACTORS), help=f"comma-separated, of: {', '.join(FACTORS)}")
    ap.add_argument("--conditions", default=",".join(CONDITIONS), help=f"comma-separated, of: {', '.join(CONDITIONS)}")
    ap.add_argument("--time-limit", type=float, default=60.0, help="[s] per start, every factor (env ones too)")
    ap.add_argument("--workers", type=int, default=1, help="processes")
    ap.add_argument("--obs-check", action="store_true", help="compare loop and env observations (first start)")
    ap.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    ap.add_argument("--out", type=Path, default=None, help="write the JSON record (with every start) here")
    args = ap.parse_args()
    if args.n_starts < 1:
        _fail(f"--n-starts must be >= 1, got {args.n_starts}")
    if args.workers < 1:
        _fail(f"--workers must be >= 1, got {args.workers}")
    if not (math.isfinite(args.time_limit) and args.time_limit > 0):
        _fail(f"--time-limit must be a positive number of seconds, got {args.time_limit}")
    agents = _split(args.agents, None, "agents")
    factors = _split(args.factors, tuple(FACTORS), "factors")
    conditions = _split(args.conditions, CONDITIONS, "conditions")
    from cosurgeon.errors import CosurgeonError

    for spec in agents:
        try:
            make_agent(spec, 0.1)
        except CosurgeonError as exc:
            _fail(str(exc))
    jobs = [(a, f, c, args.seed * 100003 + i, args.obs_check and i == 0 and f.startswith("loop"))
            for a in agents for f in factors for c in conditions for i in range(args.n_starts)]  # fmt: skip
    t0 = time.perf_counter()
    call: Callable[..., dict[str, Any]] = functools.partial(run_one, time_limit=args.time_limit)
    if args.workers == 1:
        rows = [call(a, f, c, s, obs_check=o) for a, f, c, s, o in jobs]
    else:
        with ProcessPoolExecutor(args.workers) as pool:
            futs = [pool.submit(call, a, f, c, s, obs_check=o) for a, f, c, s, o in jobs]
            rows = [fu.result() for fu in futs]
    wall = time.perf_counter() - t0
    table: dict[str, dict[str, dict[str, Any]]] = {}
    per_start: dict[str, dict[str, dict[str, list[dict[str, Any]]]]] = {}
    for (a, f, c, _, _), row in zip(jobs, rows, strict=True):
        per_start.setdefault(a, {}).setdefault(f, {}).setdefault(c, []).append(row)
    for a, by_f in per_start.items():
        for f, by_c in by_f.items():
            table.setdefault(a, {})[f] = {c: summarise(rs) for c, rs in by_c.items()}
    record = {
        "command": "scripts/deployed-factors.py " + " ".join(sys.argv[1:]),
        "config": {
            "agents": agents,
            "factors": factors,
            "conditions": conditions,
            "n_starts": args.n_starts,
            "seed": args.seed,
            "time_limit": args.time_limit,
        },
        "wall_s": round(wall, 1),
        "table": table,
    }
    if args.out is not None:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps({**record, "starts": per_start}, indent=1) + "\n")
    if args.json:
        print(json.dumps(record))
        return 0
    for a, by_f in table.items():
        for f, by_c in by_f.items():
            cells = []
            for c, s in by_c.items():
                lo, hi = s["success_ci95"]
                cells.append(f"{c} {s['success']:2d}/{s['n']} [{lo:.2f},{hi:.2f}] ({s['placed']} placed)")
            print(f"{a:12s} {f:19s} " + "; ".join(cells))
    print(f"wall {wall:.0f} s", file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
