"""Predictions: the per-mode summary of a study's rows, and the variants' settings."""

from __future__ import annotations

import pytest

from cosurgeon.study.predict import BLOCK_METRIC, VARIANTS, _paper_values, summarise_study


def _row(p: int, mode: str, t: float, placed: bool = True, success: bool = True, hand: float = 0.1,
         clutch: float = 2.0, phase: str = "test") -> dict[str, object]:  # fmt: skip
    return {"participant": p, "mode": mode, "phase": phase, "placed": int(placed), "success": int(success),
            "completion_time": t, "human_input": hand, "hand_path": 5 * hand + 1.0,
            "clutch_time": clutch}  # fmt: skip


def test_summary_follows_the_documented_definitions() -> None:
    rows = [
        _row(0, "fc", 80.0, hand=0.2), _row(0, "fc", 300.0, placed=False, success=False, hand=0.4),
        _row(0, "sup", 40.0, hand=0.1, clutch=0.0), _row(1, "fc", 100.0, hand=0.2), _row(1, "sup", 60.0, hand=0.05),
        _row(1, "sup", 5.0, phase="training"),
    ]  # fmt: skip
    s = summarise_study(rows)
    assert s["fc"]["completion_time_s"] == pytest.approx((80.0 + 100.0) / 2)  # the censored trial has no time
    assert s["fc"]["success"] == pytest.approx((1 / 2 + 1) / 2)  # the mean over participants of their rates
    # human input (not the hand path): participant 0 FC mean 0.3, 1: 0.2; SUP 0.1 and 0.05 -> 0.075 / 0.25
    assert s["sup"]["human_input_ratio"] == pytest.approx(0.075 / 0.25)
    assert s["fc"]["human_input_ratio"] == pytest.approx(1.0)
    assert s["sup"]["clutch_time_s"] == pytest.approx(1.0)
    assert s["sup"]["completion_time_s"] == pytest.approx(50.0)  # the training trial is left out


def test_variants_are_named_once_and_include_the_prediction() -> None:
    names = [v.name for v in VARIANTS]
    assert len(set(names)) == len(names) and names[0] == "calibrated"
    assert VARIANTS[0].posterior_draw is None and VARIANTS[0].d_scale == 1 and VARIANTS[0].speed_scale == 1


def test_paper_values_are_for_display() -> None:
    dvrk = _paper_values("dvrk")
    assert dvrk["sup"]["completion_time_s"] == 62.9 and dvrk["fc"]["human_input_ratio"] == 1.0
    assert _paper_values("simulation")["fc"]["success"] == pytest.approx(0.597)


def test_block_time_counts_every_attempt_and_success_is_the_papers_rate() -> None:
    """A block repeated until three successes: the block time sums all its attempts, failed and censored ones
    included, and the success is 3 / (failures + 3) per participant, averaged over participants."""
    rows = [
        _row(0, "fc", 50.0), _row(0, "fc", 70.0, success=False), _row(0, "fc", 600.0, placed=False, success=False),
        _row(0, "fc", 40.0), _row(0, "fc", 60.0),
        _row(1, "fc", 30.0), _row(1, "fc", 30.0), _row(1, "fc", 30.0),
    ]  # fmt: skip
    s = summarise_study(rows, blocks=True)["fc"]
    assert s[BLOCK_METRIC] == pytest.approx((820.0 + 90.0) / 2)
    assert s["success"] == pytest.approx((3 / 5 + 1.0) / 2)
    assert BLOCK_METRIC not in summarise_study(rows)["fc"]


def test_a_subset_of_participants_is_the_first_ones() -> None:
    rows = [_row(0, "fc", 10.0), _row(1, "fc", 20.0), _row(2, "fc", 90.0)]
    assert summarise_study(rows, participants=2)["fc"]["completion_time_s"] == pytest.approx(15.0)
    assert summarise_study(rows)["fc"]["completion_time_s"] == pytest.approx(40.0)


def test_the_papers_simulation_times_sit_beside_the_metric_of_the_calibrations_reading() -> None:
    transfer = _paper_values("simulation", "transfer")["fc"]
    block = _paper_values("simulation", "block-total")["fc"]
    assert transfer["completion_time_s"] == 305.9 and BLOCK_METRIC not in transfer
    assert block[BLOCK_METRIC] == 305.9 and "completion_time_s" not in block


