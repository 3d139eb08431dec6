"""The FC-only calibration: its parameters, its data (FC and nothing else), the inference, and its file format."""

from __future__ import annotations

import inspect
import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from cosurgeon.backend.local import LocalBackend
from cosurgeon.cli.main import main
from cosurgeon.operators.simulated import SurgeonParams
from cosurgeon.reproduce import PAPER
from cosurgeon.study import calibration as cal
from cosurgeon.study.calibration import (
    FC_TARGETS,
    KNOBS,
    Calibration,
    CalibrationConfig,
    CalibrationError,
    factory_for,
    fc_summary,
    load_calibration,
)
from cosurgeon.study.calibration import simulation as cal_simulation
from cosurgeon.study.calibration.result import _SHIPPED
from cosurgeon.study.calibration.targets import _target

THETA = {"pause_scale": 2.0, "movement_scale": 1.5, "perception_scale": 0.5, "clutch_scale": 3.0}


def test_factory_scales_each_participants_own_parameters() -> None:
    person = SurgeonParams(planning_time=0.7, fitts_b=0.2, max_hand_speed=0.25, perception_sd=0.002, clutch_dwell=0.1)
    p = factory_for(THETA).params(person)
    assert p.planning_time == pytest.approx(1.4) and p.hesitation == pytest.approx(person.hesitation * 2.0)
    assert p.fitts_b == pytest.approx(0.3) and p.max_hand_speed == pytest.approx(0.25 / 1.5)  # slower moves
    assert p.perception_sd == pytest.approx(0.001) and p.clutch_dwell == pytest.approx(0.3)
    assert p.reaction_time == person.reaction_time  # untouched by any knob


@pytest.mark.parametrize(
    ("theta", "msg"),
    [
        ({**THETA, "pause_scale": float("nan")}, "positive finite"),
        ({**THETA, "movement_scale": -1.0}, "positive finite"),
        ({k: v for k, v in THETA.items() if k != "clutch_scale"}, "missing"),
        ({**THETA, "speed": 2.0}, "unknown"),
    ],
)
def test_bad_parameters_are_refused(theta: dict[str, float], msg: str) -> None:
    with pytest.raises(Exception, match=msg):
        factory_for(theta)


def test_the_targets_hold_fc_numbers_only() -> None:
    """The calibration's data are the paper's FC values and no other mode's (the prediction must stay a
    prediction)."""
    fc = PAPER["dvrk_study"]["completion_time_s"]["fc"]
    assert FC_TARGETS["dvrk"].values[:2] == tuple(fc)
    sim_fc = PAPER["simulation_study"]
    assert FC_TARGETS["simulation"].values[:2] == tuple(sim_fc["completion_time_s"]["fc"])
    assert FC_TARGETS["simulation"].values[2:] == pytest.approx([v / 100 for v in sim_fc["success_rate_percent"]["fc"]])
    others = [
        v
        for study in ("dvrk_study", "simulation_study")
        for key in ("completion_time_s", "success_rate_percent", "human_input")
        for mode, pair in PAPER[study].get(key, {}).items()
        if mode != "fc"
        for v in pair
    ]
    for target in FC_TARGETS.values():
        assert all(s.startswith("fc_") for s in target.stats)
        for v in target.values:
            assert all(not math.isclose(v, o) and not math.isclose(v, o / 100) for o in others), v
    # The module reads no table of results: it does not even import the paper's.
    assert "PAPER" not in inspect.getsource(cal) and "reproduce" not in inspect.getsource(cal)


def test_simulating_runs_fc_trials_only(monkeypatch: pytest.MonkeyPatch) -> None:
    import cosurgeon.trial.loop as shared

    seen: list[tuple[str, Any]] = []
    real = shared.run_trial

    def spy(operator: Any, agent: Any, mode: str, *args: Any, **kw: Any) -> Any:
        seen.append((mode, agent))
        return real(operator, agent, mode, *args, **kw)

    monkeypatch.setattr(shared, "run_trial", spy)
    trials = cal.simulate_fc("dvrk", THETA, seed=3, people=1, time_limit=60.0)
    assert len(trials) == 4 and {(t["target"], t["obstacle"]) for t in trials} == {
        ("close", "none"), ("far", "none"), ("close", "visual"), ("far", "physical")
    }  # fmt: skip
    assert seen and all(mode == "fc" and agent is None for mode, agent in seen)


