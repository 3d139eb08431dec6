"""The intervals of a prediction, one per source of uncertainty, and their combination.

The definitions are in :mod:`cosurgeon.study.predict` (module docstring, "Intervals, one per source"): pure functions
of a study's rows (:func:`sampling_intervals`) and of the variants' paired differences (:func:`interval_sources`).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from cosurgeon.errors import ConfigError
from cosurgeon.study.summary import summarise_study

__all__ = [
    "BOOTSTRAP",
    "INTERVAL_METHOD",
    "INTERVAL_SOURCES",
    "STUDY_SIZES",
    "clip",
    "interval_sources",
    "metric_range",
    "sampling_intervals",
]

#: The sources of uncertainty each prediction's interval is reported for (module docstring), and their combination.
INTERVAL_SOURCES = ("posterior", "assumptions", "sampling", "combined")
#: How the intervals are made, in one line (recorded in each result and registered record).
INTERVAL_METHOD = (
    "combined = prediction -/+ root sum of squares of three sources: posterior (paired differences "
    "of posterior-draw variants), assumptions (paired differences of the other variants; none: no "
    "width), sampling (95 % bootstrap over participants at the paper's study size)"
)
#: Bootstrap resamples of the sampling interval.
BOOTSTRAP = 2000
#: The paper's participant counts (Section II-C: eight; Section III-A: 20): the sampling interval is for a study of
#: this size.
STUDY_SIZES = {"simulation": 8, "dvrk": 20}


_ROW_KEYS = ("phase", "participant", "mode", "placed", "completion_time", "success", "human_input", "clutch_time",
             "target", "obstacle", "obstacle_contacts")  # fmt: skip


def sampling_intervals(
    rows: Sequence[Mapping[str, Any]],
    size: int,
    blocks: bool = False,
    seed: int = 0,
    n_boot: int = BOOTSTRAP,
    level: float = 0.95,
) -> dict[str, dict[str, list[float] | None]]:
    """``{mode: {metric: [lo, hi]}}``: percentile bootstrap intervals of :func:`summarise_study`'s values for a study
    of ``size`` participants drawn with replacement from the participants of ``rows`` (their test trials).

    Each resample relabels its participants 0..size-1, so a participant drawn twice counts twice, and recomputes the
    summary as the prediction itself is computed (the human-input ratio as a ratio of the resample's means). A metric
    with fewer than half the resamples finite is None.

    Args:
        rows: a study's trial rows.
        size: participants per resampled study (the paper's study size, :data:`STUDY_SIZES`).
        blocks: also :data:`BLOCK_METRIC`.
        seed: the bootstrap's seed.
        n_boot: resamples.
        level: the interval's coverage, in (0, 1).

    Raises:
        ConfigError: ``size`` or ``n_boot`` below 1, or ``level`` outside (0, 1).
    """
    if size < 1 or n_boot < 1 or not 0.0 < level < 1.0:
        raise ConfigError(f"a bootstrap needs size >= 1, n_boot >= 1 and 0 < level < 1, got {size}, {n_boot}, {level}")
    by: dict[int, list[dict[str, Any]]] = {}
    for r in rows:
        if r.get("phase") == "test":
            by.setdefault(int(r["participant"]), []).append({k: r.get(k) for k in _ROW_KEYS})
    people = sorted(by)
    if not people:
        return {}
    rng = np.random.default_rng([seed, 29])
    draws: dict[tuple[str, str], list[float]] = {}
    for _ in range(n_boot):
        picked = rng.integers(0, len(people), size)
        sample = [{**r, "participant": j} for j, i in enumerate(picked) for r in by[people[int(i)]]]
        for m, metrics in summarise_study(sample, blocks).items():
            for metric, v in metrics.items():
                if v is not None and math.isfinite(v):
                    draws.setdefault((m, metric), []).append(float(v))
    q = [100 * (1 - level) / 2, 100 * (1 + level) / 2]
    out: dict[str, dict[str, list[float] | None]] = {}
    for (m, metric), vals in draws.items():
        ok = len(vals) >= n_boot / 2
        out.setdefault(m, {})[metric] = [float(x) for x in np.percentile(vals, q)] if ok else None
    return out


def _side(values: Sequence[float], pred: float) -> list[float]:
    """``[lo, hi]`` spanning ``values`` and ``pred``."""
    return [min(pred, *values), max(pred, *values)] if values else [pred, pred]


def interval_sources(
    prediction: float | None,
    posterior: Mapping[str, float | None],
    assumptions: Mapping[str, float | None],
    sampling: Sequence[float] | None,
) -> dict[str, list[float] | None]:
    """The prediction's interval per source of uncertainty, and combined (the module docstring).

    Args:
        prediction: the predicted value; None: nothing is predicted (every interval None).
        posterior: each posterior-draw variant's paired difference from the calibrated variant (same people).
        assumptions: each other variant's paired difference.
        sampling: the bootstrap interval (:func:`sampling_intervals`), or None where it could not be computed.

    Returns:
        ``{source: [lo, hi]}`` for :data:`INTERVAL_SOURCES`. ``combined`` lies ``sqrt(sum of squares)`` of the
        sources' distances below and above the prediction; a missing sampling interval contributes nothing (and is
        None).

    >>> iv = interval_sources(10.0, {"p1": 1.0, "p2": -2.0}, {"d": 0.0}, [7.0, 14.0])
    >>> iv["posterior"], iv["assumptions"], iv["sampling"]
    ([8.0, 11.0], [10.0, 10.0], [7.0, 14.0])
    >>> [round(x, 3) for x in iv["combined"]]
    [6.394, 14.123]
    """
    if prediction is None or not math.isfinite(prediction):
        return dict.fromkeys(INTERVAL_SOURCES)
    pred = float(prediction)

    def shifted(diffs: Mapping[str, float | None]) -> list[float]:
        return _side([pred + float(d) for d in diffs.values() if d is not None and math.isfinite(d)], pred)

    out: dict[str, list[float] | None] = {"posterior": shifted(posterior), "assumptions": shifted(assumptions),
                                          "sampling": [float(sampling[0]), float(sampling[1])]
                                          if sampling is not None else None}  # fmt: skip
    below = [pred - iv[0] for iv in out.values() if iv is not None]
    above = [iv[1] - pred for iv in out.values() if iv is not None]
    out["combined"] = [pred - math.sqrt(sum(max(0.0, b) ** 2 for b in below)),
                       pred + math.sqrt(sum(max(0.0, a) ** 2 for a in above))]  # fmt: skip
    return out


def metric_range(metric: str) -> tuple[float, float]:
    """The values a metric can take: fractions (success, the obstacle interaction) in [0, 1], the others (times, the
    human-input ratio) at least 0."""
    fraction = metric.startswith("success") or metric == "obstacle_interaction"
    return (0.0, 1.0) if fraction else (0.0, math.inf)


def clip(iv: list[float] | None, metric: str) -> list[float] | None:
    """An interval cut to the metric's range (:func:`metric_range`): a combination of paired differences can reach
    past it (a success above 1), which no study can give. Records from r4 on; r3's were registered unclipped."""
    if iv is None:
        return None
    lo, hi = metric_range(metric)
    return [min(max(iv[0], lo), hi), min(max(iv[1], lo), hi)]
