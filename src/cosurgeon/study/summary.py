"""A study's trial rows summarised per mode, as the predictions and the registered records define each metric.

See :mod:`cosurgeon.study.predict` for the definitions (``completion_time_s``, ``success``, ``human_input_ratio``,
``clutch_time_s``, ``block_time_s``, the per-condition metrics and ``obstacle_interaction``).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

__all__ = ["BLOCK_METRIC", "METRICS", "condition_code", "summarise_study"]

METRICS = ("completion_time_s", "success", "human_input_ratio", "clutch_time_s")
#: The extra metric of protocols whose blocks repeat attempts until three successes.
BLOCK_METRIC = "block_time_s"


def condition_code(target: Any, obstacle: Any) -> str:
    """The paper's name of a dVRK condition (Fig. 6): ``c``/``f`` for the close or far peg, then ``o`` with an
    obstacle (visual or physical) or ``w`` without: ``co``, ``cw``, ``fo``, ``fw``."""
    return f"{str(target)[:1]}{'w' if str(obstacle) == 'none' else 'o'}"


def _by_condition(tests: Sequence[Mapping[str, Any]], m: str) -> dict[str, float | None]:
    """Per condition of mode ``m`` (:func:`condition_code`): ``success@<c>`` (the fraction of its trials that
    succeeded) and ``completion_time_s@<c>`` (the mean over its placed trials), pooled over participants."""
    out: dict[str, float | None] = {}
    conds = sorted({condition_code(r.get("target"), r.get("obstacle")) for r in tests if str(r["mode"]) == m})
    for c in conds:
        sub = [r for r in tests if str(r["mode"]) == m and condition_code(r.get("target"), r.get("obstacle")) == c]
        times = [float(r["completion_time"]) for r in sub if r.get("placed") and r.get("completion_time") is not None]
        out[f"success@{c}"] = float(np.mean([float(bool(r.get("success"))) for r in sub])) if sub else None
        out[f"completion_time_s@{c}"] = float(np.mean(times)) if times else None
    return out


def summarise_study(
    rows: Sequence[Mapping[str, Any]], blocks: bool = False, participants: int | None = None
) -> dict[str, dict[str, float | None]]:
    """``{mode: {metric: value}}`` (:data:`METRICS`, and :data:`BLOCK_METRIC` with ``blocks``) from a study's trial
    rows; None where it cannot be computed. ``participants``: only the first that many (indices below it).

    Protocols with more than one condition (the dVRK study's co, cw, fo, fw) add, per mode, ``success@<c>`` and
    ``completion_time_s@<c>`` for each condition (:func:`_by_condition`); protocols with the physical obstacle add
    ``obstacle_interaction``, the fraction of the mode's physical-obstacle trials with at least one contact (the
    paper's "likelihood of obstacle interaction", IV-B; :func:`cosurgeon.study.metrics.obstacle_interactions`)."""
    from cosurgeon.study.metrics import ratios_to_control

    tests = [r for r in rows if r.get("phase") == "test"]
    if participants is not None:
        tests = [r for r in tests if int(r["participant"]) < participants]
    modes = sorted({str(r["mode"]) for r in tests})
    several = len({condition_code(r.get("target"), r.get("obstacle")) for r in tests}) > 1
    per: dict[Any, dict[str, dict[str, list[float]]]] = {}
    for r in tests:
        cell = per.setdefault(r["participant"], {}).setdefault(str(r["mode"]), {"t": [], "h": [], "all": [], "ok": []})
        if r.get("placed") and r.get("completion_time") is not None:
            cell["t"].append(float(r["completion_time"]))
        if r.get("completion_time") is not None:
            cell["all"].append(float(r["completion_time"]))
        cell["ok"].append(float(bool(r.get("success"))))
        if r.get("human_input") is not None and math.isfinite(float(r["human_input"])):
            cell["h"].append(float(r["human_input"]))
    hand = {p: {m: float(np.mean(c["h"])) for m, c in cells.items() if c["h"]} for p, cells in per.items()}
    has_fc = any("fc" in h for h in hand.values())
    ratios: dict[str, dict[str, Any]] = ratios_to_control(hand, "fc") if has_fc else {}
    if has_fc:
        ratios["fc"] = {"ratio_of_means": 1.0}
    out: dict[str, dict[str, float | None]] = {}
    for m in modes:
        sub = [r for r in tests if str(r["mode"]) == m]
        times = [float(np.mean(c[m]["t"])) for c in per.values() if m in c and c[m]["t"]]
        rates = [float(np.mean(c[m]["ok"])) for c in per.values() if m in c and c[m]["ok"]]
        clutch = [float(r["clutch_time"]) for r in sub if r.get("clutch_time") is not None]
        out[m] = {
            "completion_time_s": float(np.mean(times)) if times else None,
            "success": float(np.mean(rates)) if rates else None,
            "human_input_ratio": ratios.get(m, {}).get("ratio_of_means"),
            "clutch_time_s": float(np.mean(clutch)) if clutch else None,
        }
        if blocks:
            block = [float(np.sum(c[m]["all"])) for c in per.values() if m in c and c[m]["all"]]
            out[m][BLOCK_METRIC] = float(np.mean(block)) if block else None
        physical = [r for r in sub if r.get("obstacle") == "physical"]
        if physical:
            out[m]["obstacle_interaction"] = float(np.mean([float((r.get("obstacle_contacts") or 0) > 0)
                                                            for r in physical]))  # fmt: skip
        if several:
            out[m].update(_by_condition(tests, m))
    return out
