#!/usr/bin/env python3
"""Why SUP touches the far physical obstacle (docs/study.md, "The far-obstacle SUP miss, by experiment").

A diagnosis, not a model change: it runs the dVRK study's SUP trials in the far-peg, physical-obstacle condition
("fo") with the study's own pieces, and changes one factor at a time (the cells are crossed: they are cheap):

- the agent: ``tgail`` (the shipped agent the study uses), ``tgail-obstacle`` (the obstacle-aware ablation),
  ``expert`` (the scripted expert, which reads the block pose from the observation and, as ``--agent expert``, plans
  as if there were no obstacle), all made by ``cosurgeon.agents.registry.shared_control_agent``;
- the operator: ``surgeon`` (the calibrated simulated surgeon of ``cosurgeon study run --surgeons calibrated``,
  ``load_calibration("dvrk").factory()``) or ``idle`` (``IdleOperator``: no input, the agent alone in the loop, as
  ``cosurgeon evaluate deployed`` and the study's agent-alone counterfactual run it:
  ``cosurgeon.trial.deployed.agent_alone_trial``);
- the surgeon's ``sup_lookahead`` [s] (how far ahead it extrapolates the tool's motion to foresee an obstacle hit;
  every participant has 0.6), set by a ``SurgeonFactory`` override, as ``cosurgeon.study.predict`` varies
  ``pedal_modes`` with ``dataclasses.replace`` on the factory. The idle operator has no look-ahead: one cell each.

``--override FIELD=VALUE[,...]`` adds probes: one more surgeon cell per agent, at the model's look-ahead, with
those ``SurgeonParams`` overridden for every participant (e.g. ``planning_time=0``), to see which of the surgeon's
parameters the contacts depend on. A probe is a diagnosis run beside the model, not a change of it.

Every cell has the same participants and start states: the study's participants 0..N-1 of study seed ``--seed``
(``SurgeonSource.participants``; the draw is prefix-stable, so they are the first N of the 20-person study), each
in their fo SUP slot with the slot's seed (``slot_seed`` of that block in their realised block order), with the
protocol's shared-control settings (300 s limit). A surgeon cell is ``cosurgeon.trial.loop.run_trial``, as the study
runner calls it.

Per trial it logs success (placed without a failure event, the paper's), placed, obstacle contact (the event
``obstacle_contact``) and the time of the first, and who drove at that first contact: the tick of the first contact
(the last tick that started before the event's time), its ``k_alpha`` of eq. (2), ``law`` and ``authority``, the
human and agent commands ``|dx_h|`` and ``|dx_a|`` [m/tick] and their weighted shares of eq. (1) (human
``(1 + k_alpha) |dx_h|``, the log's ``human_contribution``; agent ``(1 - k_alpha) |dx_a|``), the same shares summed
over the ``--window`` seconds before it, whether the block was held, and what the surgeon had done before it:
interventions started, pedal pressed, intervening, disagreeing or in a pause (planning a phase, looking again) at
that tick (read from the surgeon's own state after each tick: a wrapper that reads it and changes nothing).
**Who leads** is the controller's own rule (the one that gives the wrist and the jaws to the human:
``SharedController.step``'s ``human_leads``): the human when the law is ``human``, or ``blend`` with
``k_alpha >= 0.5``; the agent otherwise (law ``agent``, or ``blend`` with ``k_alpha < 0.5``). Under eq. (1) at
``k_alpha = 0`` both commands act at weight 1, so the table also gives the human's and the agent's weighted motion
over the window (medians over the trials with a contact).

Writes a JSON record (``--out``: config, seed, package versions, every trial) and prints a Markdown table.

Example::

    PYTHONPATH=src python scripts/sup-obstacle-contact.py --out out/sup-obstacle/contact.json
    PYTHONPATH=src python scripts/sup-obstacle-contact.py --agents tgail --operators surgeon --lookaheads 0.6 \\
        --override planning_time=0,hesitation=0,relook_time=0 --override pedal_after=1,pedal_probability=1
"""

from __future__ import annotations

import argparse
import dataclasses
import functools
import math
import statistics
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

AGENTS = ("tgail", "tgail-obstacle", "expert")
OPERATORS = ("surgeon", "idle")
DEFAULT_LOOKAHEADS = (0.6, 1.2, 2.4)
TARGET, OBSTACLE = "far", "physical"


def _fail(msg: str) -> None:
    print(f"sup-obstacle-contact: error: {msg}", file=sys.stderr)
    raise SystemExit(2)


