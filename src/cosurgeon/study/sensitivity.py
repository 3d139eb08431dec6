"""Sensitivity of shared control to the interference distances of eq. (2), ``d_min`` and ``d_max``.

The paper gives no values for them. :func:`band_sweep` reruns the SUP trials of a fixed-length protocol (the dVRK
study's four SUP conditions per participant) for every valid ``(d_min, d_max)`` pair of a grid, with the same
simulated participants and trial seeds that ``cosurgeon study run`` would use, and summarises each cell with the
paper's metrics (:mod:`cosurgeon.study.metrics`): success, placed, timeouts, the Kaplan-Meier median completion time
and the human contribution. ``cosurgeon study sensitivity`` is the command; it writes a JSON record, a Markdown table
and a heat map.
"""

from __future__ import annotations

import dataclasses
import json
import math
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from cosurgeon.errors import ConfigError, optional_imports

if TYPE_CHECKING:
    from cosurgeon.agents.policy import Policy
    from cosurgeon.backend import Backend
    from cosurgeon.control.controller import SharedControlConfig
    from cosurgeon.operators.simulated import SurgeonFactory

__all__ = ["band_sweep", "write_band_sweep"]


def _cell_job(args: tuple[float, float, list[dict[str, Any]], Callable[[Any], Any], Any, Any]) -> list[dict[str, Any]]:
    d_min, d_max, slots, make_agent, config, factory = args
    from cosurgeon.study.metrics import trial_metrics
    from cosurgeon.trial.loop import run_trial

    cfg = dataclasses.replace(config, d_min=d_min, d_max=d_max)
    rows = []
    for s in slots:
        spec = s["spec"]
        r = run_trial(
            factory(s["params"]), make_agent(cfg), spec.mode, spec.target, spec.obstacle, seed=s["seed"], config=cfg
        )
        m = trial_metrics(r)
        rows.append(
            {
                "d_min": d_min,
                "d_max": d_max,
                "participant": s["participant"],
                "condition": f"{spec.target}/{spec.obstacle}",
                "placed": m.placed,
                "success": m.success,
                "status": m.status,
                "completion_time": m.completion_time,
                "human_contribution": m.human_contribution,
                "k_alpha_mean": m.k_alpha_mean,
            }
        )
    return rows


def _cell_label(index: int, job: tuple[Any, ...]) -> str:
    """A grid cell in error messages: ``"d_min 5 mm, d_max 20 mm"``."""
    return f"d_min {job[0] * 1000:g} mm, d_max {job[1] * 1000:g} mm"


def band_sweep(
    d_mins: Sequence[float],
    d_maxs: Sequence[float],
    make_agent: Callable[[SharedControlConfig], Policy],
    config: SharedControlConfig,
    participants: int = 6,
    seed: int = 0,
    protocol: str = "dvrk",
    mode: str = "sup",
    workers: int = 1,
    surgeons: SurgeonFactory | None = None,
    backend: Backend | None = None,
) -> list[dict[str, Any]]:
    """One row per valid ``(d_min, d_max)`` cell of the grid (``d_min < d_max``), in metres.

    Args:
        d_mins, d_maxs: the grid [m].
        make_agent: ``(SharedControlConfig) -> Policy``; picklable when ``workers > 1``.
        config: the other shared-control settings (``SharedControlConfig``).
        participants, seed: the simulated participants (as ``cosurgeon study run --participants N --seed S``).
        protocol: a fixed-length protocol (``dvrk``).
        mode: the blended mode whose trials are rerun (``sup`` or ``seg-s``).
        workers: local processes, one grid cell at a time each (1: in this process), when no ``backend`` is given.
        surgeons: a :class:`~cosurgeon.operators.simulated.SurgeonFactory` (default: the documented model).
        backend: where the cells run (:mod:`cosurgeon.backend`); default a local backend with ``workers``
            processes, closed on return. The results do not depend on it.

    Returns:
        Per cell: ``d_min``, ``d_max`` [m], ``trials``, ``success_rate``, ``placed_rate``, ``timeouts``,
        ``km_median_s`` (None when not reached), ``human_contribution_m`` (mean) and ``k_alpha_mean``.

    Raises:
        ConfigError: no valid cell, a distance that is not finite and >= 0, or a mode without a blend.
    """
    from cosurgeon.operators.simulated import SurgeonFactory
    from cosurgeon.study.metrics import kaplan_meier
    from cosurgeon.study.protocol import get_protocol
    from cosurgeon.study.runner import planned_trials

    if mode not in ("sup", "seg-s"):
        raise ConfigError(f"mode {mode!r} has no blended law; use sup or seg-s")
    for d in (*d_mins, *d_maxs):
        if not (math.isfinite(d) and d >= 0):
            raise ConfigError(f"interference distances must be finite and >= 0 [m], got {d}")
    cells = [(lo, hi) for lo in d_mins for hi in d_maxs if lo < hi]
    if not cells:
        raise ConfigError("no grid cell has d_min < d_max; give some d_max above some d_min")
    factory = surgeons if surgeons is not None else SurgeonFactory()
    slots = [s for s in planned_trials(get_protocol(protocol), seed, participants) if s["spec"].mode == mode]
    jobs = [(lo, hi, slots, make_agent, config, factory) for lo, hi in cells]
    if backend is None:
        from cosurgeon.backend import LocalBackend

        with LocalBackend(workers) as own:
            per_cell = own.map(_cell_job, jobs, desc="sensitivity sweep", label=_cell_label)
    else:
        per_cell = backend.map(_cell_job, jobs, desc="sensitivity sweep", label=_cell_label)
    out = []
    for (lo, hi), rows in zip(cells, per_cell, strict=True):
        km = kaplan_meier([r["completion_time"] for r in rows], [r["placed"] for r in rows])
        out.append(
            {
                "d_min": lo,
                "d_max": hi,
                "trials": len(rows),
                "success_rate": float(np.mean([r["success"] for r in rows])),
                "placed_rate": float(np.mean([r["placed"] for r in rows])),
                "timeouts": sum(r["status"] == "timeout" for r in rows),
                "km_median_s": km.median,
                "human_contribution_m": float(np.mean([r["human_contribution"] for r in rows])),
                "k_alpha_mean": float(np.mean([r["k_alpha_mean"] for r in rows])),
                "trials_detail": rows,
            }
        )
    return out


