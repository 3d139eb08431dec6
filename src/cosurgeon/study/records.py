"""One stored trial, defined once: :class:`TrialRecord` gives the ``trials`` table's DDL, its column list and its rows.

The study database (:mod:`cosurgeon.study.storage`) creates the table from :func:`trials_ddl`, selects
:data:`TRIAL_COLUMNS` and inserts a record's :meth:`TrialRecord.values`; the study runner builds one record per trial,
from the slot and the trial's :class:`~cosurgeon.study.metrics.TrialMetrics`. A column added here is added to all three;
the metric columns must match :meth:`cosurgeon.study.metrics.TrialMetrics.row` (building a record from it fails
otherwise). The order of the fields is the order of the table's columns in schema version 2: changing it, a name or a
type changes the schema (bump ``SCHEMA_VERSION``).

The column types follow the annotations: ``int`` is ``INTEGER``, ``float`` is ``REAL``, text (``str`` and the Literal
types) is ``TEXT``, and only a field that may be None is nullable. Flags are stored as 0/1, lists and dicts as JSON
text.

>>> TRIAL_COLUMNS[:3], len(TRIAL_COLUMNS), sorted(NULLABLE_COLUMNS)
(('participant', 'trial_index', 'block'), 27, ['agent_alone_placed', 'agent_alone_success'])
>>> print(trials_ddl().splitlines()[1])
    participant INTEGER NOT NULL REFERENCES participants(participant),
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:  # not at run time: importing cosurgeon.control loads SciPy, and the database needs none of it
    from cosurgeon.control.modes import Mode
    from cosurgeon.trial.log import TrialStatus

__all__ = ["NULLABLE_COLUMNS", "TRIAL_COLUMNS", "TrialRecord", "trials_ddl"]


def _references(target: str) -> Any:
    return field(metadata={"references": target})


@dataclass(frozen=True, kw_only=True)
class TrialRecord:
    """One row of the ``trials`` table: one completed trial, ``UNIQUE (participant, trial_index)``."""

    participant: int = _references("participants(participant)")
    trial_index: int
    """The trial's place in the participant's sequence (0, 1, ...)."""
    block: int
    """Index into the participant's stored block order."""
    phase: str
    """``"training"`` or ``"test"``."""
    mode: Mode
    target: str
    obstacle: str
    seed: int
    """The trial's seed (:func:`cosurgeon.study.runner.trial_seed`)."""
    status: TrialStatus
    placed: int
    """1 when the block ended on the goal peg, failures or not."""
    success: int
    """1 when placed without any failure event (the paper's success)."""
    completion_time: float
    human_input: float
    human_input_rate: float
    hand_path: float
    human_contribution: float
    clutch_time: float
    clutch_count: int
    path_length: float
    obstacle_contacts: int
    k_alpha_mean: float
    k_alpha_time: str
    """JSON: time at each k_alpha level [s]."""
    failures: str
    """JSON: the failure kinds that happened."""
    agent_alone_placed: int | None = None
    """The agent alone from the same start (None: no agent, or not run)."""
    agent_alone_success: int | None = None
    log_path: str
    """The trial's Parquet log, relative to the database."""
    created_utc: str = ""
    """When the row was stored; the database fills it in."""

    def row(self) -> dict[str, Any]:
        """The row as a dict, keys in column order (as :meth:`cosurgeon.study.storage.StudyDB.trials` reads it)."""
        return {c: getattr(self, c) for c in TRIAL_COLUMNS}

    def values(self) -> tuple[object, ...]:
        """The row's values in column order, as the database inserts them."""
        return tuple(getattr(self, c) for c in TRIAL_COLUMNS)

    @classmethod
    def from_row(cls, row: Mapping[str, Any]) -> TrialRecord:
        """A record from a stored row (:meth:`cosurgeon.study.storage.StudyDB.trials`); extra keys are ignored."""
        return cls(**{c: row[c] for c in TRIAL_COLUMNS if c in row})


# The annotations are postponed (text): the column type of each one used above.
_SQL_TYPES = {"int": "INTEGER", "float": "REAL", "str": "TEXT", "Mode": "TEXT", "TrialStatus": "TEXT"}


def _column(f: dataclasses.Field[Any]) -> tuple[str, bool]:
    """``(SQL type, nullable)`` of a field, from its annotation."""
    text = str(f.type)
    base = text.removesuffix(" | None")
    if base not in _SQL_TYPES:
        raise TypeError(f"TrialRecord.{f.name}: no SQL type for the annotation {text!r}")
    return _SQL_TYPES[base], base != text


_FIELDS = dataclasses.fields(TrialRecord)

#: The columns of the ``trials`` table, in order.
TRIAL_COLUMNS: tuple[str, ...] = tuple(f.name for f in _FIELDS)

#: The columns that may be NULL: the agent-alone outcome exists only for trials with an agent.
NULLABLE_COLUMNS: frozenset[str] = frozenset(f.name for f in _FIELDS if _column(f)[1])


def trials_ddl() -> str:
    """``CREATE TABLE IF NOT EXISTS trials (...)``: one line per column, then the uniqueness of a trial slot."""
    lines = []
    for f in _FIELDS:
        sql, nullable = _column(f)
        ref = f.metadata.get("references")
        lines.append(f"    {f.name} {sql}{'' if nullable else ' NOT NULL'}{f' REFERENCES {ref}' if ref else ''},")
    return "CREATE TABLE IF NOT EXISTS trials (\n" + "\n".join(lines) + "\n    UNIQUE (participant, trial_index)\n);"
