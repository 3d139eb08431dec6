"""``cosurgeon report``: figures, a statistics table, a self-contained HTML page and a JSON of every number shown.

Analysed are the test-phase trials of a study database, with the metric definitions of
:mod:`cosurgeon.study.metrics`:

- **success rate**: the fraction of a participant's test trials under a mode that succeeded, a success being a
  placed block without any failure event. For the simulation protocol's blocks this is ``3 / (failures + 3)``.
- **completion time**: over placed trials only. A timeout is censored, never averaged in: the report gives the number
  of timeouts per mode and a Kaplan-Meier median with its 95 % CI (trials pooled over participants).
- **human input**: hand path (master side), human contribution (tool side, under the active law) and the schema-1
  human input, each with the unit-free ratio to FC per participant.
- **obstacle interactions** per mode, over the physical-obstacle trials.

Each participant's trials under one mode are averaged per dependent variable by :func:`cosurgeon.study.stats.analyze`,
which records that in its notes; a participant without a placed trial under some mode drops out of the completion-time
test (listwise, noted).

Figures (PNG and SVG), in the style of the paper's Fig. 3 and Fig. 6. Every panel shows each participant's value as a
point, and the mean with its bootstrap 95 % CI (:func:`cosurgeon.study.stats.bootstrap_mean_ci`), which stays within
the data's range, so rates stay in [0, 1] and times above 0:

- ``modes``: completion time (placed trials; timeouts counted under each mode), success rate, hand path, human
  contribution, human input and clutch time by mode;
- ``conditions``: completion time and success rate by condition (co, cw, fo, fw) and mode;
- ``completion``: the Kaplan-Meier curves of completion time per mode (fraction of trials not yet completed), with
  the censored trials marked;
- ``ratios`` (when the study has FC and another mode): each participant's hand path, human contribution and human
  input relative to their own FC value;
- ``questionnaire`` and ``preferences`` (only when people answered the paper's questionnaire; simulated participants
  answer none): the Fig. 3(c) / Fig. 6(d) analogue, the four custom-TLX ratings by mode, and the preferred mode as an
  operator and as a potential patient.
"""

from __future__ import annotations

import base64
import html
import json
import math
from pathlib import Path
from typing import Any

from cosurgeon.errors import CosurgeonError, optional_imports
from cosurgeon.study.protocol import CONDITIONS, condition_code

__all__ = ["BLOCK_DV", "DVS", "write_report"]

DVS: dict[str, str] = {
    "completion_time": "completion time, placed trials [s]",
    "success": "success rate",
    "hand_path": "hand path, master side [m]",
    "human_contribution": "human contribution, tool side [m]",
    "human_input": "human input |dx_h|, tool side [m]",
    "clutch_time": "clutch time [s]",
}
#: Studies whose blocks repeat attempts until three successes (the simulation protocol) also get this DV.
BLOCK_DV = ("block_time", "block time, every attempt until three successes [s]")
_INPUTS = ("hand_path", "human_contribution", "human_input")
_MODE_ORDER = ("sup", "seg-s", "seg-a", "fc")
# Colour-blind-safe (Okabe-Ito), one per mode in every figure.
_COLOURS = {"sup": "#0072B2", "seg-s": "#E69F00", "seg-a": "#009E73", "fc": "#D55E00"}


def _frame(db_path: Path) -> tuple[Any, dict[str, str], list[dict[str, Any]]]:
    import pandas as pd

    from cosurgeon.study.storage import StudyDB

    with StudyDB.open(db_path, create=False) as db:
        rows, meta = db.trials(), db.meta()
        questionnaires = db.questionnaires()  # people's only: the database refuses them for simulated participants
    frame = pd.DataFrame(rows)
    if frame.empty:
        raise CosurgeonError(f"{db_path} holds no trials yet; run `cosurgeon study run --db {db_path}` first")
    frame = frame[frame["phase"] == "test"].copy()
    if frame.empty:
        raise CosurgeonError(f"{db_path} holds no test trials yet; resume the study with `cosurgeon study run`")
    frame["condition"] = [condition_code(t, o) for t, o in zip(frame["target"], frame["obstacle"], strict=True)]
    # A completion time exists only for a placed trial; the others are censored (NaN here, never the cap).
    frame["completion_time_raw"] = frame["completion_time"]
    frame["completion_time"] = frame["completion_time"].where(frame["placed"].astype(bool))
    return frame, meta, questionnaires


