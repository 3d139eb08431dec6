"""Validation of the statistics' inputs: a sample (n,), named groups, or a subjects x conditions table (n, k)."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from cosurgeon.errors import ConfigError, optional_imports

with optional_imports("study", what="study statistics"):
    import pandas as pd

MIN_SUBJECTS = 3  # scipy.stats.shapiro needs at least 3 observations per condition


def _as_sample(x: ArrayLike, name: str, min_n: int) -> NDArray[np.float64]:
    try:
        v = np.asarray(x, dtype=np.float64)
    except (TypeError, ValueError):
        raise ConfigError(f"{name} must be numbers; convert it to a numeric array first") from None
    if v.ndim != 1:
        raise ConfigError(f"{name} must be one-dimensional, got shape {v.shape}")
    if not np.all(np.isfinite(v)):
        raise ConfigError(f"{name} contains NaN or inf; remove the missing values first")
    if v.size < min_n:
        raise ConfigError(f"{name} has {v.size} value(s); this needs at least {min_n}")
    return v


def _as_groups(groups: Mapping[str, ArrayLike]) -> tuple[list[str], list[NDArray[np.float64]]]:
    if not isinstance(groups, Mapping):
        raise ConfigError(f"groups must be a mapping of condition name to values, got {type(groups).__name__}")
    if len(groups) < 2:
        raise ConfigError(f"need at least 2 groups to compare, got {len(groups)}")
    names = [str(k) for k in groups]
    samples = [_as_sample(v, f"group '{k}'", min_n=2) for k, v in zip(names, groups.values(), strict=True)]
    return names, samples


def _as_matrix(
    data: ArrayLike | pd.DataFrame, conditions: Sequence[str] | None = None
) -> tuple[NDArray[np.float64], list[str]]:
    """Validate a within-subject table: rows are subjects, columns conditions."""
    if isinstance(data, pd.DataFrame):
        names = [str(c) for c in data.columns]
        raw: Any = data.to_numpy()
    else:
        raw = data
        names = []
    try:
        x = np.asarray(raw, dtype=np.float64)
    except (TypeError, ValueError):
        raise ConfigError("the subjects x conditions table must be numbers; convert it first") from None
    if x.ndim != 2 or x.shape[1] < 2:
        raise ConfigError(f"expected a (subjects, conditions) table with at least 2 conditions, got shape {x.shape}")
    if x.shape[0] < 2:
        raise ConfigError(f"need at least 2 subjects for a within-subject test, got {x.shape[0]}")
    if not np.all(np.isfinite(x)):
        raise ConfigError(
            "the subjects x conditions table has NaN or inf; drop incomplete subjects first (see to_wide)"
        )
    if conditions is not None:
        names = [str(c) for c in conditions]
    if not names:
        names = [f"c{j + 1}" for j in range(x.shape[1])]
    if len(names) != x.shape[1]:
        raise ConfigError(f"got {len(names)} condition names for {x.shape[1]} columns; pass one name per column")
    if len(set(names)) != len(names):
        raise ConfigError(f"condition names must be unique, got {names}")
    return x, names
