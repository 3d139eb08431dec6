"""``cosurgeon calibrate`` and ``cosurgeon study power``: fit the simulated surgeon on manual control, and size a study.

Thin: parse, call :mod:`cosurgeon.study.calibration` / :mod:`cosurgeon.study.power`, print.
"""

from __future__ import annotations

import json
import shlex
import sys
from pathlib import Path
from typing import TYPE_CHECKING

import click

from cosurgeon.cli.backend_options import backend_from_options, backend_options
from cosurgeon.cli.common import emit_json

if TYPE_CHECKING:
    from cosurgeon.study.predict import Variant

PROTOCOLS = click.Choice(["dvrk", "simulation"])


@click.command("calibrate")
@click.option("--protocol", type=PROTOCOLS, default=None, help="Whose people: the dVRK study's or the simulation's.")
@click.option("--simulations", type=click.IntRange(min=8), default=None, help="Prior draws simulated [default 80].")
@click.option("--people", type=click.IntRange(min=1), default=None, help="Participants per draw [default 4].")
@click.option(
    "--attempts", type=click.IntRange(min=1), default=None, help="FC trials per participant (simulation protocol)."
)
@click.option(
    "--rounds",
    type=click.IntRange(min=1),
    default=1,
    show_default=True,
    help="Sequential NPE: each round after the first simulates --simulations draws from the posterior so far.",
)
@click.option("--seed", type=int, default=0, show_default=True)
@click.option(
    "--out",
    type=click.Path(dir_okay=False, path_type=Path),
    default=None,
    help="Where the calibration goes [default calibration-<protocol>.json].",
)
@click.option(
    "--reading",
    type=click.Choice(["transfer", "block", "block-total"]),
    default="transfer",
    show_default=True,
    help="Simulation protocol: read the paper's FC time as one transfer, as the block of three (3x a transfer), or as "
    "the time to complete the block, failed attempts included (simulates whole blocks; --attempts is their cap).",
)
@click.option(
    "--cache",
    type=click.Path(dir_okay=False, path_type=Path),
    default=None,
    help="The simulations' cache (JSON lines) [default: beside --out]; another reading can reuse it.",
)
@click.option("--quick", is_flag=True, help="A smoke-test budget (8 short draws): the posterior stays near the prior.")
@click.option(
    "--check",
    "check_file",
    type=click.Path(dir_okay=False, path_type=Path),
    default=None,
    help="Calibrate nothing: re-simulate some of FILE's stored draws with the installed model and report the drift "
    "per statistic (exit 1 above --tolerance).",
)
@click.option("--draws", type=click.IntRange(min=1), default=2, show_default=True, help="Draws re-simulated (--check).")
@click.option(
    "--tolerance",
    type=click.FloatRange(min=0.0),
    default=0.01,
    show_default=True,
    help="Largest relative drift of a statistic that is not stale (--check).",
)
@backend_options("Simulations run at the same time (results do not depend on it)")
@click.option("--json", "as_json", is_flag=True, help="Print one JSON object.")
def calibrate_cmd(
    protocol: str | None,
    simulations: int | None,
    people: int | None,
    attempts: int | None,
    rounds: int,
    seed: int,
    out: Path | None,
    reading: str,
    cache: Path | None,
    quick: bool,
    check_file: Path | None,
    draws: int,
    tolerance: float,
    backend: str,
    address: str | None,
    workers: int | None,
    as_json: bool,
) -> None:
    """Fit the simulated surgeon's pause, movement, perception and clutch factors to the paper's FC data only.

    Neural posterior estimation (sbi) over FC-only simulations; each simulation is cached beside --out as it lands,
    so the same command resumes. The shipped calibrations came from this command (see docs/study.md). A new file
    records the commit and the model's fingerprint; --check FILE tells whether a file is stale.
    """
    import dataclasses

    if check_file is not None:
        _check(check_file, draws, tolerance, cache, backend, workers, address, as_json)
        return
    if protocol is None:
        raise click.UsageError("give --protocol (dvrk or simulation), or --check FILE")

    from rich.progress import Progress

    from cosurgeon.study.calibration import CalibrationConfig, calibrate, plot_calibration

    cfg = CalibrationConfig.quick(protocol, seed) if quick else CalibrationConfig(protocol, seed=seed)
    cfg = dataclasses.replace(
        cfg,
        simulations=simulations or cfg.simulations,
        people=people or cfg.people,
        attempts=attempts or cfg.attempts,
        reading=reading,
        rounds=rounds,
    )
    out = out or Path(f"calibration-{protocol}.json")
    cache = cache or out.with_name(out.name + ".sims.jsonl")
    command = "cosurgeon " + " ".join(shlex.quote(a) for a in sys.argv[1:])
    with Progress(disable=as_json) as bar, backend_from_options(backend, workers, address) as be:
        task = bar.add_task(f"calibrate {protocol}", total=cfg.simulations * cfg.rounds)
        cal = calibrate(cfg, be, cache, lambda d, t: bar.update(task, completed=d), command=command)
    cal.save(out)
    plot_calibration(cal, out.with_suffix(".png"))
    med, ci = cal.median(), cal.interval(0.9)
    if as_json:
        emit_json({"out": str(out), **cal.to_json()})
        return
    click.echo(f"calibration of the {protocol} protocol's FC data -> {out} (figure {out.with_suffix('.png')})")
    for k in med:
        click.echo(f"  {k:17s} median {med[k]:6.2f}   90% [{ci[k][0]:.2f}, {ci[k][1]:.2f}]")
    click.echo("  posterior predictive check (simulated FC at posterior draws | paper):")
    for i, name in enumerate(cal.target["stats"]):
        vals = [c["stats"][name] for c in cal.check if c["stats"].get(name) is not None]
        sim = f"{sum(vals) / len(vals):.3g}" if vals else "n/a"
        click.echo(f"    {name:17s} {sim:>8s} | {cal.target['values'][i]:.3g}")