def test_fc_summary_follows_the_stated_definitions() -> None:
    rows = [
        {"participant": 0, "placed": True, "success": True, "completion_time": 80.0},
        {"participant": 0, "placed": True, "success": False, "completion_time": 100.0},
        {"participant": 1, "placed": False, "success": False, "completion_time": 300.0},  # censored: no time
        {"participant": 1, "placed": True, "success": True, "completion_time": 60.0},
    ]
    d = fc_summary("dvrk", rows)
    assert d == {"fc_time_mean_s": 75.0, "fc_time_sd_s": pytest.approx(np.std([90.0, 60.0], ddof=1)), "fc_success": 0.5}
    s = fc_summary("simulation", rows)
    assert s["fc_success_mean"] == 0.5 and s["fc_success_sd"] == 0.0
    assert math.isnan(fc_summary("dvrk", rows[2:3])["fc_time_mean_s"])


def _fake_simulator(protocol: str, theta: dict[str, float], seed: int, people: int = 4, attempts: int = 3,
                    time_limit: float | None = None, until_successes: int = 0) -> list[dict[str, Any]]:  # fmt: skip
    """A cheap stand-in with a known answer: time grows with pauses and movement, success falls with noise."""
    rng = np.random.default_rng(seed)
    base = 30.0 * theta["pause_scale"] ** 0.5 * theta["movement_scale"]
    out = []
    for p in range(people):
        for _ in range(4):
            t = base * float(np.exp(rng.normal(0, 0.2)))
            ok = bool(rng.random() < 1.0 / (1.0 + theta["perception_scale"] ** 2))
            out.append({"participant": p, "placed": True, "success": ok, "completion_time": t})
    return out


