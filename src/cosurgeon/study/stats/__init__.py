"""Statistics for shared-control user studies: the paper's analysis, and the within-subject analysis beside it.

The paper (Sections II-D and IV-B) checks each control mode for normality with the Shapiro-Wilk test. If the data are
normal it runs a one-way ANOVA across the modes, with Bonferroni-corrected pairwise comparisons and Fisher's least
significant difference (LSD) test between pairs; if not, it runs a Friedman test. The one-way ANOVA treats the modes
as independent groups, although every participant used every mode. It is kept so that the paper's analysis can be
reproduced. Beside it this package reports the analysis that matches the design: a repeated-measures ANOVA with
Mauchly's sphericity test, Greenhouse-Geisser and Huynh-Feldt corrections and paired post-hoc t-tests.

Where each number comes from:

- scipy.stats: Shapiro-Wilk, Friedman, Wilcoxon signed-rank, paired t-test, F and chi-square tails, Helmert contrasts.
- statsmodels: the one-way ANOVA table (OLS and ``anova_lm``), the pooled-MSE pairwise t-tests (``t_test_pairwise``:
  Fisher's LSD and its Bonferroni correction), ``AnovaRM`` and ``multipletests``.
- this package, as documented pure functions, because neither library has them: Mauchly's test, the Greenhouse-Geisser
  and Huynh-Feldt epsilons (``sphericity``), Kendall's W, Cohen's d and d_z, the Wilcoxon effect size r and the percent
  reduction (``effects``).

:func:`analyze` works on long-format data (one row per measurement) and makes these choices, each recorded in the
result's ``notes``:

- several rows for one subject and condition (repeated trials) are averaged into one value for that cell;
- rows with an empty dependent variable are dropped;
- subjects without a value for every condition are dropped (listwise deletion, as R's ``friedman.test`` and SPSS's
  repeated-measures GLM do), and every test, the paper's one-way ANOVA included, runs on the same complete subjects.

The result of :func:`analyze` is plain JSON (floats, strings, lists, dicts; NaN becomes ``None``); its layout is
versioned by ``schema`` and ``schema_version``.
"""

from __future__ import annotations

from cosurgeon.study.stats.analysis import SCHEMA, SCHEMA_VERSION, analyze, analyze_csv
from cosurgeon.study.stats.effects import (
    bootstrap_mean_ci,
    cohens_d,
    cohens_dz,
    describe,
    kendalls_w,
    percent_reduction,
    wilcoxon_r,
)
from cosurgeon.study.stats.results import (
    Descriptives,
    FriedmanResult,
    MeanCI,
    OneWayAnovaResult,
    Pairwise,
    RMAnovaResult,
    ShapiroWilkResult,
    SphericityResult,
)
from cosurgeon.study.stats.samples import MIN_SUBJECTS
from cosurgeon.study.stats.sphericity import greenhouse_geisser_epsilon, huynh_feldt_epsilon, mauchly_test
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
from cosurgeon.study.stats.wide import read_study_csv, to_wide

__all__ = [
    "MIN_SUBJECTS",
    "SCHEMA",
    "SCHEMA_VERSION",
    "Descriptives",
    "FriedmanResult",
    "MeanCI",
    "OneWayAnovaResult",
    "Pairwise",
    "RMAnovaResult",
    "ShapiroWilkResult",
    "SphericityResult",
    "analyze",
    "analyze_csv",
    "bootstrap_mean_ci",
    "cohens_d",
    "cohens_dz",
    "describe",
    "friedman",
    "greenhouse_geisser_epsilon",
    "huynh_feldt_epsilon",
    "kendalls_w",
    "mauchly_test",
    "one_way_anova",
    "percent_reduction",
    "posthoc_bonferroni",
    "posthoc_lsd",
    "posthoc_paired_t",
    "posthoc_wilcoxon",
    "read_study_csv",
    "rm_anova",
    "shapiro_wilk",
    "to_wide",
    "wilcoxon_r",
]