def write_band_sweep(cells: list[dict[str, Any]], out: Path, record: dict[str, Any]) -> list[Path]:
    """Write ``sensitivity.json`` (with ``record``: config, seed, versions), ``sensitivity.md`` and a heat map of the
    success rate (``sensitivity.png``/``.svg``) into ``out``; returns the paths."""
    with optional_imports("study", what="the sensitivity heat map"):
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

    out.mkdir(parents=True, exist_ok=True)
    (out / "sensitivity.json").write_text(json.dumps({**record, "cells": cells}, indent=1, default=str) + "\n")
    lines = [
        "| d_min [mm] | d_max [mm] | trials | success | placed | timeouts | KM median [s] | human contribution [m] |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for c in cells:
        km = "not reached" if c["km_median_s"] is None else f"{c['km_median_s']:.1f}"
        lines.append(
            f"| {1000 * c['d_min']:.0f} | {1000 * c['d_max']:.0f} | {c['trials']} | {c['success_rate']:.2f} | "
            f"{c['placed_rate']:.2f} | {c['timeouts']} | {km} | {c['human_contribution_m']:.3f} |"
        )
    (out / "sensitivity.md").write_text("\n".join(lines) + "\n")
    lows = sorted({c["d_min"] for c in cells})
    highs = sorted({c["d_max"] for c in cells})
    panels = [
        ("success_rate", "SUP success rate", (0.0, 1.0), "{:.2f}"),
        ("km_median_s", "SUP Kaplan-Meier median [s]", None, "{:.1f}"),
        ("human_contribution_m", "human contribution [m]", None, "{:.2f}"),
    ]
    fig, axes = plt.subplots(1, len(panels), figsize=(4.0 * len(panels), 3.4))
    for ax, (key, label, limits, fmt) in zip(axes, panels, strict=True):
        grid = np.full((len(lows), len(highs)), np.nan)
        for c in cells:
            v = c[key]
            grid[lows.index(c["d_min"]), highs.index(c["d_max"])] = np.nan if v is None else float(v)
        lo, hi = limits if limits is not None else (np.nanmin(grid), np.nanmax(grid))
        im = ax.imshow(grid, vmin=lo, vmax=hi if hi > lo else lo + 1e-9, cmap="viridis", origin="lower")
        ax.set_xticks(range(len(highs)), [f"{1000 * h:.0f}" for h in highs])
        ax.set_yticks(range(len(lows)), [f"{1000 * lo_:.0f}" for lo_ in lows])
        ax.set_xlabel("$D_{max}$ [mm]")
        ax.set_ylabel("$D_{min}$ [mm]")
        mid = 0.5 * (lo + hi)
        for i in range(len(lows)):
            for j in range(len(highs)):
                if math.isfinite(grid[i, j]):
                    colour = "w" if grid[i, j] < mid else "k"
                    ax.text(j, i, fmt.format(grid[i, j]), ha="center", va="center", color=colour)
        fig.colorbar(im, ax=ax, label=label, shrink=0.85)
    fig.tight_layout()
    paths = [out / "sensitivity.png", out / "sensitivity.svg"]
    for p in paths:
        fig.savefig(p, dpi=200)
    plt.close(fig)
    return [out / "sensitivity.json", out / "sensitivity.md", *paths]