def test_the_inference_recovers_a_known_answer(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    """NPE on a simulator with a known answer: the posterior puts the truth inside its 90 % interval and narrows
    the identifiable direction well below the prior's width. Runs in this process (one worker) with the fake."""
    monkeypatch.setattr(cal_simulation, "simulate_fc", _fake_simulator)
    truth = {"pause_scale": 4.0, "movement_scale": 1.2, "perception_scale": 1.0, "clutch_scale": 1.0}
    sims = _fake_simulator("dvrk", truth, seed=123, people=20)
    x_true = fc_summary("dvrk", sims)
    monkeypatch.setitem(
        cal.FC_TARGETS, "dvrk", cal.FCTarget("dvrk", tuple(x_true), tuple(x_true.values()), "synthetic", "synthetic")
    )
    cfg = CalibrationConfig("dvrk", simulations=200, people=4, check_draws=2, check_people=2, posterior_samples=500)
    cache = tmp_path / "sims.jsonl"
    result = cal.calibrate(cfg, LocalBackend(workers=1), cache)
    lo, hi = result.interval(0.9)["perception_scale"]
    assert lo <= truth["perception_scale"] <= hi
    # Time constrains movement_scale * sqrt(pause_scale): its posterior is far narrower than the prior's.
    comb = np.log(result.samples["movement_scale"]) + 0.5 * np.log(result.samples["pause_scale"])
    assert abs(float(np.median(comb)) - math.log(1.2 * 2.0)) < 0.25
    assert float(np.std(comb)) < 0.5 * (math.log(4.0 / 0.5) + 0.5 * math.log(20.0 / 0.5)) / math.sqrt(12)
    assert len(cache.read_text().splitlines()) == 200
    assert len(result.check) == 2 and result.simulations["used"] == 200
    # A new calibration records what made it: the commit and the model's fingerprint (issue 20).
    from cosurgeon.study.fingerprint import model_fingerprint

    assert result.provenance["commit"] and result.provenance["commit"] != ""
    assert result.provenance["model_fingerprint"]["components"] == model_fingerprint("dvrk")["components"]


def test_a_rerun_resumes_from_the_cache(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    calls: list[int] = []

    def counting(*args: Any, **kw: Any) -> list[dict[str, Any]]:
        calls.append(1)
        return _fake_simulator(*args, **kw)

    monkeypatch.setattr(cal_simulation, "simulate_fc", counting)
    cfg = CalibrationConfig("dvrk", simulations=12, people=2, check_draws=1, check_people=1, posterior_samples=50)
    cache = tmp_path / "sims.jsonl"
    cal.calibrate(cfg, LocalBackend(workers=1), cache)
    assert len(calls) == 12 + 1
    with cache.open("a") as f:
        f.write('{"protocol": "dvrk", "index": 3, "the')  # a line cut by a crash is ignored
    calls.clear()
    cal.calibrate(cfg, LocalBackend(workers=1), cache)
    assert len(calls) == 1  # only the posterior check ran again


def _valid() -> dict[str, Any]:
    c = Calibration("dvrk", {"stats": ["fc_time_mean_s"], "values": [92.1]}, {k.name: [1.0, 2.0] for k in KNOBS},
                    {"protocol": "dvrk"})  # fmt: skip
    return c.to_json()


@pytest.mark.parametrize(
    ("edit", "msg"),
    [
        (lambda d: d.update(schema_version=99), "schema version 99"),
        (lambda d: d.update(schema="other"), "not a cosurgeon calibration"),
        (lambda d: d["samples"].update(pause_scale=[1.0, float("nan")]), "non-finite"),
        (lambda d: d["samples"].pop("clutch_scale"), "must hold samples"),
        (lambda d: d.pop("config"), "lacks field"),
    ],
)
def test_bad_calibration_files_give_one_line(tmp_path: Path, edit: Any, msg: str) -> None:
    data = _valid()
    edit(data)
    path = tmp_path / "c.json"
    path.write_text(json.dumps(data))
    with pytest.raises(CalibrationError, match=msg) as e:
        Calibration.load(path)
    assert "\n" not in str(e.value)


def test_missing_and_corrupt_files(tmp_path: Path) -> None:
    with pytest.raises(CalibrationError, match="does not exist"):
        load_calibration(tmp_path / "nope.json")
    bad = tmp_path / "bad.json"
    bad.write_text('{"schema": ')
    with pytest.raises(CalibrationError, match="not valid JSON"):
        load_calibration(bad)
    c = Calibration.from_json(_valid())
    assert c.median()["pause_scale"] == 1.5 and len(c.draws(5)) == 5
    assert Calibration.load(c.save(tmp_path / "ok.json")) == c


@pytest.mark.parametrize("protocol", ["dvrk", "simulation"])
def test_the_shipped_calibrations_load(protocol: str) -> None:
    c = load_calibration(protocol)
    assert c.protocol == protocol and c.command.startswith("cosurgeon calibrate")
    assert c.simulations["used"] >= 8 and c.check
    for k in KNOBS:
        assert all(k.low * 0.999 <= v <= k.high * 1.001 for v in c.samples[k.name])
    # Each file holds the command that made it, and that command wrote a file of this name (in the package, or
    # elsewhere and copied in with its simulations, as r5's simulation-block-total.json was: registered/REVISIONS.md).
    words = c.command.split()
    assert Path(words[words.index("--out") + 1]).name == cal.DEFAULT_CALIBRATIONS[protocol]
    if protocol == "simulation":
        assert c.config["reading"] == "block-total" and c.config["rounds"] == 2


def test_every_shipped_calibration_loads_and_names_its_own_file() -> None:
    files = sorted(_SHIPPED.glob("*.json"))
    assert {f.name for f in files} >= set(cal.DEFAULT_CALIBRATIONS.values()) | {"simulation.json"}
    for f in files:
        c = load_calibration(f)
        words = c.command.split()
        assert Path(words[words.index("--out") + 1]).name == f.name
        sims = Path(words[words.index("--cache") + 1]).name if "--cache" in words else f"{f.name}.sims.jsonl"
        assert (f.parent / sims).is_file()  # its simulations ship with it


@pytest.mark.parametrize(
    ("argv", "msg"),
    [
        (["calibrate", "--protocol", "bogus"], "bogus"),
        (["calibrate", "--protocol", "dvrk", "--simulations", "3"], "simulations"),
        (["study", "power", "--participants", "0,8"], "at least 3"),
        (["study", "power", "--participants", "a,b"], "whole numbers"),
        (["study", "power", "--db", "/nonexistent/x.db"], "does not exist"),
    ],
)
def test_cli_bad_input_is_one_line(argv: list[str], msg: str, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and msg in err, err


def test_the_block_reading_divides_the_simulation_studys_times_by_three() -> None:
    t = _target("simulation", "block")
    assert t.values[:2] == pytest.approx((305.9 / 3, 92.7 / 3)) and t.values[2:] == FC_TARGETS["simulation"].values[2:]
    with pytest.raises(Exception, match="simulation protocol only"):
        CalibrationConfig("dvrk", reading="block")
    with pytest.raises(Exception, match="unknown reading"):
        CalibrationConfig("simulation", reading="sum")


def test_the_block_total_reading_keeps_the_papers_values_and_is_the_simulation_protocols_only() -> None:
    t = _target("simulation", "block-total")
    assert t.values == FC_TARGETS["simulation"].values and "failed attempts included" in t.reading
    with pytest.raises(Exception, match="simulation protocol only"):
        CalibrationConfig("dvrk", reading="block-total")


def test_block_total_simulations_run_whole_blocks_until_three_successes() -> None:
    """The protocol's FC block: attempts until three succeed, at most ``attempts``, stopped by the time budget."""
    trials = cal.simulate_fc("simulation", THETA, seed=5, people=2, attempts=8, time_limit=120.0, until_successes=3)
    for p in (0, 1):
        mine = [t for t in trials if t["participant"] == p]
        assert [t["attempt"] for t in mine] == list(range(len(mine)))
        ok = sum(t["success"] for t in mine)
        assert ok == 3 or len(mine) == 8  # a block ends at its third success or at its cap
        assert ok < 3 or mine[-1]["success"]  # ... and not later
    one = cal.simulate_fc("simulation", THETA, seed=5, people=1, attempts=8, time_limit=120.0, until_successes=3,
                          block_time_budget=1.0)  # fmt: skip
    assert len(one) == 1  # the first attempt used the whole budget
    with pytest.raises(Exception, match="until_successes"):
        cal.simulate_fc("dvrk", THETA, seed=5, people=1, until_successes=3)


def test_fc_summary_block_total_sums_every_attempt_of_the_block() -> None:
    rows = [
        {"participant": 0, "placed": True, "success": False, "completion_time": 100.0},  # a failed attempt counts
        {"participant": 0, "placed": True, "success": True, "completion_time": 80.0},
        {"participant": 1, "placed": False, "success": False, "completion_time": 600.0},  # censored: its end time
        {"participant": 1, "placed": True, "success": True, "completion_time": 60.0},
    ]
    d = fc_summary("simulation", rows, "block-total")
    assert d["fc_time_mean_s"] == 420.0 and d["fc_time_sd_s"] == pytest.approx(np.std([180.0, 660.0], ddof=1))
    assert d["fc_success_mean"] == 0.5
    assert fc_summary("simulation", rows)["fc_time_mean_s"] == 75.0  # the transfer reading: placed trials' mean


def test_block_total_calibrations_do_not_reuse_per_attempt_simulations(monkeypatch: pytest.MonkeyPatch,
                                                                       tmp_path: Path) -> None:  # fmt: skip
    """The readings ``transfer`` and ``block`` share their simulations; ``block-total`` simulates blocks, so a cache
    of per-attempt simulations must not stand in for them."""
    designs: list[int] = []

    def recording(*args: Any, **kw: Any) -> list[dict[str, Any]]:
        designs.append(int(kw.get("until_successes", 0)))
        return _fake_simulator(*args, **kw)

    monkeypatch.setattr(cal_simulation, "simulate_fc", recording)
    cache = tmp_path / "sims.jsonl"
    base = {"simulations": 8, "people": 2, "check_draws": 1, "check_people": 1, "posterior_samples": 50}
    cal.calibrate(CalibrationConfig("simulation", **base), LocalBackend(workers=1), cache)
    cal.calibrate(CalibrationConfig("simulation", reading="block", **base), LocalBackend(workers=1), cache)
    assert designs.count(0) == 8 + 2  # the block reading reused the 8 simulations (each run adds its check)
    designs.clear()
    cal.calibrate(CalibrationConfig("simulation", reading="block-total", **base), LocalBackend(workers=1), cache)
    assert designs == [3] * (8 + 1)  # all 8 simulated again, as blocks, and the check too
    designs.clear()
    cal.calibrate(CalibrationConfig("simulation", reading="block-total", **base), LocalBackend(workers=1), cache)
    assert designs == [3]  # resumed: only its check ran again


def test_sequential_rounds_simulate_near_the_data_and_resume(monkeypatch: pytest.MonkeyPatch,
                                                            tmp_path: Path) -> None:  # fmt: skip
    """Sequential NPE: round 2 draws its parameters from round 1's posterior, so they sit nearer the truth than the
    prior's; the posterior keeps the truth inside its 90 % interval; a rerun resumes both rounds from the cache."""
    drawn: list[float] = []

    def recording(protocol: str, theta: dict[str, float], seed: int, **kw: Any) -> list[dict[str, Any]]:
        drawn.append(theta["perception_scale"])
        return _fake_simulator(protocol, theta, seed, **kw)

    monkeypatch.setattr(cal_simulation, "simulate_fc", recording)
    truth = {"pause_scale": 4.0, "movement_scale": 1.2, "perception_scale": 1.0, "clutch_scale": 1.0}
    x_true = fc_summary("dvrk", _fake_simulator("dvrk", truth, seed=123, people=20))
    monkeypatch.setitem(
        cal.FC_TARGETS, "dvrk", cal.FCTarget("dvrk", tuple(x_true), tuple(x_true.values()), "synthetic", "synthetic")
    )
    cfg = CalibrationConfig("dvrk", simulations=100, rounds=2, people=4, check_draws=1, check_people=2,
                            posterior_samples=300)  # fmt: skip
    cache = tmp_path / "sims.jsonl"
    result = cal.calibrate(cfg, LocalBackend(workers=1), cache)
    first, second = np.log(drawn[:100]), np.log(drawn[100:200])
    assert len(drawn) == 201 and float(np.std(second)) < 0.7 * float(np.std(first))  # round 2 is focused
    lo, hi = result.interval(0.9)["perception_scale"]
    assert lo <= truth["perception_scale"] <= hi and result.simulations["run"] == 200
    drawn.clear()
    cal.calibrate(cfg, LocalBackend(workers=1), cache)
    assert len(drawn) == 1  # resumed: only the check ran again
