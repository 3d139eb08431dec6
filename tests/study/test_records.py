"""study/records.py: one TrialRecord gives the trials table's DDL, its columns and its rows, as in schema version 2."""

from __future__ import annotations

import dataclasses
import sqlite3
from pathlib import Path

import pytest

from cosurgeon.study.execution import trial_record
from cosurgeon.study.protocol import TrialSpec
from cosurgeon.study.records import NULLABLE_COLUMNS, TRIAL_COLUMNS, TrialRecord, trials_ddl
from cosurgeon.study.storage import SCHEMA_VERSION, StudyDB

from .test_metrics import make_result

#: The trials table as schema version 2 wrote it before TrialRecord existed (frozen here, never to be edited: a
#: database written then must still open).
SCHEMA_2_TRIALS = """
CREATE TABLE IF NOT EXISTS trials (
    participant INTEGER NOT NULL REFERENCES participants(participant),
    trial_index INTEGER NOT NULL,
    block INTEGER NOT NULL, phase TEXT NOT NULL, mode TEXT NOT NULL, target TEXT NOT NULL, obstacle TEXT NOT NULL,
    seed INTEGER NOT NULL, status TEXT NOT NULL, placed INTEGER NOT NULL, success INTEGER NOT NULL,
    completion_time REAL NOT NULL, human_input REAL NOT NULL, human_input_rate REAL NOT NULL,
    hand_path REAL NOT NULL, human_contribution REAL NOT NULL,
    clutch_time REAL NOT NULL, clutch_count INTEGER NOT NULL, path_length REAL NOT NULL,
    obstacle_contacts INTEGER NOT NULL, k_alpha_mean REAL NOT NULL, k_alpha_time TEXT NOT NULL,
    failures TEXT NOT NULL, agent_alone_placed INTEGER, agent_alone_success INTEGER,
    log_path TEXT NOT NULL, created_utc TEXT NOT NULL,
    UNIQUE (participant, trial_index)
);
"""
SCHEMA_2_REST = """
CREATE TABLE IF NOT EXISTS meta (key TEXT PRIMARY KEY, value TEXT NOT NULL);
CREATE TABLE IF NOT EXISTS participants (
    participant INTEGER PRIMARY KEY, seed INTEGER NOT NULL, kind TEXT NOT NULL, params TEXT NOT NULL,
    block_order TEXT NOT NULL
);
CREATE TABLE IF NOT EXISTS events (
    participant INTEGER NOT NULL, trial_index INTEGER NOT NULL, time REAL NOT NULL, kind TEXT NOT NULL,
    detail TEXT NOT NULL
);
CREATE TABLE IF NOT EXISTS questionnaires (
    participant INTEGER NOT NULL, block INTEGER NOT NULL, instrument TEXT NOT NULL, answers TEXT NOT NULL,
    created_utc TEXT NOT NULL
);
"""


def _shape(conn: sqlite3.Connection) -> tuple[list[tuple[object, ...]], ...]:
    """Columns (name, type, not null, default, primary key; in order), foreign keys and unique indexes of trials."""
    indexes = conn.execute("PRAGMA index_list(trials)").fetchall()
    return (
        conn.execute("PRAGMA table_info(trials)").fetchall(),
        conn.execute("PRAGMA foreign_key_list(trials)").fetchall(),
        [(i[2], conn.execute(f"PRAGMA index_info('{i[1]}')").fetchall()) for i in indexes],
    )


def test_the_generated_table_is_schema_2s() -> None:
    old, new = sqlite3.connect(":memory:"), sqlite3.connect(":memory:")
    old.executescript(SCHEMA_2_REST + SCHEMA_2_TRIALS)
    new.executescript(SCHEMA_2_REST + trials_ddl())
    assert _shape(new) == _shape(old)
    assert tuple(r[1] for r in _shape(old)[0]) == TRIAL_COLUMNS
    assert {r[1] for r in _shape(old)[0] if not r[3]} == NULLABLE_COLUMNS


def test_a_database_written_before_opens_and_takes_new_trials(tmp_path: Path) -> None:
    path = tmp_path / "old.db"
    conn = sqlite3.connect(path)
    conn.executescript(SCHEMA_2_REST + SCHEMA_2_TRIALS)
    conn.execute("INSERT INTO meta VALUES ('schema_version', ?)", (str(SCHEMA_VERSION),))
    conn.execute("INSERT INTO participants VALUES (0, 1, 'simulated', '{}', '[]')")
    conn.commit()
    conn.close()
    spec = TrialSpec(0, "test", "sup", "far", "physical")
    record = trial_record(0, 0, spec, 7, make_result(), "logs/t.parquet")
    with StudyDB.open(path, create=False) as db:
        db.commit_trial(record, [{"kind": "grasp", "time": 1.0}])
        (stored,) = db.trials()
    assert stored["created_utc"] != "" and {**stored, "created_utc": ""} == record.row()


def test_a_row_is_a_record_of_the_slot_the_metrics_and_the_agent_alone() -> None:
    spec = TrialSpec(3, "test", "seg-a", "close", "visual")
    record = trial_record(2, 5, spec, 11, make_result(mode="seg-a"), "l.parquet", alone=make_result(status="timeout"))
    row = record.row()
    assert tuple(row) == TRIAL_COLUMNS and record.values() == tuple(row.values())  # keys and values in column order
    assert TrialRecord.from_row(row) == record and dataclasses.replace(record, created_utc="x").created_utc == "x"
    assert (record.participant, record.trial_index, record.block, record.mode, record.seed) == (2, 5, 3, "seg-a", 11)
    assert (record.status, record.placed, record.success) == ("success", 1, 1)
    assert (record.agent_alone_placed, record.agent_alone_success) == (0, 0)
    assert trial_record(2, 5, spec, 11, make_result(), "l.parquet").agent_alone_success is None  # no agent alone


def test_metrics_that_do_not_fit_the_record_are_refused() -> None:
    from cosurgeon.study.metrics import trial_metrics

    metrics = trial_metrics(make_result()).row()
    slot = dict(participant=0, trial_index=0, block=0, phase="test", mode="sup", target="far", obstacle="none")
    TrialRecord(**slot, seed=0, log_path="x", **metrics)
    with pytest.raises(TypeError, match="unexpected keyword argument 'tremor'"):
        TrialRecord(**slot, seed=0, log_path="x", **metrics, tremor=0.0)  # a metric without a column
    with pytest.raises(TypeError, match="missing 1 required keyword-only argument: 'hand_path'"):
        TrialRecord(**slot, seed=0, log_path="x", **{k: v for k, v in metrics.items() if k != "hand_path"})
