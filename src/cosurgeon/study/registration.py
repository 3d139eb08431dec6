"""Pre-registered predictions: a record frozen before the comparison, and the scoring of it.

:func:`preregister` runs the predictions (:func:`cosurgeon.study.predict.predict`) and freezes them into a record
(:data:`RECORD_SCHEMA`, version :data:`RECORD_VERSION`, JSON): the model's fingerprint
(:func:`cosurgeon.study.fingerprint.model_fingerprint`), every predicted quantity with its interval(s), each declared
comparison (the quantity, the two modes, the test, the expected direction), the time and the command. The record
holds no value of the paper: it is written before any is looked at.

:func:`score` reads a record and scores it against the paper (:mod:`cosurgeon.study.paper`: its published means and
its verdicts, quoted as it gives them) or against a study database (a lab's own study: its means, and the paper's
statistics run on it, :func:`cosurgeon.study.stats.analyze`). A quantity is a *hit* when the target lies inside the
interval (ends included), a *miss* otherwise; a comparison *agrees* when the verdict is the expected direction. The
prediction is never recomputed. A record whose model fingerprint differs from the installed model's is refused
(:class:`StaleRecordError`) unless it is scored *post hoc*, and then every line says so.

A comparison's expected direction follows one rule, fixed here and recorded in each comparison (:data:`RULE`):
``a < b`` ("less") when a's interval lies wholly below b's, ``a > b`` ("greater") when wholly above, ``similar``
when the intervals overlap.
"""

from __future__ import annotations

import datetime as _dt
import json
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from cosurgeon.errors import CosurgeonError

if TYPE_CHECKING:
    from cosurgeon.backend import Backend
    from cosurgeon.study.predict import Variant

__all__ = [
    "MEASURE_METRICS",
    "READ_VERSIONS",
    "RECORD_SCHEMA",
    "RECORD_VERSION",
    "RULE",
    "RegistrationError",
    "StaleRecordError",
    "build_record",
    "declared_comparisons",
    "format_value",
    "load_record",
    "preregister",
    "score",
    "score_lines",
    "write_record",
]

RECORD_SCHEMA = "cosurgeon.preregistration"
RECORD_VERSION = 2
#: Record versions this cosurgeon reads: version 1 (r2's records) has one interval per quantity, the range over the
#: prediction and every variant; version 2 has the intervals per source (:data:`cosurgeon.study.predict.
#: INTERVAL_SOURCES`), scored on the combined one.
READ_VERSIONS = (1, 2)
RULE = ("expected a < b when a's interval lies wholly below b's, a > b when wholly above, similar when they overlap; "
        "verdict of a test: a < b or a > b when its p < alpha, by the means, else similar")  # fmt: skip
#: The predicted metric (:data:`cosurgeon.study.predict.METRICS`) each of the paper's measures is compared with.
#: The paper's human input is compared with the ratio to FC of ``human_input``, ``sum(|dx_h|)`` in tool space: eq. (1)
#: calls ``dx_h(t)`` "the human input" (docs/study.md, "One human-input measure").
MEASURE_METRICS: dict[str, str] = {
    "completion_time": "completion_time_s",
    "human_input": "human_input_ratio",
    "success": "success",
    "clutch_time": "clutch_time_s",
    "obstacle_interaction": "obstacle_interaction",
}
_WORDS = {"less": "<", "greater": ">", "similar": "~"}
_TESTS = {
    "completion_time": "the paper's pipeline on participant means (Shapiro-Wilk; one-way ANOVA + Fisher's LSD, or "
    "Friedman + Wilcoxon), alpha 0.05",
    "human_input": "the paper's pipeline on participant means of human_input, sum(|dx_h|) (Shapiro-Wilk; one-way "
    "ANOVA + Fisher's LSD, or Friedman + Wilcoxon), alpha 0.05",
    "success": "the paper's pipeline on participant success fractions (Shapiro-Wilk; one-way ANOVA + Fisher's LSD, "
    "or Friedman + Wilcoxon), alpha 0.05",
    "clutch_time": "the paper's pipeline on participant means of clutch time per trial (Shapiro-Wilk; one-way ANOVA "
    "+ Fisher's LSD, or Friedman + Wilcoxon), alpha 0.05; the paper gives its verdict in words, without a p-value",
    "obstacle_interaction": "the paper's pipeline on each participant's fraction of physical-obstacle trials with a "
    "contact, alpha 0.05; the paper states only the order of the modes, without a test",
}
ALPHA = 0.05
#: FC's metrics the calibration was fitted to (:data:`cosurgeon.study.calibration.FC_TARGETS`): scored like the
#: others, but a fit, not a prediction (``role``).
_FITTED = ("completion_time_s", "success", "block_time_s")