def _has_blocks(meta: dict[str, str]) -> bool:
    """Whether the study's protocol repeats blocks until successes (the simulation protocol)."""
    from cosurgeon.study.protocol import PROTOCOLS

    proto = PROTOCOLS.get(str(meta.get("protocol", "")))
    seed = int(meta.get("seed", 0) or 0)
    return proto is not None and any(b.until_successes for b in proto.blocks(seed))


def _save(fig: Any, out: Path) -> tuple[list[str], str]:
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


def _points_and_ci(
    ax: Any, x: float, values: Any, colour: str, rng: Any, width: float = 0.28, ci_colour: str = "black"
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


def _mode_axis(ax: Any, modes: list[str], label: str) -> None:
    ax.set_xticks(range(len(modes)), [m.upper() for m in modes])
    ax.set_xlim(-0.6, len(modes) - 0.4)
    ax.set_ylabel(label)
    ax.grid(alpha=0.25, axis="y", lw=0.6)


def _modes_figure(per: Any, modes: list[str], completion: dict[str, Any], out: Path) -> tuple[list[str], str]:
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
    fig.text(
        0.5,
        -0.01,
        "Points: participants (mean of their test trials under the mode). Black: mean and bootstrap 95 % CI. "
        "t/o: timed-out trials, censored, so not in (a).",
        ha="center",
        fontsize=7,
        color="#444",
    )
    fig.tight_layout()
    return _save(fig, out / "modes")


def _conditions_figure(cond: Any, modes: list[str], out: Path) -> tuple[list[str], str]:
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
    fig.text(
        0.5,
        -0.02,
        "co/cw: close peg with/without obstacle, fo/fw: far peg with/without. Light points: participants; dark: mean "
        "and bootstrap 95 % CI.",
        ha="center",
        fontsize=7,
        color="#444",
    )
    fig.tight_layout()
    return _save(fig, out / "conditions")


def _completion_figure(frame: Any, modes: list[str], completion: dict[str, Any], out: Path) -> tuple[list[str], str]:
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
        fig.text(
            0.5,
            -0.02,
            f"The paper's custom TLX, {people} people. Control: higher is more confident; mental, temporal, physical: "
            "higher is more effort. Black: mean and bootstrap 95 % CI.",
            ha="center",
            fontsize=7,
            color="#444",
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


def write_report(db_path: Path, out: Path) -> dict[str, Any]:
    """Write ``report.html``, ``report.json``, ``stats.csv`` and the figures (PNG and SVG) into ``out``.

    Returns:
        The JSON-ready report: study metadata, per-DV statistics, the censored completion-time summary, the ratios to
        FC, the obstacle interactions, the questionnaire summaries and the figure paths.
    """
    _style()
    with optional_imports("study", what="the study report"):
        import pandas as pd

    from cosurgeon.study.metrics import agent_rescues, completion_summary, obstacle_interactions, ratios_to_control
    from cosurgeon.study.questionnaire import paper_tlx_by_mode, preference_counts
    from cosurgeon.study.stats import analyze, bootstrap_mean_ci

    frame, meta, questionnaires = _frame(Path(db_path))
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    modes = [m for m in _MODE_ORDER if m in set(frame["mode"])]
    control = "fc" if "fc" in modes else None
    per = frame.groupby(["participant", "mode"])[[*DVS, "placed"]].mean().reset_index()
    dvs = list(DVS)
    if _has_blocks(meta):
        # The time to complete the block: the sum of its attempts, failed and censored ones included.
        block = frame.groupby(["participant", "mode"])["completion_time_raw"].sum().rename(BLOCK_DV[0])
        per = per.merge(block.reset_index(), on=["participant", "mode"])
        dvs.append(BLOCK_DV[0])

    results: dict[str, Any] = {}
    for dv in dvs:
        try:
            results[dv] = analyze(per, dv, "mode", "participant", control=control)
        except CosurgeonError as exc:  # e.g. fewer than 3 complete participants
            results[dv] = {"error": str(exc)}

    completion = completion_summary(frame.assign(completion_time=frame["completion_time_raw"]))
    ratios: dict[str, dict[str, Any]] = {}
    if control is not None and len(modes) > 1:
        for dv in _INPUTS:
            wide = per.pivot(index="participant", columns="mode", values=dv)
            values = {int(p): {str(m): float(v) for m, v in row.items() if pd.notna(v)} for p, row in wide.iterrows()}
            ratios[dv] = ratios_to_control(values, control)
    obstacles = obstacle_interactions(frame) if (frame["obstacle"] == "physical").any() else {}
    rescues = agent_rescues(frame)
    by_scale = paper_tlx_by_mode(questionnaires)
    prefs = preference_counts(questionnaires)

    files_modes, b64_modes = _modes_figure(per, modes, completion, out)
    cond = frame.groupby(["participant", "mode", "condition"])[["completion_time", "success"]].mean().reset_index()
    files_cond, b64_cond = _conditions_figure(cond, modes, out)
    files_km, b64_km = _completion_figure(frame, modes, completion, out)
    figures = files_modes + files_cond + files_km
    extra_b64 = [b64_km]
    if ratios:
        f, b = _ratios_figure(ratios, modes, out)
        figures += f
        extra_b64.append(b)
    q_files, q_b64 = _questionnaire_figures(by_scale, prefs, modes, out)
    figures += q_files

    table = []
    for dv, r in results.items():
        if "error" in r:
            table.append({"dv": dv, "error": r["error"]})
            continue
        for m, d in r["descriptives"].items():
            red = (r.get("reductions") or {}).get("percent_reduction_of_mean", {}).get(m)
            ci = bootstrap_mean_ci(per.loc[per["mode"] == m, dv])
            ratio = ratios.get(dv, {}).get(m, {})
            table.append(
                {
                    "dv": dv,
                    "mode": m,
                    "n": d["n"],
                    "mean": d["mean"],
                    "sd": d["sd"],
                    "median": d["median"],
                    "ci95_low": ci.low if math.isfinite(ci.low) else None,
                    "ci95_high": ci.high if math.isfinite(ci.high) else None,
                    "reduction_vs_fc_percent": red,
                    "ratio_to_fc_of_means": ratio.get("ratio_of_means"),
                    "ratio_to_fc_median": ratio.get("median"),
                    "path": r["path"],
                }
            )
    pd.DataFrame(table).to_csv(out / "stats.csv", index=False)
    completion_json = {
        m: {k: v for k, v in c.items() if k not in ("km_times", "km_survival")} for m, c in completion.items()
    }
    report = {
        "study": {k: (json.loads(v) if k in ("config", "versions") else v) for k, v in meta.items()},
        "participants": int(frame["participant"].nunique()),
        "test_trials": len(frame),
        "definitions": _DEFINITIONS,
        "statistics": results,
        "table": table,
        "completion": completion_json,
        "placed_rate": {m: float(per.loc[per["mode"] == m, "placed"].mean()) for m in modes},
        "ratios_to_fc": ratios,
        "obstacle_interactions": obstacles,
        "agent_rescues": rescues,
        "questionnaires": {
            "paper_tlx": {s: {m: len(v) for m, v in d.items()} for s, d in by_scale.items()},
            "preferences": prefs,
        },
        "figures": figures,
    }
    (out / "report.json").write_text(json.dumps(report, indent=2, default=str) + "\n")
    (out / "report.html").write_text(_html(report, [b64_modes, b64_cond, *extra_b64], q_b64))
    return report


_DEFINITIONS: dict[str, str] = {
    "success": "block on the goal peg without any failure event (collision, drop, off_board, workspace); the paper: "
    "'the relocation of the block from the starting peg to the goal peg without failures'",
    "placed": "block on the goal peg, failures or not",
    "completion_time": "time until the block was placed [s], over placed trials only; a timeout is censored",
    "block_time": "simulation protocol: the time a participant took to complete a mode's block, i.e. the sum of all "
    "its attempts until three succeeded (failed and timed-out attempts included); the paper: 'The participants were "
    "required to complete three successful peg transfers with each controller'",
    "hand_path": "master-side hand path while the clutch is released, unscaled [m]",
    "human_contribution": "tool motion the human contributed under the active law, sum(w_h |dx_h|) [m]",
    "human_input": "path length of the filtered, scaled human command in tool space, sum(|dx_h|) [m]",
    "obstacle_interactions": "contacts begun with the physical obstacle; likelihood = fraction of physical-obstacle "
    "trials with at least one",
    "agent_rescues": "each agent trial beside the agent alone from the same start (idle operator, same loop): "
    "rescued = the shared trial succeeded where the agent alone failed; lost = the reverse",
}


def _fmt(v: Any, digits: int = 3) -> str:
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "&ndash;"
    return f"{v:.{digits}g}"


def _html(report: dict[str, Any], b64_figures: list[str], b64_questionnaire: list[str]) -> str:
    esc = html.escape
    study = report["study"]
    rows = []
    for r in report["table"]:
        if "error" in r:
            rows.append(f"<tr><td>{esc(r['dv'])}</td><td colspan=8>{esc(r['error'])}</td></tr>")
            continue
        red = r["reduction_vs_fc_percent"]
        ci = f"[{_fmt(r['ci95_low'])}, {_fmt(r['ci95_high'])}]"
        rows.append(
            f"<tr><td>{esc(r['dv'])}</td><td>{r['mode'].upper()}</td><td>{r['n']}</td><td>{r['mean']:.4g}</td>"
            f"<td>{r['sd']:.4g}</td><td>{ci}</td><td>{'' if red is None else f'{red:.1f} %'}</td>"
            f"<td>{_fmt(r['ratio_to_fc_of_means'])}</td><td>{esc(r['path'])}</td></tr>"
        )
    comp = []
    for m, c in report["completion"].items():
        med = "not reached" if c["km_median"] is None else f"{c['km_median']:.1f}"
        ci = f"[{_fmt(c['km_ci_low'], 4)}, {'not reached' if c['km_ci_high'] is None else _fmt(c['km_ci_high'], 4)}]"
        mean = "&ndash;" if c["completed_mean"] is None else f"{c['completed_mean']:.1f}"
        sd = "" if c["completed_sd"] is None else f" &plusmn; {c['completed_sd']:.1f}"
        comp.append(
            f"<tr><td>{m.upper()}</td><td>{c['trials']}</td><td>{c['placed']}</td><td>{c['timeouts']}</td>"
            f"<td>{mean}{sd}</td><td>{med}</td><td>{ci}</td></tr>"
        )
    ratio_rows = []
    for dv, by_mode in report["ratios_to_fc"].items():
        for m, r in by_mode.items():
            ratio_rows.append(
                f"<tr><td>{esc(dv)}</td><td>{m.upper()}</td><td>{r['n']}</td><td>{_fmt(r['ratio_of_means'])}</td>"
                f"<td>{_fmt(r['median'])}</td><td>{_fmt(r['mean'])}</td></tr>"
            )
    obst = [
        f"<tr><td>{m.upper()}</td><td>{o['trials']}</td><td>{o['trials_with_contact']}</td>"
        f"<td>{_fmt(o['likelihood'])}</td><td>{o['contacts']}</td></tr>"
        for m, o in report["obstacle_interactions"].items()
    ]
    rescue_rows = [
        f"<tr><td>{m.upper()}</td><td>{r['trials']}</td><td>{r['agent_alone']}</td><td>{r['shared']}</td>"
        f"<td>{r['rescued']}</td><td>{r['lost']}</td></tr>"
        for m, r in report.get("agent_rescues", {}).items()
    ]
    rescue_html = (
        "<table><tr><th>mode</th><th>trials</th><th>agent alone succeeded</th><th>with the human</th>"
        f"<th>rescued by the human</th><th>lost by the human</th></tr>{''.join(rescue_rows)}</table>"
        if rescue_rows
        else "<p>No agent-alone outcomes stored (run the study with --agent-alone).</p>"
    )
    tests = []
    for dv, r in report["statistics"].items():
        if "error" in r:
            continue
        tests.append(f"<h3>{esc(DVS.get(dv, BLOCK_DV[1]))}</h3><p>{esc(r['path_reason'])}</p>")
        block = r.get(r["path"]) or {}
        tests.append(f"<pre>{esc(json.dumps(block, indent=1, default=str)[:6000])}</pre>")
        for note in r.get("notes", []):
            tests.append(f"<p class=note>note: {esc(note)}</p>")
    definitions = "".join(f"<li><b>{esc(k)}</b>: {esc(v)}</li>" for k, v in report["definitions"].items())
    figures = "".join(f'<img src="data:image/png;base64,{b}" style="max-width:100%">' for b in b64_figures)
    if b64_questionnaire:
        questionnaire = "".join(
            f'<img src="data:image/png;base64,{b}" style="max-width:100%">' for b in b64_questionnaire
        )
        questionnaire = "<p>The paper's custom TLX (0..10) and preference questions, answered by people.</p>" + (
            questionnaire
        )
    else:
        questionnaire = "<p>No questionnaires: simulated participants answer none, and no person has filled one in.</p>"
    obstacle_html = (
        "<table><tr><th>mode</th><th>physical-obstacle trials</th><th>with a contact</th><th>likelihood</th>"
        f"<th>contacts</th></tr>{''.join(obst)}</table>"
        if obst
        else "<p>No trials with the physical obstacle.</p>"
    )
    versions = esc(json.dumps(study.get("versions", {})))
    config = esc(json.dumps(study.get("config", {})))
    return f"""<!doctype html><html><head><meta charset="utf-8"><title>cosurgeon study report</title>
<style>body{{font-family:sans-serif;max-width:1100px;margin:2em auto}} td,th{{padding:2px 8px;text-align:right}}
table{{border-collapse:collapse}} tr:nth-child(even){{background:#f4f4f4}} pre{{background:#f8f8f8;font-size:11px;
overflow-x:auto}} .note{{color:#666}}</style></head><body>
<h1>Study report: {esc(str(study.get("protocol")))}</h1>
<p>Protocol <b>{esc(str(study.get("protocol")))}</b>, study seed {esc(str(study.get("seed")))},
{report["participants"]} participants, {report["test_trials"]} test trials. Created {
        esc(str(study.get("created_utc")))
    }. Simulated participants give simulated results, not human data.</p>
<h2>Definitions</h2><ul>{definitions}</ul>
<h2>Figures</h2>{figures}
<h2>Completion time, timeouts censored</h2>
<table><tr><th>mode</th><th>trials</th><th>placed</th><th>timeouts</th><th>placed trials: mean &plusmn; SD [s]</th>
<th>Kaplan-Meier median [s]</th><th>95 % CI [s]</th></tr>{"".join(comp)}</table>
<p class=note>Kaplan-Meier over all test trials of the mode, pooled over participants; a trial that did not place the
block is censored at the time it ended.</p>
<h2>Descriptives</h2><table><tr><th>DV</th><th>mode</th><th>n</th><th>mean</th><th>SD</th><th>bootstrap 95 % CI</th>
<th>reduction vs FC</th><th>ratio to FC (of means)</th><th>path</th></tr>{"".join(rows)}</table>
<h2>Human input relative to FC</h2>
<table><tr><th>measure</th><th>mode</th><th>participants</th><th>ratio of means</th><th>median ratio</th>
<th>mean ratio</th></tr>{"".join(ratio_rows)}</table>
<p class=note>Unit-free: each participant's value under the mode divided by their own FC value. The paper's human
input (no unit given) gives SUP / FC = 0.45 and SEG-A / FC = 0.80 from its means.</p>
<h2>Obstacle interactions</h2>{obstacle_html}
<h2>The human and the agent alone</h2>{rescue_html}
<p class=note>Success as defined above; the agent alone ran from the same start in the same loop (50 Hz, speed caps,
eq. (2)) with an idle operator, for at most 120 s.</p>
<h2>Questionnaires</h2>{questionnaire}
<h2>Tests</h2>{"".join(tests)}
<h2>Configuration and software</h2><pre>{config}</pre><pre>{versions}</pre>
</body></html>
"""
