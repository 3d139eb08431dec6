"""Power analysis: how many participants a study needs for the paper's own pipeline to detect a difference.

A study's power for a comparison is the probability that its analysis finds the difference at alpha. Here it is
estimated by simulation, in two steps:

1. **A pool of participants.** Either simulated with the calibrated surgeon population
   (:func:`simulate_pool`: ``run_study`` with :func:`cosurgeon.study.calibration.load_calibration`'s factory, through
   the backend seam, resumable like any study), or an existing study database (a simulated study, or a lab's own
   pilot with people).
2. **Many studies drawn from it.** For each participant count ``n``, ``repeats`` studies of ``n`` participants are
   drawn from the pool with replacement (the participant bootstrap), and each is analysed as the paper does
   (:func:`cosurgeon.study.stats.analyze`: Shapiro-Wilk picks the one-way ANOVA with Fisher's LSD, or the Friedman
   test with Bonferroni-corrected Wilcoxon tests). A comparison is *detected* when its pairwise p-value on the path
   the pipeline took is below alpha.

Each participant contributes one value per mode: the mean over their test trials of the metric (for completion time,
the trials that placed the block; a censored trial has no completion time). Participants without a value in every
mode of the comparison are left out, as the pipeline does (listwise deletion).

What the bootstrap cannot know: the pool is finite, so for ``n`` near or above the pool's size the drawn studies
repeat participants and the estimate leans on the pool; a pool of a few dozen participants keeps this small for the
counts of interest. The power is conditional on the population model: for simulated pools, on the calibration
(:mod:`cosurgeon.study.calibration`), which fitted manual control only.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from cosurgeon.errors import ConfigError, CosurgeonError

if TYPE_CHECKING:
    from cosurgeon.backend import Backend

__all__ = [
    "METRICS",
    "PowerResult",
    "participant_means",
    "plot_power",
    "power_curve",
    "simulate_pool",
]

#: Metrics a power analysis can use: the trials-table column, and whether only placed trials count.
METRICS: dict[str, tuple[str, bool]] = {
    "completion_time": ("completion_time", True),
    "human_input": ("human_input", False),
    "clutch_time": ("clutch_time", False),
}


def participant_means(
    rows: Sequence[Mapping[str, Any]], metric: str = "completion_time"
) -> dict[Any, dict[str, float]]:
    """``{participant: {mode: mean of the metric over their test trials}}`` from study-database trial rows.

    For ``completion_time`` only trials that placed the block count (a censored trial has no completion time).

    Raises:
        ConfigError: unknown metric.
    """
    if metric not in METRICS:
        raise ConfigError(f"unknown metric {metric!r}; use one of {', '.join(METRICS)}")
    col, placed_only = METRICS[metric]
    acc: dict[Any, dict[str, list[float]]] = {}
    for r in rows:
        if r.get("phase") != "test" or (placed_only and not r.get("placed")):
            continue
        v = r.get(col)
        if v is None or not math.isfinite(float(v)):
            continue
        acc.setdefault(r["participant"], {}).setdefault(str(r["mode"]), []).append(float(v))
    return {p: {m: float(np.mean(vs)) for m, vs in modes.items()} for p, modes in acc.items()}


@dataclass(frozen=True)
class PowerResult:
    """Estimated power per participant count and comparison.

    Attributes:
        participants: the participant counts.
        pairs: the comparisons, ``(mode, control)``.
        power: ``{"sup-fc": [power at each count]}``: the fraction of drawn studies that detected the pair.
        ci: ``{"sup-fc": [(low, high) at each count]}``: 95 % Clopper-Pearson intervals of ``power`` (the Monte-Carlo
            error of ``repeats`` studies; not the uncertainty of the population model).
        same_direction: ``{"sup-fc": [fraction at each count]}``: detected *and* with the mode's mean below the
            control's (e.g. SUP faster than FC, the paper's finding).
        effect: ``{"sup-fc": mean difference (mode - control) in the pool}`` [metric unit].
        repeats, alpha, metric, pool_size, seed, notes: the settings and what the pool looked like.
    """

    participants: list[int]
    pairs: list[tuple[str, str]]
    power: dict[str, list[float]]
    ci: dict[str, list[tuple[float, float]]]
    same_direction: dict[str, list[float]]
    effect: dict[str, float]
    repeats: int
    alpha: float
    metric: str
    pool_size: int
    seed: int
    notes: list[str]

    def smallest_n(self, pair: str, level: float = 0.8) -> int | None:
        """The smallest participant count whose power reaches ``level`` (None if none does)."""
        for n, pw in zip(self.participants, self.power[pair], strict=True):
            if pw >= level:
                return n
        return None

    def to_json(self) -> dict[str, Any]:
        """Plain JSON."""
        return {
            "schema": "cosurgeon.power",
            "schema_version": 1,
            "participants": self.participants,
            "pairs": [list(p) for p in self.pairs],
            "power": self.power,
            "ci95": {k: [list(c) for c in v] for k, v in self.ci.items()},
            "same_direction": self.same_direction,
            "effect": self.effect,
            "smallest_n_for_80_percent": {k: self.smallest_n(k) for k in self.power},
            "repeats": self.repeats,
            "alpha": self.alpha,
            "metric": self.metric,
            "pool_size": self.pool_size,
            "seed": self.seed,
            "notes": self.notes,
        }


def _pair_p(result: Mapping[str, Any], a: str, b: str) -> float:
    """The pairwise p-value of (a, b) on the path :func:`~cosurgeon.study.stats.analyze` took (LSD or Wilcoxon)."""
    if result["path"] == "parametric":
        pairs = result["parametric"]["posthoc_lsd"]
    else:
        pairs = result["nonparametric"]["posthoc_wilcoxon"]
    for p in pairs:
        if {p["a"], p["b"]} == {a, b}:
            return float(p["p"]) if p["p"] is not None else float("nan")
    return float("nan")


def _pool(
    means: Mapping[Any, Mapping[str, float]], pairs: Sequence[tuple[str, str]]
) -> tuple[list[str], list[Any], np.ndarray]:
    """The modes of the comparisons, the pool's participants with a value in each, and those values (people, modes).

    Raises:
        ConfigError: a mode the pool lacks.
        CosurgeonError: fewer than 3 complete participants.
    """
    modes = sorted({m for pair in pairs for m in pair})
    complete = {p: v for p, v in means.items() if all(m in v for m in modes)}
    have = sorted({m for v in means.values() for m in v})
    missing = [m for m in modes if m not in have]
    if missing:
        raise ConfigError(f"the pool has no {', '.join(missing)} trials (it has {', '.join(have) or 'none'})")
    if len(complete) < 3:
        raise CosurgeonError(
            f"only {len(complete)} participants of the pool have a value in every mode of {', '.join(modes)}; "
            "simulate a larger pool (--pool)"
        )
    ids = list(complete)
    return modes, ids, np.array([[complete[p][m] for m in modes] for p in ids])


def _detections(
    values: np.ndarray,
    modes: list[str],
    participants: Sequence[int],
    repeats: int,
    pairs: Sequence[tuple[str, str]],
    alpha: float,
    seed: int,
) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray], dict[str, int]]:
    """Draw ``repeats`` studies of each size from the pool and analyse each: per pair, the detections and the
    detections with the mode's mean below the control's at each size, and how often each path was taken."""
    import pandas as pd

    from cosurgeon.study.stats import analyze

    rng = np.random.default_rng(seed)
    keys = [f"{a}-{b}" for a, b in pairs]
    hits = {k: np.zeros(len(participants), int) for k in keys}
    same = {k: np.zeros(len(participants), int) for k in keys}
    paths = {"parametric": 0, "nonparametric": 0}
    for j, n in enumerate(int(x) for x in participants):
        for _ in range(repeats):
            pick = rng.integers(len(values), size=n)
            cells = [(f"s{i}", m, values[k, c]) for i, k in enumerate(pick) for c, m in enumerate(modes)]
            long = pd.DataFrame(cells, columns=["subject", "mode", "y"])
            try:
                res = analyze(long, "y", "mode", "subject", alpha=alpha)
            except CosurgeonError:
                continue  # a degenerate draw (e.g. constant values): not detected
            paths[res["path"]] += 1
            for (a, b), key in zip(pairs, keys, strict=True):
                p = _pair_p(res, a, b)
                if math.isfinite(p) and p < alpha:
                    hits[key][j] += 1
                    ia, ib = modes.index(a), modes.index(b)
                    if values[pick, ia].mean() < values[pick, ib].mean():
                        same[key][j] += 1
    return hits, same, paths


def power_curve(
    means: Mapping[Any, Mapping[str, float]],
    participants: Sequence[int],
    repeats: int = 200,
    pairs: Sequence[tuple[str, str]] = (("sup", "fc"), ("seg-a", "fc")),
    alpha: float = 0.05,
    seed: int = 0,
    metric: str = "completion_time",
) -> PowerResult:
    """Power of the paper's pipeline for each participant count, by drawing studies from a pool.

    Args:
        means: :func:`participant_means` of the pool.
        participants: the study sizes to evaluate (each at least 3, the smallest Shapiro-Wilk sample).
        repeats: drawn studies per size.
        pairs: comparisons ``(mode, control)``; every mode named must be in the pool.
        alpha: significance level.
        seed: seeds the draws.
        metric: recorded in the result.

    Raises:
        ConfigError: a size below 3, no repeats, a bad alpha, or a mode the pool lacks.
    """
    from scipy.stats import binomtest

    if not participants or any(int(n) < 3 for n in participants):
        raise ConfigError(
            f"participant counts must each be at least 3 (Shapiro-Wilk needs 3), got {list(participants)}"
        )
    if repeats < 1:
        raise ConfigError(f"repeats must be at least 1, got {repeats}")
    if not 0.0 < alpha < 1.0:
        raise ConfigError(f"alpha must be between 0 and 1, got {alpha}")
    modes, ids, values = _pool(means, pairs)
    keys = [f"{a}-{b}" for a, b in pairs]
    hits, same, paths = _detections(values, modes, participants, repeats, pairs, alpha, seed)
    notes: list[str] = []
    total = paths["parametric"] + paths["nonparametric"]
    if total:
        notes.append(f"the pipeline took the parametric path in {paths['parametric'] / total:.0%} of drawn studies")
    if max(participants) > len(ids):
        notes.append(f"counts above the pool's {len(ids)} complete participants repeat participants in every draw")
    ci: dict[str, list[tuple[float, float]]] = {}
    for key in keys:
        ci[key] = []
        for k in hits[key]:
            iv = binomtest(int(k), repeats).proportion_ci(0.95, method="exact")
            ci[key].append((float(iv.low), float(iv.high)))
    effect = {f"{a}-{b}": float(values[:, modes.index(a)].mean() - values[:, modes.index(b)].mean()) for a, b in pairs}
    return PowerResult(
        participants=[int(n) for n in participants],
        pairs=[(a, b) for a, b in pairs],
        power={k: [float(h) / repeats for h in hits[k]] for k in keys},
        ci=ci,
        same_direction={k: [float(h) / repeats for h in same[k]] for k in keys},
        effect=effect,
        repeats=int(repeats),
        alpha=float(alpha),
        metric=metric,
        pool_size=len(ids),
        seed=int(seed),
        notes=notes,
    )


def simulate_pool(
    db_path: Path,
    protocol: str,
    pool: int,
    seed: int = 0,
    calibration: str | Path | None = None,
    agent: str | None = None,
    backend: Backend | None = None,
    progress: bool = False,
) -> list[dict[str, Any]]:
    """Simulate (or resume) a pool of ``pool`` calibrated participants through ``protocol``; returns its trial rows.

    Args:
        db_path: the pool's study database (a normal study: ``cosurgeon report`` reads it too).
        protocol: ``"dvrk"`` or ``"simulation"``.
        pool: participants.
        seed: the study seed (the participants and their block orders).
        calibration: a calibration file; default the shipped one of ``protocol``.
        agent: the agent; default the paper's (tGAIL for the dVRK study, EG MaxEnt IRL for the simulation study).
        backend: where participants run (default local processes).
    """
    import functools

    from cosurgeon.agents.registry import shared_control_agent
    from cosurgeon.control.controller import SharedControlConfig
    from cosurgeon.study.calibration import load_calibration
    from cosurgeon.study.model import default_agent, population, record_model, study_model
    from cosurgeon.study.protocol import get_protocol
    from cosurgeon.study.runner import StudyRunConfig, run_study
    from cosurgeon.study.storage import StudyDB

    if pool < 3:
        raise ConfigError(f"the pool needs at least 3 participants, got {pool}")
    proto = get_protocol(protocol)
    cal = load_calibration(calibration or protocol)
    agent = agent or default_agent(protocol)
    config = SharedControlConfig(time_limit=proto.time_limit)
    study = StudyRunConfig(
        proto,
        pool,
        seed,
        functools.partial(shared_control_agent, agent),
        config,
        agent_name=agent,
        progress=progress,
        surgeons=cal.factory(),
        agent_alone=False,
        backend=backend,
    )
    people = population(calibration or protocol, protocol)
    record_model(db_path, protocol, seed, study_model(protocol, people, agent),
                 fix=f"pass another --out (or delete {db_path})", allow_flag="")  # fmt: skip
    run_study(db_path, study)
    with StudyDB.open(db_path, create=False) as db:
        return list(db.trials())


def plot_power(result: PowerResult, out: Path, title: str = "") -> Path:
    """Draw the power curves to ``out`` (PNG or PDF by suffix): per comparison, a solid line for any detection (with
    its 95 % Monte-Carlo interval) and a dashed line for detections with the paper's sign (the mode faster than the
    control), so that a detection of the opposite effect does not read as power."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    colours = {"sup": "#0072B2", "seg-s": "#E69F00", "seg-a": "#009E73"}
    fig, ax = plt.subplots(figsize=(4.2, 3.6), dpi=150)
    for (a, _b), key in zip(result.pairs, result.power, strict=True):
        lo = [c[0] for c in result.ci[key]]
        hi = [c[1] for c in result.ci[key]]
        col = colours.get(a, "0.3")
        ax.fill_between(result.participants, lo, hi, color=col, alpha=0.2, linewidth=0)
        name = key.upper().replace("-FC", " vs FC")
        ax.plot(result.participants, result.power[key], "o-", color=col, label=f"{name}, any sign")
        same = result.same_direction.get(key)
        if same is not None:  # a detection with the opposite sign to the paper's finding is not a success
            ax.plot(
                result.participants, same, "s--", color=col, markersize=3, linewidth=1.0, label=f"{name}, paper's sign"
            )
    ax.axhline(0.8, color="0.5", linestyle="--", linewidth=0.8)
    ax.set_xlabel("participants")
    ax.set_ylabel(f"power (alpha = {result.alpha:g})")
    ax.set_ylim(-0.02, 1.02)
    ax.set_title(title or f"{result.metric.replace('_', ' ')}: paper's pipeline", fontsize=9)
    ax.legend(frameon=False, fontsize=7, ncol=2, loc="upper center", bbox_to_anchor=(0.5, -0.2))
    fig.tight_layout()
    from cosurgeon.study.figures import save_figure

    return save_figure(fig, out)
