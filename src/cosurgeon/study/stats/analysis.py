"""The pipeline: :func:`analyze` one dependent variable as the paper does and as the design requires, into plain
JSON (schema :data:`SCHEMA`, version :data:`SCHEMA_VERSION`)."""

from __future__ import annotations

import itertools
import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from cosurgeon.errors import ConfigError, optional_imports
from cosurgeon.study.stats.effects import cohens_d, cohens_dz, describe, percent_reduction
from cosurgeon.study.stats.results import Pairwise, RMAnovaResult, ShapiroWilkResult
from cosurgeon.study.stats.tests import (
    friedman,
    one_way_anova,
    posthoc_bonferroni,
    posthoc_lsd,
    posthoc_paired_t,
    posthoc_wilcoxon,
    rm_anova,
    shapiro_wilk,
)
from cosurgeon.study.stats.wide import _names, read_study_csv, to_wide

with optional_imports("study", what="study statistics"):
    import pandas as pd

SCHEMA = "cosurgeon.study.stats"
SCHEMA_VERSION = 1


def _jsonable(obj: Any) -> Any:
    """Plain-JSON copy of ``obj``: NamedTuples become dicts, numpy scalars Python numbers, NaN and inf None."""
    if isinstance(obj, Mapping):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, tuple) and hasattr(obj, "_asdict"):
        return _jsonable(obj._asdict())
    if isinstance(obj, np.ndarray):
        return _jsonable(obj.tolist())
    if isinstance(obj, list | tuple):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, bool | np.bool_):
        return bool(obj)
    if isinstance(obj, int | np.integer):
        return int(obj)
    if isinstance(obj, float | np.floating):
        v = float(obj)
        return v if math.isfinite(v) else None
    if obj is None or isinstance(obj, str):
        return obj
    return str(obj)


def _pair_dicts(pairs: list[Pairwise], alpha: float) -> list[dict[str, Any]]:
    return [{**p._asdict(), "significant": bool(p.p < alpha) if math.isfinite(p.p) else None} for p in pairs]


def _fmt(p: float) -> str:
    return "undefined" if not math.isfinite(p) else f"{p:.3g}"


def _rm_anova_dict(res: RMAnovaResult, alpha: float) -> dict[str, Any]:
    # Which p to read: uncorrected unless Mauchly rejects sphericity, then GG if epsilon_GG < 0.75, else HF
    # (Girden 1992, as recommended by Field, Discovering Statistics Using SPSS, 2013, Sec. 13.2.6).
    sph_p = res.sphericity.p
    if not (math.isfinite(sph_p) and sph_p < alpha):
        correction, p_rec = "none", res.p
        why = (
            "sphericity holds trivially with 2 conditions"
            if res.n_conditions == 2
            else f"Mauchly's test did not reject sphericity (p = {_fmt(sph_p)})"
        )
    elif res.epsilon_gg < 0.75:
        correction, p_rec = "greenhouse-geisser", res.p_gg
        why = f"Mauchly's test rejected sphericity (p = {_fmt(sph_p)}) and epsilon_GG = {res.epsilon_gg:.3f} < 0.75"
    else:
        correction, p_rec = "huynh-feldt", res.p_hf
        why = f"Mauchly's test rejected sphericity (p = {_fmt(sph_p)}) and epsilon_GG = {res.epsilon_gg:.3f} >= 0.75"
    return {
        **res._asdict(),
        "sphericity": res.sphericity._asdict(),
        "correction": correction,
        "p_recommended": p_rec,
        "correction_reason": why,
    }


