"""The report's figures (PNG and SVG, in the style of the paper's Fig. 3 and Fig. 6): each participant's value as a
point, and the mean with its bootstrap 95 % CI."""

from __future__ import annotations

import base64
import math
from pathlib import Path
from typing import TYPE_CHECKING, Any

from cosurgeon.errors import optional_imports
from cosurgeon.study.protocol import CONDITIONS
from cosurgeon.study.report.definitions import _COLOURS, _INPUTS, DVS

if TYPE_CHECKING:
    import numpy as np
    import pandas as pd
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure
    from numpy.typing import ArrayLike


def _save(fig: Figure, out: Path) -> tuple[list[str], str]:
    import matplotlib.pyplot as plt

    png, svg = out.with_suffix(".png"), out.with_suffix(".svg")
    fig.savefig(png, dpi=200, bbox_inches="tight")
    fig.savefig(svg, bbox_inches="tight")
    plt.close(fig)
    return [str(png), str(svg)], base64.b64encode(png.read_bytes()).decode()


def _style() -> None:
    with optional_imports("study", what="the study report"):
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

    plt.rcParams.update(
        {
            "font.size": 9,
            "axes.titlesize": 9,
            "axes.labelsize": 9,
            "xtick.labelsize": 8,
            "ytick.labelsize": 8,
            "legend.fontsize": 8,
            "axes.spines.top": False,
            "axes.spines.right": False,
            "svg.fonttype": "none",
        }
    )


def _caption(fig: Figure, y: float, text: str) -> None:
    """A small grey note centred under the figure, at height ``y`` (figure fraction, below 0: under the axes)."""
    fig.text(0.5, y, text, ha="center", fontsize=7, color="#444")


def _points_and_ci(
    ax: Axes,
    x: float,
    values: ArrayLike,
    colour: str,
    rng: np.random.Generator,
    width: float = 0.28,
    ci_colour: str = "black",
) -> None:
    """Each value as a point (jittered sideways), and the mean with its bootstrap 95 % CI beside them."""
    import numpy as np

    from cosurgeon.study.stats import bootstrap_mean_ci

    v = np.asarray(values, dtype=float)
    v = v[~np.isnan(v)]
    if not v.size:
        return
    ax.scatter(
        x - 0.08 + rng.uniform(-width / 2, width / 2, v.size),
        v,
        s=14,
        color=colour,
        alpha=0.55,
        linewidths=0,
        zorder=2,
    )
    ci = bootstrap_mean_ci(v)
    if math.isfinite(ci.low):
        ax.errorbar(
            x + width / 2 + 0.04,
            ci.mean,
            yerr=[[ci.mean - ci.low], [ci.high - ci.mean]],
            fmt="o",
            color=ci_colour,
            mec="black",
            mew=0.6,
            ms=4,
            capsize=3,
            lw=1.2,
            zorder=3,
        )
    else:
        ax.plot(x + width / 2 + 0.04, ci.mean, "o", color=ci_colour, mec="black", mew=0.6, ms=4, zorder=3)


def _mode_axis(ax: Axes, modes: list[str], label: str) -> None:
    ax.set_xticks(range(len(modes)), [m.upper() for m in modes])
    ax.set_xlim(-0.6, len(modes) - 0.4)
    ax.set_ylabel(label)
    ax.grid(alpha=0.25, axis="y", lw=0.6)


def _modes_figure(per: pd.DataFrame, modes: list[str], completion: dict[str, Any], out: Path) -> tuple[list[str], str]:
    import matplotlib.pyplot as plt
    import numpy as np

    rng = np.random.default_rng(0)
    fig, axes = plt.subplots(2, 3, figsize=(8.6, 5.4))
    for k, (ax, (dv, label)) in enumerate(zip(axes.ravel(), DVS.items(), strict=True)):
        ax.set_title(f"({'abcdef'[k]})", loc="left", fontweight="bold")
        for i, m in enumerate(modes):
            _points_and_ci(ax, i, per.loc[per["mode"] == m, dv], _COLOURS.get(m, "grey"), rng)
        _mode_axis(ax, modes, label)
        if dv == "success":
            ax.set_ylim(-0.04, 1.04)
        else:
            ax.set_ylim(bottom=0)
        if dv == "completion_time":  # the censored trials, counted under each mode
            labels = [f"{m.upper()}\n{completion[m]['timeouts']}/{completion[m]['trials']} t/o" for m in modes]
            ax.set_xticks(range(len(modes)), labels)
    _caption(
        fig,
        -0.01,
        "Points: participants (mean of their test trials under the mode). Black: mean and bootstrap 95 % CI. "
        "t/o: timed-out trials, censored, so not in (a).",
    )
    fig.tight_layout()
    return _save(fig, out / "modes")


