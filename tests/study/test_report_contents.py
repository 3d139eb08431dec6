"""study/report/ beyond the headline numbers: agent rescues, the statistics table, and what it says when it cannot."""

from __future__ import annotations

import csv
import dataclasses
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from cosurgeon.errors import CosurgeonError
from cosurgeon.study.protocol import get_protocol
from cosurgeon.study.report import DVS, write_report
from cosurgeon.study.storage import StudyDB

from .synthetic import make_study_db, trial_row


def _study_with_agent_alone(path: Path, participants: int = 4) -> pd.DataFrame:
    """A dvrk study whose agent trials carry a made-up agent-alone outcome; returns its test trials."""
    proto = get_protocol("dvrk")
    rng = np.random.default_rng(3)
    with StudyDB.open(path) as db:
        db.bind("dvrk", 0, {"participants": participants}, {})
        for p in range(participants):
            blocks = proto.blocks(p)
            db.add_participant(p, p, "simulated", {}, [dataclasses.asdict(b) for b in blocks])
            for i, b in enumerate(blocks):
                row = trial_row(p, i, b, rng, 120.0)
                if b.mode != "fc":
                    row["agent_alone_success"] = int((p + i) % 3 == 0)
                    row["agent_alone_placed"] = row["agent_alone_success"]
                db.commit_trial(row, [])
        trials = pd.DataFrame(db.trials())
    return trials[trials["phase"] == "test"]


def test_rescues_compare_each_trial_with_the_agent_alone(tmp_path: Path) -> None:
    test = _study_with_agent_alone(tmp_path / "s.db")
    rep = write_report(tmp_path / "s.db", tmp_path / "rep")
    assert set(rep["agent_rescues"]) == {"sup", "seg-a"}  # FC has no agent
    for mode, r in rep["agent_rescues"].items():
        sub = test[test["mode"] == mode]
        alone, shared = sub["agent_alone_success"].astype(int), sub["success"].astype(int)
        assert r == {
            "trials": len(sub),
            "agent_alone": int(alone.sum()),
            "shared": int(shared.sum()),
            "rescued": int(((shared == 1) & (alone == 0)).sum()),
            "lost": int(((shared == 0) & (alone == 1)).sum()),
        }
    page = (tmp_path / "rep" / "report.html").read_text()
    r = rep["agent_rescues"]["sup"]
    assert f"<td>SUP</td><td>{r['trials']}</td><td>{r['agent_alone']}</td><td>{r['shared']}</td>" in page
    assert "No agent-alone outcomes stored" not in page


def test_without_agent_alone_outcomes_the_page_says_so(tmp_path: Path) -> None:
    make_study_db(tmp_path / "s.db", people=0, simulated=4)
    rep = write_report(tmp_path / "s.db", tmp_path / "rep")
    assert rep["agent_rescues"] == {}
    assert (
        "No agent-alone outcomes stored (run the study with --agent-alone)"
        in (tmp_path / "rep" / "report.html").read_text()
    )


def test_stats_csv_is_the_table_of_the_report(tmp_path: Path) -> None:
    make_study_db(tmp_path / "s.db", people=0, simulated=4)
    rep = write_report(tmp_path / "s.db", tmp_path / "rep")
    with open(tmp_path / "rep" / "stats.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert [(r["dv"], r["mode"]) for r in rows] == [(t["dv"], t["mode"]) for t in rep["table"]]
    assert {r["dv"] for r in rows} == set(DVS)
    for r, t in zip(rows, rep["table"], strict=True):
        assert float(r["mean"]) == pytest.approx(t["mean"]) and int(r["n"]) == t["n"] == 4
    assert rep["participants"] == 4 and rep["test_trials"] == 4 * 12


def test_too_few_participants_give_an_error_row_not_a_crash(tmp_path: Path) -> None:
    make_study_db(tmp_path / "s.db", people=0, simulated=2)
    rep = write_report(tmp_path / "s.db", tmp_path / "rep")
    errors = [r for r in rep["table"] if "error" in r]
    assert {r["dv"] for r in errors} == set(DVS)  # every test needs more participants
    page = (tmp_path / "rep" / "report.html").read_text()
    assert all(f"<td>{r['dv']}</td><td colspan=8>" in page for r in errors)
    assert (tmp_path / "rep" / "modes.png").is_file()  # the figures are drawn all the same


def test_a_study_with_only_training_trials_has_nothing_to_report(tmp_path: Path) -> None:
    proto = get_protocol("dvrk")
    with StudyDB.open(tmp_path / "s.db") as db:
        db.bind("dvrk", 0, {"participants": 1}, {})
        blocks = proto.blocks(0)
        db.add_participant(0, 0, "simulated", {}, [dataclasses.asdict(b) for b in blocks])
        assert blocks[0].phase == "training"
        db.commit_trial(trial_row(0, 0, blocks[0], np.random.default_rng(0), 120.0), [])
    with pytest.raises(CosurgeonError, match="no test trials yet"):
        write_report(tmp_path / "s.db", tmp_path / "rep")