def _path(normality: Mapping[str, ShapiroWilkResult], alpha: float) -> tuple[bool, str]:
    """The paper's rule: whether every condition is normal (the parametric path), and the reason in words."""
    k = len(normality)
    failed = [(c, r.p) for c, r in normality.items() if not (math.isfinite(r.p) and r.p >= alpha)]
    if not failed:
        worst = min(normality.items(), key=lambda item: item[1].p)
        return True, (
            f"Shapiro-Wilk did not reject normality for any of the {k} conditions at alpha = {alpha:g} (smallest "
            f"p = {_fmt(worst[1].p)}, '{worst[0]}'), so, following the paper, the parametric path: one-way ANOVA "
            "with Bonferroni and Fisher's LSD post-hoc tests, and beside it the repeated-measures ANOVA that matches "
            "the within-subject design"
        )
    listed = ", ".join(
        f"'{c}' (p = {_fmt(p)})" if math.isfinite(p) else f"'{c}' (constant values: undefined)" for c, p in failed
    )
    omnibus = "Friedman test with Bonferroni-corrected Wilcoxon signed-rank post-hoc tests"
    if k == 2:
        omnibus = "Wilcoxon signed-rank test (Friedman needs 3 or more conditions)"
    return False, (
        f"Shapiro-Wilk did not support normality at alpha = {alpha:g} for {listed}, so, following the paper, the "
        f"non-parametric path: {omnibus}"
    )


def _effect_sizes(x: NDArray[np.float64], conditions: list[str]) -> list[dict[str, Any]]:
    """Mean difference, Cohen's d and d_z of every pair of the conditions (columns of x (n, k))."""
    return [
        {
            "a": conditions[i],
            "b": conditions[j],
            "mean_diff": float(np.mean(x[:, i]) - np.mean(x[:, j])),
            "cohens_d": cohens_d(x[:, i], x[:, j]),
            "cohens_dz": cohens_dz(x[:, i], x[:, j]),
        }
        for i, j in itertools.combinations(range(x.shape[1]), 2)
    ]


def _parametric(
    cols: Mapping[str, NDArray[np.float64]], x: NDArray[np.float64], conditions: list[str], alpha: float
) -> dict[str, Any]:
    """The parametric path: the paper's one-way ANOVA and post-hoc tests, and the repeated-measures ANOVA beside it."""
    return {
        "oneway_anova": {
            **one_way_anova(cols)._asdict(),
            "note": "between-groups ANOVA as in the paper; it ignores that every subject used every condition",
        },
        "posthoc_bonferroni": _pair_dicts(posthoc_bonferroni(cols), alpha),
        "posthoc_lsd": _pair_dicts(posthoc_lsd(cols), alpha),
        "rm_anova": _rm_anova_dict(rm_anova(x, conditions), alpha),
        "posthoc_paired_t": _pair_dicts(posthoc_paired_t(x, conditions), alpha),
    }


def _nonparametric(x: NDArray[np.float64], conditions: list[str], alpha: float, notes: list[str]) -> dict[str, Any]:
    """The non-parametric path: Friedman (3 or more conditions) and the Wilcoxon tests; notes a skipped Friedman."""
    k = x.shape[1]
    out: dict[str, Any] = {
        "friedman": friedman(x, conditions)._asdict() if k >= 3 else None,
        "posthoc_wilcoxon": _pair_dicts(posthoc_wilcoxon(x, conditions), alpha),
    }
    if k == 2:
        notes.append("Friedman test skipped: it needs 3 or more conditions; the Wilcoxon test is the omnibus test")
    return out


def _reductions(cols: Mapping[str, NDArray[np.float64]], control: str, notes: list[str]) -> dict[str, Any]:
    """Each condition's percent reduction of the mean relative to ``control``; notes an undefined one."""
    means = {c: float(np.mean(v)) for c, v in cols.items()}
    if means[control] == 0:
        notes.append(f"percent reductions undefined: the mean of the control '{control}' is 0")
    return {
        "control": control,
        "formula": "(mean_control - mean_condition) / mean_control * 100",
        "percent_reduction_of_mean": {c: percent_reduction(means[control], m) for c, m in means.items()},
    }


