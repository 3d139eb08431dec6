"""`cosurgeon report` on a synthetic study: the new metric definitions, censoring, ratios and figures."""

from __future__ import annotations

import json
from pathlib import Path

import pandas as pd
import pytest

from cosurgeon.errors import CosurgeonError
from cosurgeon.study.metrics import kaplan_meier
from cosurgeon.study.protocol import get_protocol
from cosurgeon.study.questionnaire import score_paper_tlx, score_preferences
from cosurgeon.study.report import write_report
from cosurgeon.study.storage import StudyDB

from .synthetic import make_study_db


def _answer(db: StudyDB, participant: int, last_block: int) -> None:
    modes = get_protocol("dvrk").modes
    ratings = {m: {"control": 7, "mental": 3 + i, "temporal": 4, "physical": 2} for i, m in enumerate(modes)}
    db.add_questionnaire(participant, last_block, "paper-tlx", score_paper_tlx(ratings, modes))
    db.add_questionnaire(
        participant, last_block, "paper-preference", score_preferences({"operator": "sup", "patient": "fc"}, modes)
    )


def test_report_uses_the_papers_definitions(tmp_path: Path) -> None:
    db = tmp_path / "s.db"
    make_study_db(db, people=2, simulated=4)
    with StudyDB.open(db, create=False) as s:
        for p in (0, 1):
            _answer(s, p, len(s.participants()[p]["block_order"]) - 1)
        trials = pd.DataFrame(s.trials())
    rep = write_report(db, tmp_path / "rep")
    test = trials[trials["phase"] == "test"]

    # Completion time: placed trials only, timeouts counted and censored.
    for m, c in rep["completion"].items():
        sub = test[test["mode"] == m]
        assert c["timeouts"] == int((sub["status"] == "timeout").sum()) and c["trials"] == len(sub)
        km = kaplan_meier(sub["completion_time"].tolist(), sub["placed"].astype(bool).tolist())
        assert c["km_median"] == km.median and c["completed_mean"] == pytest.approx(
            sub.loc[sub["placed"] == 1, "completion_time"].mean()
        )
    assert sum(c["timeouts"] for c in rep["completion"].values()) > 0  # the example has timeouts to censor
    per = test.assign(ct=test["completion_time"].where(test["placed"] == 1)).groupby(["participant", "mode"])["ct"]
    means = per.mean().groupby("mode").mean()
    row = {r["mode"]: r for r in rep["table"] if r.get("dv") == "completion_time"}
    for m, r in row.items():
        assert r["mean"] == pytest.approx(means[m])  # never the 120 s cap averaged in
    # Success: placed without failures; the rate and its CI stay in [0, 1].
    for r in (r for r in rep["table"] if r.get("dv") == "success"):
        assert 0.0 <= r["ci95_low"] <= r["mean"] <= r["ci95_high"] <= 1.0
    expected = test.groupby(["participant", "mode"])["success"].mean().groupby("mode").mean()
    assert {r["mode"]: r["mean"] for r in rep["table"] if r.get("dv") == "success"} == pytest.approx(expected.to_dict())
    assert all(0.0 <= v <= 1.0 for v in rep["placed_rate"].values())
    # Human input: three measures, each with ratios to FC.
    assert set(rep["ratios_to_fc"]) == {"hand_path", "human_contribution", "human_input"}
    assert set(rep["ratios_to_fc"]["hand_path"]) == {"sup", "seg-a"}
    assert rep["ratios_to_fc"]["hand_path"]["sup"]["n"] == 6
    # Obstacle interactions over the physical-obstacle trials.
    assert rep["obstacle_interactions"]["fc"]["trials"] == 6  # one fo trial per participant
    # Questionnaires from the two people; the figures exist.
    assert rep["questionnaires"]["paper_tlx"]["control"] == {"sup": 2, "seg-a": 2, "fc": 2}
    assert rep["questionnaires"]["preferences"] == {"operator": {"sup": 2}, "patient": {"fc": 2}}
    for name in ("modes", "conditions", "completion", "ratios", "questionnaire", "preferences"):
        assert (tmp_path / "rep" / f"{name}.png").stat().st_size > 10_000
        assert (tmp_path / "rep" / f"{name}.svg").is_file()
    page = (tmp_path / "rep" / "report.html").read_text()
    assert "Kaplan-Meier" in page and "timeouts" in page and "ratio to FC" in page and "custom TLX" in page
    saved = json.loads((tmp_path / "rep" / "report.json").read_text())
    assert saved["definitions"]["success"].startswith("block on the goal peg without any failure event")


def test_report_without_people_draws_no_questionnaire(tmp_path: Path) -> None:
    db = tmp_path / "s.db"
    make_study_db(db, protocol="simulation", people=0, simulated=4)
    rep = write_report(db, tmp_path / "rep")
    assert not (tmp_path / "rep" / "questionnaire.png").exists()
    assert not (tmp_path / "rep" / "preferences.png").exists()
    assert "simulated participants answer none" in (tmp_path / "rep" / "report.html").read_text()
    assert rep["obstacle_interactions"] == {}  # the simulation protocol has no obstacle
    assert set(rep["completion"]) == {"sup", "seg-s", "fc"}


def test_simulation_study_report_times_whole_blocks(tmp_path: Path) -> None:
    """The simulation protocol's block time: the sum of each participant's attempts under a mode, failed and
    timed-out ones included; the dVRK protocol (single trials) has none."""
    db = tmp_path / "s.db"
    make_study_db(db, protocol="simulation", people=0, simulated=4)
    with StudyDB.open(db, create=False) as s:
        test = pd.DataFrame(s.trials()).query("phase == 'test'")
    rep = write_report(db, tmp_path / "rep")
    expected = test.groupby(["participant", "mode"])["completion_time"].sum().groupby("mode").mean()
    got = {r["mode"]: r["mean"] for r in rep["table"] if r.get("dv") == "block_time"}
    assert got == pytest.approx(expected.to_dict()) and "block_time" in rep["statistics"]
    dvrk = tmp_path / "d.db"
    make_study_db(dvrk, protocol="dvrk", people=0, simulated=4)
    assert "block_time" not in write_report(dvrk, tmp_path / "rep-d")["statistics"]


def test_report_of_an_empty_study_says_so(tmp_path: Path) -> None:
    db = tmp_path / "s.db"
    StudyDB.open(db).close()
    with pytest.raises(CosurgeonError, match="no trials yet"):
        write_report(db, tmp_path / "rep")