class RegistrationError(CosurgeonError):
    """A record is missing, corrupt, of another schema or version, or cannot be scored as asked."""


class StaleRecordError(RegistrationError):
    """A record was made with another model than the installed one (score it post hoc, or register again)."""


# ------------------------------------------------------------------------------------------------ making a record
def _time_metric(protocol: str, reading: str) -> str:
    from cosurgeon.study.predict import BLOCK_METRIC

    return BLOCK_METRIC if protocol == "simulation" and reading == "block-total" else "completion_time_s"


def _metric_of(measure: str, protocol: str, reading: str) -> str:
    return _time_metric(protocol, reading) if measure == "completion_time" else MEASURE_METRICS[measure]


def _expected(ia: Sequence[float | None], ib: Sequence[float | None]) -> str | None:
    if None in (*ia, *ib):
        return None
    (alo, ahi), (blo, bhi) = (float(ia[0]), float(ia[1])), (float(ib[0]), float(ib[1]))  # type: ignore[arg-type]
    return "less" if ahi < blo else "greater" if alo > bhi else "similar"


def declared_comparisons(protocol: str, quantities: Sequence[Mapping[str, Any]], reading: str) -> list[dict[str, Any]]:
    """The comparisons a record declares: the pairs the paper tested (:func:`cosurgeon.study.paper.paper_verdicts`:
    which pairs, never their outcome), each with its expected direction by :data:`RULE` from the quantities'
    intervals; a pair without both intervals is declared with no expectation (``expected`` None)."""
    from cosurgeon.study.paper import paper_verdicts

    by = {(q["mode"], q["metric"]): q for q in quantities}
    # FC's human-input ratio is 1 by definition (the ratio's denominator): an exact interval to compare against.
    by.setdefault(("fc", "human_input_ratio"), {"interval": [1.0, 1.0]})
    out: list[dict[str, Any]] = []
    for v in paper_verdicts(protocol):
        metric = _metric_of(v.measure, protocol, reading)
        qa, qb = by.get((v.a, metric)), by.get((v.b, metric))
        exp = _expected(qa["interval"], qb["interval"]) if qa and qb else None
        stmt = f"{v.a.upper()} {_WORDS[exp]} {v.b.upper()} {v.measure.replace('_', ' ')}" if exp else None
        out.append({"id": f"{v.measure}:{v.a}-{v.b}", "measure": v.measure, "metric": metric, "modes": [v.a, v.b],
                    "test": _TESTS[v.measure], "alpha": ALPHA, "rule": RULE, "expected": exp,
                    "statement": stmt})  # fmt: skip
    return out


def build_record(
    result: Mapping[str, Any], fingerprint: Mapping[str, Any], command: str, created_utc: str | None = None
) -> dict[str, Any]:
    """A record from :func:`~cosurgeon.study.predict.predict`'s result and the model's fingerprint. The paper's
    values that the result shows beside the predictions are left out."""
    from cosurgeon.study.predict import predicted_cells

    reading = str((result.get("calibration") or {}).get("reading", "transfer"))
    quantities: list[dict[str, Any]] = []
    for mode, metric, c in predicted_cells(result["predictions"]):
        if mode == "fc" and metric == "human_input_ratio":
            continue  # the ratio of FC to itself: 1 by definition
        lo, hi = c["interval"]
        role = "calibration target" if mode == "fc" and metric in _FITTED else "prediction"
        quantities.append({"id": f"{mode}:{metric}", "mode": mode, "metric": metric, "role": role,
                           "prediction": c["prediction"], "interval": [lo, hi],
                           "intervals": dict(c.get("intervals") or {"variants": [lo, hi]}),
                           "variants": dict(c["variants"]),
                           "differences": dict(c.get("differences") or {})})  # fmt: skip
    protocol = str(result["protocol"])
    return {
        "schema": RECORD_SCHEMA,
        "schema_version": RECORD_VERSION,
        "created_utc": created_utc or _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds"),
        "command": command,
        "fingerprint": dict(fingerprint),
        "protocol": protocol,
        "participants": result["participants"],
        "prediction_participants": result.get("prediction_participants", result["participants"]),
        "seed": result["seed"],
        "agent": result["agent"],
        "calibration": dict(result["calibration"]),
        "variants": dict(result["variants"]),
        "interval": str(
            result.get("interval_method")
            or "variants: the minimum and maximum over the prediction and every variant's value"
        ),
        "sampling_size": result.get("sampling_size"),
        "quantities": quantities,
        "comparisons": declared_comparisons(protocol, quantities, reading),
    }