def analyze(
    df: pd.DataFrame,
    dv: str,
    within: str,
    subject: str,
    control: str | None = None,
    alpha: float = 0.05,
) -> dict[str, Any]:
    """Analyse one dependent variable of a within-subject user study, as the paper does and as the design requires.

    Steps: validate and reshape (:func:`to_wide`); describe each condition; Shapiro-Wilk on each condition. The
    paper's rule picks the path: if every condition is normal (p >= alpha), the parametric path runs the paper's
    one-way ANOVA with Bonferroni and Fisher's LSD post-hoc tests, and, beside it, the repeated-measures ANOVA with
    Mauchly's test, GG/HF corrections and Bonferroni-corrected paired t-tests. Otherwise the non-parametric path runs
    the Friedman test with Kendall's W and Bonferroni-corrected Wilcoxon signed-rank tests (with 2 conditions the
    Wilcoxon test alone). The result states the path and the reason in ``path`` and ``path_reason``. Cohen's d and
    d_z for every pair, and percent reductions relative to ``control``, are reported on both paths.

    Args:
        df: long-format data, one row per measurement.
        dv: dependent-variable column (numeric).
        within: condition column (e.g. control mode).
        subject: participant column.
        control: the condition reductions are relative to (e.g. "FC"); None for no reductions.
        alpha: significance level, 0 < alpha < 1.

    Returns:
        A JSON-serialisable dict (NaN as None), schema :data:`SCHEMA` version :data:`SCHEMA_VERSION`.

    Raises:
        ConfigError: bad arguments or data; the message names the problem and the fix.
    """
    if isinstance(alpha, bool) or not isinstance(alpha, int | float) or not 0.0 < float(alpha) < 1.0:
        raise ConfigError(f"alpha must be a number between 0 and 1 (e.g. 0.05), got {alpha!r}")
    alpha = float(alpha)
    wide, notes = to_wide(df, dv, within, subject)
    conditions = [str(c) for c in wide.columns]
    if control is not None and str(control) not in conditions:
        raise ConfigError(
            f"control condition '{control}' is not in column '{within}'; choose one of {_names(conditions)}"
        )
    x = wide.to_numpy(dtype=np.float64)  # (n, k)
    cols = {c: x[:, j] for j, c in enumerate(conditions)}
    normality = {c: shapiro_wilk(v) for c, v in cols.items()}
    parametric, reason = _path(normality, alpha)
    result: dict[str, Any] = {
        "schema": SCHEMA,
        "schema_version": SCHEMA_VERSION,
        "dv": dv,
        "within": within,
        "subject": subject,
        "alpha": alpha,
        "control": None if control is None else str(control),
        "conditions": conditions,
        "n_subjects": x.shape[0],
        "subjects": [str(s) for s in wide.index],
        "notes": notes,
        "descriptives": {c: describe(v)._asdict() for c, v in cols.items()},
        "normality": {
            "test": "shapiro-wilk",
            "rule": "parametric path if every condition has p >= alpha",
            "conditions": {
                c: {**r._asdict(), "normal": bool(math.isfinite(r.p) and r.p >= alpha)} for c, r in normality.items()
            },
            "all_normal": parametric,
        },
        "path": "parametric" if parametric else "nonparametric",
        "path_reason": reason,
        "parametric": _parametric(cols, x, conditions, alpha) if parametric else None,
        "nonparametric": None if parametric else _nonparametric(x, conditions, alpha, notes),
        "pairs": _effect_sizes(x, conditions),
        "reductions": None if control is None else _reductions(cols, str(control), notes),
    }
    return dict(_jsonable(result))


def analyze_csv(
    path: str | Path,
    dv: str,
    within: str,
    subject: str,
    control: str | None = None,
    alpha: float = 0.05,
) -> dict[str, Any]:
    """:func:`analyze` on a long-format CSV file (see :func:`read_study_csv`); adds ``source`` to the result."""
    result = analyze(read_study_csv(path), dv, within, subject, control=control, alpha=alpha)
    result["source"] = str(path)
    return result
