"""Shared-control trials written as a demonstration set (Minari), through the expert recorder's writer."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from cosurgeon.trial.log import TrialResult

__all__ = ["record_trials_as_demos"]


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
