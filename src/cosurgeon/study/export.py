"""The trials of a study database as a long-format table: one row per trial, the input of ``cosurgeon stats``.

``cosurgeon study export`` writes :func:`export_trials`' CSV. Its columns are the stored trial columns
(:meth:`cosurgeon.study.storage.StudyDB.trials`) and ``condition``, the task condition's short code
(:func:`cosurgeon.study.protocol.condition_code`: ``co``, ``cw``, ``fo``, ``fw``).

A study with remote trials (run from a browser, ``cosurgeon web serve``) has more columns after ``condition``:
``remote`` (1 for a trial a remote participant ran, 0 otherwise) and that trial's network measurements
(:data:`cosurgeon.study.storage.NETWORK_COLUMNS`: round-trip latency p50 and p99 [ms], dropped input frames, ticks on
late input, ...; empty for a local trial). A study without remote trials is exported exactly as before.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from cosurgeon.errors import ConfigError, CosurgeonError

if TYPE_CHECKING:
    import pandas as pd

__all__ = ["PHASES", "export_frame", "export_trials", "label_remote", "trials_frame"]

#: What ``phase`` may select: every trial, or one phase's.
PHASES: tuple[str, ...] = ("all", "training", "test")


def trials_frame(rows: Sequence[Mapping[str, Any]], phase: str = "all") -> pd.DataFrame:
    """Stored trial rows as a DataFrame with a ``condition`` column, keeping only ``phase``'s trials.

    Args:
        rows: trial rows as :meth:`cosurgeon.study.storage.StudyDB.trials` returns them (at least ``phase``,
            ``target`` and ``obstacle``).
        phase: ``"all"``, ``"training"`` or ``"test"``.

    Raises:
        ConfigError: an unknown phase.
    """
    import pandas as pd

    from cosurgeon.study.protocol import condition_code

    if phase not in PHASES:
        raise ConfigError(f"unknown phase {phase!r}; use one of {', '.join(PHASES)}")
    frame = pd.DataFrame([dict(r) for r in rows])
    if phase != "all":
        frame = frame[frame["phase"] == phase].copy()
    frame["condition"] = [condition_code(t, o) for t, o in zip(frame["target"], frame["obstacle"], strict=True)]
    return frame


def label_remote(frame: pd.DataFrame, network: Sequence[Mapping[str, Any]]) -> pd.DataFrame:
    """``frame`` (trial rows) with the ``remote`` column and the network measurements of its remote trials
    (:meth:`cosurgeon.study.storage.StudyDB.network`); unchanged when ``network`` is empty (no remote trial)."""
    import pandas as pd

    from cosurgeon.study.storage import NETWORK_COLUMNS

    if not network:
        return frame
    net = pd.DataFrame([{k: r[k] for k in ("participant", "trial_index", *NETWORK_COLUMNS)} for r in network])
    net["remote"] = 1
    out = frame.merge(net, on=["participant", "trial_index"], how="left")
    out["remote"] = out["remote"].fillna(0).astype(int)
    return out[[*frame.columns, "remote", *NETWORK_COLUMNS]]


def export_frame(db_path: Path, phase: str = "all") -> pd.DataFrame:
    """The export of the study database ``db_path``: its trials (only ``phase``'s), remote trials labelled.

    Raises:
        CosurgeonError: the database holds no trial yet.
    """
    from cosurgeon.study.storage import StudyDB

    with StudyDB.open(db_path, create=False) as db:
        rows = db.trials()
        network = db.network()
    if not rows:
        raise CosurgeonError(f"{db_path} holds no trials yet; run `cosurgeon study run --db {db_path}` first")
    return label_remote(trials_frame(rows, phase), network)


def export_trials(db_path: Path, csv_path: Path, phase: str = "all") -> int:
    """Write the trials of the study database ``db_path`` (only ``phase``'s) to ``csv_path``; returns the rows written.

    Raises:
        CosurgeonError: the database holds no trial yet.
    """
    frame = export_frame(db_path, phase)
    csv_path.parent.mkdir(parents=True, exist_ok=True)
    frame.to_csv(csv_path, index=False)
    return len(frame)
