"""The hypothesis tests: Shapiro-Wilk, the paper's between-groups one-way ANOVA with Fisher's LSD and Bonferroni
post-hoc tests, and the within-subject repeated-measures ANOVA, paired t-tests, Friedman and Wilcoxon tests."""

from __future__ import annotations

import itertools
import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy import stats as sps

from cosurgeon.errors import ConfigError, optional_imports
from cosurgeon.study.stats.effects import cohens_d, cohens_dz, kendalls_w, wilcoxon_r
from cosurgeon.study.stats.results import (
    FriedmanResult,
    OneWayAnovaResult,
    Pairwise,
    RMAnovaResult,
    ShapiroWilkResult,
)
from cosurgeon.study.stats.samples import MIN_SUBJECTS, _as_groups, _as_matrix, _as_sample
from cosurgeon.study.stats.sphericity import greenhouse_geisser_epsilon, huynh_feldt_epsilon, mauchly_test

with optional_imports("study", what="study statistics"):
    import pandas as pd
    import statsmodels.formula.api as smf
    from statsmodels.stats.anova import AnovaRM, anova_lm
    from statsmodels.stats.multitest import multipletests


def shapiro_wilk(x: ArrayLike) -> ShapiroWilkResult:
    """Shapiro-Wilk test of normality (``scipy.stats.shapiro``).

    Args:
        x: sample (n,), n >= 3.

    Returns:
        W statistic, p-value and n. A sample with zero range has no defined W: both are NaN (scipy would report 1).
    """
    v = _as_sample(x, "x", min_n=MIN_SUBJECTS)
    if np.ptp(v) == 0.0:
        return ShapiroWilkResult(math.nan, math.nan, int(v.size))
    res = sps.shapiro(v)
    return ShapiroWilkResult(float(res.statistic), float(res.pvalue), int(v.size))


# ------------------------------------------------------------------------------------------- between-groups (paper)


def _oneway_model(groups: Mapping[str, ArrayLike]) -> tuple[list[str], list[NDArray[np.float64]], list[str], Any]:
    names, samples = _as_groups(groups)
    codes = [f"g{i:04d}" for i in range(len(names))]  # formula-safe labels that sort in condition order
    frame = pd.DataFrame(
        {"y": np.concatenate(samples), "g": np.repeat(np.array(codes), [s.size for s in samples])},
    )
    if frame.shape[0] - len(names) < 1:
        raise ConfigError("the one-way ANOVA needs more observations than groups")
    return names, samples, codes, smf.ols("y ~ C(g)", data=frame).fit()


def one_way_anova(groups: Mapping[str, ArrayLike]) -> OneWayAnovaResult:
    """One-way between-groups ANOVA (statsmodels OLS + ``anova_lm``), as the paper runs across control modes.

    Args:
        groups: condition name -> values (n_i,), at least 2 groups of at least 2 values.

    Returns:
        F, p, degrees of freedom, sums of squares, the pooled MSE and eta squared.
    """
    _, _, _, model = _oneway_model(groups)
    table = anova_lm(model)
    effect, resid = table.loc["C(g)"], table.loc["Residual"]
    ss_b, ss_w = float(effect["sum_sq"]), float(resid["sum_sq"])
    return OneWayAnovaResult(
        f=float(effect["F"]),
        p=float(effect["PR(>F)"]),
        df_between=round(float(effect["df"])),
        df_within=round(float(resid["df"])),
        ss_between=ss_b,
        ss_within=ss_w,
        ms_within=float(resid["mean_sq"]),
        eta_squared=ss_b / (ss_b + ss_w) if ss_b + ss_w > 0 else math.nan,
    )


def _pooled_pairwise(groups: Mapping[str, ArrayLike], bonferroni: bool) -> list[Pairwise]:
    names, samples, codes, model = _oneway_model(groups)
    frame = model.t_test_pairwise("C(g)", method="bonferroni").result_frame
    df = float(model.df_resid)
    out = []
    for i, j in itertools.combinations(range(len(names)), 2):
        # statsmodels labels a row "later-earlier"; flip it so that the estimate is mean(a) - mean(b), a first
        later_first = f"{codes[j]}-{codes[i]}"
        if later_first in frame.index:
            row, sign = frame.loc[later_first], -1.0
        else:
            row, sign = frame.loc[f"{codes[i]}-{codes[j]}"], 1.0
        p_raw = float(row["P>|t|"])
        out.append(
            Pairwise(
                a=names[i],
                b=names[j],
                method="bonferroni (pooled MSE)" if bonferroni else "fisher lsd",
                estimate=sign * float(row["coef"]),
                estimate_kind="mean(a) - mean(b)",
                statistic=sign * float(row["t"]),
                df=df,
                z=None,
                p_unadjusted=p_raw,
                p=float(row["pvalue-bonferroni"]) if bonferroni else p_raw,
                effect_size=cohens_d(samples[i], samples[j]),
                effect_size_kind="cohens_d",
            )
        )
    return out