def _split(text: str, known: tuple[str, ...] | None, what: str) -> list[str]:
    items = [t.strip() for t in text.split(",") if t.strip()]
    if not items:
        _fail(f"--{what} is empty")
    bad = [t for t in items if known is not None and t not in known]
    if bad:
        _fail(f"unknown {what} {', '.join(bad)}; use any of {', '.join(known or ())}")
    return items


class Watched:
    """An operator passed through unchanged; after each ``read`` it notes the simulated surgeon's own state: its
    interventions and pedal presses so far, whether it is intervening, disagreeing, in a pause (planning a new phase
    or looking again: no new sub-movement before ``planner.state.wait_until``) and moving its hand (a sub-movement
    under way). It only reads them."""

    def __init__(self, inner: Any) -> None:
        self.inner = inner
        self.ticks: list[dict[str, Any]] = []

    def connect(self) -> None:
        self.inner.connect()

    def disconnect(self) -> None:
        self.inner.disconnect()

    def reset(self, seed: int | None = None) -> None:
        self.ticks = []
        self.inner.reset(seed)

    def read(self, context: Any) -> Any:
        cmd = self.inner.read(context)
        op, t = self.inner, float(context.time)
        self.ticks.append(
            {
                "time": t,
                "interventions": int(op.stats.interventions),
                "pedal_presses": int(op.stats.pedal_presses),
                "intervening": bool(op.supervisor.state.active),
                "disagreeing": op.supervisor.state.disagree_since is not None,
                "paused": t < float(op.planner.state.wait_until),
                "stroke": op.servo.state.stroke is not None,
                "phase": str(op.planner.state.phase),
            }
        )
        return cmd


def fo_sup_slots(study_seed: int, n: int, protocol: Any) -> list[tuple[int, int, int]]:
    """``(participant, block index, trial seed)`` of each participant's fo SUP slot, as the study runner seeds it."""
    from cosurgeon.study.participants import simulated_seeds
    from cosurgeon.study.schedule import slot_seed

    out = []
    for p, pseed in enumerate(simulated_seeds(study_seed, n)):
        blocks = protocol.blocks(int(pseed))
        b = next(i for i, bl in enumerate(blocks)
                 if (bl.phase, bl.mode, bl.target, bl.obstacle) == ("test", "sup", TARGET, OBSTACLE))  # fmt: skip
        out.append((p, b, slot_seed(study_seed, p, b, 0, bool(blocks[b].until_successes))))
    return out


