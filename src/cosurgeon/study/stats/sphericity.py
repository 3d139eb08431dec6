"""Sphericity of a one-way within-subject design: Mauchly's test and the Greenhouse-Geisser and Huynh-Feldt
epsilons, computed as R's ``stats::mauchly.test`` and car, ez and JASP do (neither scipy nor statsmodels has them)."""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy import linalg as sla
from scipy import stats as sps

from cosurgeon.errors import optional_imports
from cosurgeon.study.stats.results import SphericityResult
from cosurgeon.study.stats.samples import _as_matrix

with optional_imports("study", what="study statistics"):
    import pandas as pd


def _contrast_covariance(x: NDArray[np.float64]) -> NDArray[np.float64]:
    """Covariance (k-1, k-1) of the orthonormal Helmert contrasts of the k conditions of x (n, k)."""
    c = sla.helmert(x.shape[1])  # (k - 1, k): orthonormal rows, each orthogonal to the ones vector
    s = np.cov(x, rowvar=False)  # (k, k)
    return np.asarray(c @ s @ c.T, dtype=np.float64)


def mauchly_test(data: ArrayLike | pd.DataFrame) -> SphericityResult:
    """Mauchly's (1940) test of sphericity for a one-way within-subject design.

    With ``T`` the covariance (p, p) of p = k - 1 orthonormal contrasts of the k conditions and n subjects::

        W    = det(T) / (tr(T) / p)^p
        rho  = 1 - (2 p^2 + p + 2) / (6 p (n - 1))
        chi2 = -(n - 1) rho ln W,    df = p (p + 1) / 2 - 1

    The p-value adds the second-order term of the chi-square expansion,
    ``P = P1 + w2 (P2 - P1)`` with ``P1 = P(chi2_df > chi2)``, ``P2 = P(chi2_{df+4} > chi2)`` and
    ``w2 = (p+2)(p-1)(p-2)(2p^3 + 6p^2 + 3k + 2) / (288 (n-1)^2 p^2 rho^2)``. This is term for term R's
    ``stats::mauchly.test``, which car, ez, afex and JASP reuse (note its ``3k``, where k counts the conditions), so the
    p-values agree with theirs.

    Args:
        data: table (n, k), rows subjects and columns conditions (array or DataFrame).

    Returns:
        W, chi2, df, p. For k = 2, W = 1 and chi2, p are NaN (sphericity holds trivially). When ``T`` is singular
        (e.g. n - 1 < k - 1) W = 0 and chi2, p are NaN.
    """
    x, _ = _as_matrix(data)
    n, k = x.shape
    p = k - 1
    if p < 2:
        return SphericityResult(1.0, math.nan, 0, math.nan)
    t = _contrast_covariance(x)
    df = p * (p + 1) // 2 - 1
    sign, logdet = np.linalg.slogdet(t)
    trace = float(np.trace(t))
    if sign <= 0 or trace <= 0:
        return SphericityResult(0.0, math.nan, df, math.nan)
    log_w = float(logdet) - p * math.log(trace / p)
    nu = n - 1
    rho = 1.0 - (2 * p**2 + p + 2) / (6 * p * nu)
    chi2 = -nu * rho * log_w
    w2 = (p + 2) * (p - 1) * (p - 2) * (2 * p**3 + 6 * p**2 + 3 * k + 2) / (288 * (nu * p * rho) ** 2)
    p1 = float(sps.chi2.sf(chi2, df))
    p2 = float(sps.chi2.sf(chi2, df + 4))
    return SphericityResult(math.exp(log_w), chi2, df, p1 + w2 * (p2 - p1))


def greenhouse_geisser_epsilon(data: ArrayLike | pd.DataFrame) -> float:
    """Greenhouse-Geisser (1959) epsilon, Box's (1954) estimator: ``tr(T)^2 / (p tr(T T))``.

    ``T`` is the covariance (p, p) of p = k - 1 orthonormal contrasts of the k conditions; the value lies in
    ``[1 / (k - 1), 1]`` and is 1 for k = 2. NaN when every contrast has zero variance.

    Args:
        data: table (n, k), rows subjects and columns conditions.
    """
    x, _ = _as_matrix(data)
    p = x.shape[1] - 1
    if p == 1:
        return 1.0
    t = _contrast_covariance(x)
    den = p * float(np.trace(t @ t))
    return float(np.trace(t)) ** 2 / den if den > 0 else math.nan


def huynh_feldt_epsilon(data: ArrayLike | pd.DataFrame) -> float:
    """Huynh-Feldt (1976) epsilon for one group of n subjects: ``(n p e - 2) / (p (n - 1 - p e))``, capped at 1.

    ``e`` is the Greenhouse-Geisser epsilon and p = k - 1. This is the original formula, as SPSS, car, ez and JASP
    report it (not Lecoutre's 1991 correction). When the denominator is not positive (very few subjects) it returns 1.

    Args:
        data: table (n, k), rows subjects and columns conditions.
    """
    x, _ = _as_matrix(data)
    n, k = x.shape
    p = k - 1
    e = greenhouse_geisser_epsilon(x)
    if p == 1 or math.isnan(e):
        return 1.0 if p == 1 else math.nan
    den = p * (n - 1 - p * e)
    if den <= 0:
        return 1.0
    eps: float = min(1.0, (n * p * e - 2) / den)
    return eps
