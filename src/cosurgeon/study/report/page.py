"""The report as one self-contained HTML page: the figures inline, the tables, the tests and the configuration."""

from __future__ import annotations

import html
import json
import math
from collections.abc import Callable
from typing import Any

from cosurgeon.study.report.definitions import BLOCK_DV, DVS


def _fmt(v: Any, digits: int = 3) -> str:
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "&ndash;"
    return f"{v:.{digits}g}"


def _descriptive_rows(table: list[dict[str, Any]]) -> str:
    """The rows of the descriptives table: one per DV and mode, or the DV's error across the row."""
    esc = html.escape
    rows = []
    for r in table:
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
    return "".join(rows)


def _completion_rows(completion: dict[str, Any]) -> str:
    """The rows of the censored completion-time table, one per mode."""
    comp = []
    for m, c in completion.items():
        med = "not reached" if c["km_median"] is None else f"{c['km_median']:.1f}"
        ci = f"[{_fmt(c['km_ci_low'], 4)}, {'not reached' if c['km_ci_high'] is None else _fmt(c['km_ci_high'], 4)}]"
        mean = "&ndash;" if c["completed_mean"] is None else f"{c['completed_mean']:.1f}"
        sd = "" if c["completed_sd"] is None else f" &plusmn; {c['completed_sd']:.1f}"
        comp.append(
            f"<tr><td>{m.upper()}</td><td>{c['trials']}</td><td>{c['placed']}</td><td>{c['timeouts']}</td>"
            f"<td>{mean}{sd}</td><td>{med}</td><td>{ci}</td></tr>"
        )
    return "".join(comp)


def _ratio_rows(ratios: dict[str, dict[str, Any]]) -> str:
    """The rows of the human-input-relative-to-FC table, one per measure and mode."""
    ratio_rows = []
    for dv, by_mode in ratios.items():
        for m, r in by_mode.items():
            ratio_rows.append(
                f"<tr><td>{html.escape(dv)}</td><td>{m.upper()}</td><td>{r['n']}</td><td>{_fmt(r['ratio_of_means'])}</td>"
                f"<td>{_fmt(r['median'])}</td><td>{_fmt(r['mean'])}</td></tr>"
            )
    return "".join(ratio_rows)


def _mode_table(
    by_mode: dict[str, Any], heads: tuple[str, ...], cells: Callable[[dict[str, Any]], tuple[Any, ...]], empty: str
) -> str:
    """A table of one row per mode (the mode, then the ``cells`` of its entry) under ``heads``; ``empty`` if none."""
    if not by_mode:
        return empty
    head = "".join(f"<th>{h}</th>" for h in ("mode", *heads))
    rows = "".join(
        f"<tr><td>{m.upper()}</td>" + "".join(f"<td>{c}</td>" for c in cells(e)) + "</tr>" for m, e in by_mode.items()
    )
    return f"<table><tr>{head}</tr>{rows}</table>"


def _obstacle_html(obstacles: dict[str, Any]) -> str:
    """The obstacle-interaction table, or a line saying there were no physical-obstacle trials."""
    return _mode_table(
        obstacles,
        ("physical-obstacle trials", "with a contact", "likelihood", "contacts"),
        lambda o: (o["trials"], o["trials_with_contact"], _fmt(o["likelihood"]), o["contacts"]),
        "<p>No trials with the physical obstacle.</p>",
    )


def _rescue_html(rescues: dict[str, Any]) -> str:
    """The table of the human against the agent alone, or a line saying none were stored."""
    return _mode_table(
        rescues,
        ("trials", "agent alone succeeded", "with the human", "rescued by the human", "lost by the human"),
        lambda r: (r["trials"], r["agent_alone"], r["shared"], r["rescued"], r["lost"]),
        "<p>No agent-alone outcomes stored (run the study with --agent-alone).</p>",
    )


def _tests_html(statistics: dict[str, Any]) -> str:
    """Each analysed DV: the path the analysis took and why, its tests (as JSON) and its notes."""
    esc = html.escape
    tests = []
    for dv, r in statistics.items():
        if "error" in r:
            continue
        tests.append(f"<h3>{esc(DVS.get(dv, BLOCK_DV[1]))}</h3><p>{esc(r['path_reason'])}</p>")
        block = r.get(r["path"]) or {}
        tests.append(f"<pre>{esc(json.dumps(block, indent=1, default=str)[:6000])}</pre>")
        for note in r.get("notes", []):
            tests.append(f"<p class=note>note: {esc(note)}</p>")
    return "".join(tests)


def _questionnaire_html(b64_questionnaire: list[str]) -> str:
    """The questionnaire figures inline, or a line saying nobody answered."""
    if b64_questionnaire:
        questionnaire = "".join(
            f'<img src="data:image/png;base64,{b}" style="max-width:100%">' for b in b64_questionnaire
        )
        return "<p>The paper's custom TLX (0..10) and preference questions, answered by people.</p>" + (questionnaire)
    return "<p>No questionnaires: simulated participants answer none, and no person has filled one in.</p>"