def posthoc_lsd(groups: Mapping[str, ArrayLike]) -> list[Pairwise]:
    """Fisher's least significant difference: pairwise t-tests on the ANOVA's pooled MSE and error df, unadjusted.

    ``t = (mean_a - mean_b) / sqrt(MSE (1/n_a + 1/n_b))`` with the ANOVA's error df (statsmodels
    ``t_test_pairwise`` on the one-way OLS fit). Effect size: Cohen's d of the pair.
    """
    return _pooled_pairwise(groups, bonferroni=False)


def posthoc_bonferroni(groups: Mapping[str, ArrayLike]) -> list[Pairwise]:
    """Bonferroni post-hoc test: the LSD t-tests with p multiplied by the number of pairs (capped at 1).

    This is SPSS's "Bonferroni" post-hoc and R's ``pairwise.t.test(p.adjust.method = "bonferroni")`` with its default
    pooled SD.
    """
    return _pooled_pairwise(groups, bonferroni=True)


# ---------------------------------------------------------------------------------------------- within-subject


def rm_anova(data: ArrayLike | pd.DataFrame, conditions: Sequence[str] | None = None) -> RMAnovaResult:
    """One-way repeated-measures ANOVA (statsmodels ``AnovaRM``) with Mauchly's test and corrected p-values.

    The Greenhouse-Geisser and Huynh-Feldt p-values use F with both degrees of freedom multiplied by the epsilon.
    Partial eta squared is ``SS_effect / (SS_effect + SS_error) = F df1 / (F df1 + df2)``.

    Args:
        data: table (n, k), rows subjects and columns conditions; complete (no NaN).
        conditions: column names, if ``data`` is an array.
    """
    x, _ = _as_matrix(data, conditions)
    n, k = x.shape
    long = pd.DataFrame(
        {
            "subject": np.repeat(np.arange(n), k),
            "condition": np.tile(np.array([f"c{j:04d}" for j in range(k)]), n),
            "y": x.ravel(),
        }
    )
    row = AnovaRM(long, depvar="y", subject="subject", within=["condition"]).fit().anova_table.iloc[0]
    f, df1, df2, p = (float(row[c]) for c in ("F Value", "Num DF", "Den DF", "Pr > F"))
    gg, hf = greenhouse_geisser_epsilon(x), huynh_feldt_epsilon(x)
    return RMAnovaResult(
        f=f,
        p=p,
        df_effect=df1,
        df_error=df2,
        partial_eta_squared=f * df1 / (f * df1 + df2) if math.isfinite(f) else math.nan,
        sphericity=mauchly_test(x),
        epsilon_gg=gg,
        epsilon_hf=hf,
        epsilon_lb=1.0 / (k - 1),
        p_gg=float(sps.f.sf(f, df1 * gg, df2 * gg)),
        p_hf=float(sps.f.sf(f, df1 * hf, df2 * hf)),
        n_subjects=n,
        n_conditions=k,
    )


def posthoc_paired_t(data: ArrayLike | pd.DataFrame, conditions: Sequence[str] | None = None) -> list[Pairwise]:
    """Paired t-tests between all pairs of conditions (``scipy.stats.ttest_rel``), Bonferroni-corrected.

    Each pair uses its own variance of differences (not the RM-ANOVA's pooled error), as SPSS's and JASP's
    repeated-measures post-hoc tests do. Effect size: Cohen's d_z.

    Args:
        data: table (n, k), rows subjects and columns conditions.
        conditions: column names, if ``data`` is an array.
    """
    x, names = _as_matrix(data, conditions)
    pairs = list(itertools.combinations(range(len(names)), 2))
    tests = [sps.ttest_rel(x[:, i], x[:, j]) for i, j in pairs]
    p_raw = [float(t.pvalue) for t in tests]
    p_adj = multipletests(p_raw, method="bonferroni")[1]
    return [
        Pairwise(
            a=names[i],
            b=names[j],
            method="paired t, bonferroni",
            estimate=float(np.mean(x[:, i] - x[:, j])),
            estimate_kind="mean(a - b)",
            statistic=float(t.statistic),
            df=float(x.shape[0] - 1),
            z=None,
            p_unadjusted=pr,
            p=float(pa),
            effect_size=cohens_dz(x[:, i], x[:, j]),
            effect_size_kind="cohens_dz",
        )
        for (i, j), t, pr, pa in zip(pairs, tests, p_raw, p_adj, strict=True)
    ]


