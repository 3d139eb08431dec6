"""The network table is added beside schema version 2: an existing database opens unchanged, with the empty table; a
remote trial's measurements are committed with the trial, and the export labels only studies that have remote trials."""

from __future__ import annotations

import sqlite3
from pathlib import Path

import pytest

from cosurgeon.errors import ConfigError
from cosurgeon.study.export import export_frame
from cosurgeon.study.storage import NETWORK_COLUMNS, StudyDB


def _trial(p: int, i: int) -> dict[str, object]:
    return {
        "participant": p, "trial_index": i, "block": 0, "phase": "test", "mode": "fc", "target": "far",
        "obstacle": "none", "seed": 1, "status": "success", "placed": 1, "success": 1, "completion_time": 10.0,
        "human_input": 0.1, "human_input_rate": 0.01, "hand_path": 0.1, "human_contribution": 0.1,
        "clutch_time": 0.0, "clutch_count": 0, "path_length": 0.1, "obstacle_contacts": 0, "k_alpha_mean": 0.0,
        "k_alpha_time": "{}", "failures": "[]", "log_path": "x.parquet",
    }  # fmt: skip


NET = {"transport": "web", **dict.fromkeys(NETWORK_COLUMNS, 1)}


def test_an_old_database_opens_with_the_empty_network_table_and_keeps_its_trials(tmp_path: Path) -> None:
    db_path = tmp_path / "old.db"
    with StudyDB.open(db_path) as db:
        db.add_participant(0, 1, "person", {}, [])
        db.commit_trial(_trial(0, 0), [])
    with sqlite3.connect(db_path) as conn:
        conn.execute("DROP TABLE network")  # as a database written before the table existed
    with StudyDB.open(db_path) as db:
        assert len(db.trials()) == 1 and db.network() == []
    assert list(export_frame(db_path).columns)[-1] == "condition"  # no remote trial: the export as before


def test_a_remote_trial_is_committed_with_its_measurements_and_labelled(tmp_path: Path) -> None:
    db_path = tmp_path / "s.db"
    with StudyDB.open(db_path) as db:
        db.add_participant(0, 1, "person", {}, [])
        db.commit_trial(_trial(0, 0), [])
        db.commit_trial(_trial(0, 1), [], network=NET)
        with pytest.raises(ConfigError, match="lack"):
            db.commit_trial(_trial(0, 2), [], network={"transport": "web"})
        assert len(db.trials()) == 2  # the refused one stored nothing
        with pytest.raises(sqlite3.IntegrityError):
            db.commit_trial(_trial(0, 1), [], network=NET)
        assert [r["trial_index"] for r in db.network()] == [1]
    frame = export_frame(db_path)
    assert list(frame["remote"]) == [0, 1] and frame["rtt_p99_ms"].isna().tolist() == [True, False]