def contact_analysis(result: Any, watched: Watched | None, window_s: float) -> dict[str, Any]:
    """The trial's outcome, its obstacle contacts and, at the first, who drove (see the module docstring)."""
    from cosurgeon.study.metrics import obstacle_contacts, placed, success

    ev = result.events
    contacts = [float(e["time"]) for e in ev if e.get("kind") == "obstacle_contact"]
    obstacle_collisions = [float(e["time"]) for e in ev if e.get("kind") == "collision"
                           and (e.get("with") == "obstacle" or "obstacle" in str(e.get("with", "")))]  # fmt: skip
    pedals = [float(e["time"]) for e in ev if e.get("kind") == "pedal"]
    row: dict[str, Any] = {
        "status": result.status,
        "success": bool(success(result)),
        "placed": bool(placed(result)),
        "completion_time_s": round(result.completion_time, 3),
        "failures": sorted(set(result.failures)),
        "obstacle_contacts": int(obstacle_contacts(result)),
        "first_contact_s": contacts[0] if contacts else None,
        "first_obstacle_collision_s": obstacle_collisions[0] if obstacle_collisions else None,
        "pedal_s": pedals[0] if pedals else None,
    }
    if watched is not None and watched.ticks:
        row["interventions"] = watched.ticks[-1]["interventions"]
        row["pedal_presses"] = watched.ticks[-1]["pedal_presses"]
        row["first_intervention_s"] = next((w["time"] for w in watched.ticks if w["interventions"] > 0), None)
    if not contacts:
        return row
    t_c = contacts[0]
    arr = result.log.arrays()
    times = arr["time"]
    i = max(0, int(np.searchsorted(times, t_c - 1e-9, side="left")) - 1)  # the last tick started before the event
    k = arr["k_alpha"]
    law = arr["law"]
    dxh = np.linalg.norm(arr["dx_h"], axis=1)
    dxa = np.linalg.norm(arr["dx_a"], axis=1)
    moved = np.linalg.norm(arr["dx"], axis=1) > 0  # a held tick (clutch, dropout) moves nobody
    w_a = np.where(law == "blend", 1.0 - k, np.where(law == "agent", 1.0, 0.0)) * moved
    human_part = arr["human_contribution"]
    agent_part = w_a * dxa
    lo = max(0, i + 1 - max(1, round(window_s / result.dt)))
    agent_leads = bool(law[i] == "agent" or (law[i] == "blend" and k[i] < 0.5))
    obs = result.log.obs[i] if i < len(result.log.obs) else None
    at: dict[str, Any] = {
        "tick_time_s": float(times[i]),
        "k_alpha": float(k[i]),
        "law": str(law[i]),
        "authority": str(arr["authority"][i]),
        "agent_leads": agent_leads,
        "dx_h_mm": 1e3 * float(dxh[i]),
        "dx_a_mm": 1e3 * float(dxa[i]),
        "human_part_mm": 1e3 * float(human_part[i]),
        "agent_part_mm": 1e3 * float(agent_part[i]),
        "window_s": window_s,
        "window_k_alpha_mean": float(np.mean(k[lo : i + 1])),
        "window_human_mm": 1e3 * float(np.sum(human_part[lo : i + 1])),
        "window_agent_mm": 1e3 * float(np.sum(agent_part[lo : i + 1])),
        "holding_block": None if obs is None else bool(obs[18] > 0.5),
        "pedal_before": any(t < t_c for t in pedals),
    }
    at["agent_moves_more"] = at["window_agent_mm"] > at["window_human_mm"]
    if watched is not None and watched.ticks:
        w = watched.ticks[min(i, len(watched.ticks) - 1)]
        before = watched.ticks[lo : i + 1]
        at.update(
            interventions_before=w["interventions"],
            intervened_before=w["interventions"] > 0,
            intervening=w["intervening"],
            disagreeing=w["disagreeing"],
            paused=w["paused"],
            surgeon_phase=w["phase"],
            pedal_presses_before=w["pedal_presses"],
            window_paused_fraction=sum(b["paused"] for b in before) / max(1, len(before)),
            window_stroke_fraction=sum(b["stroke"] for b in before) / max(1, len(before)),
        )
    row["at_first_contact"] = at
    return row


def run_cell(agent: str, operator: str, slots: list[tuple[int, int, int]], people: list[Any],
             source: Any, cfg: Any, window_s: float) -> list[dict[str, Any]]:  # fmt: skip
    """The fo SUP trial of every participant in one cell."""
    from cosurgeon.agents.registry import shared_control_agent
    from cosurgeon.trial.deployed import agent_alone_trial
    from cosurgeon.trial.loop import run_trial

    make_agent = functools.partial(shared_control_agent, agent)
    rows = []
    for (p, block, seed), params in zip(slots, people, strict=True):
        t0 = time.process_time()
        if operator == "idle":
            watched = None
            result = agent_alone_trial(make_agent(cfg), TARGET, OBSTACLE, seed, cfg)
        else:
            watched = Watched(source.operator(params))
            result = run_trial(watched, make_agent(cfg), "sup", TARGET, OBSTACLE, seed=seed, config=cfg)
        row = {"participant": p, "block": block, "seed": seed, **contact_analysis(result, watched, window_s)}
        row["cpu_s"] = round(time.process_time() - t0, 2)
        rows.append(row)
    return rows


def summarise(rows: list[dict[str, Any]]) -> dict[str, Any]:
    """One cell's counts."""
    firsts = [r["first_contact_s"] for r in rows if r["first_contact_s"] is not None]
    at = [r["at_first_contact"] for r in rows if "at_first_contact" in r]
    return {
        "n": len(rows),
        "contact_trials": len(firsts),
        "contacts": sum(r["obstacle_contacts"] for r in rows),
        "success": sum(r["success"] for r in rows),
        "placed": sum(r["placed"] for r in rows),
        "obstacle_collision_trials": sum(r["first_obstacle_collision_s"] is not None for r in rows),
        "median_first_contact_s": statistics.median(firsts) if firsts else None,
        "agent_leads_at_contact": sum(a["agent_leads"] for a in at),
        "agent_moves_more_before_contact": sum(a["agent_moves_more"] for a in at),
        "median_k_alpha_at_contact": statistics.median(a["k_alpha"] for a in at) if at else None,
        "holding_block_at_contact": sum(bool(a["holding_block"]) for a in at),
        "intervened_before_contact": sum(bool(a.get("intervened_before")) for a in at),
        "intervening_at_contact": sum(bool(a.get("intervening")) for a in at),
        "pedal_before_contact": sum(a["pedal_before"] for a in at),
        "paused_at_contact": sum(bool(a.get("paused")) for a in at),
        "hand_still_before_contact": sum(a.get("window_stroke_fraction", 1.0) == 0.0 for a in at),
        "median_window_human_mm": statistics.median(a["window_human_mm"] for a in at) if at else None,
        "median_window_agent_mm": statistics.median(a["window_agent_mm"] for a in at) if at else None,
    }


