"""The result types of the study statistics: one NamedTuple per test, so that a result reads by field name."""

from __future__ import annotations

from typing import NamedTuple

__all__ = [
    "Descriptives",
    "FriedmanResult",
    "MeanCI",
    "OneWayAnovaResult",
    "Pairwise",
    "RMAnovaResult",
    "ShapiroWilkResult",
    "SphericityResult",
]


class ShapiroWilkResult(NamedTuple):
    """Shapiro-Wilk test of normality. ``w`` and ``p`` are NaN when the sample has zero range."""

    w: float
    p: float
    n: int


class Descriptives(NamedTuple):
    """Per-condition summary. Quartiles use linear interpolation (R's default ``quantile`` type 7)."""

    n: int
    mean: float
    sd: float  # sample standard deviation (ddof = 1)
    median: float
    q1: float
    q3: float
    iqr: float


class OneWayAnovaResult(NamedTuple):
    """Between-groups one-way ANOVA. ``ms_within`` is the pooled MSE that Fisher's LSD uses."""

    f: float
    p: float
    df_between: int
    df_within: int
    ss_between: float
    ss_within: float
    ms_within: float
    eta_squared: float  # ss_between / (ss_between + ss_within)


class Pairwise(NamedTuple):
    """One pairwise comparison of conditions ``a`` and ``b``.

    ``p_unadjusted`` is the comparison's own p-value; ``p`` is the one to report for ``method`` (equal to
    ``p_unadjusted`` for Fisher's LSD, Bonferroni-adjusted and capped at 1 otherwise).
    """

    a: str
    b: str
    method: str
    estimate: float  # see estimate_kind; positive when a is larger
    estimate_kind: str
    statistic: float  # t, or the Wilcoxon signed-rank statistic (the smaller of the two rank sums)
    df: float | None  # degrees of freedom of t; None for Wilcoxon
    z: float | None  # normal-approximation z of the Wilcoxon statistic; None for t-tests
    p_unadjusted: float
    p: float
    effect_size: float
    effect_size_kind: str  # "cohens_d", "cohens_dz" or "r"


class SphericityResult(NamedTuple):
    """Mauchly's test of sphericity. With 2 conditions sphericity holds trivially: ``w = 1``, ``chi2`` and ``p`` NaN."""

    w: float
    chi2: float
    df: int
    p: float


class RMAnovaResult(NamedTuple):
    """One-way repeated-measures ANOVA with sphericity diagnostics and corrected p-values."""

    f: float
    p: float  # sphericity assumed
    df_effect: float
    df_error: float
    partial_eta_squared: float
    sphericity: SphericityResult
    epsilon_gg: float
    epsilon_hf: float
    epsilon_lb: float
    p_gg: float
    p_hf: float
    n_subjects: int
    n_conditions: int


class FriedmanResult(NamedTuple):
    """Friedman test (tie-corrected chi-square, as scipy and R compute it) and Kendall's W."""

    chi2: float
    df: int
    p: float
    kendalls_w: float
    n: int


class MeanCI(NamedTuple):
    """A sample mean with a confidence interval; ``low`` and ``high`` are NaN when undefined (fewer than 2 values)."""

    mean: float
    low: float
    high: float
    n: int
