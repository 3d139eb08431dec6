"""``report/index.html`` of :func:`cosurgeon.reproduce.reproduce`: the generalisation test, both studies and their
registered predictions, beside the paper's published results (labelled as the paper's human data)."""

from __future__ import annotations

import base64
import html
import json
from pathlib import Path
from typing import Any

from cosurgeon.study.paper import PAPER
from cosurgeon.study.registration import format_value

__all__ = ["index_html"]


def _b64(path: Path) -> str:
    return base64.b64encode(path.read_bytes()).decode()


def _mean_sd(table: list[dict[str, Any]], dv: str, mode: str) -> str:
    scale = 100.0 if dv == "success" else 1.0  # success: the per-participant rate, shown in percent
    for row in table:
        if row.get("dv") == dv and row.get("mode") == mode:
            return f"{scale * row['mean']:.3g} &plusmn; {scale * row['sd']:.2g}"
    return "&ndash;"


def _paper_cell(values: dict[str, list[float]] | None, mode: str) -> str:
    if not values or mode not in values:
        return "&ndash;"
    m, sd = values[mode]
    return f"{m:g} &plusmn; {sd:g}"


def _paper_time_dv(study: str, record: dict[str, Any]) -> str:
    """The measure the paper's completion times are compared with: ``block_time`` for the simulation study when its
    calibration read them as the block's total time (``block-total``), else ``completion_time``."""
    if study != "simulation":
        return "completion_time"
    pred = (record.get("predictions") or {}).get("simulation") or {}
    reading = (pred.get("calibration") or {}).get("reading")
    if reading is None and record.get("config", {}).get("surgeons") == "calibrated":
        from cosurgeon.study.calibration import load_calibration

        reading = load_calibration("simulation").config.get("reading")
    return "block_time" if reading == "block-total" else "completion_time"


def _generalization_rows(gen: dict[str, Any]) -> str:
    """The generalisation table's rows: each agent's successes (placed without a failure, the paper's definition)
    and placements beside the paper's successes (Fig. 4)."""
    esc = html.escape
    rows = []
    for name, r in gen["agents"].items():
        short = Path(name).name if "/" in name else name
        paper = PAPER["generalization"]["successes"].get(short.removesuffix("-paper"))
        rows.append(
            f"<tr><td>{esc(short)}</td><td>{r['clean_successes']} / {r['n']} (placed {r['successes']})</td>"
            f"<td>{'&ndash;' if paper is None else f'{paper} / 1000'}</td></tr>"
        )
    return "".join(rows)


def _study_html(
    study: str, key: str, dvs: tuple[str, ...], rep: dict[str, Any], record: dict[str, Any], out: Path
) -> str:
    """One study's section: its modes figure and, per measure and mode, our mean and SD beside the paper's."""
    esc = html.escape
    table = rep["table"]
    order = ("sup", "seg-s", "seg-a", "fc")
    modes = sorted({row["mode"] for row in table if "mode" in row}, key=order.index)
    paper = PAPER[key]
    rows = []
    # The paper's simulation-study times sit beside the measure its calibration read them as (the paper does
    # not say whether they are per transfer or per block); the dVRK study timed single trials.
    time_dv = _paper_time_dv(study, record)
    for dv in dvs:
        key = {time_dv: "completion_time_s", "success": "success_rate_percent"}.get(dv, dv)
        ref = paper.get(key)  # None for the measure the paper's times are not compared with
        label = "success rate [%]" if dv == "success" else dv.replace("_", " ")
        for m in modes:
            rows.append(
                f"<tr><td>{esc(label)}</td><td>{m.upper()}</td><td>{_mean_sd(table, dv, m)}</td>"
                f"<td>{_paper_cell(ref, m)}</td></tr>"
            )
    reg = ((record.get("predictions") or {}).get(study) or {}).get("registered") or {}
    cfg = record.get("config") or {}
    own = cfg.get("surgeons") == "calibrated" and cfg.get("time_limit") is None
    status = (
        f"This study is the prediction of the registered record <code>{esc(str(reg['record']))}</code>, "
        "frozen before this report set it beside the paper."
        if reg and own
        else "<b>post-hoc</b>: this study is not the prediction of a registered record (uncalibrated surgeons, "
        "another time limit or no predictions step); its numbers beside the paper's were not registered."
    )
    return (
        f"<h2>{esc(study)} study: {rep['participants']} simulated participants</h2>"
        f"<p><a href='{study}/report.html'>full report</a> (figures, tests, per-condition results). {status}</p>"
        f"<img src='data:image/png;base64,{_b64(out / 'report' / study / 'modes.png')}' style='max-width:100%'>"
        "<table><tr><th>measure</th><th>mode</th><th>ours (simulated operators), mean &plusmn; SD</th>"
        f"<th>paper (human participants, n = {paper['participants']})</th></tr>{''.join(rows)}</table>"
        f"<p class='note'>Paper: {esc(str(paper.get('note', '')))}</p>"
    )


def _iv(x: Any) -> str:
    return "&ndash;" if not x or x[0] is None else f"[{x[0]:.3g}, {x[1]:.3g}]"