def operator_label(cell: dict[str, Any]) -> str:
    """The operator, with a probe's overrides."""
    ov = cell.get("overrides") or {}
    return cell["operator"] + "".join(f", {k}={v:g}" for k, v in ov.items())


def cell_name(cell: dict[str, Any]) -> str:
    la = cell["lookahead"]
    return f"{cell['agent']} / {operator_label(cell)}" + ("" if la is None else f" / {la:g} s")


def _overrides(text: str) -> tuple[tuple[str, float], ...]:
    """``field=value,...`` as SurgeonFactory overrides (a whole number stays an int)."""
    out: list[tuple[str, float]] = []
    for item in _split(text, None, "override"):
        name, eq, value = item.partition("=")
        try:
            out.append((name.strip(), int(value) if value.strip().lstrip("-").isdigit() else float(value)))
        except ValueError:
            eq = ""
        if not eq:
            _fail(f"--override wants FIELD=VALUE pairs, got {item!r}")
    return tuple(out)


def table(cells: list[dict[str, Any]], window_s: float) -> str:
    """The Markdown table: one row per cell; the columns after the median count the trials with a contact."""
    cols = ["agent", "operator", "look-ahead [s]", "contact trials", "success", "placed", "median first contact [s]",
            "agent leads at contact (k_α < 0.5)", f"human / agent motion in the {window_s:g} s before [mm]",
            "holding the block", "surgeon intervened before", "intervening at contact", "in a pause at contact",
            "pedal before"]  # fmt: skip
    lines = ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
    for c in cells:
        s = c["summary"]
        n, k = s["n"], s["contact_trials"]
        med = s["median_first_contact_s"]
        surgeon = c["operator"] == "surgeon"

        def of(key: str, surgeon_only: bool = False) -> str:
            return "-" if (surgeon_only and not surgeon) or k == 0 else f"{s[key]} of {k}"  # noqa: B023

        hm, am = s["median_window_human_mm"], s["median_window_agent_mm"]
        cells_md = [
            c["agent"],
            operator_label(c),
            ", ".join(f"{v:g}" for v in c["sup_lookahead_s"]) or "-",
            f"{k} of {n}",
            f"{s['success']} of {n}",
            f"{s['placed']} of {n}",
            "-" if med is None else f"{med:.1f}",
            of("agent_leads_at_contact"),
            "-" if hm is None else f"{hm:.1f} / {am:.1f}",
            of("holding_block_at_contact"),
            of("intervened_before_contact", True),
            of("intervening_at_contact", True),
            of("paused_at_contact", True),
            of("pedal_before_contact", True),
        ]
        lines.append("| " + " | ".join(cells_md) + " |")
    return "\n".join(lines)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--participants", type=int, default=10, help="N: participants 0..N-1 of the study seed")
    ap.add_argument("--seed", type=int, default=0, help="the study seed (the r2 dVRK study: 0)")
    ap.add_argument("--agents", default=",".join(AGENTS), help=f"comma-separated, of: {', '.join(AGENTS)}")
    ap.add_argument("--operators", default=",".join(OPERATORS), help=f"comma-separated, of: {', '.join(OPERATORS)}")
    ap.add_argument("--lookaheads", default=",".join(f"{v:g}" for v in DEFAULT_LOOKAHEADS),
                    help="the surgeon's sup_lookahead values [s], comma-separated (0.6 is the model's)")  # fmt: skip
    ap.add_argument("--override", action="append", default=[], metavar="FIELD=VALUE[,FIELD=VALUE]",
                    help="a further surgeon cell per agent, at the model's look-ahead, with these SurgeonParams "
                    "overrides (a probe of the surgeon's parameters, not a model change); repeatable")  # fmt: skip
    ap.add_argument("--window", type=float, default=0.5, help="[s] before the first contact, for the motion shares")
    ap.add_argument("--out", type=Path, default=None, help="write the JSON record (every trial) here")
    args = ap.parse_args()
    if args.participants < 1:
        _fail(f"--participants must be >= 1, got {args.participants}")
    if not (math.isfinite(args.window) and args.window > 0):
        _fail(f"--window must be a positive number of seconds, got {args.window}")
    agents = _split(args.agents, AGENTS, "agents")
    operators = _split(args.operators, OPERATORS, "operators")
    try:
        lookaheads = [float(v) for v in _split(args.lookaheads, None, "lookaheads")]
    except ValueError:
        _fail(f"--lookaheads must be numbers of seconds, got {args.lookaheads!r}")
    if not all(math.isfinite(v) and v > 0 for v in lookaheads):
        _fail(f"--lookaheads must be positive [s], got {args.lookaheads!r}")
    probes = [_overrides(text) for text in args.override]

    try:
        import torch

        torch.set_num_threads(1)  # one core: the learned agents are small
    except ImportError:
        pass
    from cosurgeon.control.controller import SharedControlConfig
    from cosurgeon.errors import CosurgeonError
    from cosurgeon.provenance import config_dict, run_record, write_json
    from cosurgeon.study.calibration import load_calibration
    from cosurgeon.study.participants import SurgeonSource
    from cosurgeon.study.protocol import get_protocol

    protocol = get_protocol("dvrk")
    cfg = SharedControlConfig(time_limit=protocol.time_limit)  # as `cosurgeon study run --protocol dvrk`
    factory = load_calibration("dvrk").factory()  # as `--surgeons calibrated`
    slots = fo_sup_slots(args.seed, args.participants, protocol)
    plan: list[tuple[str, str, float | None, tuple[tuple[str, float], ...]]] = []
    for a in agents:
        for o in operators:
            plan.extend([(a, o, la, ()) for la in lookaheads] if o == "surgeon" else [(a, o, None, ())])
        plan.extend((a, "surgeon", None, ov) for ov in probes)
    prepared = []
    for a, o, la, ov in plan:  # every cell's people first: a bad override fails before any trial
        extra = (*ov, *((("sup_lookahead", la),) if la is not None else ()))
        try:
            source = SurgeonSource(dataclasses.replace(factory, overrides=(*factory.overrides, *extra)))
            people = source.participants(args.seed, args.participants)
        except CosurgeonError as exc:
            _fail(str(exc))
        prepared.append((a, o, la, ov, source, people))
    t_all = time.process_time()
    wall0 = time.perf_counter()
    cells = []
    for a, o, la, ov, source, people in prepared:
        t0 = time.process_time()
        rows = run_cell(a, o, slots, people, source, cfg, args.window)
        seen = sorted({float(q.sup_lookahead) for q in people}) if o == "surgeon" else []
        cells.append({"agent": a, "operator": o, "lookahead": la, "overrides": dict(ov), "sup_lookahead_s": seen,
                      "cpu_s": round(time.process_time() - t0, 1), "summary": summarise(rows),
                      "trials": rows})  # fmt: skip
        print(f"{cell_name(cells[-1])}: {cells[-1]['summary']['contact_trials']} of {len(rows)} touch "
              f"({cells[-1]['cpu_s']} s CPU)", file=sys.stderr)  # fmt: skip
    cpu = time.process_time() - t_all
    md = table(cells, args.window)
    if args.out is not None:
        record = run_record(
            "scripts/sup-obstacle-contact.py " + " ".join(sys.argv[1:]),
            {
                "protocol": "dvrk",
                "condition": "fo (far peg, physical obstacle), SUP",
                "participants": args.participants,
                "agents": agents,
                "operators": operators,
                "lookaheads_s": lookaheads,
                "probes": [dict(ov) for ov in probes],
                "window_s": args.window,
                "shared_control": config_dict(cfg),
                "surgeons": config_dict(factory),
                "who_leads": "agent when law == 'agent' or (law == 'blend' and k_alpha < 0.5); else the human",
            },
            args.seed,
            slots=[{"participant": p, "block": b, "seed": s} for p, b, s in slots],
            cpu_s=round(cpu, 1),
            wall_s=round(time.perf_counter() - wall0, 1),
            cells=cells,
            table_md=md,
        )
        write_json(args.out, record)
    print(md)
    print(f"\n{len(plan)} cells x {args.participants} trials, {cpu:.0f} s CPU", file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