def write_record(path: Path, record: Mapping[str, Any], overwrite: bool = False) -> Path:
    """Write a record (atomically). A registered record is frozen: an existing file is refused unless
    ``overwrite``.

    Raises:
        RegistrationError: the file exists.
    """
    path = Path(path)
    if path.exists() and not overwrite:
        raise RegistrationError(f"{path} exists; a registered record is frozen: write a new file (or pass --force)")
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(json.dumps(record, indent=1, allow_nan=False) + "\n")
    tmp.replace(path)
    return path


def preregister(
    path: Path,
    protocol: str,
    participants: int,
    seed: int = 0,
    variants: Sequence[Variant] | None = None,
    work: Path | None = None,
    backend: Backend | None = None,
    command: str = "",
    overwrite: bool = False,
    progress: bool = False,
    prediction_participants: int | None = None,
) -> dict[str, Any]:
    """Run the predictions of the installed model (shipped calibration, the protocol's agent) and freeze them into a
    record at ``path``.

    Args:
        path: the record (refused if it exists, unless ``overwrite``).
        protocol: ``"dvrk"`` or ``"simulation"``.
        participants: simulated participants per variant.
        seed: the study seed.
        variants: the variants (one must be ``calibrated``) [default: all of
            :data:`cosurgeon.study.predict.VARIANTS`].
        work: where the variants' study databases go (resumable) [default ``out/preregister-<protocol>``].
        backend: where the participants run.
        command: the command line, recorded.
        overwrite: replace an existing record.
        progress: show progress bars.
        prediction_participants: people of the prediction itself (the ``calibrated`` variant) [default:
            ``participants``]; the other variants' paired differences use its first ``participants``.

    Raises:
        RegistrationError: the record exists.
        ConfigError: bad arguments (:func:`~cosurgeon.study.predict.predict`).
    """
    from cosurgeon.study.fingerprint import model_fingerprint
    from cosurgeon.study.predict import VARIANTS, predict

    if Path(path).exists() and not overwrite:
        write_record(path, {}, overwrite=False)  # raises the one-line refusal before anything runs
    fingerprint = model_fingerprint(protocol)
    work = work or Path("out") / f"preregister-{protocol}"
    result = predict(work, protocol, participants, seed, None, None, tuple(variants or VARIANTS), backend, progress,
                     prediction_participants=prediction_participants)  # fmt: skip
    if model_fingerprint(protocol)["components"] != fingerprint["components"]:
        raise RegistrationError("the installed model changed while the predictions ran; register again")
    record = build_record(result, fingerprint, command)
    write_record(path, record, overwrite)
    return record


# ---------------------------------------------------------------------------------------------- reading a record
def load_record(path: Path) -> dict[str, Any]:
    """Read and check a record.

    Raises:
        RegistrationError: missing, not JSON, not a record, another version, or lacking a field (one line).
    """
    path = Path(path)
    try:
        data = json.loads(path.read_text())
    except FileNotFoundError:
        raise RegistrationError(f"{path} does not exist; make a record with `cosurgeon study preregister`") from None
    except (json.JSONDecodeError, UnicodeDecodeError) as e:
        raise RegistrationError(f"{path} is not valid JSON ({e}); it is not a readable pre-registered record") \
            from None  # fmt: skip
    if not isinstance(data, dict) or data.get("schema") != RECORD_SCHEMA:
        raise RegistrationError(f"{path} is not a pre-registered record (schema {RECORD_SCHEMA!r}); make one with "
                                "`cosurgeon study preregister`")  # fmt: skip
    if data.get("schema_version") not in READ_VERSIONS:
        raise RegistrationError(f"{path} is record version {data.get('schema_version')!r}; this cosurgeon reads "
                                f"versions {', '.join(map(str, READ_VERSIONS))}")  # fmt: skip
    for key, kind in (("fingerprint", dict), ("protocol", str), ("quantities", list), ("comparisons", list)):
        if not isinstance(data.get(key), kind):
            raise RegistrationError(f"{path} lacks a valid {key!r}; the record is corrupt")
    for q in data["quantities"]:
        iv = q.get("interval") if isinstance(q, dict) else None
        if not (isinstance(q, dict) and {"mode", "metric"} <= q.keys() and isinstance(iv, list) and len(iv) == 2):
            raise RegistrationError(f"{path} holds a quantity without a mode, a metric and an interval; it is corrupt")
    return data


