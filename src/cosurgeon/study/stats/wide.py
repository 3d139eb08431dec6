"""Long-format study data in, the complete subjects x conditions table out: validation, averaging of repeated trials
and listwise deletion, each recorded in a note; and the reading of a study CSV."""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path
from typing import Any

import numpy as np

from cosurgeon.errors import ConfigError, optional_imports
from cosurgeon.study.stats.samples import MIN_SUBJECTS

with optional_imports("study", what="study statistics"):
    import pandas as pd


def _names(items: Iterable[Any], limit: int = 8) -> str:
    items = [str(i) for i in items]
    shown = ", ".join(f"'{i}'" for i in items[:limit])
    return shown + (f", ... ({len(items) - limit} more)" if len(items) > limit else "")


def _rows(positions: Iterable[int], limit: int = 8) -> str:
    rows = [str(int(p) + 1) for p in positions]  # 1-based data rows, header excluded
    return ", ".join(rows[:limit]) + (f", ... ({len(rows) - limit} more)" if len(rows) > limit else "")


def _one_line(text: str) -> str:
    return " ".join(str(text).split())


def _check_columns(df: pd.DataFrame, dv: str, within: str, subject: str) -> None:
    """Refuse anything but a non-empty DataFrame holding three distinct, named columns."""
    if not isinstance(df, pd.DataFrame):
        raise ConfigError(
            f"expected a pandas DataFrame in long format (one row per measurement), got {type(df).__name__}"
        )
    for role, name in (("dv", dv), ("within", within), ("subject", subject)):
        if not isinstance(name, str) or not name:
            raise ConfigError(f"{role} must be a column name (a non-empty string), got {name!r}")
    if len({dv, within, subject}) < 3:
        raise ConfigError(
            f"dv, within and subject must name three different columns, got {dv!r}, {within!r}, {subject!r}"
        )
    columns = [str(c) for c in df.columns]
    missing = [c for c in (dv, within, subject) if c not in columns]
    if missing:
        raise ConfigError(
            f"column(s) {_names(missing)} not in the data; available columns: {_names(columns, limit=30)}; "
            "pass dv=, within= and subject= with names from that list"
        )
    if df.shape[0] == 0:
        raise ConfigError("the data have no rows; add one row per subject, condition and measurement")


def _labelled(df: pd.DataFrame, dv: str, within: str, subject: str) -> pd.DataFrame:
    """The columns ``subject``, ``condition`` and ``y`` of ``df``, the labels as one-line strings (none empty)."""
    data = df.loc[:, [subject, within, dv]].reset_index(drop=True)
    data.columns = ["subject", "condition", "y"]
    for col, role, name in (("subject", "subject", subject), ("condition", "condition", within)):
        empty = np.flatnonzero(data[col].isna().to_numpy())
        if empty.size:
            raise ConfigError(
                f"column '{name}' is empty in data row(s) {_rows(empty)}; fill in the {role} label or delete those rows"
            )
    data["subject"] = data["subject"].map(lambda v: _one_line(str(v)))
    data["condition"] = data["condition"].map(lambda v: _one_line(str(v)))
    return data


def _numeric(data: pd.DataFrame, dv: str, notes: list[str]) -> pd.DataFrame:
    """``data`` with ``y`` as floats: non-numbers and infinities refused, empty rows dropped (and noted)."""
    raw = data["y"]
    blank = raw.map(lambda v: isinstance(v, str) and not v.strip()).to_numpy(dtype=bool)
    raw = raw.mask(blank)
    values = pd.to_numeric(raw, errors="coerce")
    bad = np.flatnonzero((values.isna() & raw.notna()).to_numpy())
    if bad.size:
        examples = _names(raw.iloc[bad[:3]].tolist())
        raise ConfigError(
            f"column '{dv}' must be numeric but data row(s) {_rows(bad)} hold non-numbers (e.g. {examples}); "
            "fix those cells or pass the right column as dv"
        )
    y = values.to_numpy(dtype=np.float64)
    infinite = np.flatnonzero(np.isinf(y))
    if infinite.size:
        raise ConfigError(f"column '{dv}' is infinite in data row(s) {_rows(infinite)}; fix or delete those rows")
    empty = np.flatnonzero(np.isnan(y))
    data["y"] = y
    if empty.size:
        notes.append(f"dropped {empty.size} row(s) with an empty '{dv}' (data rows {_rows(empty)})")
        data = data.drop(index=data.index[empty])
        if data.shape[0] == 0:
            raise ConfigError(f"column '{dv}' has no values; fill it in")
    return data