def test_the_agent_speed_variants_scale_the_agent_only() -> None:
    """agent-slow / agent-fast scale the agent's translation commands, fitted into the action bounds along their
    direction (so the robot's cap holds); yaw and jaw, the config and the operator are untouched."""
    import functools
    import pickle

    import numpy as np

    from cosurgeon.control.controller import SharedControlConfig
    from cosurgeon.study.predict import SpeedScaledAgent, speed_scaled_agent

    class Fixed:
        stateless = True

        def __init__(self, a: list[float]) -> None:
            self.a = np.array(a, dtype=np.float32)

        def reset(self) -> None:
            pass

        def act(self, obs: object) -> np.ndarray:
            return self.a.copy()

    slow = SpeedScaledAgent(Fixed([0.5, -0.2, 0.0, 0.3, 1.0]), 0.7)
    assert slow.act(None) == pytest.approx([0.35, -0.14, 0.0, 0.3, 1.0])
    fast = SpeedScaledAgent(Fixed([0.9, 0.45, 0.0, -0.4, -1.0]), 1.4).act(None)
    assert fast[:3] == pytest.approx([1.0, 0.5, 0.0]) and fast[3:] == pytest.approx([-0.4, -1.0])  # same direction
    assert slow.stateless
    with pytest.raises(Exception, match="positive"):
        SpeedScaledAgent(Fixed([0.0] * 5), 0.0)
    make = functools.partial(speed_scaled_agent, "expert", 0.7)
    agent = pickle.loads(pickle.dumps(make))(SharedControlConfig())
    assert isinstance(agent, SpeedScaledAgent) and agent.scale == 0.7
    assert not isinstance(speed_scaled_agent("expert", 1.0, SharedControlConfig()), SpeedScaledAgent)


def _study_rows(n: int, fc_mean: float, sup_mean: float, sd: float, seed: int = 0) -> list[dict[str, object]]:
    import numpy as np

    rng = np.random.default_rng(seed)
    rows: list[dict[str, object]] = []
    for p in range(n):
        for mode, mean in (("fc", fc_mean), ("sup", sup_mean)):
            rows += [_row(p, mode, float(rng.normal(mean, sd)), hand=0.2 if mode == "fc" else 0.1) for _ in range(3)]
    return rows


def test_the_sampling_interval_is_a_bootstrap_at_the_studys_size_and_can_exclude() -> None:
    """20 simulated people, FC ~ 80 s (SD 10 per trial): the 95 % bootstrap interval of a 20-person study's mean
    holds the mean and excludes a value two of its own widths away; a study of 5 gets a wider interval."""
    from cosurgeon.study.predict import sampling_intervals

    rows = _study_rows(20, 80.0, 40.0, 10.0)
    mean = summarise_study(rows)["fc"]["completion_time_s"]
    assert mean is not None
    lo, hi = sampling_intervals(rows, 20, seed=3)["fc"]["completion_time_s"] or (0.0, 0.0)
    assert lo < mean < hi and hi - lo < 8.0  # SD of a participant mean ~ 5.8 s: a 20-person mean within ~ +-2.6 s
    assert not lo <= 92.1 <= hi  # a value the model does not predict is outside
    lo5, hi5 = sampling_intervals(rows, 5, seed=3)["fc"]["completion_time_s"] or (0.0, 0.0)
    assert hi5 - lo5 > 1.5 * (hi - lo)
    assert sampling_intervals(rows, 20, seed=3) == sampling_intervals(rows, 20, seed=3)  # seeded
    ratio = sampling_intervals(rows, 20, seed=3)["sup"]["human_input_ratio"]
    assert ratio == [pytest.approx(0.5), pytest.approx(0.5)]  # every participant's SUP/FC ratio is 0.5
    with pytest.raises(Exception, match="size >= 1"):
        sampling_intervals(rows, 0)


def test_intervals_per_source_do_not_contain_the_prediction_by_construction() -> None:
    """A mode no variant changes gets no structural width; the combined interval adds the sources' distances in
    quadrature on each side, so it excludes what none of them reaches."""
    from cosurgeon.study.predict import interval_sources

    iv = interval_sources(80.0, {"posterior-1": 3.0, "posterior-2": -1.0}, {"d-half": 0.0, "agent-fast": 0.0},
                          [78.0, 82.5])  # fmt: skip
    assert iv["assumptions"] == [80.0, 80.0] and iv["posterior"] == [79.0, 83.0] and iv["sampling"] == [78.0, 82.5]
    lo, hi = iv["combined"] or (0.0, 0.0)
    assert lo == pytest.approx(80.0 - (1.0**2 + 2.0**2) ** 0.5) and hi == pytest.approx(80.0 + (3.0**2 + 2.5**2) ** 0.5)
    assert not lo <= 92.1 <= hi
    none = interval_sources(None, {"p": 1.0}, {}, [0.0, 1.0])
    assert all(v is None for v in none.values())
    no_sampling = interval_sources(10.0, {}, {"x": None, "y": -2.0}, None)
    assert no_sampling["sampling"] is None and no_sampling["combined"] == [8.0, 10.0]


