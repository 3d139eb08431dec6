"""`study run`'s defaults (the protocol's calibrated population and the paper's agent) and the model record of every
study: stored in its meta, checked on resume, printed by the report (cosurgeon.study.model)."""

from __future__ import annotations

import hashlib
import json
from pathlib import Path
from typing import Any

import pytest

from cosurgeon.study.calibration import load_calibration, shipped_calibration_path
from cosurgeon.study.model import PAPER_AGENT, describe_model, record_model
from cosurgeon.study.storage import StudyDB

ONE_TRIAL = ["--participants", "1", "--max-trials", "1", "--workers", "1", "--no-agent-alone", "--time-limit", "20"]


def _run(capsys: pytest.CaptureFixture[str], *args: str) -> tuple[int, str]:
    """``cosurgeon study run ARGS``: the exit status and stderr."""
    from cosurgeon.cli.main import main

    capsys.readouterr()
    rc = main(["study", "run", *args])
    return rc, capsys.readouterr().err


def _model(db: Path) -> dict[str, Any]:
    with StudyDB.open(db, create=False) as s:
        rec = s.get_meta_json("model")
    assert rec is not None
    return dict(rec)


def test_the_default_agent_and_population_are_the_protocols_and_are_stored(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from cosurgeon.study.fingerprint import model_fingerprint
    from cosurgeon.study.predict import predict

    assert PAPER_AGENT == {"dvrk": "tgail", "simulation": "maxent-irl"}
    assert "default_agent" in predict.__code__.co_names  # predict's default is the same one
    db = tmp_path / "s.db"
    rc, err = _run(capsys, "--protocol", "dvrk", "--db", str(db), *ONE_TRIAL)
    assert rc == 0, err
    rec = _model(db)
    assert rec["agent"] == "tgail"
    with StudyDB.open(db, create=False) as s:
        assert json.loads(s.meta()["config"])["agent"] == "tgail"
    pop, path = rec["population"], shipped_calibration_path("dvrk")
    assert pop["name"] == "calibrated:dvrk" and pop["calibration_file"] == str(path)
    assert pop["calibration_sha256"] == hashlib.sha256(path.read_bytes()).hexdigest()
    assert pop["theta"] == pytest.approx(load_calibration("dvrk").median())
    fp = model_fingerprint("dvrk")
    assert rec["fingerprint"]["digest"] == fp["digest"] and rec["fingerprint"]["commit"] == fp["commit"]
    rc, err = _run(capsys, "--protocol", "dvrk", "--db", str(db), *ONE_TRIAL)  # the same model resumes
    assert rc == 0, err
    rc, err = _run(capsys, "--protocol", "dvrk", "--db", str(db), *ONE_TRIAL, "--surgeons", "documented")
    assert rc == 2 and "population 'calibrated:dvrk', not 'documented'" in err and len(err.strip().splitlines()) == 1
    rc, err = _run(capsys, "--protocol", "dvrk", "--db", str(db), *ONE_TRIAL, "--agent", "expert")
    assert rc == 2 and "--agent tgail, not expert" in err


def test_resume_with_a_changed_fingerprint_refuses_in_one_line_unless_allowed(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    import cosurgeon.study.fingerprint as fingerprint

    db = tmp_path / "s.db"
    args = ["--protocol", "dvrk", "--db", str(db), *ONE_TRIAL, "--agent", "expert"]
    assert _run(capsys, *args)[0] == 0
    real = fingerprint.model_fingerprint

    def changed(protocol: str, *a: Any, **k: Any) -> dict[str, Any]:
        fp = real(protocol, *a, **k)
        comps = {**fp["components"], "surgeon": "0" * 64}
        return {**fp, "components": comps, "digest": fingerprint.hash_data(comps), "commit": "abc123"}

    monkeypatch.setattr(fingerprint, "model_fingerprint", changed)
    rc, err = _run(capsys, *args)
    lines = err.strip().splitlines()
    assert rc == 2 and len(lines) == 1, err
    assert "differs in surgeon" in lines[0] and "another --db" in lines[0] and "--allow-model-change" in lines[0]
    with StudyDB.open(db, create=False) as s:
        assert len(s.trials()) == 1  # nothing ran
    assert _run(capsys, *args, "--allow-model-change")[0] == 0
    rec = _model(db)
    assert rec["fingerprint"]["commit"] == "abc123"
    (change,) = rec["changes"]
    assert change["differences"] == ["surgeon"] and change["trials_before"] == 1 and change["to_commit"] == "abc123"


def test_a_device_operator_without_surgeons_works_as_before_and_with_them_errors(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    base = ["--protocol", "dvrk", "--db", str(tmp_path / "p.db"), "--operator", "keyboard", "--participant", "3"]
    monkeypatch.delenv("DISPLAY", raising=False)
    # No --surgeons: the population flag does not apply; it gets as far as before (here: no display for the viewer).
    rc, err = _run(capsys, *base)
    assert rc == 2 and "needs a display" in err
    rc, err = _run(capsys, *base, "--surgeons", "calibrated")
    assert rc == 2 and "--surgeons is for simulated participants; a device --operator is a person" in err


def test_a_person_study_records_the_person_and_the_agent(tmp_path: Path) -> None:
    from cosurgeon.study.model import Population, study_model

    db = tmp_path / "p.db"
    record_model(db, "dvrk", 0, study_model("dvrk", Population("person (keyboard)"), "tgail"))
    with StudyDB.open(db, create=False) as s:
        shown = describe_model(s.meta())
    assert shown["population"] == "person (keyboard)" and shown["agent"] == "tgail" and len(shown["digest"]) == 64


def test_an_old_database_says_not_recorded(tmp_path: Path) -> None:
    from cosurgeon.study.report.page import model_lines

    db = tmp_path / "old.db"
    with StudyDB.open(db) as s:
        s.bind("dvrk", 0, {"operator": "simulated", "participants": 1}, {})
        shown = describe_model(s.meta())
    assert shown["population"] == shown["agent"] == shown["digest"] == shown["commit"] == "not recorded"
    assert "population: not recorded" in model_lines(shown)
