"""Pre-registered records: scoring that can miss, refusal of another model's record, post-hoc labels, bad files."""

from __future__ import annotations

import json
import shutil
from pathlib import Path
from typing import Any

import pytest

from cosurgeon.cli.main import main
from cosurgeon.study import registration as reg
from cosurgeon.study.fingerprint import model_fingerprint
from cosurgeon.study.paper import DVRK_COMPLETION_TIME_S

SHIPPED = Path(reg.__file__).resolve().parent / "calibrations"


def _cell(pred: float | None, lo: float | None, hi: float | None) -> dict[str, Any]:
    return {"prediction": pred, "interval": [lo, hi], "variants": {"calibrated": pred}, "paper": 1.0,
            "paper_inside_interval": True}  # fmt: skip


def _result(sup: tuple[float, float, float] = (60.0, 55.0, 70.0)) -> dict[str, Any]:
    """A :func:`predict`-shaped result of the dVRK study (the numbers are made up)."""
    table = {
        "sup": {"completion_time_s": _cell(*sup), "human_input_ratio": _cell(0.4, 0.3, 0.5)},
        "seg-a": {"completion_time_s": _cell(85.0, 80.0, 90.0), "human_input_ratio": _cell(0.8, 0.7, 0.9)},
        "fc": {"completion_time_s": _cell(92.0, 88.0, 96.0), "human_input_ratio": _cell(1.0, 1.0, 1.0),
               "success": _cell(0.9, 0.85, 0.95)},
    }  # fmt: skip
    return {"protocol": "dvrk", "participants": 2, "prediction_participants": 2, "seed": 0, "agent": "tgail",
            "calibration": {"protocol": "dvrk", "median": {}, "command": "", "reading": "transfer"},
            "variants": {"calibrated": "the defaults"}, "predictions": table, "disagreements": []}  # fmt: skip


@pytest.fixture(scope="module")
def installed() -> dict[str, Any]:
    return model_fingerprint("dvrk")


@pytest.fixture
def record_file(tmp_path: Path, installed: dict[str, Any]) -> Path:
    return reg.write_record(tmp_path / "rec.json", reg.build_record(_result(), installed, "test"))


def test_a_record_holds_predictions_and_comparisons_and_nothing_of_the_paper(installed: dict[str, Any]) -> None:
    rec = reg.build_record(_result(), installed, "cosurgeon study preregister ...")
    assert rec["schema"] == reg.RECORD_SCHEMA and rec["fingerprint"]["digest"] == installed["digest"]
    text = json.dumps(rec)
    assert "paper_inside_interval" not in text and '"paper"' not in text
    ids = {q["id"]: q for q in rec["quantities"]}
    assert "fc:human_input_ratio" not in ids  # 1 by definition
    assert ids["fc:completion_time_s"]["role"] == "calibration target" and ids["sup:completion_time_s"]["role"] == (
        "prediction"
    )
    stmts = {c["id"]: c["statement"] for c in rec["comparisons"]}
    assert stmts["completion_time:sup-fc"] == "SUP < FC completion time"
    assert stmts["completion_time:seg-a-fc"] == "SEG-A ~ FC completion time"  # the intervals overlap
    # FC's ratio is no prediction, but 1 by definition: SUP's interval [0.3, 0.5] lies wholly below it
    assert stmts["human_input:sup-fc"] == "SUP < FC human input"
    assert "fc:human_input_ratio" not in {q["id"] for q in rec["quantities"]}


def test_an_interval_that_excludes_the_papers_value_is_a_miss(tmp_path: Path, installed: dict[str, Any]) -> None:
    paper_sup = DVRK_COMPLETION_TIME_S["sup"][0]  # 62.9 s
    inside = reg.score(reg.build_record(_result((60.0, 55.0, 70.0)), installed, ""), "paper", installed=installed)
    outside = reg.score(reg.build_record(_result((40.0, 35.0, 45.0)), installed, ""), "paper", installed=installed)
    q_in = next(q for q in inside["quantities"] if q["id"] == "sup:completion_time_s")
    q_out = next(q for q in outside["quantities"] if q["id"] == "sup:completion_time_s")
    assert q_in["target"] == q_out["target"] == paper_sup
    assert q_in["outcome"] == "hit" and q_out["outcome"] == "miss"
    assert outside["summary"]["miss"] == inside["summary"]["miss"] + 1
    # The paper's verdict, as it gives it: SEG-A and FC similar (p = 0.075).
    seg = next(c for c in inside["comparisons"] if c["id"] == "completion_time:seg-a-fc")
    assert (seg["verdict"], seg["p"], seg["outcome"]) == ("similar", "p = 0.075", "agree")
    assert "SEG-A and FC showed similar time performance (p = 0.075)" in seg["note"]