def test_the_prediction_table_scores_the_combined_interval() -> None:
    """Variants of 2 people that do not act on FC (their FC rows are the calibrated variant's) give FC no
    structural width, whatever the full study's value; the paper's value is judged against the combined interval."""
    from cosurgeon.study.predict import _prediction_table

    results = {"calibrated": {"fc": {"completion_time_s": 70.0}}, "d-half": {"fc": {"completion_time_s": 70.0}},
               "posterior-1": {"fc": {"completion_time_s": 72.0}}}  # fmt: skip
    full = {"fc": {"completion_time_s": 80.0}}  # more people than the variants: the prediction differs from 70
    sampling = {"fc": {"completion_time_s": [77.0, 83.0]}}
    t = _prediction_table(["fc"], False, results, full, {"fc": {"completion_time_s": 92.1}}, sampling,
                          ["posterior-1"])["fc"]["completion_time_s"]  # fmt: skip
    assert t["differences"] == {"d-half": 0.0, "posterior-1": 2.0}
    assert t["intervals"]["assumptions"] == [80.0, 80.0] and t["intervals"]["posterior"] == [80.0, 82.0]
    assert t["interval"][0] == pytest.approx(77.0) and t["interval"][1] == pytest.approx(80 + (4 + 9) ** 0.5)
    assert t["paper_inside_interval"] is False  # under the old rule (min/max with the 2-person 70 s) it spanned 70-80


def test_per_condition_success_and_obstacle_interaction_follow_the_papers_words() -> None:
    """The dVRK study's conditions (co, cw, fo, fw) get their own success and time; the obstacle interaction is the
    fraction of a mode's physical-obstacle trials with a contact (the visual obstacle cannot be touched)."""
    from cosurgeon.study.predict import condition_code

    def row(p: int, target: str, obstacle: str, ok: bool, contacts: int, t: float = 50.0) -> dict[str, object]:
        return {**_row(p, "sup", t, success=ok), "target": target, "obstacle": obstacle, "obstacle_contacts": contacts}

    rows = [row(0, "far", "physical", False, 2), row(1, "far", "physical", True, 0), row(0, "close", "visual", True, 0),
            row(1, "close", "none", True, 0, t=30.0), row(0, "far", "none", True, 0)]  # fmt: skip
    s = summarise_study(rows)["sup"]
    assert [condition_code(t, o) for t, o in (("close", "visual"), ("close", "none"), ("far", "physical"))] == [
        "co", "cw", "fo"]  # fmt: skip
    assert s["success@fo"] == 0.5 and s["success@co"] == 1.0 and s["completion_time_s@cw"] == 30.0
    assert s["obstacle_interaction"] == 0.5  # one of the two physical-obstacle trials touched it
    one = summarise_study([row(0, "far", "none", True, 0)])["sup"]
    assert "success@fw" not in one and "obstacle_interaction" not in one  # one condition, no physical obstacle


def test_intervals_stay_within_what_a_metric_can_take() -> None:
    """Paired differences of a few people can add up past a fraction's bounds; the table cuts them to [0, 1]."""
    from cosurgeon.study.predict import _prediction_table, metric_range

    results = {"calibrated": {"sup": {"success": 0.5}}, "d-half": {"sup": {"success": 1.0}},
               "agent-fast": {"sup": {"success": 0.0}}}  # fmt: skip
    t = _prediction_table(["sup"], False, results, {"sup": {"success": 0.9}}, {}, {"sup": {"success": [0.7, 1.0]}},
                          [])["sup"]["success"]  # fmt: skip
    assert t["intervals"]["assumptions"] == [0.4, 1.0] and t["interval"][1] == 1.0 and t["interval"][0] >= 0.0
    assert metric_range("success@fo") == (0.0, 1.0) and metric_range("clutch_time_s")[1] == float("inf")