def friedman(data: ArrayLike | pd.DataFrame, conditions: Sequence[str] | None = None) -> FriedmanResult:
    """Friedman test (``scipy.stats.friedmanchisquare``, tie-corrected) with Kendall's W.

    When every subject has the same value in all conditions the statistic is undefined: chi2, p and W are NaN.

    Args:
        data: table (n, k), rows subjects and columns conditions, k >= 3.
        conditions: column names, if ``data`` is an array.
    """
    x, _ = _as_matrix(data, conditions)
    n, k = x.shape
    if k < 3:
        raise ConfigError(
            f"the Friedman test needs at least 3 conditions, got {k}; with 2 use the Wilcoxon signed-rank test "
            "(posthoc_wilcoxon)"
        )
    if np.all(np.ptp(x, axis=1) == 0.0):  # every subject ties all conditions: the statistic is 0 / 0
        return FriedmanResult(math.nan, k - 1, math.nan, math.nan, n)
    res = sps.friedmanchisquare(*x.T)
    chi2 = float(res.statistic)
    return FriedmanResult(chi2, k - 1, float(res.pvalue), kendalls_w(chi2, n, k), n)


def _paired_differences(a: NDArray[np.float64], b: NDArray[np.float64]) -> NDArray[np.float64]:
    """a - b with float noise removed, so that equal differences tie (e.g. 5.40 - 5.50 and 5.50 - 5.60).

    Differences below 1e-12 of the data's magnitude are rounding error of the subtraction, not data.
    """
    scale = float(max(np.max(np.abs(a)), np.max(np.abs(b)), 1e-300))
    return np.asarray(np.round((a - b) / scale, 12) * scale, dtype=np.float64)


def posthoc_wilcoxon(data: ArrayLike | pd.DataFrame, conditions: Sequence[str] | None = None) -> list[Pairwise]:
    """Wilcoxon signed-rank tests between all pairs of conditions, Bonferroni-corrected.

    ``scipy.stats.wilcoxon`` with its defaults: zero differences dropped (Wilcoxon's method), exact p without ties
    or zeros up to 50 pairs, otherwise exact permutations up to 13 pairs and the normal approximation beyond. The
    effect size is ``r = |z| / sqrt(n_pairs)`` with z from scipy's normal approximation (no continuity correction).
    When every difference of a pair is zero, its statistic, z, p and r are NaN.

    Args:
        data: table (n, k), rows subjects and columns conditions.
        conditions: column names, if ``data`` is an array.
    """
    x, names = _as_matrix(data, conditions)
    n = x.shape[0]
    pairs = list(itertools.combinations(range(len(names)), 2))
    rows: list[tuple[float, float, float]] = []  # (statistic, z, p)
    diffs = [_paired_differences(x[:, i], x[:, j]) for i, j in pairs]
    for d in diffs:
        if not np.any(d != 0.0):
            rows.append((math.nan, math.nan, math.nan))
            continue
        res = sps.wilcoxon(d)
        z = float(sps.wilcoxon(d, method="asymptotic").zstatistic)
        rows.append((float(res.statistic), z, float(res.pvalue)))
    p_adj = multipletests([r[2] for r in rows], method="bonferroni")[1]
    return [
        Pairwise(
            a=names[i],
            b=names[j],
            method="wilcoxon signed-rank, bonferroni",
            estimate=float(np.median(d)),
            estimate_kind="median(a - b)",
            statistic=stat,
            df=None,
            z=z,
            p_unadjusted=p,
            p=float(pa),
            effect_size=wilcoxon_r(z, n) if math.isfinite(z) else math.nan,
            effect_size_kind="r",
        )
        for (i, j), d, (stat, z, p), pa in zip(pairs, diffs, rows, p_adj, strict=True)
    ]
