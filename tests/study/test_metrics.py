"""Trial metrics as the paper defines them (study.metrics), against hand-computed examples."""

from __future__ import annotations

import dataclasses
import json
import math
from typing import Any

import numpy as np
import pandas as pd
import pytest
from hypothesis import given
from hypothesis import strategies as st

from cosurgeon.errors import ConfigError
from cosurgeon.study.metrics import (
    FAILURE_KINDS,
    completion_summary,
    completion_time,
    failure_kinds,
    hand_path,
    human_contribution,
    kaplan_meier,
    obstacle_interactions,
    paper_success_rate,
    placed,
    ratios_to_control,
    success,
    success_rate,
    trial_metrics,
)
from cosurgeon.study.stats import bootstrap_mean_ci
from cosurgeon.study.storage import TRIAL_COLUMNS
from cosurgeon.trial.log import TrialLog, TrialResult


def make_result(completion_time: float = 12.5, dt: float = 0.5, **kw: Any) -> TrialResult:
    """A TrialResult whose log runs ``completion_time`` [s] in ticks of ``dt`` [s]; fields the loop may add later are
    filled with None."""
    log = TrialLog()
    log.time = [i * dt for i in range(round(completion_time / dt))] if dt > 0 else []
    log.k_alpha = [0.0, 0.5, 1.0, 1.0]
    log.hand_path = [0.01, 0.02, 0.0, 0.03]
    log.human_contribution = [0.0, 0.015, 0.02, 0.02]
    base: dict[str, Any] = dict(
        mode="sup",
        target="far",
        obstacle="physical",
        seed=0,
        status="success",
        dt=dt,
        events=[],
        path_generations=1,
        log=log,
    )
    base.update(kw)
    names = {f.name for f in dataclasses.fields(TrialResult)}
    base.update({n: None for n in names - base.keys()})
    return TrialResult(**{k: v for k, v in base.items() if k in names})


def test_failure_kinds_are_the_simulators() -> None:
    from cosurgeon.sim.events import EVENT_KINDS
    from cosurgeon.sim.events import FAILURE_KINDS as SIM_FAILURE_KINDS

    assert FAILURE_KINDS is SIM_FAILURE_KINDS
    assert set(FAILURE_KINDS) <= set(EVENT_KINDS)


def test_placed_with_a_drop_is_not_a_success() -> None:
    dropped = make_result(events=[{"kind": "drop", "time": 3.0}])
    assert placed(dropped) and not success(dropped)
    assert failure_kinds(dropped) == ("drop",)
    clean = make_result(events=[{"kind": "obstacle_contact", "time": 2.0}, {"kind": "grasp", "time": 4.0}])
    assert placed(clean) and success(clean)  # touching the obstacle is an interaction, not a failure
    timeout = make_result(status="timeout", completion_time=300.0)
    assert not placed(timeout) and not success(timeout)
    assert completion_time(timeout) is None and completion_time(clean) == 12.5
    # A failure reported only as an event counts too.
    assert not success(make_result(events=[{"kind": "collision", "time": 1.0}]))


def test_human_input_measures_are_the_log_sums() -> None:
    r = make_result()
    assert hand_path(r) == pytest.approx(0.06) and human_contribution(r) == pytest.approx(0.055)


def test_trial_metrics_row_fills_the_schema() -> None:
    r = make_result(
        events=[{"kind": "workspace", "time": 0.5}, {"kind": "drop", "time": 0.7}, {"kind": "drop", "time": 0.9}]
        + [{"kind": "obstacle_contact", "time": 1.0}, {"kind": "authority", "time": 2.0}],
    )
    m = trial_metrics(r)
    assert m.placed and not m.success and m.failures == ("drop", "workspace") and m.obstacle_contacts == 1
    assert m.authority_switches == 1 and m.k_alpha_mean == pytest.approx(0.625)
    assert sum(m.k_alpha_time.values()) == pytest.approx(4 * r.dt)
    row = m.row()
    slot = {"participant", "trial_index", "block", "phase", "mode", "target", "obstacle", "seed", "log_path"}
    slot |= {"agent_alone_placed", "agent_alone_success"}  # stored by the runner beside the metrics
    assert set(row) | slot | {"created_utc"} == set(TRIAL_COLUMNS)
    assert row["placed"] == 1 and row["success"] == 0 and json.loads(row["failures"]) == ["drop", "workspace"]
    out = m.as_json()
    assert out["completion_time_s"] == 12.5 and out["hand_path_m"] == pytest.approx(0.06) and not out["censored"]
    json.dumps(out)  # JSON-ready
    t = trial_metrics(make_result(status="timeout", completion_time=300.0)).as_json()
    assert t["completion_time_s"] is None and t["trial_time_s"] == 300.0 and t["censored"]
    with pytest.raises(ConfigError, match="control tick"):
        trial_metrics(make_result(dt=0.0))