def _conditions_figure(cond: pd.DataFrame, modes: list[str], out: Path) -> tuple[list[str], str]:
    import matplotlib.pyplot as plt
    import numpy as np
    from matplotlib.lines import Line2D

    present = [c for c in CONDITIONS if c in set(cond["condition"])]
    rng = np.random.default_rng(1)
    fig, axes = plt.subplots(1, 2, figsize=(8.6, 3.3))
    step = 0.8 / max(1, len(modes))
    for k, (ax, dv) in enumerate(zip(axes, ("completion_time", "success"), strict=True)):
        ax.set_title(f"({'ab'[k]})", loc="left", fontweight="bold")
        for j, m in enumerate(modes):
            for i, c in enumerate(present):
                vals = cond.loc[(cond["mode"] == m) & (cond["condition"] == c), dv]
                x = i - 0.4 + step * (j + 0.5)
                colour = _COLOURS.get(m, "grey")
                _points_and_ci(ax, x, vals, colour, rng, width=step * 0.5, ci_colour=colour)
        ax.set_xticks(range(len(present)), present)
        ax.set_xlim(-0.55, len(present) - 0.45)
        ax.set_ylabel(DVS[dv])
        ax.grid(alpha=0.25, axis="y", lw=0.6)
        if dv == "success":
            ax.set_ylim(-0.04, 1.04)
        else:
            ax.set_ylim(bottom=0)
    handles = [Line2D([], [], ls="", marker="o", color=_COLOURS.get(m, "grey"), label=m.upper(), ms=5) for m in modes]
    fig.legend(handles=handles, loc="upper center", frameon=False, ncols=len(modes), bbox_to_anchor=(0.5, 1.06))
    _caption(
        fig,
        -0.02,
        "co/cw: close peg with/without obstacle, fo/fw: far peg with/without. Light points: participants; dark: mean "
        "and bootstrap 95 % CI.",
    )
    fig.tight_layout()
    return _save(fig, out / "conditions")


def _completion_figure(
    frame: pd.DataFrame, modes: list[str], completion: dict[str, Any], out: Path
) -> tuple[list[str], str]:
    import matplotlib.pyplot as plt
    import numpy as np

    fig, ax = plt.subplots(figsize=(6.2, 3.2))
    for m in modes:
        c = completion[m]
        colour = _COLOURS.get(m, "grey")
        med = "not reached" if c["km_median"] is None else f"{c['km_median']:.1f} s"
        ax.step(
            c["km_times"], c["km_survival"], where="post", color=colour, lw=1.4, label=f"{m.upper()} (median {med})"
        )
        sub = frame[(frame["mode"] == m) & ~frame["placed"].astype(bool)]
        if len(sub):
            t = sub["completion_time_raw"].to_numpy(dtype=float)
            times, surv = np.asarray(c["km_times"]), np.asarray(c["km_survival"])
            at = surv[np.clip(np.searchsorted(times, t, side="right") - 1, 0, len(surv) - 1)]
            ax.plot(t, at, "|", color=colour, ms=8, mew=1.2)
    ax.axhline(0.5, color="#888", lw=0.6, ls=":")
    ax.set_xlim(left=0)
    ax.set_ylim(-0.02, 1.02)
    ax.set_xlabel("time since the trial started [s]")
    ax.set_ylabel("fraction of trials not yet completed")
    ax.grid(alpha=0.25, lw=0.6)
    ax.legend(frameon=False, loc="center left", bbox_to_anchor=(1.01, 0.5))
    ax.set_title("Kaplan-Meier, timeouts censored (|)", loc="left")
    fig.tight_layout()
    return _save(fig, out / "completion")


