"""Tests of cosurgeon.study.stats against published worked examples.

Every expected number below is either printed by a published source (cited next to it) or derived from published
numbers by a closed form that the comment states. The datasets:

- PlantGrowth: R ``datasets::PlantGrowth`` (Dobson 1983, Table 7.1), dried plant weight, 3 groups of 10.
  https://stat.ethz.ch/R-manual/R-devel/library/datasets/html/PlantGrowth.html
- sleep: R ``datasets::sleep`` (Cushny & Peebles 1905, Student 1908), extra hours of sleep, 10 patients x 2 drugs.
  https://stat.ethz.ch/R-manual/R-devel/library/datasets/html/sleep.html
- Bushtucker: Field (2013), Discovering Statistics Using IBM SPSS Statistics, 4th ed., ch. 13 (Bushtucker.sav):
  retching time of 8 celebrities eating 4 animals; also tests/study/data/bushtucker.csv.
- RoundingTimes: R ``?friedman.test`` example (Hollander & Wolfe 1973, p. 140ff), 22 players x 3 base-rounding methods.
- Darwin's corn-height differences: SciPy ``scipy.stats.wilcoxon`` documentation example.
- Depression scores: R ``?wilcox.test`` example (Hollander & Wolfe 1973, p. 29), 9 patients before and after.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp
from scipy import stats as sps

from cosurgeon.errors import ConfigError, CosurgeonError
from cosurgeon.study import stats as ss
from cosurgeon.study.stats.tests import _paired_differences

DATA = Path(__file__).parent / "data"

# R datasets::PlantGrowth
CTRL = [4.17, 5.58, 5.18, 6.11, 4.50, 4.61, 5.17, 4.53, 5.33, 5.14]
TRT1 = [4.81, 4.17, 4.41, 3.59, 5.87, 3.83, 6.03, 4.89, 4.32, 4.69]
TRT2 = [6.31, 5.12, 5.54, 5.50, 5.37, 5.29, 4.92, 6.15, 5.80, 5.26]
PLANT = {"ctrl": CTRL, "trt1": TRT1, "trt2": TRT2}

# R datasets::sleep, extra hours of sleep for the same 10 patients under drug 1 and drug 2
SLEEP1 = [0.7, -1.6, -0.2, -1.2, -0.1, 3.4, 3.7, 0.8, 0.0, 2.0]
SLEEP2 = [1.9, 0.8, 1.1, 0.1, -0.1, 4.4, 5.5, 1.6, 4.6, 3.4]

# Field (2013) Bushtucker data: rows are celebrities, columns stick insect, kangaroo testicle, fish eye, witchetty grub
ANIMALS = ["stick", "kangaroo", "fish", "grub"]
BUSH = np.array(
    [[8, 7, 1, 6], [9, 5, 2, 5], [6, 2, 3, 8], [5, 3, 1, 9], [8, 4, 5, 8], [7, 5, 6, 7], [10, 2, 7, 2], [12, 6, 8, 1]],
    dtype=float,
)

# R ?friedman.test: RoundingTimes (Round Out, Narrow Angle, Wide Angle)
ROUNDING = np.array(
    [
        [5.40, 5.50, 5.55], [5.85, 5.70, 5.75], [5.20, 5.60, 5.50], [5.55, 5.50, 5.40], [5.90, 5.85, 5.70],
        [5.45, 5.55, 5.60], [5.40, 5.40, 5.35], [5.45, 5.50, 5.35], [5.25, 5.15, 5.00], [5.85, 5.80, 5.70],
        [5.25, 5.20, 5.10], [5.65, 5.55, 5.45], [5.60, 5.35, 5.45], [5.05, 5.00, 4.95], [5.50, 5.50, 5.40],
        [5.45, 5.55, 5.50], [5.55, 5.55, 5.35], [5.45, 5.50, 5.55], [5.50, 5.45, 5.25], [5.65, 5.60, 5.40],
        [5.70, 5.65, 5.55], [6.30, 6.30, 6.25],
    ]
)  # fmt: skip


def _long(x: np.ndarray, conditions: list[str], subject: str = "subject", within: str = "mode") -> pd.DataFrame:
    rows = [(f"P{i + 1}", c, float(x[i, j])) for i in range(x.shape[0]) for j, c in enumerate(conditions)]
    return pd.DataFrame(rows, columns=[subject, within, "time"])


def _pair(pairs: list[Any], a: str, b: str) -> Any:
    """The comparison of a with b, from a list of Pairwise tuples or of their dicts."""
    key = (lambda p: (p["a"], p["b"])) if isinstance(pairs[0], dict) else (lambda p: (p.a, p.b))
    return next(p for p in pairs if key(p) == (a, b))


# ------------------------------------------------------------------------------------------------ Shapiro-Wilk


def test_shapiro_wilk_plantgrowth_groups_match_r() -> None:
    # R: by(PlantGrowth$weight, PlantGrowth$group, shapiro.test)
    #   ctrl W = 0.95668, p-value = 0.7475; trt1 W = 0.93041, p-value = 0.4519; trt2 W = 0.94101, p-value = 0.5643
    for x, w, p in ((CTRL, 0.95668, 0.7475), (TRT1, 0.93041, 0.4519), (TRT2, 0.94101, 0.5643)):
        res = ss.shapiro_wilk(x)
        assert res.w == pytest.approx(w, abs=5e-6)
        assert res.p == pytest.approx(p, abs=5e-5)
        assert res.n == 10


def test_shapiro_wilk_plantgrowth_residuals_match_r() -> None:
    # R: shapiro.test(residuals(aov(weight ~ group, data = PlantGrowth))) -> W = 0.96607, p-value = 0.4379
    # (R output, reproduced in many R one-way ANOVA tutorials).
    # The residuals of a one-way ANOVA are the values minus their group mean.
    residuals = np.concatenate([np.asarray(g) - np.mean(g) for g in PLANT.values()])
    res = ss.shapiro_wilk(residuals)
    assert res.w == pytest.approx(0.96607, abs=5e-6)
    assert res.p == pytest.approx(0.4379, abs=5e-5)


def test_shapiro_wilk_constant_sample_is_undefined_and_small_sample_refused() -> None:
    res = ss.shapiro_wilk([2.0, 2.0, 2.0, 2.0])
    assert math.isnan(res.w) and math.isnan(res.p)
    with pytest.raises(ConfigError, match="at least 3"):
        ss.shapiro_wilk([1.0, 2.0])


# ---------------------------------------------------------------------------------------- one-way ANOVA (paper)


def test_one_way_anova_plantgrowth_matches_r() -> None:
    # R: anova(lm(weight ~ group, data = PlantGrowth)) (the ?PlantGrowth example):
    #   group      2  3.7663  1.8832  4.8461 0.01591
    #   Residuals 27 10.4921  0.3886
    # summary(lm(...)): "Multiple R-squared: 0.2641" (= eta squared for a one-way ANOVA).
    res = ss.one_way_anova(PLANT)
    assert (res.df_between, res.df_within) == (2, 27)
    assert res.f == pytest.approx(4.8461, abs=5e-5)
    assert res.p == pytest.approx(0.01591, abs=5e-6)
    assert res.ss_between == pytest.approx(3.7663, abs=5e-5)
    assert res.ss_within == pytest.approx(10.4921, abs=5e-5)
    assert res.ms_within == pytest.approx(0.3886, abs=5e-5)
    assert res.eta_squared == pytest.approx(0.2641, abs=5e-5)


def test_posthoc_bonferroni_plantgrowth_matches_r_pairwise_t_test() -> None:
    # R: pairwise.t.test(PlantGrowth$weight, PlantGrowth$group, p.adjust.method = "bonferroni")
    #   (t tests with pooled SD):      ctrl   trt1
    #                             trt1 0.583  -
    #                             trt2 0.263  0.013
    pairs = ss.posthoc_bonferroni(PLANT)
    assert [(p.a, p.b) for p in pairs] == [("ctrl", "trt1"), ("ctrl", "trt2"), ("trt1", "trt2")]
    for (a, b), expected in {("ctrl", "trt1"): 0.583, ("ctrl", "trt2"): 0.263, ("trt1", "trt2"): 0.013}.items():
        assert _pair(pairs, a, b).p == pytest.approx(expected, abs=5e-4)
        assert _pair(pairs, a, b).df == 27


def test_posthoc_lsd_plantgrowth_matches_r_lm_coefficients() -> None:
    # Fisher's LSD uses the ANOVA's pooled MSE and error df, exactly like the treatment-coded lm coefficients. R:
    # coef(summary(lm(weight ~ group, data = PlantGrowth))):
    #   grouptrt1 Estimate -0.371  t value -1.330791  Pr(>|t|) 1.943879e-01
    #   grouptrt2 Estimate  0.494  t value  1.771996  Pr(>|t|) 8.768168e-02
    # Our estimate is mean(a) - mean(b) with a = ctrl, so the signs flip.
    pairs = ss.posthoc_lsd(PLANT)
    ct1, ct2, t12 = _pair(pairs, "ctrl", "trt1"), _pair(pairs, "ctrl", "trt2"), _pair(pairs, "trt1", "trt2")
    assert ct1.estimate == pytest.approx(0.371, abs=1e-9)
    assert ct1.statistic == pytest.approx(1.330791, abs=5e-7)
    assert ct1.p == pytest.approx(0.1943879, abs=5e-8)
    assert ct2.estimate == pytest.approx(-0.494, abs=1e-9)
    assert ct2.statistic == pytest.approx(-1.771996, abs=5e-7)
    assert ct2.p == pytest.approx(0.08768168, abs=5e-9)
    # trt1 vs trt2: R's Bonferroni value 0.013 (above) is 3 x the unadjusted LSD p.
    assert 3 * t12.p == pytest.approx(0.013, abs=5e-4)
    for p in pairs:
        assert p.p == p.p_unadjusted
        assert p.df == 27


def test_one_way_anova_with_two_groups_is_students_t_test() -> None:
    # R ?t.test: t.test(extra ~ group, data = sleep, var.equal = TRUE) -> t = -1.8608, df = 18, p-value = 0.07919.
    # With two groups the ANOVA's F is t^2 and the LSD test is that t-test.
    res = ss.one_way_anova({"1": SLEEP1, "2": SLEEP2})
    assert (res.df_between, res.df_within) == (1, 18)
    assert res.f == pytest.approx(1.8608**2, rel=1e-4)
    assert res.p == pytest.approx(0.07919, abs=5e-6)
    (lsd,) = ss.posthoc_lsd({"1": SLEEP1, "2": SLEEP2})
    assert lsd.statistic == pytest.approx(-1.8608, abs=5e-5)
    assert lsd.p == pytest.approx(0.07919, abs=5e-6)
    # Cohen's d from t for two independent groups: d = t sqrt(1/n1 + 1/n2) (Lakens 2013, Front. Psychol. 4:863, eq. 2).
    assert lsd.effect_size == pytest.approx(-1.8608 * math.sqrt(0.2), abs=5e-5)
    assert ss.cohens_d(SLEEP1, SLEEP2) == pytest.approx(-1.8608 * math.sqrt(0.2), abs=5e-5)


# ------------------------------------------------------------------------------------------- repeated measures


def test_rm_anova_bushtucker_matches_field_and_jasp() -> None:
    # Field (2013), ch. 13, SPSS output: Mauchly's W = .136, chi2(5) = 11.41, p = .047; epsilon_GG = .533,
    # epsilon_HF = .666; F(3, 21) = 3.79, p = .026. JASP reproduces it to full precision in its regression test
    # "Field - Chapter 8 results match" (jasp-stats/jasp-desktop, JASP-Tests/R/tests/testthat/
    # test-anovarepeatedmeasures.R): W 0.136248029372535, chi2 11.4059814340564, df 5, p 0.0468458123067897,
    # GG 0.532845552798473, HF 0.66576361409737, lower bound 1/3; F 3.79380603096984, p 0.0255702968630395;
    # GG p 0.0625841206869634 (df 1.59853665839542), HF p 0.0483306135519432 (df 1.99729084229211); partial eta
    # squared 0.351479915433404.
    res = ss.rm_anova(BUSH, ANIMALS)
    assert (res.df_effect, res.df_error, res.n_subjects, res.n_conditions) == (3, 21, 8, 4)
    assert res.f == pytest.approx(3.79380603096984, rel=1e-9)
    assert res.p == pytest.approx(0.0255702968630395, rel=1e-7)
    assert res.sphericity.w == pytest.approx(0.136248029372535, rel=1e-9)
    assert res.sphericity.chi2 == pytest.approx(11.4059814340564, rel=1e-9)
    assert res.sphericity.df == 5
    assert res.sphericity.p == pytest.approx(0.0468458123067897, rel=1e-7)
    assert res.epsilon_gg == pytest.approx(0.532845552798473, rel=1e-9)
    assert res.epsilon_hf == pytest.approx(0.66576361409737, rel=1e-9)
    assert res.epsilon_lb == pytest.approx(1 / 3)
    assert res.df_effect * res.epsilon_gg == pytest.approx(1.59853665839542, rel=1e-9)
    assert res.df_effect * res.epsilon_hf == pytest.approx(1.99729084229211, rel=1e-9)
    assert res.p_gg == pytest.approx(0.0625841206869634, rel=1e-7)
    assert res.p_hf == pytest.approx(0.0483306135519432, rel=1e-7)
    assert res.partial_eta_squared == pytest.approx(0.351479915433404, rel=1e-9)
    # Field's rounded SPSS values agree.
    sph = res.sphericity
    assert (round(sph.w, 3), round(sph.chi2, 2), round(sph.p, 3)) == (0.136, 11.41, 0.047)
    assert (round(res.epsilon_gg, 3), round(res.epsilon_hf, 3), round(res.p, 3)) == (0.533, 0.666, 0.026)


def test_posthoc_paired_t_bushtucker_matches_jasp() -> None:
    # JASP, same test, post hoc (Bonferroni, unpooled SE): t, p_bonf, Cohen's d (d_z) per pair, e.g.
    #   Stick-Kangaroo  t 4.77528950227193  p 0.0121396972553231   d 1.68831979459271
    #   Stick-Fish      t 5.46504040851179  p 0.00564485983507568  d 1.93218356615859
    #   Stick-Grub      t 1.32517191772833  p 1                    d 0.468519024631843
    #   Kangaroo-Fish   t 0.104015217053423 p 1                    d 0.0367749326625332
    #   Kangaroo-Grub   t -1.12249721603218 p 1                    d -0.396862696659689
    #   Fish-Grub       t -0.891942561653216 p 1                   d -0.315349316886945
    expected = {
        ("stick", "kangaroo"): (4.77528950227193, 0.0121396972553231, 1.68831979459271),
        ("stick", "fish"): (5.46504040851179, 0.00564485983507568, 1.93218356615859),
        ("stick", "grub"): (1.32517191772833, 1.0, 0.468519024631843),
        ("kangaroo", "fish"): (0.104015217053423, 1.0, 0.0367749326625332),
        ("kangaroo", "grub"): (-1.12249721603218, 1.0, -0.396862696659689),
        ("fish", "grub"): (-0.891942561653216, 1.0, -0.315349316886945),
    }
    pairs = ss.posthoc_paired_t(pd.DataFrame(BUSH, columns=ANIMALS))
    assert len(pairs) == 6
    for (a, b), (t, p, d) in expected.items():
        got = _pair(pairs, a, b)
        assert got.statistic == pytest.approx(t, rel=1e-9)
        assert got.p == pytest.approx(p, rel=1e-7)
        assert got.effect_size == pytest.approx(d, rel=1e-9)
        assert got.df == 7
        assert got.p == pytest.approx(min(1.0, 6 * got.p_unadjusted))


def test_rm_anova_with_two_conditions_is_the_paired_t_test() -> None:
    # R ?t.test: t.test(extra ~ group, data = sleep, paired = TRUE) -> t = -4.0621, df = 9, p-value = 0.002833.
    # With two conditions the RM-ANOVA's F is t^2 and sphericity holds trivially; d_z = t / sqrt(n) (Lakens 2013,
    # eq. 7).
    x = np.column_stack([SLEEP1, SLEEP2])
    res = ss.rm_anova(x, ["drug1", "drug2"])
    assert (res.df_effect, res.df_error) == (1, 9)
    assert res.f == pytest.approx(4.0621**2, rel=1e-4)
    assert res.p == pytest.approx(0.002833, abs=5e-7)
    assert res.epsilon_gg == res.epsilon_hf == 1.0
    assert res.p_gg == pytest.approx(res.p) and res.p_hf == pytest.approx(res.p)
    assert res.sphericity.w == 1.0 and math.isnan(res.sphericity.p)
    (pair,) = ss.posthoc_paired_t(x, ["drug1", "drug2"])
    assert pair.statistic == pytest.approx(-4.0621, abs=5e-5)
    assert pair.p == pytest.approx(0.002833, abs=5e-7)
    assert pair.estimate == pytest.approx(-1.58)  # R: "mean of the differences -1.58"
    assert pair.effect_size == pytest.approx(-4.0621 / math.sqrt(10), abs=5e-5)
    assert ss.cohens_dz(SLEEP1, SLEEP2) == pytest.approx(-4.0621 / math.sqrt(10), abs=5e-5)


def test_sphericity_pingouin_documentation_example() -> None:
    # pingouin.sphericity / pingouin.epsilon docstrings (https://pingouin-stats.org):
    #   data A = [2.2, 3.1, 4.3, 4.1, 7.2], B = [1.1, 2.5, 4.1, 5.2, 6.4], C = [8.2, 4.5, 3.4, 6.2, 7.2]
    #   sphericity -> W 0.21, chi2 4.677, dof 2; epsilon lb 0.50, gg 0.56, hf 0.62.
    # (pingouin's p = 0.096 is the first-order chi-square tail; ours adds R's second-order term, so it is not compared.)
    data = pd.DataFrame(
        {"A": [2.2, 3.1, 4.3, 4.1, 7.2], "B": [1.1, 2.5, 4.1, 5.2, 6.4], "C": [8.2, 4.5, 3.4, 6.2, 7.2]}
    )
    sph = ss.mauchly_test(data)
    assert round(sph.w, 2) == 0.21
    assert round(sph.chi2, 3) == 4.677
    assert sph.df == 2
    assert sps.chi2.sf(sph.chi2, 2) == pytest.approx(0.096, abs=5e-4)  # pingouin's first-order p
    assert round(ss.greenhouse_geisser_epsilon(data), 2) == 0.56
    assert round(ss.huynh_feldt_epsilon(data), 2) == 0.62


# ----------------------------------------------------------------------------------------------- non-parametric


def test_friedman_rounding_times_matches_r() -> None:
    # R ?friedman.test: friedman.test(RoundingTimes) -> Friedman chi-squared = 11.143, df = 2, p-value = 0.003805.
    # Kendall's W = chi2 / (n (k - 1)) = 11.143 / (22 * 2) = 0.2532.
    res = ss.friedman(ROUNDING, ["round_out", "narrow_angle", "wide_angle"])
    assert res.chi2 == pytest.approx(11.143, abs=5e-4)
    assert res.df == 2 and res.n == 22
    assert res.p == pytest.approx(0.003805, abs=5e-7)
    assert res.kendalls_w == pytest.approx(11.143 / 44, abs=5e-5)
    assert ss.kendalls_w(res.chi2, 22, 3) == pytest.approx(res.kendalls_w)


def test_friedman_refuses_two_conditions() -> None:
    with pytest.raises(ConfigError, match="at least 3 conditions"):
        ss.friedman(np.column_stack([SLEEP1, SLEEP2]))


def test_wilcoxon_scipy_documentation_example() -> None:
    # scipy.stats.wilcoxon docs, Darwin's cross- minus self-fertilised corn heights:
    #   wilcoxon(d) -> (24.0, 0.041259765625) (exact); method='asymptotic' -> p 0.04088813291185591.
    # As a pair: condition a = d, condition b = 0. Effect size r = |z| / sqrt(n), z from the asymptotic p.
    d = np.array([6, 8, 14, 16, 23, 24, 28, 29, 41, -48, 49, 56, 60, -67, 75], dtype=float)
    (pair,) = ss.posthoc_wilcoxon(np.column_stack([d, np.zeros_like(d)]), ["cross", "self"])
    assert pair.statistic == 24.0
    assert pair.p == pytest.approx(0.041259765625, rel=1e-12)  # one pair: Bonferroni leaves p unchanged
    z = sps.norm.isf(0.04088813291185591 / 2)
    assert abs(pair.z) == pytest.approx(z, rel=1e-9)
    assert pair.effect_size == pytest.approx(z / math.sqrt(15), rel=1e-9)
    assert pair.estimate == 24.0  # median of the differences: sorted -67, -48, 6, 8, 14, 16, 23, [24], 28, ...


def test_wilcoxon_hollander_wolfe_depression_example_matches_r() -> None:
    # R ?wilcox.test (Hollander & Wolfe 1973, p. 29):
    #   wilcox.test(x, y, paired = TRUE, alternative = "greater") -> V = 40, p-value = 0.01953 (exact)
    #   wilcox.test(y - x, alternative = "less", exact = FALSE, correct = FALSE) -> V = 5, p-value = 0.01908
    # Two-sided exact p = 2 x 0.01953; the two-sided statistic is min(T+, T-) = 9*10/2 - 40 = 5.
    x = [1.83, 0.50, 1.62, 2.48, 1.68, 1.88, 1.55, 3.06, 1.30]
    y = [0.878, 0.647, 0.598, 2.05, 1.06, 1.29, 1.06, 3.14, 1.29]
    (pair,) = ss.posthoc_wilcoxon(np.column_stack([x, y]), ["before", "after"])
    assert pair.statistic == 5.0
    assert pair.p == pytest.approx(2 * 0.01953, abs=1e-5)
    z = sps.norm.isf(0.01908)  # |z| of R's normal approximation without continuity correction
    assert abs(pair.z) == pytest.approx(z, abs=5e-4)
    assert pair.effect_size == pytest.approx(z / 3, abs=5e-4)
    assert ss.wilcoxon_r(pair.z, 9) == pair.effect_size


def test_wilcoxon_bonferroni_multiplies_by_number_of_pairs() -> None:
    pairs = ss.posthoc_wilcoxon(ROUNDING, ["round_out", "narrow_angle", "wide_angle"])
    assert len(pairs) == 3
    for p in pairs:
        assert p.p == pytest.approx(min(1.0, 3 * p.p_unadjusted))
        assert p.df is None and p.effect_size_kind == "r"
    # Float noise must not break ties: 5.40 - 5.50 and 5.50 - 5.60 are the same difference.
    assert len(set(_paired_differences(ROUNDING[:, 0], ROUNDING[:, 1]).tolist())) < 22


# ------------------------------------------------------------------------------------------- descriptives, misc


def test_describe_plantgrowth_control() -> None:
    # Mean 5.032 (R: lm intercept); var 0.3399956 (R: var(PlantGrowth$weight[1:10])).
    # Quartiles by hand, R type 7 (position h = (n - 1) q + 1 in the sorted sample
    # 4.17 4.50 4.53 4.61 5.14 5.17 5.18 5.33 5.58 6.11): Q1 = 4.53 + 0.25 (4.61 - 4.53) = 4.55,
    # median = (5.14 + 5.17) / 2 = 5.155, Q3 = 5.18 + 0.75 (5.33 - 5.18) = 5.2925.
    d = ss.describe(CTRL)
    assert d.n == 10
    assert d.mean == pytest.approx(5.032)
    assert d.sd == pytest.approx(math.sqrt(0.3399956), abs=1e-7)
    assert (d.q1, d.median, d.q3) == pytest.approx((4.55, 5.155, 5.2925))
    assert d.iqr == pytest.approx(0.7425)


def test_describe_bushtucker_matches_jasp() -> None:
    # JASP (same test file): stick 8.125 (SD 2.232071), testicle 4.25 (1.832251), eye 4.125 (2.748376),
    # witchetty 5.75 (2.915476).
    for j, (mean, sd) in enumerate([(8.125, 2.232071), (4.25, 1.832251), (4.125, 2.748376), (5.75, 2.915476)]):
        d = ss.describe(BUSH[:, j])
        assert d.mean == pytest.approx(mean) and d.sd == pytest.approx(sd, abs=5e-7)


def test_percent_reduction_closed_form() -> None:
    # Paper Sec. IV-B completion-time means: FC 92.1 s, SUP 62.9 s -> (92.1 - 62.9) / 92.1 * 100 = 31.7047 %.
    assert ss.percent_reduction(92.1, 62.9) == pytest.approx(31.70466883, rel=1e-8)
    assert ss.percent_reduction(92.1, 92.1) == 0.0
    assert ss.percent_reduction(10.0, 12.0) == pytest.approx(-20.0)
    assert math.isnan(ss.percent_reduction(0.0, 1.0))


# ------------------------------------------------------------------------------------------- properties


_tables = hnp.arrays(
    np.float64,
    st.tuples(st.integers(6, 12), st.integers(3, 5)),
    elements=st.floats(-100, 100, allow_nan=False, width=32),
)


@settings(max_examples=30, deadline=None)
@given(x=_tables, seed=st.integers(0, 2**31 - 1))
def test_sphericity_statistics_are_bounded_and_invariant(x: np.ndarray, seed: int) -> None:
    rng = np.random.default_rng(seed)
    x = x + rng.normal(size=x.shape)  # break exact degeneracy
    k = x.shape[1]
    gg, hf, sph = ss.greenhouse_geisser_epsilon(x), ss.huynh_feldt_epsilon(x), ss.mauchly_test(x)
    assert 1 / (k - 1) - 1e-9 <= gg <= 1 + 1e-9
    assert hf <= 1.0
    assert 0.0 <= sph.w <= 1.0 + 1e-9
    # Invariant to a per-subject offset and to the order of the conditions.
    shifted = x[:, rng.permutation(k)] + rng.normal(scale=50, size=(x.shape[0], 1))
    assert ss.greenhouse_geisser_epsilon(shifted) == pytest.approx(gg, rel=1e-6, abs=1e-9)
    assert ss.mauchly_test(shifted).w == pytest.approx(sph.w, rel=1e-6, abs=1e-9)


@settings(max_examples=25, deadline=None)
@given(x=_tables)
def test_kendalls_w_is_between_zero_and_one(x: np.ndarray) -> None:
    if np.all(np.ptp(x, axis=1) == 0):
        return  # every subject constant: Friedman undefined
    res = ss.friedman(x)
    assert -1e-12 <= res.kendalls_w <= 1 + 1e-12


@settings(max_examples=40, deadline=None)
@given(c=st.floats(0.1, 1e4), m=st.floats(0.0, 1e4))
def test_percent_reduction_inverts(c: float, m: float) -> None:
    r = ss.percent_reduction(c, m)
    assert c * (1 - r / 100) == pytest.approx(m, rel=1e-9, abs=1e-9)


# ---------------------------------------------------------------------------------------------------- pipeline


def test_pipeline_bushtucker_csv_takes_parametric_path() -> None:
    path = DATA / "bushtucker.csv"
    res = ss.analyze_csv(path, dv="retch", within="animal", subject="celebrity", control="stick_insect")
    json.dumps(res, allow_nan=False)
    assert res["schema"] == ss.SCHEMA and res["schema_version"] == ss.SCHEMA_VERSION
    assert res["conditions"] == ["stick_insect", "kangaroo_testicle", "fish_eye", "witchetty_grub"]
    assert res["path"] == "parametric"
    assert "Shapiro-Wilk did not reject" in res["path_reason"] and "repeated-measures ANOVA" in res["path_reason"]
    assert res["nonparametric"] is None
    par = res["parametric"]
    # JASP's eta squared for this design, SS_Animal / SS_total = 0.327424913835549, is the one-way ANOVA's eta^2.
    assert par["oneway_anova"]["eta_squared"] == pytest.approx(0.327424913835549, rel=1e-9)
    assert par["oneway_anova"]["ss_between"] == pytest.approx(83.125)  # JASP: Sum of Squares 83.125
    rm = par["rm_anova"]
    assert rm["f"] == pytest.approx(3.79380603096984, rel=1e-9)
    assert rm["sphericity"]["p"] == pytest.approx(0.0468458123067897, rel=1e-7)
    # Mauchly rejects at 0.05 and epsilon_GG < 0.75, so the Greenhouse-Geisser p is the one to read.
    assert rm["correction"] == "greenhouse-geisser"
    assert rm["p_recommended"] == pytest.approx(0.0625841206869634, rel=1e-7)
    assert len(par["posthoc_bonferroni"]) == len(par["posthoc_lsd"]) == len(par["posthoc_paired_t"]) == 6
    paired = _pair(par["posthoc_paired_t"], "stick_insect", "fish_eye")
    assert paired["p"] == pytest.approx(0.00564485983507568, rel=1e-7) and paired["significant"] is True
    assert res["descriptives"]["stick_insect"]["mean"] == 8.125
    red = res["reductions"]["percent_reduction_of_mean"]
    assert red["stick_insect"] == 0.0
    assert red["kangaroo_testicle"] == pytest.approx((8.125 - 4.25) / 8.125 * 100)
    assert _pair(res["pairs"], "stick_insect", "kangaroo_testicle")["cohens_dz"] == pytest.approx(1.68831979459271)
    assert res["source"].endswith("bushtucker.csv")


def test_pipeline_plantgrowth_reproduces_published_anova() -> None:
    x = np.column_stack([CTRL, TRT1, TRT2])
    res = ss.analyze(_long(x, ["ctrl", "trt1", "trt2"]), dv="time", within="mode", subject="subject")
    # Every group passes Shapiro-Wilk in R (p = 0.7475, 0.4519, 0.5643), so the paper's rule picks the parametric path.
    assert res["path"] == "parametric"
    assert all(c["normal"] for c in res["normality"]["conditions"].values())
    assert res["normality"]["conditions"]["ctrl"]["p"] == pytest.approx(0.7475, abs=5e-5)
    assert res["parametric"]["oneway_anova"]["f"] == pytest.approx(4.8461, abs=5e-5)
    assert res["reductions"] is None


def test_pipeline_skewed_data_takes_friedman_path() -> None:
    rng = np.random.default_rng(7)
    x = rng.normal(10.0, 1.0, size=(12, 3))
    x[:, 1] = np.r_[3.0 + 0.01 * np.arange(11), 60.0]  # SEG-S: eleven values near 3 s and one of 60 s
    res = ss.analyze(_long(x, ["SUP", "SEG-S", "FC"]), dv="time", within="mode", subject="subject", control="FC")
    json.dumps(res, allow_nan=False)
    assert res["path"] == "nonparametric"
    assert "did not support normality" in res["path_reason"] and "'SEG-S'" in res["path_reason"]
    assert "Friedman" in res["path_reason"]
    assert res["normality"]["conditions"]["SEG-S"]["normal"] is False
    assert res["parametric"] is None
    fr = res["nonparametric"]["friedman"]
    expected = ss.friedman(x)
    assert fr["chi2"] == pytest.approx(expected.chi2) and fr["kendalls_w"] == pytest.approx(expected.kendalls_w)
    assert len(res["nonparametric"]["posthoc_wilcoxon"]) == 3
    assert res["reductions"]["control"] == "FC"


def test_pipeline_rounding_times_friedman_matches_r() -> None:
    res = ss.analyze(_long(ROUNDING, ["round_out", "narrow_angle", "wide_angle"]), "time", "mode", "subject")
    assert res["path"] == "nonparametric"  # narrow_angle fails Shapiro-Wilk at 0.05
    fr = res["nonparametric"]["friedman"]
    assert fr["chi2"] == pytest.approx(11.143, abs=5e-4) and fr["p"] == pytest.approx(0.003805, abs=5e-7)


def test_pipeline_two_conditions_json_has_no_nan() -> None:
    # R: shapiro.test on each sleep group gives p > 0.05, so the parametric path; R's paired t-test p = 0.002833.
    x = np.column_stack([SLEEP1, SLEEP2])
    res = ss.analyze(_long(x, ["drug1", "drug2"]), "time", "mode", "subject")
    text = json.dumps(res, allow_nan=False)
    assert "NaN" not in text and "Infinity" not in text
    assert res["path"] == "parametric"
    rm = res["parametric"]["rm_anova"]
    assert rm["sphericity"]["p"] is None and rm["sphericity"]["chi2"] is None  # NaN -> null
    assert rm["correction"] == "none" and "2 conditions" in rm["correction_reason"]
    assert rm["p"] == pytest.approx(0.002833, abs=5e-7)


def test_pipeline_two_conditions_nonparametric_skips_friedman() -> None:
    x = np.column_stack([np.r_[np.ones(9), 40.0], np.arange(10.0)])
    res = ss.analyze(_long(x, ["A", "B"]), "time", "mode", "subject")
    assert res["path"] == "nonparametric"
    assert res["nonparametric"]["friedman"] is None
    assert len(res["nonparametric"]["posthoc_wilcoxon"]) == 1
    assert any("Friedman test skipped" in n for n in res["notes"])
    json.dumps(res, allow_nan=False)


def test_pipeline_averages_repeated_trials_and_notes_it() -> None:
    df = _long(BUSH, ANIMALS)
    extra = pd.DataFrame([("P1", "stick", 10.0), ("P1", "stick", 12.0)], columns=df.columns)
    res = ss.analyze(pd.concat([df, extra], ignore_index=True), "time", "mode", "subject")
    # P1/stick now holds 8, 10 and 12: its cell is their mean, 10.
    assert res["descriptives"]["stick"]["mean"] == pytest.approx((BUSH[:, 0].sum() - 8 + 10) / 8)
    assert any("averaged 3 rows into 1" in n and "P1/stick" in n for n in res["notes"])


def test_pipeline_drops_incomplete_subjects_and_names_them() -> None:
    df = _long(BUSH, ANIMALS)
    df = df[~((df["subject"] == "P3") & (df["mode"] == "fish"))]
    res = ss.analyze(df, "time", "mode", "subject")
    assert res["n_subjects"] == 7 and "P3" not in res["subjects"]
    assert any("dropped 1 subject" in n and "P3 (missing fish)" in n for n in res["notes"])


def test_pipeline_drops_empty_dv_cells_with_a_note() -> None:
    df = _long(BUSH, ANIMALS)
    df.loc[5, "time"] = np.nan
    res = ss.analyze(df, "time", "mode", "subject")
    assert res["n_subjects"] == 7
    assert any("dropped 1 row(s) with an empty 'time'" in n for n in res["notes"])


# -------------------------------------------------------------------------------------------------- validation


def _raises(match: str) -> Any:
    return pytest.raises(ConfigError, match=match)


def _check_one_line(exc: pytest.ExceptionInfo[ConfigError]) -> None:
    assert isinstance(exc.value, CosurgeonError)
    assert "\n" not in str(exc.value)


def test_missing_file(tmp_path: Path) -> None:
    with _raises("not found") as exc:
        ss.analyze_csv(tmp_path / "nope.csv", "time", "mode", "subject")
    _check_one_line(exc)
    with _raises("is not a file"):
        ss.analyze_csv(tmp_path, "time", "mode", "subject")


def test_corrupt_csv(tmp_path: Path) -> None:
    ragged = tmp_path / "ragged.csv"
    ragged.write_text("subject,mode,time\nP1,FC,3.0\nP1,SUP,2.0,9,9\n")
    with _raises("cannot parse .* as CSV") as exc:
        ss.analyze_csv(ragged, "time", "mode", "subject")
    _check_one_line(exc)
    binary = tmp_path / "binary.csv"
    binary.write_bytes(b"subject,mode,time\n\xff\xfe\xfa\x00\x81,FC,1\n")
    with _raises("not UTF-8") as exc:
        ss.analyze_csv(binary, "time", "mode", "subject")
    _check_one_line(exc)
    empty = tmp_path / "empty.csv"
    empty.write_text("")
    with _raises("is empty"):
        ss.analyze_csv(empty, "time", "mode", "subject")
    header_only = tmp_path / "header.csv"
    header_only.write_text("subject,mode,time\n")
    with _raises("no rows"):
        ss.analyze_csv(header_only, "time", "mode", "subject")


def test_missing_columns_are_named_with_the_available_ones() -> None:
    expected = r"column\(s\) 'duration', 'participant' not in the data; available columns: 'subject', 'mode', 'time';"
    with _raises(expected):
        ss.analyze(_long(BUSH, ANIMALS), "duration", "mode", "participant")


def test_non_numeric_dv_names_rows_and_values() -> None:
    df = _long(BUSH, ANIMALS)
    df["time"] = df["time"].astype(object)
    df.loc[2, "time"] = "n/a?"
    with _raises(r"column 'time' must be numeric but data row\(s\) 3 hold non-numbers \(e.g. 'n/a\?'\)") as exc:
        ss.analyze(df, "time", "mode", "subject")
    _check_one_line(exc)
    df.loc[2, "time"] = np.inf
    with _raises("infinite in data row"):
        ss.analyze(df, "time", "mode", "subject")


def test_fewer_than_two_conditions() -> None:
    df = _long(BUSH[:, :1], ["FC"])
    with _raises("has 1 condition .*'FC'.* need at least 2"):
        ss.analyze(df, "time", "mode", "subject")


def test_too_few_complete_subjects_names_them() -> None:
    df = _long(BUSH[:4], ANIMALS)
    df = df[~((df["subject"].isin(["P1", "P2"])) & (df["mode"] == "grub"))]
    expected = r"only 2 subject\(s\) have a value for every condition.*P1 \(missing grub\); P2 \(missing grub\)"
    with _raises(expected) as e:
        ss.analyze(df, "time", "mode", "subject")
    _check_one_line(e)


def test_empty_labels_and_bad_arguments() -> None:
    df = _long(BUSH, ANIMALS)
    df.loc[4, "subject"] = None
    with _raises(r"column 'subject' is empty in data row\(s\) 5"):
        ss.analyze(df, "time", "mode", "subject")
    good = _long(BUSH, ANIMALS)
    with _raises("control condition 'FC' is not in column 'mode'; choose one of 'stick', 'kangaroo'"):
        ss.analyze(good, "time", "mode", "subject", control="FC")
    with _raises("alpha must be a number between 0 and 1"):
        ss.analyze(good, "time", "mode", "subject", alpha=5)
    with _raises("three different columns"):
        ss.analyze(good, "time", "time", "subject")
    with _raises("expected a pandas DataFrame in long format"):
        ss.analyze(BUSH, "time", "mode", "subject")  # type: ignore[arg-type]


def test_pure_functions_validate_input() -> None:
    with _raises("at least 2 groups"):
        ss.one_way_anova({"only": [1.0, 2.0, 3.0]})
    with _raises("NaN or inf"):
        ss.rm_anova(np.array([[1.0, np.nan], [2.0, 3.0]]))
    with _raises("one name per column"):
        ss.rm_anova(BUSH, ["a", "b"])
    with _raises("same length"):
        ss.cohens_dz([1.0, 2.0, 3.0], [1.0, 2.0])