def test_the_cli_scores_a_record(record_file: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["study", "compare", str(record_file)]) == 0
    out = capsys.readouterr().out
    assert "hit        SUP    completion_time_s" in out and "summary:" in out and "post-hoc" not in out
    assert main(["study", "compare", str(record_file), "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["against"] == "paper" and data["post_hoc"] is False and data["differences"] == []


def test_a_changed_surgeon_default_is_refused_then_scored_post_hoc(
    record_file: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    from cosurgeon.operators.simulated import SurgeonParams

    defaults = list(SurgeonParams.__init__.__defaults__ or ())
    defaults[0] *= 2.0
    monkeypatch.setattr(SurgeonParams.__init__, "__defaults__", tuple(defaults))
    assert main(["study", "compare", str(record_file)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "another model" in err and "surgeon" in err and "--post-hoc" in err

    assert main(["study", "compare", str(record_file), "--post-hoc"]) == 0
    lines = capsys.readouterr().out.strip().splitlines()
    assert len(lines) > 5 and all(line.startswith("post-hoc ") for line in lines)
    assert "model differs: surgeon" in lines[0]
    assert main(["study", "compare", str(record_file), "--post-hoc", "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["post_hoc"] is True and data["differences"] == ["surgeon"]
    assert all(x["post_hoc"] for x in (*data["quantities"], *data["comparisons"]))


def test_a_changed_calibration_file_is_refused(tmp_path: Path, installed: dict[str, Any]) -> None:
    rec = reg.build_record(_result(), installed, "")
    cal = tmp_path / "calibrations"
    shutil.copytree(SHIPPED, cal)
    data = json.loads((cal / "dvrk.json").read_text())
    data["samples"]["pause_scale"][0] *= 1.01
    (cal / "dvrk.json").write_text(json.dumps(data))
    other = model_fingerprint("dvrk", calibrations=cal)
    with pytest.raises(reg.StaleRecordError, match=r"calibrations \(dvrk.json\)"):
        reg.score(rec, "paper", installed=other)
    assert reg.score(rec, "paper", post_hoc=True, installed=other)["differences"] == ["calibrations (dvrk.json)"]


@pytest.mark.parametrize(
    ("edit", "msg"),
    [
        (lambda p: p.write_text("{not json"), "not valid JSON"),
        (lambda p: p.write_text(json.dumps({"schema": "other"})), "not a pre-registered record"),
        (lambda p: p.write_text(p.read_text().replace('"schema_version": 2', '"schema_version": 99')), "version 99"),
        (lambda p: p.write_text(p.read_text().replace('"quantities"', '"quantitie"')), "quantities"),
        (lambda p: p.unlink(), "does not exist"),
    ],
)
def test_corrupt_or_wrong_version_records_give_one_line(
    record_file: Path, edit: Any, msg: str, capsys: pytest.CaptureFixture[str]
) -> None:
    edit(record_file)
    assert main(["study", "compare", str(record_file)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and msg in err, err


def test_a_registered_record_is_not_overwritten(record_file: Path, capsys: pytest.CaptureFixture[str]) -> None:
    argv = ["study", "preregister", "--protocol", "dvrk", "--out", str(record_file), "--participants", "1"]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "frozen" in err


def test_a_small_real_record_scored_against_its_own_study(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    rec, work = tmp_path / "registered" / "pilot.json", tmp_path / "work"
    argv = ["study", "preregister", "--protocol", "dvrk", "--out", str(rec), "--participants", "1",
            "--prediction-participants", "1", "--variants",
            "calibrated", "--work", str(work), "--workers", "1", "--json"]  # fmt: skip
    assert main(argv) == 0
    capsys.readouterr()
    data = reg.load_record(rec)
    assert data["command"].startswith("cosurgeon ") and data["created_utc"]
    assert {q["id"] for q in data["quantities"]} >= {"sup:completion_time_s", "seg-a:completion_time_s"}
    assert main(["study", "compare", str(rec), "--against", str(work / "predict-dvrk-calibrated.db"), "--json"]) == 0
    scored = json.loads(capsys.readouterr().out)
    assert {q["outcome"] for q in scored["quantities"]} == {"hit"}  # the study is the prediction itself
    assert {c["outcome"] for c in scored["comparisons"]} == {"not tested"}  # one participant: no statistics
    assert main(["study", "compare", str(rec), "--against", str(tmp_path / "none.db")]) == 2


def test_the_papers_words_as_targets_and_the_fresh_rounds_comparisons(installed: dict[str, Any]) -> None:
    """SEG-A's far-with-obstacle success is the paper's 85 %; "near 100 %" is a range a prediction's interval must
    reach; clutch time and the obstacle interactions' order are declared comparisons with the paper's words."""
    assert reg._hit([0.8, 0.9], 0.85) == "hit" and reg._hit([0.6, 0.8], 0.85) == "miss"
    assert reg._hit([0.85, 0.97], (0.95, 1.0)) == "hit" and reg._hit([0.7, 0.9], (0.95, 1.0)) == "miss"
    targets = reg._paper_targets("dvrk", "transfer")
    assert targets["seg-a"]["success@fo"] == 0.85 and targets["sup"]["success@fo"] == (0.95, 1.0)
    res = _result()
    res["predictions"]["sup"]["obstacle_interaction"] = _cell(0.9, 0.8, 1.0)
    res["predictions"]["seg-a"]["obstacle_interaction"] = _cell(0.3, 0.1, 0.5)
    res["predictions"]["fc"]["obstacle_interaction"] = _cell(0.0, 0.0, 0.05)
    rec = reg.build_record(res, installed, "")
    scored = {c["id"]: c for c in reg.score(rec, "paper", installed=installed)["comparisons"]}
    assert scored["obstacle_interaction:fc-seg-a"]["expected"] == "less"  # predicted: FC touches least
    assert scored["obstacle_interaction:fc-seg-a"]["outcome"] == "disagree"  # the paper: highest in FC
    assert scored["obstacle_interaction:seg-a-sup"]["outcome"] == "disagree"
    assert scored["clutch_time:sup-fc"]["expected"] is None  # no clutch interval in this made-up result
    rows = [{"phase": "test", "participant": 0, "mode": "fc", "obstacle": "physical", "obstacle_contacts": 3},
            {"phase": "test", "participant": 0, "mode": "fc", "obstacle": "none", "obstacle_contacts": 1}]  # fmt: skip
    assert reg._participant_values(rows, "obstacle_interaction") == {0: {"fc": 1.0}}  # the visual trial is left out