def _cell_means(data: pd.DataFrame, within: str, notes: list[str]) -> tuple[pd.DataFrame, list[Any]]:
    """The subjects x conditions table of cell means (repeated rows averaged, and noted) and the conditions."""
    conditions = list(pd.unique(data["condition"]))
    if len(conditions) < 2:
        raise ConfigError(
            f"column '{within}' has {len(conditions)} condition ({_names(conditions)}); need at least 2 to compare; "
            "check that within= names the condition (control mode) column"
        )
    subjects = list(pd.unique(data["subject"]))

    grouped = data.groupby(["subject", "condition"], sort=False)["y"]
    counts = grouped.size()
    repeated = counts[counts > 1]
    if len(repeated):
        cells = [f"{s}/{c} x{int(m)}" for (s, c), m in repeated.items()]
        notes.append(
            f"averaged {int(repeated.sum())} rows into {len(repeated)} subject/condition cell(s) that had more than "
            f"one row (e.g. repeated trials): {', '.join(cells[:8])}" + (" ..." if len(cells) > 8 else "")
        )
    return grouped.mean().unstack("condition").reindex(index=subjects, columns=conditions), conditions


def _complete(wide: pd.DataFrame, conditions: list[Any], notes: list[str]) -> pd.DataFrame:
    """``wide`` without the subjects that lack a condition (noted); at least :data:`MIN_SUBJECTS` must remain."""
    incomplete = wide.index[wide.isna().any(axis=1)]
    if len(incomplete):
        detail = [f"{s} (missing {', '.join(c for c in conditions if pd.isna(wide.loc[s, c]))})" for s in incomplete]
        complete = wide.shape[0] - len(incomplete)
        if complete < MIN_SUBJECTS:
            raise ConfigError(
                f"only {complete} subject(s) have a value for every condition, need at least {MIN_SUBJECTS}; "
                f"incomplete: {'; '.join(detail[:8])}; add the missing measurements or drop the conditions they lack"
            )
        notes.append(
            f"dropped {len(incomplete)} subject(s) without a value for every condition (the within-subject tests "
            f"need complete subjects; all tests use the same {complete}): {'; '.join(detail[:8])}"
            + (" ..." if len(detail) > 8 else "")
        )
        wide = wide.drop(index=incomplete)
    elif wide.shape[0] < MIN_SUBJECTS:
        raise ConfigError(
            f"only {wide.shape[0]} subject(s) in the data, need at least {MIN_SUBJECTS} (Shapiro-Wilk's minimum)"
        )
    return wide


def to_wide(df: pd.DataFrame, dv: str, within: str, subject: str) -> tuple[pd.DataFrame, list[str]]:
    """Validate long-format study data and reshape it to one row per subject and one column per condition.

    Conditions and subjects keep their order of first appearance; labels become strings. Rows are referred to by
    their 1-based position in ``df`` (for a CSV, the line number minus the header line).

    Args:
        df: long-format data, one row per measurement.
        dv: name of the numeric dependent-variable column (e.g. completion time [s]).
        within: name of the condition column (e.g. control mode: SUP, SEG-S, FC).
        subject: name of the participant column.

    Returns:
        The complete subjects x conditions table and the notes on what was averaged or dropped.

    Raises:
        ConfigError: missing columns, a non-numeric or infinite dv, empty labels, fewer than 2 conditions, or fewer
            than :data:`MIN_SUBJECTS` subjects with a value for every condition.
    """
    _check_columns(df, dv, within, subject)
    notes: list[str] = []
    data = _numeric(_labelled(df, dv, within, subject), dv, notes)
    wide, conditions = _cell_means(data, within, notes)
    wide = _complete(wide, conditions, notes)
    wide.index.name, wide.columns.name = subject, within
    return wide.astype(np.float64), notes


def read_study_csv(path: str | Path) -> pd.DataFrame:
    """Read a long-format study CSV (header row, comma-separated, UTF-8).

    Raises:
        ConfigError: the file is missing, not a file, unreadable, empty, not UTF-8, or not parseable as CSV.
    """
    p = Path(path)
    if not p.exists():
        raise ConfigError(f"study data file not found: {p}; check the path (relative to {Path.cwd()})")
    if not p.is_file():
        raise ConfigError(f"{p} is not a file; pass the path of a CSV file")
    try:
        return pd.read_csv(p)
    except UnicodeDecodeError:
        raise ConfigError(
            f"cannot read {p}: it is not UTF-8 text; export it as a UTF-8 CSV with a header row"
        ) from None
    except pd.errors.EmptyDataError:
        raise ConfigError(f"{p} is empty; it needs a header row and one row per measurement") from None
    except pd.errors.ParserError as exc:
        reason = _one_line(str(exc).splitlines()[0] if str(exc) else "parse error")
        raise ConfigError(
            f"cannot parse {p} as CSV ({reason}); every row needs as many comma-separated fields as the header"
        ) from None
    except OSError as exc:
        raise ConfigError(f"cannot open {p}: {exc.strerror or exc}; check that the file is readable") from None