# ------------------------------------------------------------------------------------------------ scoring a record
def _paper_targets(protocol: str, reading: str) -> dict[str, dict[str, float | tuple[float, float]]]:
    """The paper's values per mode and metric: its means (:func:`~cosurgeon.study.predict._paper_values`) and, for
    the dVRK study, its per-condition success as it words it (:data:`cosurgeon.study.paper.DVRK_CONDITION_SUCCESS`;
    a range where it says "near 100%")."""
    from cosurgeon.study.paper import DVRK_CONDITION_SUCCESS
    from cosurgeon.study.predict import _paper_values

    out: dict[str, dict[str, float | tuple[float, float]]] = {m: dict(v) for m, v in
                                                              _paper_values(protocol, reading).items()}  # fmt: skip
    if protocol == "dvrk":
        for m, conds in DVRK_CONDITION_SUCCESS.items():
            for c, t in conds.items():
                out.setdefault(m, {})[f"success@{c}"] = t
    return out


def _hit(interval: Sequence[float | None], target: Any) -> str:
    """``hit`` when the target (a value, or a ``[lo, hi]`` range the paper's words give) lies inside the interval
    (a range: overlaps it), ends included; else ``miss``; ``no target`` or ``no prediction`` without either."""
    lo, hi = interval
    if isinstance(target, list | tuple):
        tlo, thi = float(target[0]), float(target[1])
    elif target is None or not math.isfinite(float(target)):
        return "no target"
    else:
        tlo = thi = float(target)
    if lo is None or hi is None:
        return "no prediction"
    return "hit" if float(lo) <= thi and tlo <= float(hi) else "miss"


def _db_rows(db: Path) -> tuple[list[dict[str, Any]], str, bool]:
    from cosurgeon.study.protocol import PROTOCOLS
    from cosurgeon.study.storage import StudyDB

    if not Path(db).is_file():
        raise RegistrationError(f"the study database {db} does not exist; give --against paper or a study database")
    with StudyDB.open(db, create=False) as sdb:
        rows = list(sdb.trials())
        meta = sdb.meta()
    protocol = str(meta.get("protocol", ""))
    proto = PROTOCOLS.get(protocol)
    blocks = proto is not None and any(b.until_successes for b in proto.blocks(int(meta.get("seed", 0) or 0)))
    return rows, protocol, blocks


_DB_COLUMNS = {"completion_time_s": "completion_time", "human_input_ratio": "human_input", "success": "success",
               "clutch_time_s": "clutch_time", "block_time_s": "completion_time",
               "obstacle_interaction": "obstacle_contacts"}  # fmt: skip


def _participant_values(rows: Sequence[Mapping[str, Any]], metric: str) -> dict[Any, dict[str, float]]:
    """``{participant: {mode: value}}`` of a metric from test trials (as :func:`~cosurgeon.study.predict.
    summarise_study` defines it per participant: the block time is a sum, the others means)."""
    acc: dict[Any, dict[str, list[float]]] = {}
    col = _DB_COLUMNS[metric]
    for r in rows:
        if r.get("phase") != "test" or (metric == "completion_time_s" and not r.get("placed")):
            continue
        if metric == "obstacle_interaction" and r.get("obstacle") != "physical":
            continue
        v = r.get(col)
        if v is None or not math.isfinite(float(v)):
            continue
        if metric == "obstacle_interaction":
            v = float(float(v) > 0)
        acc.setdefault(r["participant"], {}).setdefault(str(r["mode"]), []).append(float(v))
    agg = sum if metric == "block_time_s" else (lambda vs: sum(vs) / len(vs))
    return {p: {m: float(agg(vs)) for m, vs in modes.items()} for p, modes in acc.items()}


