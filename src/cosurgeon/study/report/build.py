"""``write_report``: a study database's test trials in, the report's files out."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import TYPE_CHECKING, Any

from cosurgeon.errors import CosurgeonError, optional_imports
from cosurgeon.study.export import label_remote
from cosurgeon.study.protocol import condition_code
from cosurgeon.study.report.definitions import _DEFINITIONS, _INPUTS, _MODE_ORDER, BLOCK_DV, DVS
from cosurgeon.study.report.figures import (
    _completion_figure,
    _conditions_figure,
    _modes_figure,
    _questionnaire_figures,
    _ratios_figure,
    _style,
)
from cosurgeon.study.report.page import _html

if TYPE_CHECKING:
    import pandas as pd

__all__ = ["write_report"]


def _frame(db_path: Path) -> tuple[pd.DataFrame, dict[str, str], list[dict[str, Any]]]:
    import pandas as pd

    from cosurgeon.study.storage import StudyDB

    with StudyDB.open(db_path, create=False) as db:
        rows, meta = db.trials(), db.meta()
        questionnaires = db.questionnaires()  # people's only: the database refuses them for simulated participants
        network = db.network()  # the remote trials' measurements (none in a local study)
    frame = pd.DataFrame(rows)
    if frame.empty:
        raise CosurgeonError(f"{db_path} holds no trials yet; run `cosurgeon study run --db {db_path}` first")
    frame = frame[frame["phase"] == "test"].copy()
    if frame.empty:
        raise CosurgeonError(f"{db_path} holds no test trials yet; resume the study with `cosurgeon study run`")
    frame["condition"] = [condition_code(t, o) for t, o in zip(frame["target"], frame["obstacle"], strict=True)]
    frame = label_remote(frame, network)  # remote trials are analysed as every other trial, and labelled
    # A completion time exists only for a placed trial; the others are censored (NaN here, never the cap).
    frame["completion_time_raw"] = frame["completion_time"]
    frame["completion_time"] = frame["completion_time"].where(frame["placed"].astype(bool))
    return frame, meta, questionnaires


def _remote_summary(frame: pd.DataFrame) -> dict[str, Any]:
    """How many test trials (and participants) were remote, and their measured network quality."""
    if "remote" not in frame:
        return {"participants": 0, "test_trials": 0}
    remote = frame[frame["remote"] == 1]

    def stat(col: str, how: str) -> float | None:
        values = remote[col].dropna()
        return None if values.empty else float(getattr(values, how)())

    return {
        "participants": int(remote["participant"].nunique()),
        "test_trials": len(remote),
        "rtt_p50_ms_median": stat("rtt_p50_ms", "median"),
        "rtt_p99_ms_max": stat("rtt_p99_ms", "max"),
        "dropped_frames": int(remote["dropped_frames"].sum()),
        "late_ticks": int(remote["late_ticks"].sum()),
    }


def _has_blocks(meta: dict[str, str]) -> bool:
    """Whether the study's protocol repeats blocks until successes (the simulation protocol)."""
    from cosurgeon.study.protocol import PROTOCOLS

    proto = PROTOCOLS.get(str(meta.get("protocol", "")))
    seed = int(meta.get("seed", 0) or 0)
    return proto is not None and any(b.until_successes for b in proto.blocks(seed))


def _participant_means(frame: pd.DataFrame, meta: dict[str, str]) -> tuple[pd.DataFrame, list[str]]:
    """Each participant's mean of every DV under each mode, and the DVs (with the block time for block studies)."""
    per = frame.groupby(["participant", "mode"])[[*DVS, "placed"]].mean().reset_index()
    dvs = list(DVS)
    if _has_blocks(meta):
        # The time to complete the block: the sum of its attempts, failed and censored ones included.
        block = frame.groupby(["participant", "mode"])["completion_time_raw"].sum().rename(BLOCK_DV[0])
        per = per.merge(block.reset_index(), on=["participant", "mode"])
        dvs.append(BLOCK_DV[0])
    return per, dvs