def _predictions_html(study: str, res: dict[str, Any]) -> str:
    """One study's predictions section, read from its registered record's scoring (``res["registered"]``, made by
    :func:`_register` before this report): per quantity the prediction, its interval per source, the paper's value
    and hit or miss; per declared comparison the expected direction, the paper's verdict and agree or disagree."""
    esc = html.escape
    scored = res.get("registered") or {}
    cells = {(m, metric): c for m, row in res["predictions"].items() for metric, c in row.items()}
    tag = "post-hoc " if scored.get("post_hoc") else ""
    prow = []
    for q in scored.get("quantities", []):
        c = cells.get((q["mode"], q["metric"]), {})
        ivs = c.get("intervals") or {}
        paper = "&ndash;" if q["target"] is None else format_value(q["target"])
        flag = " class='warn'" if q["outcome"] == "miss" else ""
        prow.append(f"<tr{flag}><td>{q['mode'].upper()}</td><td>{esc(q['metric'])}</td><td>{esc(q['role'])}</td>"
                    f"<td>{q['prediction']:.3g}</td><td>{_iv(q['interval'])}</td><td>{_iv(ivs.get('posterior'))}</td>"
                    f"<td>{_iv(ivs.get('assumptions'))}</td><td>{_iv(ivs.get('sampling'))}</td><td>{paper}</td>"
                    f"<td>{tag}{esc(q['outcome'])}</td></tr>")  # fmt: skip
    crow = [f"<tr{' class=warn' if c['outcome'] == 'disagree' else ''}><td>{esc(c['id'])}</td>"
            f"<td>{esc(str(c['expected']))}</td><td>{esc(str(c['verdict']))} {esc(str(c.get('p') or ''))}</td>"
            f"<td>{tag}{esc(c['outcome'])}</td></tr>" for c in scored.get("comparisons", [])]  # fmt: skip
    median = ", ".join(f"{k} {v:.2f}" for k, v in res["calibration"]["median"].items())
    s = scored.get("summary") or {}
    return (
        f"<h2>{esc(study)} study: registered predictions from the FC-only calibration</h2>"
        f"<p>Surgeons calibrated on the paper's FC numbers only ({esc(median)}; reading of the paper's times: "
        f"{esc(str(res['calibration'].get('reading', 'transfer')))}). This run froze its predictions in the "
        f"registered record <code>{esc(str(scored.get('record', '')))}</code> (model "
        f"{esc(str(scored.get('fingerprint_digest', '')))}) before this report scored it against the paper: "
        f"{s.get('hit', 0)} hits, {s.get('miss', 0)} misses; {s.get('agree', 0)} comparisons agree, "
        f"{s.get('disagree', 0)} disagree. The prediction comes from "
        f"{res.get('prediction_participants', res['participants'])} calibrated participants; the variants' paired "
        f"differences from {res['participants']} (the same first people): "
        f"{esc('; '.join(f'{k}: {v}' for k, v in res['variants'].items()))}. Intervals: "
        f"{esc(str(res.get('interval_method', '')))}; the sampling interval is for a study of "
        f"{res.get('sampling_size')} participants. Highlighted rows: misses.</p>"
        "<table><tr><th>mode</th><th>metric</th><th>role</th><th>predicted</th><th>combined</th><th>posterior</th>"
        f"<th>assumptions</th><th>sampling</th><th>paper</th><th>outcome</th></tr>{''.join(prow)}</table>"
        "<table><tr><th>comparison</th><th>expected</th><th>paper's verdict</th><th>outcome</th></tr>"
        f"{''.join(crow)}</table>"
    )


def index_html(record: dict[str, Any], gen: dict[str, Any], reports: dict[str, dict[str, Any]], out: Path) -> str:
    """``report/index.html``: the generalisation test, both studies and the predictions, beside the paper's."""
    esc = html.escape
    fig = out / "generalization" / "generalization.png"
    blocks = [
        _study_html(study, key, dvs, reports[study], record, out)
        for study, key, dvs in (
            ("simulation", "simulation_study", ("block_time", "completion_time", "success")),
            ("dvrk", "dvrk_study", ("completion_time", "human_input", "success")),
        )
    ]
    blocks += [_predictions_html(study, res) for study, res in (record.get("predictions") or {}).items()]
    cfg = record["config"]
    agents_used = "retrained agents" if cfg["retrain"] else "shipped agents"
    budget = "; quick budget" if cfg["quick"] else ""
    timing = json.dumps({k: round(v, 1) for k, v in record["seconds"].items()})
    return f"""<!doctype html>
<html><head><meta charset="utf-8"><title>cosurgeon reproduce</title>
<style>body{{font-family:sans-serif;max-width:1100px;margin:2em auto;color:#222}}
table{{border-collapse:collapse;margin:1em 0}}td,th{{border:1px solid #ccc;padding:4px 8px;text-align:left}}
.note{{color:#555;font-size:90%}}.warn{{background:#fff4d6;padding:8px;border-left:4px solid #e0a800}}</style>
</head><body>
<h1>cosurgeon reproduce</h1>
<p class="warn">Our results come from <b>simulated operators</b> in a MuJoCo simulation of the dVRK PSM. The paper's
columns are <b>human data from the paper</b>, shown for comparison only; nothing here was fitted to them.</p>
<p>seed {cfg["seed"]}; {agents_used}{budget}; generated {esc(record["created_utc"])};
time per step [s]: {esc(timing)}</p>
<h2>Generalisation test (Fig. 4)</h2>
<img src="data:image/png;base64,{_b64(fig)}" style="max-width:100%">
<table><tr><th>agent</th><th>ours: successes without a failure (placed)</th><th>paper</th></tr>
{_generalization_rows(gen)}</table>
{"".join(blocks)}
<h2>Software</h2><pre>{esc(json.dumps(record["versions"], indent=1))}</pre>
<h2>Configuration</h2><pre>{esc(json.dumps(cfg, indent=1))}</pre>
</body></html>
"""
