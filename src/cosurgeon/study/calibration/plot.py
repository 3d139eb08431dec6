"""The figure of a calibration's fit: posterior against prior, and the posterior predictive check against the paper."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from cosurgeon.study.calibration.knobs import KNOBS
from cosurgeon.study.calibration.result import Calibration

__all__ = ["plot_calibration"]


def plot_calibration(cal: Calibration, out: Path) -> Path:
    """The calibration's fit as a figure: each knob's posterior against its prior range, and each FC statistic of
    the posterior predictive check (one point per check draw) against the paper's value. PNG or PDF by suffix."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    stats = list(cal.target["stats"])
    fig, axes = plt.subplots(2, max(len(KNOBS), len(stats)), figsize=(2.4 * max(len(KNOBS), len(stats)), 4.6),
                             dpi=150)  # fmt: skip
    for ax, k in zip(axes[0], KNOBS, strict=False):
        ax.hist(np.log10(cal.samples[k.name]), bins=25, range=(math.log10(k.low), math.log10(k.high)), color="#0072B2")
        ax.set_xlabel(f"log10 {k.name}", fontsize=8)
        ax.set_yticks([])
        ax.tick_params(labelsize=7)
    for ax in axes[0][len(KNOBS) :]:
        ax.axis("off")
    for ax, (i, name) in zip(axes[1], enumerate(stats), strict=False):
        vals = [c["stats"].get(name) for c in cal.check]
        vals = [v for v in vals if v is not None]
        ax.plot(np.zeros(len(vals)) + np.linspace(-0.1, 0.1, len(vals)), vals, "o", color="#0072B2", label="simulated")
        ax.axhline(cal.target["values"][i], color="#D55E00", label="paper (FC)")
        ax.set_xticks([])
        ax.set_title(name, fontsize=8)
        ax.tick_params(labelsize=7)
    for ax in axes[1][len(stats) :]:
        ax.axis("off")
    axes[1][0].legend(fontsize=7, frameon=False)
    reading = cal.config.get("reading", "transfer")
    what = cal.protocol if cal.protocol == "dvrk" else f"{cal.protocol}, {reading} reading"
    fig.suptitle(f"{what}: posterior (top) and posterior predictive check (bottom)", fontsize=9)
    from cosurgeon.study.figures import save_figure

    return save_figure(fig, out)
