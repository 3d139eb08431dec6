"""Shared-control trials written as a demonstration set (Minari), through the expert recorder's writer; a person's
demonstrations on a robot (:func:`record_person_demos`)."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from cosurgeon.trial.log import TrialResult

if TYPE_CHECKING:
    from cosurgeon.control.controller import SharedControlConfig
    from cosurgeon.operators.base import Operator

__all__ = ["record_person_demos", "record_trials_as_demos"]


def record_trials_as_demos(
    out: Path | str, results: list[TrialResult], operator_name: str, overwrite: bool = False
) -> dict[str, Any]:
    """Write shared-control trials as a demonstration set, through the same writer as the expert recorder.

    Each trial becomes one episode: the observations and the executed actions (the arbitrated command). All trials
    must share the target and obstacle. Returns the sidecar record.
    """
    from cosurgeon.data.demos import DemoFileError, episode_buffer, write_demos
    from cosurgeon.errors import require

    require("minari.data_collector.episode_buffer", "learn", what="recording trials as demos")

    out = Path(out)
    if not results:
        raise DemoFileError("no trials to record")
    if out.exists() and any(out.iterdir()) and not overwrite:
        raise DemoFileError(f"{out} already exists and is not empty; choose another directory")
    variants = {(r.target, r.obstacle) for r in results}
    if len(variants) != 1:
        raise DemoFileError(f"trials mix variants {sorted(variants)}; record one target/obstacle per set")
    buffers: list[Any] = []
    episodes: list[dict[str, Any]] = []
    for i, r in enumerate(results):
        if not r.log.action or r.log.final_obs is None:
            continue
        buffers.append(
            episode_buffer(
                len(buffers),
                r.seed,
                [*r.log.obs, r.log.final_obs],
                list(r.log.action),
                list(r.log.rewards),
                r.status == "success",
            )
        )
        episodes.append(
            {
                "seed": r.seed,
                "options": {},
                "success": r.placed,
                "steps": len(r.log.action),
                "mode": r.mode,
                "status": r.status,
                "failures": r.failures,
                "trial": i,
            }
        )
    target, obstacle = variants.pop()
    return write_demos(
        out,
        buffers,
        {"target": target, "obstacle": obstacle},
        f"shared control: {operator_name}",
        f"Shared-control trials by {operator_name}",
        "trial --record-demos",
        {"target": target, "obstacle": obstacle, "operator": operator_name},
        results[0].seed,
        episodes=episodes,
    )


def record_person_demos(
    out: Path | str,
    n: int,
    run_one: Callable[..., TrialResult],
    make_operator: Callable[[], Operator],
    operator_name: str,
    target: str,
    obstacle: str,
    seed: int,
    config: SharedControlConfig,
    before_trial: Callable[[int, Any], None] | None = None,
    overwrite: bool = False,
) -> dict[str, Any]:
    """Record ``n`` demonstrations by a person (trials in FC mode, no agent) and write them as a demonstration set
    (:func:`record_trials_as_demos`); returns the sidecar record.

    Trial ``i`` has the seed ``seed + i`` (its start pose). An aborted trial is not kept and is run again with the
    same seed. ``before_trial`` (e.g. the experimenter's console) is called with ``(i, spec)`` before each.

    Raises:
        DemoFileError: ``out`` exists and is not empty (without ``overwrite``), checked before the first trial.
        ConsoleQuitError: raised by ``before_trial`` when the experimenter stops; the trials so far are written first.
    """
    from cosurgeon.data.demos import DemoFileError
    from cosurgeon.trial.console import ConsoleQuitError

    out = Path(out)
    if out.exists() and any(out.iterdir()) and not overwrite:
        raise DemoFileError(f"{out} already exists and is not empty; choose another directory")
    spec = _DemoSpec(target, obstacle)
    results: list[TrialResult] = []
    try:
        while len(results) < n:
            i = len(results)
            if before_trial is not None:
                before_trial(i, spec)
            r = run_one(make_operator(), None, "fc", target, obstacle, seed=seed + i, config=config)
            if r.status != "aborted":
                results.append(r)
    except ConsoleQuitError:
        if results:
            record_trials_as_demos(out, results, operator_name, overwrite=overwrite)
        raise
    return record_trials_as_demos(out, results, operator_name, overwrite=overwrite)


@dataclass(frozen=True)
class _DemoSpec:
    """What the console announces before a demonstration (a trial slot's fields)."""

    target: str
    obstacle: str
    mode: str = "fc"
    phase: str = "demo"