# ---------------------------------------------------------------------------------------------- success rates
def test_success_rate_is_the_papers_three_over_failures_plus_three() -> None:
    block = [False, True, False, True, True]  # two failed attempts, then the third success ends the block
    assert success_rate(block) == paper_success_rate(2) == pytest.approx(0.6)
    assert paper_success_rate(0) == 1.0
    for bad in ([], [2], ["yes"]):
        with pytest.raises(ConfigError):
            success_rate(bad)
    with pytest.raises(ConfigError, match="failures >= 0"):
        paper_success_rate(-1)
    with pytest.raises(ConfigError, match="whole number"):
        paper_success_rate(1.5)  # type: ignore[arg-type]


@given(st.integers(0, 30), st.randoms(use_true_random=False))
def test_success_rate_property(failures: int, rnd: Any) -> None:
    attempts = [False] * failures + [True] * 2
    rnd.shuffle(attempts)
    attempts.append(True)  # the block ends on its third success
    assert success_rate(attempts) == pytest.approx(paper_success_rate(failures))


# ------------------------------------------------------------------------------------------------ Kaplan-Meier
def test_kaplan_meier_median_with_censored_trials_by_hand() -> None:
    # Times 10, 20, 30+, 40, 50, 60+ (+: censored). By hand: S(10) = 5/6, S(20) = 4/6, 30 is censored (no step),
    # S(40) = 4/6 * 2/3 = 0.444 <= 0.5, so the median is 40 s. The mean of all six times, 35 s, would be wrong.
    km = kaplan_meier([10, 20, 30, 40, 50, 60], [1, 1, 0, 1, 1, 0])
    assert km.median == 40.0 and (km.n, km.completed, km.censored) == (6, 4, 2)
    expected = {0.0: 1.0, 10.0: 5 / 6, 20.0: 4 / 6, 30.0: 4 / 6, 40.0: 4 / 9, 50.0: 2 / 9, 60.0: 2 / 9}
    assert dict(zip(km.times, km.survival, strict=True)) == pytest.approx(expected)
    # The 95 % CI of the median: the log(-log) interval of S at 10 s is S^exp(+-1.96 sqrt(V)), with Greenwood's
    # V = (1 / (6 * 5)) / log(5/6)^2 = 1.0027, so its lower end is (5/6)^7.117 = 0.273 <= 0.5: the CI starts at 10 s.
    # The upper curve's lowest value is 0.615 > 0.5 (at 50 s): the CI's upper end is not reached.
    assert km.ci_low == 10.0 and km.ci_high is None


def test_kaplan_meier_agrees_with_scipy_and_says_not_reached() -> None:
    from scipy.stats import CensoredData, ecdf

    t = np.array([12.0, 300.0, 45.0, 300.0, 80.0, 33.0, 300.0, 61.0])
    done = t < 300.0
    km = kaplan_meier(t.tolist(), done.tolist())
    ref = ecdf(CensoredData(uncensored=t[done], right=t[~done])).sf
    for time, s in zip(km.times[1:], km.survival[1:], strict=True):
        assert s == pytest.approx(float(ref.evaluate(time)))
    assert km.median == 80.0
    most_timed_out = kaplan_meier([300, 300, 300, 20], [0, 0, 0, 1])
    assert most_timed_out.median is None and most_timed_out.ci_high is None  # not reached, never "300 s"


def test_kaplan_meier_refuses_bad_input() -> None:
    with pytest.raises(ConfigError, match="same length"):
        kaplan_meier([1.0, 2.0], [True])
    with pytest.raises(ConfigError, match="at least one"):
        kaplan_meier([], [])
    with pytest.raises(ConfigError, match="finite"):
        kaplan_meier([math.nan], [True])


