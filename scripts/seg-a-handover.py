"""SEG-A's hand-over release, by experiment: does the agent open the jaws on a block the surgeon has just grasped?

A diagnosis, not a model change (docs/study.md, "SEG-A's failures, read from the event logs"). The dVRK study's
SEG-A trials of the calibrated people (the shipped calibration's posterior median, study seed 0, the protocol's
300 s limit) are run again twice on the same people and trial seeds (``StudyRunConfig(modes=("seg-a",))`` keeps
every trial's seed):

- ``agent``: the studies' agent as it is (the baseline; under r3 it gave the stored study's SEG-A trials);
- ``jaw-held``: the same agent, but while the observation says the block is held (``grasped``) its jaw command is
  replaced by "closed" (:class:`JawHeldWhileGrasped`); everything else of its command is its own.
- ``operator-jaw``: the agent as it is under models r4-r5's controller, where the jaw is the operator's in every SEG-A
  segment (``SharedControlConfig.seg_jaw="operator"``, the fix that followed this diagnosis; registered/REVISIONS.md);
- ``hold``: model r6's controller (``seg_jaw="hold"``): the operator's jaw near the target, held during a movement.

The first two arms run r3's rule for the jaw (``seg_jaw="law"``: the agent commands it while it drives), under which
the diagnosis was made; the calibration, people and agent are the installed ones.

Per arm: SEG-A successes and timeouts per condition (co, cw, fo, fw), and the trials in which the block is released
within 0.1 s of the agent taking the authority (the pattern of the event logs).

    PYTHONPATH=src python scripts/seg-a-handover.py --participants 20 --out out/seg-a-handover
"""

from __future__ import annotations

import argparse
import dataclasses
import functools
import json
import sqlite3
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from cosurgeon.errors import CosurgeonError


class JawHeldWhileGrasped:
    """An agent whose jaw command is "closed" while the observation's ``grasped`` flag is set (index 18 of the
    19-D observation, :data:`cosurgeon.envs.observation.OBS_LAYOUT`); otherwise the inner agent's command."""

    def __init__(self, inner: Any) -> None:
        self.inner = inner
        self.name = f"{getattr(inner, 'name', 'agent')}+jaw-held"

    @property
    def stateless(self) -> bool:
        return bool(self.inner.stateless)

    def reset(self) -> None:
        self.inner.reset()

    def set_scene(self, obstacle: str, pose: Any) -> None:
        from cosurgeon.agents.policy import tell_scene

        tell_scene(self.inner, obstacle, pose)

    def act(self, obs: np.ndarray) -> np.ndarray:
        a = np.array(self.inner.act(obs), dtype=np.float32)
        if float(obs[18]) > 0.5:
            a[4] = -1.0  # the codec reads jaw < 0 as closed (cosurgeon.task.action.ActionCodec)
        return a


def make_agent(spec: str, held: bool, config: Any) -> Any:
    """The study's agent (``shared_control_agent``), wrapped by :class:`JawHeldWhileGrasped` when ``held``."""
    from cosurgeon.agents.registry import shared_control_agent

    agent = shared_control_agent(spec, config)
    return JawHeldWhileGrasped(agent) if held else agent


def _condition(target: str, obstacle: str) -> str:
    return f"{target[0]}{'w' if obstacle == 'none' else 'o'}"


def summarise(db: Path) -> dict[str, Any]:
    """Per condition: SEG-A test trials, successes, timeouts, and trials with a release within 0.1 s of the agent
    taking the authority (and how many of those failed)."""
    con = sqlite3.connect(db)
    out: dict[str, dict[str, int]] = {}
    trials = con.execute(
        "select participant, trial_index, target, obstacle, status, success from trials "
        "where phase='test' and mode='seg-a'"
    ).fetchall()
    for p, ti, target, obstacle, status, success in trials:
        ev = con.execute(
            "select time, kind, detail from events where participant=? and trial_index=? order by time", (p, ti)
        ).fetchall()
        to_agent = [t for t, k, d in ev if k == "authority" and d and '"to": "agent"' in d]
        released = any(k == "release" and any(0.0 <= t - ta < 0.1 for ta in to_agent) for t, k, _ in ev)
        c = out.setdefault(
            _condition(target, obstacle),
            dict.fromkeys(("trials", "successes", "timeouts", "release_at_handover", "release_at_handover_failed"), 0),
        )
        c["trials"] += 1
        c["successes"] += int(bool(success))
        c["timeouts"] += int(status == "timeout")
        c["release_at_handover"] += int(released)
        c["release_at_handover_failed"] += int(released and not success)
    con.close()
    return dict(sorted(out.items()))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--participants", type=int, default=20)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--agent", default="tgail")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--out", type=Path, default=Path("out/seg-a-handover"))
    args = ap.parse_args(argv)
    if args.participants < 1 or args.workers < 1:
        print("seg-a-handover: error: --participants and --workers must be at least 1", file=sys.stderr)
        return 2
    from cosurgeon.control.controller import SharedControlConfig
    from cosurgeon.provenance import package_versions
    from cosurgeon.study.calibration import load_calibration
    from cosurgeon.study.fingerprint import model_fingerprint
    from cosurgeon.study.protocol import get_protocol
    from cosurgeon.study.runner import StudyRunConfig, run_study

    proto = get_protocol("dvrk")
    law = SharedControlConfig(time_limit=proto.time_limit, seg_jaw="law")
    factory = load_calibration("dvrk").factory()
    args.out.mkdir(parents=True, exist_ok=True)
    result: dict[str, Any] = {"config": {k: str(v) for k, v in vars(args).items()}, "versions": package_versions(),
                              "model": model_fingerprint("dvrk")["digest"], "arms": {}}  # fmt: skip
    arms = (
        ("agent", False, law),
        ("jaw-held", True, law),
        ("operator-jaw", False, dataclasses.replace(law, seg_jaw="operator")),
        ("hold", False, dataclasses.replace(law, seg_jaw="hold")),
    )
    for arm, held, cfg in arms:
        t = time.perf_counter()
        db = args.out / f"seg-a-{arm}.db"
        study = StudyRunConfig(proto, args.participants, args.seed, functools.partial(make_agent, args.agent, held),
                               cfg, agent_name=f"{args.agent}{'+jaw-held' if held else ''}", progress=True,
                               workers=args.workers, surgeons=factory, agent_alone=False,
                               modes=("seg-a",))  # fmt: skip
        try:
            run_study(db, study)
        except CosurgeonError as exc:
            print(f"seg-a-handover: error: {exc}", file=sys.stderr)
            return 2
        result["arms"][arm] = {"db": str(db), "wall_s": round(time.perf_counter() - t, 1), "seg_a": summarise(db)}
    (args.out / "seg-a-handover.json").write_text(json.dumps(result, indent=1) + "\n")
    print("| arm | condition | SEG-A successes | timeouts | release at the hand-over (failed) |")
    print("|---|---|---|---|---|")
    for arm, r in result["arms"].items():
        for c, v in r["seg_a"].items():
            print(f"| {arm} | {c} | {v['successes']} of {v['trials']} | {v['timeouts']} | "
                  f"{v['release_at_handover']} ({v['release_at_handover_failed']}) |")  # fmt: skip
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
