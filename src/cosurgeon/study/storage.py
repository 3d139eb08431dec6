"""Crash-safe study storage: an SQLite database in WAL mode, with per-tick logs in Parquet files beside it.

Schema version 2:

- ``meta(key PRIMARY KEY, value)``: ``schema_version``, ``protocol``, ``seed``, ``created_utc``, ``config`` (JSON)
  and ``versions`` (JSON); ``model`` (JSON, :func:`cosurgeon.study.model.record_model`): the population, agent and
  model fingerprint that made the study (absent in databases from before it was recorded).
- ``participants(participant PRIMARY KEY, seed, kind, params, block_order)``: ``kind`` is ``"simulated"`` or
  ``"person"``; ``params`` and ``block_order`` are JSON (the realised randomisation).
- ``trials``: one row per completed trial, ``UNIQUE(participant, trial_index)``. It holds the block, phase, mode,
  target, obstacle and seed; the status, ``placed`` (the block on the goal peg) and ``success`` (placed without a
  failure event, the paper's definition); and the metrics of :class:`cosurgeon.study.metrics.TrialMetrics`: the
  time the trial ended (a completion time when placed, the censoring time otherwise), human input and its rate, hand
  path, human contribution, clutch time and count, path length, obstacle contacts, the mean k_alpha and the time at
  each k_alpha level. The failures and the time per k_alpha level are JSON. Timeouts and censoring follow from
  ``status`` and ``placed``. ``log_path`` points to the Parquet file, relative to the database.
- ``events(participant, trial_index, time, kind, detail)``: every event of every stored trial.
- ``questionnaires(participant, block, instrument, answers, created_utc)``: real answers only, entered by people;
  ``answers`` is JSON. :meth:`StudyDB.add_questionnaire` refuses simulated and unknown participants.
- ``network(participant, trial_index, transport, ...)``: only for a trial a remote participant ran from a browser
  (``cosurgeon web serve``, docs/web-study.md): the measured round-trip latency (p50, p99 [ms] and the number of
  samples), the input frames received and dropped (sequence-number gaps), the ticks that ran on late input, the
  server's tick time p99 [ms] and the frames sent; ``UNIQUE(participant, trial_index)``. Stored in the same
  transaction as its trial. A trial with a row here is a *remote* trial (the export's and the report's label).
  Added beside schema version 2 without changing it: an older database gets the empty table when it is opened, and
  an older cosurgeon ignores it.

Version 2 (this one) added ``placed``, ``hand_path`` and ``human_contribution`` and changed ``success`` from "placed"
to "placed without failures". A version-1 database is refused with a one-line message, not migrated: its ``success``
column steered how many attempts each simulation-protocol block got, and its logs hold no hand path, so a migrated
study would be neither the old one nor a new one. Run the study again into a new database.

Each trial is committed in one transaction, after its Parquet log has been written under a temporary name and moved
into place. A crash, whether Ctrl-C, an exception or ``kill -9``, therefore loses at most the trial in progress. That
trial is simply run again on resume, and nothing is duplicated.
"""

from __future__ import annotations

import dataclasses
import datetime as _dt
import json
import sqlite3
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from cosurgeon.errors import ConfigError, CosurgeonError
from cosurgeon.study.records import TRIAL_COLUMNS, TrialRecord, trials_ddl

__all__ = ["NETWORK_COLUMNS", "SCHEMA_VERSION", "TRIAL_COLUMNS", "StudyDB", "StudyDBError"]

SCHEMA_VERSION = 2

# The trials table comes from cosurgeon.study.records.TrialRecord, its one definition.
_SCHEMA = f"""
CREATE TABLE IF NOT EXISTS meta (key TEXT PRIMARY KEY, value TEXT NOT NULL);
CREATE TABLE IF NOT EXISTS participants (
    participant INTEGER PRIMARY KEY, seed INTEGER NOT NULL, kind TEXT NOT NULL, params TEXT NOT NULL,
    block_order TEXT NOT NULL
);
{trials_ddl()}
CREATE TABLE IF NOT EXISTS events (
    participant INTEGER NOT NULL, trial_index INTEGER NOT NULL, time REAL NOT NULL, kind TEXT NOT NULL,
    detail TEXT NOT NULL
);
CREATE TABLE IF NOT EXISTS questionnaires (
    participant INTEGER NOT NULL, block INTEGER NOT NULL, instrument TEXT NOT NULL, answers TEXT NOT NULL,
    created_utc TEXT NOT NULL
);
CREATE TABLE IF NOT EXISTS network (
    participant INTEGER NOT NULL, trial_index INTEGER NOT NULL, transport TEXT NOT NULL,
    rtt_p50_ms REAL, rtt_p99_ms REAL, rtt_samples INTEGER NOT NULL, input_frames INTEGER NOT NULL,
    dropped_frames INTEGER NOT NULL, late_ticks INTEGER NOT NULL, tick_p99_ms REAL, frames_sent INTEGER NOT NULL,
    created_utc TEXT NOT NULL,
    UNIQUE (participant, trial_index)
);
"""