def _test_verdict(rows: Sequence[Mapping[str, Any]], metric: str, a: str, b: str) -> dict[str, Any]:
    """The paper's statistics on a study's rows for one pair: verdict, p and path, or why it could not run."""
    import pandas as pd

    from cosurgeon.study.power import _pair_p
    from cosurgeon.study.stats import analyze

    values = _participant_values(rows, metric)
    cells = [(str(p), m, v) for p, ms in values.items() for m, v in ms.items()]
    try:
        res = analyze(pd.DataFrame(cells, columns=["subject", "mode", "y"]), "y", "mode", "subject", alpha=ALPHA)
    except (CosurgeonError, KeyError, ValueError) as exc:
        return {"verdict": None, "p": None, "note": f"not tested: {str(exc).splitlines()[0]}"}
    if a not in res["conditions"] or b not in res["conditions"]:
        return {"verdict": None, "p": None, "note": f"not tested: the study lacks {a} or {b}"}
    p = _pair_p(res, a, b)
    ma, mb = res["descriptives"][a]["mean"], res["descriptives"][b]["mean"]
    if not math.isfinite(p):
        return {"verdict": None, "p": None, "note": "not tested: no p-value for the pair"}
    verdict = ("less" if ma < mb else "greater") if p < ALPHA else "similar"
    return {"verdict": verdict, "p": f"p = {p:.3g}", "note": f"{res['path']} path, {res['n_subjects']} participants"}


def _fingerprint_check(record: Mapping[str, Any], installed: Mapping[str, Any] | None, post_hoc: bool) -> list[str]:
    from cosurgeon.study.fingerprint import differences, model_fingerprint

    installed = installed if installed is not None else model_fingerprint(str(record["protocol"]))
    diff = differences(record["fingerprint"], installed)
    if diff and not post_hoc:
        raise StaleRecordError(f"the record was made with another model than the installed one ({'; '.join(diff)}); "
                               "register again, or score it with --post-hoc")  # fmt: skip
    return diff