def _check(path: Path, draws: int, tolerance: float, cache: Path | None, backend: str, workers: int | None,
           address: str | None, as_json: bool) -> None:  # fmt: skip
    """``cosurgeon calibrate --check``: print the drift of each statistic; exit 1 when stale."""
    from cosurgeon.study.calibration.check import check_calibration

    if backend == "local" and (workers or 1) == 1:
        res = check_calibration(path, draws, tolerance, cache)
    else:
        with backend_from_options(backend, workers, address) as be:
            res = check_calibration(path, draws, tolerance, cache, be)
    if as_json:
        emit_json(res)
    else:
        rec = res["recorded"]
        click.echo(f"{path}: {len(res['draws'])} of its {res['stored_draws']} stored draws ({res['source']}, "
                   f"{res['people']} people each) re-simulated with the installed model; made at commit "
                   f"{rec['commit']}, model {str(rec['model'])[:16]}")  # fmt: skip
        for name, d in res["drift"].items():
            pairs = ", ".join(f"{_fmt(r['stored'][name])} -> {_fmt(r['new'][name])}" for r in res["draws"])
            click.echo(f"  {name:17s} drift {d:8.2%}   ({pairs})")
        verdict = "STALE" if res["stale"] else "current"
        click.echo(f"  {verdict}: largest drift {res['max_drift']:.2%}, tolerance {tolerance:.2%}")
    if res["stale"]:
        raise click.exceptions.Exit(1)


def _fmt(v: float | None) -> str:
    return "n/a" if v is None else f"{v:.4g}"


def _counts(text: str) -> list[int]:
    try:
        counts = [int(x) for x in text.split(",") if x.strip()]
    except ValueError:
        raise click.BadParameter(f"{text!r} is not a list of whole numbers; use e.g. 4,8,12,20,30") from None
    if not counts or any(n < 3 for n in counts):
        raise click.BadParameter(f"each participant count must be at least 3 (Shapiro-Wilk needs 3), got {text!r}")
    return counts