def _ratios_figure(ratios: dict[str, dict[str, Any]], modes: list[str], out: Path) -> tuple[list[str], str]:
    import matplotlib.pyplot as plt
    import numpy as np

    rng = np.random.default_rng(2)
    others = [m for m in modes if m != "fc"]
    fig, axes = plt.subplots(1, len(_INPUTS), figsize=(8.6, 2.9), sharey=True)
    for ax, dv in zip(axes, _INPUTS, strict=True):
        for i, m in enumerate(others):
            vals = list(ratios[dv].get(m, {}).get("per_participant", {}).values())
            _points_and_ci(ax, i, vals, _COLOURS.get(m, "grey"), rng)
        ax.axhline(1.0, color=_COLOURS["fc"], lw=0.8, ls="--")
        _mode_axis(ax, others, "")
        ax.set_title(DVS[dv].split(",")[0].split(" |")[0] + " / FC", loc="left")
        ax.set_ylim(bottom=0)
    axes[0].set_ylabel("ratio to the participant's FC value")
    fig.tight_layout()
    return _save(fig, out / "ratios")


def _questionnaire_figures(
    by_scale: dict[str, dict[str, list[float]]], prefs: dict[str, dict[str, int]], modes: list[str], out: Path
) -> tuple[list[str], list[str]]:
    import matplotlib.pyplot as plt
    import numpy as np

    from cosurgeon.study.questionnaire import PAPER_TLX_MAX, PAPER_TLX_SCALES, PREFERENCE_QUESTIONS

    files: list[str] = []
    b64: list[str] = []
    rated = [m for m in modes if any(m in by_scale[s] for s in PAPER_TLX_SCALES)]
    if rated:
        rng = np.random.default_rng(3)
        fig, axes = plt.subplots(1, len(PAPER_TLX_SCALES), figsize=(8.6, 2.9), sharey=True)
        for ax, s in zip(axes, PAPER_TLX_SCALES, strict=True):
            for i, m in enumerate(rated):
                _points_and_ci(ax, i, by_scale[s].get(m, []), _COLOURS.get(m, "grey"), rng)
            _mode_axis(ax, rated, "")
            ax.set_title(s.capitalize(), loc="left")
            ax.set_ylim(-0.3, PAPER_TLX_MAX + 0.3)
        axes[0].set_ylabel(f"rating (0..{PAPER_TLX_MAX})")
        people = max(len(v) for s in PAPER_TLX_SCALES for v in by_scale[s].values())
        _caption(
            fig,
            -0.02,
            f"The paper's custom TLX, {people} people. Control: higher is more confident; mental, temporal, physical: "
            "higher is more effort. Black: mean and bootstrap 95 % CI.",
        )
        fig.tight_layout()
        f, b = _save(fig, out / "questionnaire")
        files += f
        b64.append(b)
    if any(prefs[q] for q in PREFERENCE_QUESTIONS):
        fig, ax = plt.subplots(figsize=(4.6, 2.8))
        width = 0.8 / max(1, len(modes))
        for j, m in enumerate(modes):
            share = []
            for q in PREFERENCE_QUESTIONS:
                total = sum(prefs[q].values())
                share.append(100.0 * prefs[q].get(m, 0) / total if total else 0.0)
            ax.bar(np.arange(2) - 0.4 + width * (j + 0.5), share, width, color=_COLOURS.get(m, "grey"), label=m.upper())
        ax.set_xticks(range(2), ["as the operator", "as a potential patient"])
        ax.set_ylabel("people preferring the mode [%]")
        ax.set_ylim(0, 100)
        ax.grid(alpha=0.25, axis="y", lw=0.6)
        ax.legend(frameon=False, ncols=len(modes))
        ax.set_title(f"preferred mode, {sum(prefs['operator'].values())} people", loc="left")
        fig.tight_layout()
        f, b = _save(fig, out / "preferences")
        files += f
        b64.append(b)
    return files, b64
