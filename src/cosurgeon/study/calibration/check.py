"""Is a calibration stale? Re-simulate some of its stored draws with the installed model and measure the drift.

A calibration file is a posterior fitted to simulations of the model as it was then. Its simulations are stored: the
cache beside it (``<file>.sims.jsonl``: each draw's knobs, seed and FC statistics) and its posterior predictive check
(each check draw's knobs and statistics; their seeds follow from the calibration's seed, as
:func:`~cosurgeon.study.calibration.fit.calibrate` draws them). The simulations are seeded, so the installed model
re-simulates a stored draw to the very same statistics unless the model changed: :func:`check_calibration` re-runs
``draws`` of them and reports, per summary statistic, the largest drift relative to the stored value.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from cosurgeon.errors import ConfigError
from cosurgeon.study.calibration.fit import _read_cache
from cosurgeon.study.calibration.knobs import _KNOB_NAMES
from cosurgeon.study.calibration.result import Calibration, CalibrationError
from cosurgeon.study.calibration.simulation import _design, _sim_item

if TYPE_CHECKING:
    from cosurgeon.backend import Backend

__all__ = ["DEFAULT_TOLERANCE", "check_calibration", "stored_draws"]

#: The largest relative drift of a statistic that still counts as the same model. The simulations are seeded and
#: deterministic, so an unchanged model drifts by 0; the tolerance leaves room for floating-point differences between
#: machines and library builds.
DEFAULT_TOLERANCE = 0.01


def stored_draws(cal: Calibration, path: Path, cache: Path | None = None) -> tuple[str, list[dict[str, Any]], int]:
    """The stored simulations of a calibration: ``(source, draws, people)``, each draw ``index``, ``theta``,
    ``seed``, ``stats``.

    ``source`` is ``cache`` (the simulations it was trained on, ``cache`` or ``<path>.sims.jsonl``, when present and
    holding this calibration's design) or ``check`` (its posterior predictive check, seeds recomputed).
    """
    protocol, reading = cal.protocol, str(cal.config.get("reading", "transfer"))
    cache = cache or path.with_name(path.name + ".sims.jsonl")
    recs = _read_cache(cache, protocol, _design(reading))
    if recs:
        draws = [{"index": i, "theta": r["theta"], "seed": int(r["seed"]), "stats": r["stats"]}
                 for i, r in sorted(recs.items())]  # fmt: skip
        return "cache", draws, int(cal.config.get("people", 4))
    n = len(cal.check)
    if n == 0:
        raise CalibrationError(f"{path} stores neither simulations nor a posterior predictive check to re-simulate")
    seeds = [int(s) for s in np.random.SeedSequence([int(cal.config.get("seed", 0)), 17]).generate_state(n)]
    draws = [{"index": i, "theta": c["theta"], "seed": s, "stats": c["stats"]}
             for i, (c, s) in enumerate(zip(cal.check, seeds, strict=True))]  # fmt: skip
    return "check", draws, int(cal.config.get("check_people", 6))


def _drift(stored: float | None, new: float | None) -> float:
    """Relative drift of one statistic (0 when both are missing; inf when only one is)."""
    a = None if stored is None or not math.isfinite(float(stored)) else float(stored)
    b = None if new is None or not math.isfinite(float(new)) else float(new)
    if a is None or b is None:
        return 0.0 if a is b else math.inf
    return abs(b - a) / max(abs(a), 1e-9)


def check_calibration(
    path: Path,
    draws: int = 2,
    tolerance: float = DEFAULT_TOLERANCE,
    cache: Path | None = None,
    backend: Backend | None = None,
) -> dict[str, Any]:
    """Re-simulate ``draws`` stored draws of the calibration at ``path`` with the installed model.

    The draws are spread evenly over the stored ones (the first, the last, and between), so the check is the same on
    every run.

    Returns:
        JSON: ``source`` (``cache`` or ``check``), the draws re-simulated (each stored and new statistics),
        ``drift`` per statistic (the largest relative drift over the draws), ``max_drift``, ``tolerance`` and
        ``stale`` (any drift above the tolerance).

    Raises:
        CalibrationError: the file is missing or invalid, or stores nothing to re-simulate.
        ConfigError: ``draws`` below 1 or a negative tolerance.
    """
    if draws < 1 or not (math.isfinite(tolerance) and tolerance >= 0):
        raise ConfigError(f"draws must be at least 1 and the tolerance at least 0, got {draws} and {tolerance}")
    path = Path(path)
    cal = Calibration.load(path)
    source, stored, people = stored_draws(cal, path, cache)
    pick = sorted({round(float(x)) for x in np.linspace(0, len(stored) - 1, min(draws, len(stored)))})
    chosen = [stored[i] for i in pick]
    reading = str(cal.config.get("reading", "transfer"))
    attempts = int(cal.config.get("attempts", 3))
    items = [(d["index"], [float(d["theta"][k]) for k in _KNOB_NAMES], d["seed"]) for d in chosen]
    if backend is None:
        new = [_sim_item(cal.protocol, people, attempts, it, reading) for it in items]
    else:
        from cosurgeon.study.calibration.simulation import _sim_call

        new = backend.map(_sim_call(cal.protocol, people, attempts, reading), items, desc=f"check {path.name}")
    stats: Sequence[str] = list(cal.target.get("stats", []))
    rows = [{"index": d["index"], "seed": d["seed"], "stored": {s: d["stats"].get(s) for s in stats},
             "new": {s: _finite(n["stats"].get(s)) for s in stats}}
            for d, n in zip(chosen, new, strict=True)]  # fmt: skip
    drift = {s: max(_drift(r["stored"][s], r["new"][s]) for r in rows) for s in stats}
    worst = max(drift.values()) if drift else 0.0
    return {"file": str(path), "protocol": cal.protocol, "source": source, "people": people,
            "stored_draws": len(stored), "draws": rows, "drift": drift, "max_drift": worst, "tolerance": tolerance,
            "stale": bool(worst > tolerance), "recorded": _recorded(cal.provenance)}  # fmt: skip


def _finite(v: Any) -> float | None:
    return float(v) if v is not None and math.isfinite(float(v)) else None


def _recorded(provenance: Mapping[str, Any]) -> dict[str, Any]:
    """What the file says it was made with: the commit and the model fingerprint's digest (absent in older files)."""
    fp = provenance.get("model_fingerprint") or {}
    return {"commit": provenance.get("commit", "not recorded"), "model": fp.get("digest", "not recorded")}