#: The measured columns of the ``network`` table, in order (after participant, trial_index and transport).
NETWORK_COLUMNS: tuple[str, ...] = (
    "rtt_p50_ms",
    "rtt_p99_ms",
    "rtt_samples",
    "input_frames",
    "dropped_frames",
    "late_ticks",
    "tick_p99_ms",
    "frames_sent",
)


class StudyDBError(CosurgeonError):
    """The study database is unreadable, of a newer schema, or belongs to another study."""


def _now() -> str:
    return _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds")


class StudyDB:
    """One study's database. Open with :meth:`open`; use as a context manager."""

    def __init__(self, path: Path, conn: sqlite3.Connection) -> None:
        self.path, self.conn = path, conn

    @classmethod
    def open(cls, path: Path | str, create: bool = True) -> StudyDB:
        """Open (or create) the database at ``path``; refuses newer schemas and non-study files."""
        p = Path(path)
        if not create and not p.is_file():
            raise StudyDBError(f"no study database at {p}; run `cosurgeon study run --db {p} ...` first")
        p.parent.mkdir(parents=True, exist_ok=True)
        try:
            conn = sqlite3.connect(p, timeout=30.0)
            conn.execute("PRAGMA journal_mode=WAL")
            conn.execute("PRAGMA synchronous=FULL")
            conn.execute("PRAGMA foreign_keys=ON")
            tables = {r[0] for r in conn.execute("SELECT name FROM sqlite_master WHERE type='table'")}
        except sqlite3.DatabaseError as exc:
            raise StudyDBError(f"{p} is not a readable study database ({exc}); pass another --db") from None
        if tables and "meta" not in tables:
            conn.close()
            raise StudyDBError(f"{p} is an SQLite file but not a cosurgeon study; pass another --db")
        if "meta" in tables:
            row = conn.execute("SELECT value FROM meta WHERE key='schema_version'").fetchone()
            version = int(row[0]) if row else 0
            if version > SCHEMA_VERSION:
                conn.close()
                raise StudyDBError(
                    f"{p} has study schema version {version}; this cosurgeon reads up to {SCHEMA_VERSION}: upgrade "
                    "cosurgeon"
                )
            if version < SCHEMA_VERSION:
                conn.close()
                raise StudyDBError(
                    f"{p} has study schema version {version}, which counted a trial placed after a failure as a "
                    f"success and has no hand path; this cosurgeon reads version {SCHEMA_VERSION} only: run the study "
                    "again with another --db (an older cosurgeon still reads this one)"
                )
        with conn:
            conn.executescript(_SCHEMA)
            conn.execute("INSERT OR IGNORE INTO meta VALUES ('schema_version', ?)", (str(SCHEMA_VERSION),))
        return cls(p, conn)

    def __enter__(self) -> StudyDB:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        """Close the connection."""
        self.conn.close()

    # ------------------------------------------------------------------ meta
    def meta(self) -> dict[str, str]:
        """All meta entries."""
        return dict(self.conn.execute("SELECT key, value FROM meta").fetchall())

    def get_meta_json(self, key: str) -> Any:
        """The meta entry ``key`` decoded from JSON; None when there is none."""
        row = self.conn.execute("SELECT value FROM meta WHERE key = ?", (key,)).fetchone()
        return None if row is None else json.loads(row[0])

    def set_meta_json(self, key: str, value: Any) -> None:
        """Store ``value`` as JSON under the meta entry ``key`` (replacing it), in one transaction. Not for the
        entries :meth:`bind` writes."""
        if key in ("protocol", "seed", "created_utc", "config", "versions", "schema_version"):
            raise ConfigError(f"the meta entry {key!r} is the study's own; bind() writes it")
        with self.conn:
            self.conn.execute("INSERT OR REPLACE INTO meta VALUES (?, ?)", (key, json.dumps(value, default=str)))

    def bind(self, protocol: str, seed: int, config: dict[str, Any], versions: dict[str, str]) -> None:
        """Record which study this database holds, or check that a resumed run is the same study."""
        m = self.meta()
        if "protocol" in m:
            if m["protocol"] != protocol or int(m["seed"]) != seed:
                raise StudyDBError(
                    f"{self.path} holds the {m['protocol']!r} study with seed {m['seed']}; resume it with the same "
                    "--protocol and --seed, or pass another --db"
                )
            return
        with self.conn:
            self.conn.executemany(
                "INSERT INTO meta VALUES (?, ?)",
                [
                    ("protocol", protocol),
                    ("seed", str(seed)),
                    ("created_utc", _now()),
                    ("config", json.dumps(config)),
                    ("versions", json.dumps(versions)),
                ],
            )

    # ---------------------------------------------------------- participants
    def add_participant(
        self, participant: int, seed: int, kind: str, params: dict[str, Any], block_order: list[dict[str, Any]]
    ) -> None:
        """Register a participant (idempotent)."""
        with self.conn:
            self.conn.execute(
                "INSERT OR IGNORE INTO participants VALUES (?, ?, ?, ?, ?)",
                (participant, seed, kind, json.dumps(params), json.dumps(block_order)),
            )

    def participants(self) -> list[dict[str, Any]]:
        """All participants, with their parameters and realised block order."""
        rows = self.conn.execute(
            "SELECT participant, seed, kind, params, block_order FROM participants ORDER BY participant"
        ).fetchall()
        return [
            {"participant": p, "seed": s, "kind": k, "params": json.loads(pa), "block_order": json.loads(bo)}
            for p, s, k, pa, bo in rows
        ]

    # ---------------------------------------------------------------- trials
    def trials(self, participant: int | None = None) -> list[dict[str, Any]]:
        """Stored trials (all, or one participant's), in order."""
        q = f"SELECT {', '.join(TRIAL_COLUMNS)} FROM trials"
        args: tuple[Any, ...] = ()
        if participant is not None:
            q += " WHERE participant = ?"
            args = (participant,)
        rows = self.conn.execute(q + " ORDER BY participant, trial_index", args).fetchall()
        return [dict(zip(TRIAL_COLUMNS, r, strict=True)) for r in rows]

    def commit_trial(
        self,
        record: TrialRecord | Mapping[str, Any],
        events: Sequence[Mapping[str, Any]],
        network: Mapping[str, Any] | None = None,
    ) -> None:
        """Insert one trial and its events in a single transaction (the unit that survives a crash).

        ``record`` is the trial's :class:`~cosurgeon.study.records.TrialRecord`, or a row as :meth:`trials` reads
        it (e.g. a synthetic one; :meth:`TrialRecord.from_row`). Its ``created_utc`` is set to now. ``network``: the
        measurements of a remote trial (``transport`` and :data:`NETWORK_COLUMNS`), stored in the same transaction;
        None (every local trial): none.
        """
        rec = record if isinstance(record, TrialRecord) else TrialRecord.from_row(record)
        net_row = None
        if network is not None:
            missing = [c for c in ("transport", *NETWORK_COLUMNS) if c not in network]
            if missing:
                raise ConfigError(f"network measurements lack {', '.join(missing)}")
            net_row = (
                rec.participant,
                rec.trial_index,
                str(network["transport"]),
                *(network[c] for c in NETWORK_COLUMNS),
                _now(),
            )
        with self.conn:
            self.conn.execute(
                f"INSERT INTO trials ({', '.join(TRIAL_COLUMNS)}) VALUES ({', '.join('?' * len(TRIAL_COLUMNS))})",
                dataclasses.replace(rec, created_utc=_now()).values(),
            )
            if net_row is not None:
                self.conn.execute(f"INSERT INTO network VALUES ({', '.join('?' * len(net_row))})", net_row)
            self.conn.executemany(
                "INSERT INTO events VALUES (?, ?, ?, ?, ?)",
                [
                    (
                        rec.participant,
                        rec.trial_index,
                        float(e.get("time", 0.0)),
                        str(e.get("kind")),
                        json.dumps({k: v for k, v in e.items() if k not in ("time", "kind")}, default=str),
                    )
                    for e in events
                ],
            )

    def network(self, participant: int | None = None) -> list[dict[str, Any]]:
        """The network measurements of remote trials (all, or one participant's), by participant and trial."""
        cols = ("participant", "trial_index", "transport", *NETWORK_COLUMNS, "created_utc")
        q = f"SELECT {', '.join(cols)} FROM network"
        args: tuple[Any, ...] = ()
        if participant is not None:
            q += " WHERE participant = ?"
            args = (participant,)
        rows = self.conn.execute(q + " ORDER BY participant, trial_index", args).fetchall()
        return [dict(zip(cols, r, strict=True)) for r in rows]

    # -------------------------------------------------------- questionnaires
    def questionnaire_block(self, participant: int, block: int) -> dict[str, Any]:
        """The stored block ``block`` of a person, checked to be one that may get a questionnaire.

        Refuses (:class:`ConfigError`) an unknown participant, a simulated one (subjective data are only entered by
        people) and a block index outside the participant's stored block order.
        """
        row = self.conn.execute(
            "SELECT kind, block_order FROM participants WHERE participant = ?", (participant,)
        ).fetchone()
        if row is None:
            known = [r[0] for r in self.conn.execute("SELECT participant FROM participants ORDER BY participant")]
            listed = ", ".join(map(str, known[:20])) + (", ..." if len(known) > 20 else "") if known else "none"
            raise ConfigError(
                f"no participant {participant} in {self.path} (participants: {listed}); check the participant id"
            )
        kind, order = row[0], json.loads(row[1])
        if kind == "simulated":
            raise ConfigError(
                f"participant {participant} is simulated; questionnaires hold subjective data, which are only entered "
                "by people, never generated"
            )
        if kind != "person":
            raise ConfigError(
                f"participant {participant} has kind {kind!r}; questionnaires are only stored for kind 'person'"
            )
        if isinstance(block, bool) or not isinstance(block, int) or not 0 <= block < len(order):
            raise ConfigError(
                f"participant {participant} has no block {block!r}; their stored block order has blocks "
                f"0..{len(order) - 1}"
            )
        return dict(order[block])

    def add_questionnaire(self, participant: int, block: int, instrument: str, answers: dict[str, Any]) -> None:
        """Store one questionnaire a person filled in after ``block``, in one transaction.

        ``answers`` is stored as JSON (NaN and inf refused). The checks of :meth:`questionnaire_block` apply: unknown
        and simulated participants and unknown blocks are refused.
        """
        self.questionnaire_block(participant, block)
        if not isinstance(instrument, str) or not instrument.strip():
            raise ConfigError(f"questionnaire instrument must be a non-empty name, got {instrument!r}")
        if not isinstance(answers, dict):
            raise ConfigError(f"questionnaire answers must be a dict, got {type(answers).__name__}")
        try:
            encoded = json.dumps(answers, allow_nan=False)
        except (TypeError, ValueError) as exc:
            raise ConfigError(
                f"questionnaire answers are not storable as JSON ({exc}); pass plain numbers and text"
            ) from None
        with self.conn:
            self.conn.execute(
                "INSERT INTO questionnaires VALUES (?, ?, ?, ?, ?)", (participant, block, instrument, encoded, _now())
            )

    def questionnaires(self, participant: int | None = None) -> list[dict[str, Any]]:
        """Stored questionnaires (all, or one participant's), by participant, block, then entry; answers decoded."""
        q = "SELECT participant, block, instrument, answers, created_utc FROM questionnaires"
        args: tuple[Any, ...] = ()
        if participant is not None:
            q += " WHERE participant = ?"
            args = (participant,)
        rows = self.conn.execute(q + " ORDER BY participant, block, rowid", args).fetchall()
        return [
            {"participant": p, "block": b, "instrument": i, "answers": json.loads(a), "created_utc": c}
            for p, b, i, a, c in rows
        ]

    def questionnaire_table(self) -> list[dict[str, Any]]:
        """Every stored questionnaire as flat rows, joined to the mode of its block in the participant's block order.

        The columns are :data:`cosurgeon.study.questionnaire.TABLE_COLUMNS`; see
        :func:`cosurgeon.study.questionnaire.questionnaire_rows` for the rows each instrument gives.
        """
        from cosurgeon.study.questionnaire import questionnaire_rows

        orders = {p["participant"]: p["block_order"] for p in self.participants()}
        return questionnaire_rows(self.questionnaires(), orders)