def _analyses(per: pd.DataFrame, dvs: list[str], control: str | None) -> dict[str, Any]:
    """:func:`~cosurgeon.study.stats.analyze` of each DV by mode, or the reason it could not run."""
    from cosurgeon.study.stats import analyze

    results: dict[str, Any] = {}
    for dv in dvs:
        try:
            results[dv] = analyze(per, dv, "mode", "participant", control=control)
        except CosurgeonError as exc:  # e.g. fewer than 3 complete participants
            results[dv] = {"error": str(exc)}
    return results


def _ratios(per: pd.DataFrame, modes: list[str], control: str | None) -> dict[str, dict[str, Any]]:
    """Each human-input measure's per-participant ratios to the control mode (none without FC and another mode)."""
    import pandas as pd

    from cosurgeon.study.metrics import ratios_to_control

    ratios: dict[str, dict[str, Any]] = {}
    if control is not None and len(modes) > 1:
        for dv in _INPUTS:
            wide = per.pivot(index="participant", columns="mode", values=dv)
            values = {int(p): {str(m): float(v) for m, v in row.items() if pd.notna(v)} for p, row in wide.iterrows()}
            ratios[dv] = ratios_to_control(values, control)
    return ratios


def _figures(
    frame: pd.DataFrame,
    per: pd.DataFrame,
    modes: list[str],
    completion: dict[str, Any],
    ratios: dict[str, dict[str, Any]],
    questionnaires: tuple[dict[str, dict[str, list[float]]], dict[str, dict[str, int]]],
    out: Path,
) -> tuple[list[str], list[str], list[str]]:
    """Draw every figure into ``out``: their paths, the results' PNGs and the questionnaires' PNGs (base64)."""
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
    q_files, q_b64 = _questionnaire_figures(*questionnaires, modes, out)
    figures += q_files
    return figures, [b64_modes, b64_cond, *extra_b64], q_b64


def _table(results: dict[str, Any], per: pd.DataFrame, ratios: dict[str, dict[str, Any]]) -> list[dict[str, Any]]:
    """The statistics table (``stats.csv``): one row per DV and mode, or the DV's error."""
    from cosurgeon.study.stats import bootstrap_mean_ci

    table: list[dict[str, Any]] = []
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
    return table


def write_report(db_path: Path, out: Path) -> dict[str, Any]:
    """Write ``report.html``, ``report.json``, ``stats.csv`` and the figures (PNG and SVG) into ``out``.

    Returns:
        The JSON-ready report: study metadata, the population, agent and model that made the study (``model``,
        :func:`cosurgeon.study.model.describe_model`; "not recorded" in older databases), per-DV statistics,
        the censored completion-time summary, the ratios to FC, the obstacle interactions, the questionnaire
        summaries and the figure paths.
    """
    _style()
    with optional_imports("study", what="the study report"):
        import pandas as pd

    from cosurgeon.study.metrics import agent_rescues, completion_summary, obstacle_interactions
    from cosurgeon.study.questionnaire import paper_tlx_by_mode, preference_counts

    frame, meta, questionnaires = _frame(Path(db_path))
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    modes = [m for m in _MODE_ORDER if m in set(frame["mode"])]
    control = "fc" if "fc" in modes else None
    per, dvs = _participant_means(frame, meta)
    results = _analyses(per, dvs, control)
    completion = completion_summary(frame.assign(completion_time=frame["completion_time_raw"]))
    ratios = _ratios(per, modes, control)
    obstacles = obstacle_interactions(frame) if (frame["obstacle"] == "physical").any() else {}
    rescues = agent_rescues(frame)
    by_scale = paper_tlx_by_mode(questionnaires)
    prefs = preference_counts(questionnaires)
    figures, b64_figures, q_b64 = _figures(frame, per, modes, completion, ratios, (by_scale, prefs), out)
    table = _table(results, per, ratios)
    pd.DataFrame(table).to_csv(out / "stats.csv", index=False)
    completion_json = {
        m: {k: v for k, v in c.items() if k not in ("km_times", "km_survival")} for m, c in completion.items()
    }
    from cosurgeon.study.model import describe_model

    report = {
        "study": {k: (json.loads(v) if k in ("config", "versions", "model") else v) for k, v in meta.items()},
        "model": describe_model(meta),
        "participants": int(frame["participant"].nunique()),
        "test_trials": len(frame),
        "remote": _remote_summary(frame),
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
    (out / "report.html").write_text(_html(report, b64_figures, q_b64))
    return report
