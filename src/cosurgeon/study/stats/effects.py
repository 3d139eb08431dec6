"""Descriptive statistics and effect sizes: the per-condition summary, Cohen's d and d_z, Kendall's W, the Wilcoxon
r, the percent reduction and the bootstrap CI of a mean. Pure functions, documented formula by formula."""

from __future__ import annotations

import math
import warnings

import numpy as np
from numpy.typing import ArrayLike
from scipy import stats as sps

from cosurgeon.errors import ConfigError
from cosurgeon.study.stats.results import Descriptives, MeanCI
from cosurgeon.study.stats.samples import _as_sample


def describe(x: ArrayLike) -> Descriptives:
    """n, mean, sample SD, median and quartiles (linear interpolation, R type 7) of a sample (n,)."""
    v = _as_sample(x, "x", min_n=1)
    q1, median, q3 = (float(q) for q in np.percentile(v, [25.0, 50.0, 75.0]))
    sd = float(np.std(v, ddof=1)) if v.size > 1 else math.nan
    return Descriptives(int(v.size), float(np.mean(v)), sd, median, q1, q3, q3 - q1)


def cohens_d(a: ArrayLike, b: ArrayLike) -> float:
    """Cohen's d for two independent samples: ``(mean(a) - mean(b)) / s_pooled``.

    ``s_pooled = sqrt(((n_a - 1) s_a^2 + (n_b - 1) s_b^2) / (n_a + n_b - 2))`` (Cohen 1988; Lakens 2013, eq. 1).
    NaN when both samples are constant.
    """
    va, vb = _as_sample(a, "a", min_n=2), _as_sample(b, "b", min_n=2)
    na, nb = va.size, vb.size
    pooled = math.sqrt(((na - 1) * np.var(va, ddof=1) + (nb - 1) * np.var(vb, ddof=1)) / (na + nb - 2))
    return float((np.mean(va) - np.mean(vb)) / pooled) if pooled > 0 else math.nan


def cohens_dz(a: ArrayLike, b: ArrayLike) -> float:
    """Cohen's d_z of paired samples: ``mean(a - b) / sd(a - b)`` (Lakens 2013, eq. 6); NaN for constant differences."""
    va, vb = _as_sample(a, "a", min_n=2), _as_sample(b, "b", min_n=2)
    if va.size != vb.size:
        raise ConfigError(f"paired samples must have the same length, got {va.size} and {vb.size}")
    diff = va - vb
    sd = float(np.std(diff, ddof=1))
    return float(np.mean(diff) / sd) if sd > 0 else math.nan


def kendalls_w(chi2: float, n: int, k: int) -> float:
    """Kendall's W from Friedman's chi-square: ``chi2 / (n (k - 1))`` for n subjects and k conditions (0 to 1)."""
    if n < 1 or k < 2:
        raise ConfigError(f"Kendall's W needs n >= 1 subjects and k >= 2 conditions, got n={n}, k={k}")
    return float(chi2) / (n * (k - 1))


def wilcoxon_r(z: float, n: int) -> float:
    """Effect size r of a paired Wilcoxon test: ``|z| / sqrt(n)``, n the number of pairs (Tomczak & Tomczak 2014)."""
    if n < 1:
        raise ConfigError(f"r needs at least 1 pair, got {n}")
    return abs(float(z)) / math.sqrt(n)


def percent_reduction(control_mean: float, mean: float) -> float:
    """Percent reduction of a mean relative to a control: ``(control_mean - mean) / control_mean * 100``.

    Positive when ``mean`` is below the control (e.g. a shorter completion time than FC). NaN when the control mean is
    zero.
    """
    if control_mean == 0:
        return math.nan
    return (float(control_mean) - float(mean)) / float(control_mean) * 100.0


def bootstrap_mean_ci(x: ArrayLike, confidence: float = 0.95, seed: int = 0, n_resamples: int = 9999) -> MeanCI:
    """The mean of ``x`` with a bootstrap confidence interval (scipy.stats.bootstrap, BCa; percentile where BCa is
    undefined), seeded so that a figure is reproducible.

    The interval lies within the range of the data, so a rate's interval stays in [0, 1] and a time's above 0. NaNs are
    dropped; with all values equal the interval is that value; with fewer than 2 values it is NaN.
    """
    if not 0.0 < confidence < 1.0:
        raise ConfigError(f"confidence must be between 0 and 1 (e.g. 0.95), got {confidence!r}")
    v = np.asarray(x, dtype=np.float64).ravel()
    v = v[~np.isnan(v)]
    if v.size == 0:
        return MeanCI(math.nan, math.nan, math.nan, 0)
    mean = float(v.mean())
    if v.size < 2:
        return MeanCI(mean, math.nan, math.nan, 1)
    if float(v.max() - v.min()) == 0.0:
        return MeanCI(mean, mean, mean, int(v.size))
    lo = hi = math.nan
    for method in ("BCa", "percentile"):
        with np.errstate(all="ignore"), warnings.catch_warnings():
            warnings.simplefilter("ignore")  # BCa on tiny or heavily tied samples: degenerate, then percentile
            res = sps.bootstrap(
                (v,),
                np.mean,
                confidence_level=confidence,
                n_resamples=n_resamples,
                method=method,
                rng=np.random.default_rng(seed),
            )
        lo, hi = float(res.confidence_interval.low), float(res.confidence_interval.high)
        if math.isfinite(lo) and math.isfinite(hi):
            break
    lo, hi = max(lo, float(v.min())), min(hi, float(v.max()))
    return MeanCI(mean, lo, hi, int(v.size))