def score(
    record: Mapping[str, Any],
    against: str | Path = "paper",
    post_hoc: bool = False,
    installed: Mapping[str, Any] | None = None,
) -> dict[str, Any]:
    """Score a record against the paper (``"paper"``) or a study database.

    Args:
        record: :func:`load_record`'s output.
        against: ``"paper"`` or the path of a study database.
        post_hoc: score a record of another model (then every line is marked post hoc).
        installed: the installed model's fingerprint [default: :func:`model_fingerprint` now].

    Returns:
        ``quantities`` (each with its ``target`` and ``outcome``: hit, miss, no target), ``comparisons`` (each with
        the ``verdict``, its ``p`` and source, and ``outcome``: agree, disagree, not tested), ``summary`` counts, the
        fingerprint ``differences`` and ``post_hoc``.

    Raises:
        StaleRecordError: another model's record without ``post_hoc``.
        RegistrationError: a study database that does not exist, or of another protocol.
    """
    from cosurgeon.study.paper import paper_verdicts
    from cosurgeon.study.predict import summarise_study

    diff = _fingerprint_check(record, installed, post_hoc)
    protocol = str(record["protocol"])
    reading = str((record.get("calibration") or {}).get("reading", "transfer"))
    if str(against) == "paper":
        source = "paper"
        targets = _paper_targets(protocol, reading)
        verdicts = {f"{v.measure}:{v.a}-{v.b}": v for v in paper_verdicts(protocol)}
        rows: list[dict[str, Any]] = []
    else:
        rows, db_protocol, blocks = _db_rows(Path(against))
        if db_protocol != protocol:
            raise RegistrationError(f"{against} is a {db_protocol or 'unknown'} study; the record predicts the "
                                    f"{protocol} study")  # fmt: skip
        source = str(against)
        targets = {m: {k: v for k, v in c.items() if v is not None} for m, c in summarise_study(rows, blocks).items()}
        verdicts = {}
    quantities = []
    for q in record["quantities"]:
        t = targets.get(q["mode"], {}).get(q["metric"])
        by_source = {name: _hit(iv, t) for name, iv in (q.get("intervals") or {}).items()
                     if isinstance(iv, list) and len(iv) == 2}  # fmt: skip
        quantities.append({"id": q.get("id", f"{q['mode']}:{q['metric']}"), "mode": q["mode"], "metric": q["metric"],
                           "role": q.get("role", "prediction"), "prediction": q.get("prediction"),
                           "interval": q["interval"], "target": t, "outcome": _hit(q["interval"], t),
                           "by_source": by_source, "post_hoc": post_hoc})  # fmt: skip
    comparisons = []
    for c in record["comparisons"]:
        a, b = c["modes"]
        if source == "paper":
            v = verdicts.get(c["id"])
            got = {"verdict": v.verdict if v else None, "p": v.p if v else None,
                   "note": v.quote if v else "the paper gives no verdict"}  # fmt: skip
        else:
            got = _test_verdict(rows, c["metric"], a, b)
        exp = c.get("expected")
        outcome = ("not tested" if got["verdict"] is None else "no expectation" if exp is None
                   else "agree" if got["verdict"] == exp else "disagree")  # fmt: skip
        comparisons.append({"id": c["id"], "modes": [a, b], "measure": c["measure"], "expected": exp,
                            "statement": c.get("statement"), **got, "outcome": outcome,
                            "post_hoc": post_hoc})  # fmt: skip
    summary = {k: sum(q["outcome"] == k for q in quantities) for k in ("hit", "miss", "no target")}
    summary.update(
        {k: sum(c["outcome"] == k for c in comparisons) for k in ("agree", "disagree", "not tested", "no expectation")}
    )
    return {"record_created_utc": record.get("created_utc"), "fingerprint_digest": record["fingerprint"].get("digest"),
            "protocol": protocol, "against": source,
            "post_hoc": post_hoc, "differences": diff, "quantities": quantities, "comparisons": comparisons,
            "summary": summary}  # fmt: skip


def format_value(x: Any) -> str:
    """A value (or a ``[lo, hi]`` range) as text, three significant digits; ``n/a`` for None."""
    if isinstance(x, list | tuple):
        return f"[{format_value(x[0])}, {format_value(x[1])}]"
    return "n/a" if x is None else f"{float(x):.3g}"


def score_lines(scored: Mapping[str, Any]) -> list[str]:
    """The scored record as text lines; with ``post_hoc`` every line starts with ``post-hoc``."""
    tag = "post-hoc " if scored["post_hoc"] else ""
    out = [f"{tag}record of the {scored['protocol']} study ({scored['record_created_utc']}) against "
           f"{scored['against']}" + (f"; model differs: {'; '.join(scored['differences'])}"
                                     if scored["differences"] else "")]  # fmt: skip
    for q in scored["quantities"]:
        lo, hi = q["interval"]
        what = "predicted" if q["role"] == "prediction" else "fitted   "
        src = q.get("by_source") or {}
        parts = ", ".join(f"{k} {v}" for k, v in src.items() if k != "combined" and v in ("hit", "miss"))
        out.append(f"{tag}{q['outcome']:10s} {q['mode'].upper():6s} {q['metric']:18s} {what} "
                   f"{format_value(q['prediction'])} [{format_value(lo)}, {format_value(hi)}], "
                   f"{'paper' if scored['against'] == 'paper' else 'study'} {format_value(q['target'])}"
                   + (f" (by source: {parts})" if parts else ""))  # fmt: skip
    for c in scored["comparisons"]:
        a, b = (m.upper() for m in c["modes"])
        said = f"{c['verdict']}" + (f" ({c['p']})" if c.get("p") else "") if c["verdict"] else c.get("note", "")
        out.append(f"{tag}{c['outcome']:10s} {a} vs {b} {c['measure']}: expected {c['expected']}, "
                   f"{'paper' if scored['against'] == 'paper' else 'study'} {said}")  # fmt: skip
    s = scored["summary"]
    out.append(f"{tag}summary: {s['hit']} hits, {s['miss']} misses, {s['no target']} without a target; "
               f"{s['agree']} comparisons agree, {s['disagree']} disagree, {s['not tested']} not tested")  # fmt: skip
    return out
