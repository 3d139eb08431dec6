"""``cosurgeon calibrate --check``: a calibration's stored draws re-simulated with the installed model."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import pytest

from cosurgeon.cli.main import main
from cosurgeon.study.calibration import Calibration, load_calibration
from cosurgeon.study.calibration.check import check_calibration, stored_draws
from cosurgeon.study.calibration.result import shipped_calibration_path
from cosurgeon.study.calibration.simulation import _sim_item


@pytest.fixture(scope="module")
def small_calibration(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The shipped dVRK calibration, with a cache of one draw of one person made by the installed model."""
    tmp = tmp_path_factory.mktemp("cal")
    cal = load_calibration("dvrk")
    cal = dataclasses.replace(cal, config={**cal.config, "people": 1})
    path = cal.save(tmp / "cal.json")
    rec = _sim_item("dvrk", 1, 3, (0, list(cal.median().values()), 12345))
    (tmp / "cal.json.sims.jsonl").write_text(json.dumps({"protocol": "dvrk", **rec}) + "\n")
    return path


def test_an_unchanged_model_does_not_drift(small_calibration: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["calibrate", "--check", str(small_calibration), "--draws", "3"]) == 0
    out = capsys.readouterr().out
    assert "1 of its 1 stored draws (cache, 1 people each)" in out and "current: largest drift 0.00%" in out


def test_a_changed_model_is_a_stale_calibration(small_calibration: Path, monkeypatch: pytest.MonkeyPatch,
                                                capsys: pytest.CaptureFixture[str]) -> None:  # fmt: skip
    from cosurgeon.operators.simulated import SurgeonParams

    names = [f.name for f in dataclasses.fields(SurgeonParams)]
    defaults = list(SurgeonParams.__init__.__defaults__ or ())
    defaults[names.index("clutch_dwell")] *= 4.0  # a default the population does not draw per person
    monkeypatch.setattr(SurgeonParams.__init__, "__defaults__", tuple(defaults))
    res = check_calibration(small_calibration, draws=1)
    assert res["stale"] and res["drift"]["fc_time_mean_s"] > 0.01
    assert main(["calibrate", "--check", str(small_calibration)]) == 1
    assert "STALE" in capsys.readouterr().out


def test_without_a_cache_the_posterior_check_is_re_simulated(tmp_path: Path) -> None:
    cal = load_calibration("dvrk")
    path = cal.save(tmp_path / "lone.json")
    source, draws, people = stored_draws(Calibration.load(path), path)
    assert source == "check" and people == cal.config["check_people"] and len(draws) == len(cal.check)
    assert draws[0]["theta"] == cal.check[0]["theta"]


def test_bad_check_arguments_are_one_line(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["calibrate", "--check", str(tmp_path / "none.json")]) == 2
    assert main(["calibrate"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 2 and "does not exist" in err[0] and "--protocol" in err[1]


_SHIPPED = shipped_calibration_path("dvrk").parent
#: A shipped calibration fitted to another reading of the same simulations keeps them in the first one's cache.
_CACHES = {"simulation-block.json": "simulation.json.sims.jsonl"}


@pytest.mark.e2e
@pytest.mark.parametrize("name", sorted(p.name for p in _SHIPPED.glob("*.json")))
def test_every_shipped_calibration_is_current(name: str) -> None:
    """Two stored draws of each shipped calibration (the check's default: with one, a stale
    ``simulation-block-total.json`` passed, its first draw unmoved), re-simulated with the installed model, give the
    statistics they were fitted on (within the check's 1 % tolerance): a model change that moves FC fails here until
    the calibration is made again (`cosurgeon calibrate`, docs/study.md) and the predictions are registered again."""
    path = _SHIPPED / name
    cache = _SHIPPED / _CACHES[name] if name in _CACHES else None
    res = check_calibration(path, draws=2, cache=cache)
    assert res["source"] == "cache", f"{name}: no stored simulations to re-run"
    assert not res["stale"], f"{name} is stale: drift {res['drift']} (re-calibrate it; docs/study.md)"