def _remote_html(remote: dict[str, Any]) -> str:
    """A note on the remote (browser) trials, when there are any."""
    if not remote.get("test_trials"):
        return ""

    def ms(v: Any) -> str:
        return "-" if v is None else f"{v:.1f} ms"

    return (
        f"\n<p class=remote><b>Remote:</b> {remote['test_trials']} of these test trials, by {remote['participants']} "
        "participants, were run from a browser (cosurgeon web serve), analysed as every other trial and labelled "
        f"<code>remote</code> in the export. Round-trip latency: median p50 {ms(remote.get('rtt_p50_ms_median'))}, "
        f"worst p99 {ms(remote.get('rtt_p99_ms_max'))}; {remote.get('dropped_frames', 0)} input frames dropped, "
        f"{remote.get('late_ticks', 0)} ticks on late input (held, docs/web-study.md).</p>"
    )


def model_lines(model: dict[str, Any]) -> list[str]:
    """The population, agent and model of the study (:func:`cosurgeon.study.model.describe_model`), as text lines."""
    lines = [
        f"population: {model.get('population', 'not recorded')}",
        f"agent: {model.get('agent', 'not recorded')}",
        f"model fingerprint: {model.get('digest', 'not recorded')} (commit {model.get('commit', 'not recorded')})",
    ]
    if model.get("trials_before_record"):
        lines.append(f"  recorded when resumed after {model['trials_before_record']} trials of an unrecorded model")
    for c in model.get("changes", []):
        was = f"{str(c['from_digest'])[:12]} (commit {c['from_commit']})"
        lines.append(f"  model changed after {c['trials_before']} trials (--allow-model-change): from {was}, "
                     f"{'; '.join(c['differences'])}")  # fmt: skip
    return lines


def _model_html(model: dict[str, Any]) -> str:
    """The population, agent and model of the study, one line each."""
    return "<h2>Model</h2><ul>" + "".join(f"<li>{html.escape(line)}</li>" for line in model_lines(model)) + "</ul>"


def _html(report: dict[str, Any], b64_figures: list[str], b64_questionnaire: list[str]) -> str:
    esc = html.escape
    study = report["study"]
    rows = _descriptive_rows(report["table"])
    comp = _completion_rows(report["completion"])
    ratio_rows = _ratio_rows(report["ratios_to_fc"])
    rescue_html = _rescue_html(report.get("agent_rescues", {}))
    tests = _tests_html(report["statistics"])
    definitions = "".join(f"<li><b>{esc(k)}</b>: {esc(v)}</li>" for k, v in report["definitions"].items())
    figures = "".join(f'<img src="data:image/png;base64,{b}" style="max-width:100%">' for b in b64_figures)
    questionnaire = _questionnaire_html(b64_questionnaire)
    obstacle_html = _obstacle_html(report["obstacle_interactions"])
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
    }. Simulated participants give simulated results, not human data.</p>{_remote_html(report.get("remote", {}))}
{_model_html(report.get("model", {}))}
<h2>Definitions</h2><ul>{definitions}</ul>
<h2>Figures</h2>{figures}
<h2>Completion time, timeouts censored</h2>
<table><tr><th>mode</th><th>trials</th><th>placed</th><th>timeouts</th><th>placed trials: mean &plusmn; SD [s]</th>
<th>Kaplan-Meier median [s]</th><th>95 % CI [s]</th></tr>{comp}</table>
<p class=note>Kaplan-Meier over all test trials of the mode, pooled over participants; a trial that did not place the
block is censored at the time it ended.</p>
<h2>Descriptives</h2><table><tr><th>DV</th><th>mode</th><th>n</th><th>mean</th><th>SD</th><th>bootstrap 95 % CI</th>
<th>reduction vs FC</th><th>ratio to FC (of means)</th><th>path</th></tr>{rows}</table>
<h2>Human input relative to FC</h2>
<table><tr><th>measure</th><th>mode</th><th>participants</th><th>ratio of means</th><th>median ratio</th>
<th>mean ratio</th></tr>{ratio_rows}</table>
<p class=note>Unit-free: each participant's value under the mode divided by their own FC value. The paper's human
input (no unit given) gives SUP / FC = 0.45 and SEG-A / FC = 0.80 from its means.</p>
<h2>Obstacle interactions</h2>{obstacle_html}
<h2>The human and the agent alone</h2>{rescue_html}
<p class=note>Success as defined above; the agent alone ran from the same start in the same loop (50 Hz, speed caps,
eq. (2)) with an idle operator, for at most 120 s.</p>
<h2>Questionnaires</h2>{questionnaire}
<h2>Tests</h2>{tests}
<h2>Configuration and software</h2><pre>{config}</pre><pre>{versions}</pre>
</body></html>
"""