def test_completion_summary_counts_timeouts_and_never_averages_the_cap() -> None:
    frame = pd.DataFrame(
        {
            "mode": ["sup"] * 4 + ["fc"] * 3,
            "status": ["success", "timeout", "success", "timeout", "success", "success", "success"],
            "placed": [1, 0, 1, 0, 1, 1, 1],
            "completion_time": [10.0, 120.0, 20.0, 120.0, 30.0, 40.0, 50.0],
        }
    )
    s = completion_summary(frame)
    assert list(s) == ["sup", "fc"]
    assert s["sup"]["timeouts"] == 2 and s["sup"]["placed"] == 2 and s["sup"]["completed_mean"] == 15.0
    assert s["sup"]["km_median"] == 20.0  # S(10) = 3/4, S(20) = 2/4 <= 0.5
    assert s["fc"]["timeouts"] == 0 and s["fc"]["km_median"] == 40.0 and s["fc"]["completed_sd"] == 10.0


# ------------------------------------------------------------------------------------------------ ratios to FC
def test_ratios_to_fc_per_participant() -> None:
    values = {
        1: {"sup": 0.05, "seg-a": 0.08, "fc": 0.10},
        2: {"sup": 0.03, "seg-a": 0.09, "fc": 0.12},
        3: {"sup": 0.02, "fc": 0.0},  # no positive FC value: left out
    }
    r = ratios_to_control(values)
    assert set(r) == {"sup", "seg-a"}
    assert r["sup"]["per_participant"] == pytest.approx({"1": 0.5, "2": 0.25})
    assert (
        r["sup"]["n"] == 2 and r["sup"]["mean"] == pytest.approx(0.375) and r["sup"]["median"] == pytest.approx(0.375)
    )
    assert r["sup"]["ratio_of_means"] == pytest.approx(0.04 / 0.11)
    assert r["seg-a"]["per_participant"] == pytest.approx({"1": 0.8, "2": 0.75})
    # The paper's own means give SUP / FC = 0.45 and SEG-A / FC = 0.80.
    paper = ratios_to_control({0: {"sup": 0.047, "seg-a": 0.084, "fc": 0.105}})
    assert paper["sup"]["ratio_of_means"] == pytest.approx(0.448, abs=1e-3)
    assert paper["seg-a"]["ratio_of_means"] == pytest.approx(0.800, abs=1e-3)


def test_obstacle_interactions_count_physical_trials_only() -> None:
    frame = pd.DataFrame(
        {
            "mode": ["sup", "sup", "sup", "fc", "fc", "fc"],
            "obstacle": ["physical", "physical", "visual", "physical", "physical", "none"],
            "obstacle_contacts": [0, 1, 0, 2, 1, 0],
        }
    )
    o = obstacle_interactions(frame)
    assert o["sup"] == {
        "trials": 2,
        "trials_with_contact": 1,
        "likelihood": 0.5,
        "contacts": 1,
        "contacts_per_trial": 0.5,
    }
    assert o["fc"]["likelihood"] == 1.0 and o["fc"]["contacts"] == 3


# ------------------------------------------------------------------------------------------- bootstrap interval
def test_bootstrap_ci_stays_within_the_data() -> None:
    rate = bootstrap_mean_ci([0, 1, 1, 1, 0, 1, 1, 1])
    assert 0.0 <= rate.low <= rate.mean == 0.75 <= rate.high <= 1.0 and rate.n == 8
    times = bootstrap_mean_ci([5.0, 6.0, 300.0, 7.0, 8.0])
    assert 5.0 <= times.low < times.mean < times.high <= 300.0
    assert bootstrap_mean_ci([2.0, 2.0, 2.0])[:3] == (2.0, 2.0, 2.0)
    one = bootstrap_mean_ci([4.0, math.nan])
    assert one.mean == 4.0 and math.isnan(one.low) and one.n == 1
    assert bootstrap_mean_ci([1.0, 2.0, 3.0, 4.0]) == bootstrap_mean_ci([1.0, 2.0, 3.0, 4.0])  # seeded
    with pytest.raises(ConfigError, match="confidence"):
        bootstrap_mean_ci([1.0, 2.0], confidence=95)


def test_agent_rescues_counts_both_directions() -> None:
    import pandas as pd

    from cosurgeon.study.metrics import agent_rescues

    frame = pd.DataFrame(
        {
            "mode": ["sup", "sup", "sup", "sup", "fc"],
            "success": [1, 1, 0, 0, 1],
            "agent_alone_success": [0, 1, 1, None, None],
        }
    )
    out = agent_rescues(frame)
    assert set(out) == {"sup"}  # FC has no agent
    assert out["sup"] == {"trials": 3, "agent_alone": 2, "shared": 2, "rescued": 1, "lost": 1}