@click.command("power")
@click.option("--protocol", type=PROTOCOLS, default="dvrk", show_default=True, help="The study design.")
@click.option("--participants", default="4,8,12,20,30", show_default=True, help="Study sizes to evaluate.")
@click.option("--repeats", type=click.IntRange(min=1), default=200, show_default=True, help="Drawn studies per size.")
@click.option("--pool", type=click.IntRange(min=3), default=40, show_default=True, help="Simulated participants.")
@click.option(
    "--db",
    "db_path",
    type=click.Path(dir_okay=False, path_type=Path),
    default=None,
    help="Draw from this existing study (a simulated study or a pilot with people) instead of simulating a pool.",
)
@click.option(
    "--calibration",
    default=None,
    help="Calibration file of the simulated pool [default: the shipped one of --protocol].",
)
@click.option("--agent", default=None, help="Agent of the simulated pool [default: the paper's for --protocol].")
@click.option(
    "--metric", type=click.Choice(["completion_time", "human_input", "clutch_time"]), default="completion_time"
)
@click.option("--alpha", type=click.FloatRange(0.0, 1.0, min_open=True, max_open=True), default=0.05)
@click.option("--seed", type=int, default=0, show_default=True, help="Seeds the pool and the drawn studies.")
@click.option(
    "--out",
    type=click.Path(file_okay=False, path_type=Path),
    default=Path("power"),
    show_default=True,
    help="Folder for the pool database, power.json and power.png.",
)
@click.option("--quick", is_flag=True, help="A smoke-test budget: a pool of 6, 20 repeats, sizes 4 and 8.")
@backend_options("Simulated participants run at the same time (results do not depend on it)")
@click.option("--json", "as_json", is_flag=True, help="Print one JSON object.")
def study_power_cmd(
    protocol: str,
    participants: str,
    repeats: int,
    pool: int,
    db_path: Path | None,
    calibration: str | None,
    agent: str | None,
    metric: str,
    alpha: float,
    seed: int,
    out: Path,
    quick: bool,
    backend: str,
    address: str | None,
    workers: int | None,
    as_json: bool,
) -> None:
    """Probability that the paper's pipeline detects SUP vs FC (and SEG-A or SEG-S vs FC), per participant count.

    Simulates a pool of calibrated participants (resumable), then draws studies of each size from it with
    replacement and analyses each as the paper does (Shapiro-Wilk; ANOVA + LSD or Friedman + Wilcoxon).
    """
    from cosurgeon.study.power import participant_means, plot_power, power_curve, simulate_pool
    from cosurgeon.study.protocol import get_protocol
    from cosurgeon.study.storage import StudyDB

    counts = _counts(participants)
    if quick:
        pool, repeats, counts = 6, 20, [4, 8]
    if db_path is not None and not db_path.exists():
        raise click.BadParameter(
            f"{db_path} does not exist; give a study database or leave --db out", param_hint="--db"
        )
    out.mkdir(parents=True, exist_ok=True)
    if db_path is not None:
        with StudyDB.open(db_path, create=False) as db:
            rows = list(db.trials())
            protocol = str(db.meta().get("protocol", protocol))
        source = str(db_path)
    else:
        pool_db = out / f"pool-{protocol}-{seed}.db"
        with backend_from_options(backend, workers, address) as be:
            rows = simulate_pool(pool_db, protocol, pool, seed, calibration, agent, be, progress=not as_json)
        source = str(pool_db)
    other = [m for m in get_protocol(protocol).modes if m != "fc"]
    result = power_curve(participant_means(rows, metric), counts, repeats, [(m, "fc") for m in other], alpha, seed,
                         metric)  # fmt: skip
    data = {"source": source, "protocol": protocol, **result.to_json()}
    (out / "power.json").write_text(json.dumps(data, indent=1) + "\n")
    fig = plot_power(result, out / "power.png", title=f"{protocol} study, {metric.replace('_', ' ')}")
    if as_json:
        emit_json({**data, "figure": str(fig)})
        return
    click.echo(f"power of the paper's pipeline ({metric}, alpha {alpha:g}), {repeats} studies per size, drawn from "
               f"{result.pool_size} participants of {source}")  # fmt: skip
    sizes = " ".join(f"{n:>12d}" for n in result.participants)
    click.echo(f"  participants {sizes}   (95% intervals in power.json)")
    for key, pw in result.power.items():
        cells = " ".join(
            f"{p:5.2f} [{lo:.2f},{hi:.2f}]"[:12].rjust(12) for p, (lo, hi) in zip(pw, result.ci[key], strict=True)
        )
        click.echo(f"  {key:12s} {cells}   (pool effect {result.effect[key]:+.3g})")
        n80 = result.smallest_n(key)
        click.echo(f"  {'':12s} 80% power from {n80} participants" if n80 else f"  {'':12s} 80% power not reached")
    for note in result.notes:
        click.echo(f"  note: {note}")
    click.echo(f"  -> {out / 'power.json'}, {fig}")


