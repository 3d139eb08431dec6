"""The calibration workflow end to end, as a lab would run it: calibrate (smoke budget), predict, and size a study.

Marked ``e2e`` (``make test-e2e``, .ci/run's second step): it runs real simulations, a few minutes on 2 cores.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from cosurgeon.cli.main import main
from cosurgeon.study.calibration import Calibration

pytestmark = pytest.mark.e2e


def test_calibrate_predict_and_power(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "cal.json"
    assert main(["calibrate", "--protocol", "dvrk", "--quick", "--out", str(out), "--workers", "2", "--json"]) == 0
    cal = Calibration.load(out)
    assert cal.simulations["run"] == 8 and len(cal.check) == 1
    assert (tmp_path / "cal.json.sims.jsonl").read_text().count("\n") == 8
    capsys.readouterr()

    pred = tmp_path / "pred"
    argv = ["study", "predict", "--protocol", "dvrk", "--participants", "3", "--variants", "no-pedal-in-sup",
            "--calibration", str(out), "--out", str(pred), "--json"]  # fmt: skip
    assert main(argv) == 0
    res = json.loads(capsys.readouterr().out)
    assert set(res["variants"]) == {"calibrated", "no-pedal-in-sup"}
    for mode in ("sup", "seg-a", "fc"):
        c = res["predictions"][mode]["completion_time_s"]
        assert c["paper"] is not None
        if c["prediction"] is not None:
            ivs = c["intervals"]
            assert set(ivs) == {"posterior", "assumptions", "sampling", "combined"} and c["interval"] == ivs["combined"]
            assert c["differences"].keys() == {"no-pedal-in-sup"}
    # The no-pedal variant acts on SUP only: FC's trials are the calibrated variant's, so no structural width.
    fc = res["predictions"]["fc"]["completion_time_s"]
    if fc["prediction"] is not None:
        assert fc["differences"]["no-pedal-in-sup"] == 0.0
        assert fc["intervals"]["assumptions"] == [fc["prediction"], fc["prediction"]]
        assert res["sampling_size"] == 20  # the paper's dVRK study
    db = pred / "predict-dvrk-calibrated.db"
    assert db.is_file()

    # Studies already run stand in for variants (as cosurgeon reproduce passes its own calibrated study): the
    # prediction uses all their people, the interval the first `participants`; nothing is simulated again.
    from cosurgeon.study.predict import VARIANTS, predict, summarise_study
    from cosurgeon.study.storage import StudyDB

    chosen = [v for v in VARIANTS if v.name in ("calibrated", "no-pedal-in-sup")]
    given = {"calibrated": db, "no-pedal-in-sup": pred / "predict-dvrk-no-pedal-in-sup.db"}
    again = predict(tmp_path / "again", "dvrk", 2, calibration=str(out), variants=chosen, given=given)
    assert not list((tmp_path / "again").glob("*.db")) and again["prediction_participants"] == 3
    with StudyDB.open(db, create=False) as sdb:
        rows = list(sdb.trials())
    fc = again["predictions"]["fc"]["success"]
    assert fc["prediction"] == summarise_study(rows)["fc"]["success"]
    assert fc["variants"]["calibrated"] == summarise_study(rows, participants=2)["fc"]["success"]
    with pytest.raises(Exception, match="fewer than the 5"):
        predict(tmp_path / "again", "dvrk", 5, calibration=str(out), variants=chosen, given=given)
    with pytest.raises(Exception, match="does not exist"):
        predict(tmp_path / "again", "dvrk", 2, calibration=str(out), variants=chosen,
                given={"calibrated": tmp_path / "nope.db"})  # fmt: skip

    argv = ["study", "power", "--db", str(db), "--participants", "3,6", "--repeats", "20", "--out",
            str(tmp_path / "power"), "--json"]  # fmt: skip
    assert main(argv) == 0
    power = json.loads(capsys.readouterr().out)
    assert power["participants"] == [3, 6] and set(power["power"]) == {"sup-fc", "seg-a-fc"}
    assert all(0.0 <= p <= 1.0 for v in power["power"].values() for p in v)
    assert (tmp_path / "power" / "power.png").stat().st_size > 5000