def chosen_variants(variants: str | None) -> list[Variant]:
    """The variants named in a comma-separated ``--variants`` (with ``calibrated`` first), or all of them."""
    from cosurgeon.study.predict import VARIANTS

    if not variants:
        return list(VARIANTS)
    names = [v.strip() for v in variants.split(",") if v.strip()]
    known = {v.name: v for v in VARIANTS}
    bad = [n for n in names if n not in known]
    if bad:
        raise click.BadParameter(f"unknown variant(s) {bad}; use some of {', '.join(known)}", param_hint="--variants")
    return [known[n] for n in dict.fromkeys(["calibrated", *names])]


@click.command("predict")
@click.option("--protocol", type=PROTOCOLS, default="dvrk", show_default=True, help="The study design.")
@click.option("--participants", type=click.IntRange(min=1), default=4, show_default=True, help="Per variant.")
@click.option("--variants", default=None, help="Comma-separated subset of the variants [default: all].")
@click.option("--calibration", default=None, help="Calibration file [default: the shipped one of --protocol].")
@click.option("--agent", default=None, help="Agent [default: the paper's for --protocol].")
@click.option("--seed", type=int, default=0, show_default=True, help="Study seed (the same people in every variant).")
@click.option(
    "--out",
    type=click.Path(file_okay=False, path_type=Path),
    default=Path("predictions"),
    show_default=True,
    help="Folder for the variants' study databases and predictions-<protocol>.json.",
)
@backend_options("Simulated participants run at the same time (results do not depend on it)")
@click.option("--json", "as_json", is_flag=True, help="Print one JSON object.")
def study_predict_cmd(
    protocol: str,
    participants: int,
    variants: str | None,
    calibration: str | None,
    agent: str | None,
    seed: int,
    out: Path,
    backend: str,
    address: str | None,
    workers: int | None,
    as_json: bool,
) -> None:
    """Predict SUP and SEG with the surgeons calibrated on FC only, with intervals over what FC cannot calibrate.

    Each variant (a posterior draw, no pedal in SUP, other D_min/D_max, a slower or faster agent) is a resumable
    study database under --out; the paper's values are printed beside the predictions, never used to make them.
    """
    from cosurgeon.study.predict import predict, predicted_cells

    chosen = chosen_variants(variants)
    with backend_from_options(backend, workers, address) as be:
        result = predict(out, protocol, participants, seed, calibration, agent, chosen, be, progress=not as_json)
    path = out / f"predictions-{protocol}.json"
    path.write_text(json.dumps(result, indent=1) + "\n")
    if as_json:
        emit_json({"out": str(path), **result})
        return
    click.echo(f"predictions for the {protocol} study ({participants} participants per variant) -> {path}")
    click.echo(f"  intervals: {result['interval_method']}")
    click.echo(f"  {'mode':6s} {'metric':18s} {'predicted':>10s} {'combined':>20s} {'posterior':>20s} "
               f"{'assumptions':>20s} {'sampling':>20s} {'paper':>8s}")  # fmt: skip

    def iv(x: list[float] | None) -> str:
        return "n/a" if x is None else f"[{x[0]:.3g}, {x[1]:.3g}]"

    for mode, metric, c in predicted_cells(result["predictions"]):
        paper = "" if c["paper"] is None else f"{c['paper']:.3g}"
        s = c["intervals"]
        click.echo(f"  {mode:6s} {metric:18s} {c['prediction']:10.3g} {iv(c['interval']):>20s} "
                   f"{iv(s['posterior']):>20s} {iv(s['assumptions']):>20s} {iv(s['sampling']):>20s} "
                   f"{paper:>8s}")  # fmt: skip
    for d in result["disagreements"]:
        click.echo(f"  outside the interval: {d}")
