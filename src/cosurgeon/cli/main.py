"""The ``cosurgeon`` command line (click). Thin: parse, call the library, print.

The command groups live in their own modules under :mod:`cosurgeon.cli` (``bench``, ``trial``/``teleop``, ``study``,
``expert``/``demos``, the learners, ``dvrk``, ``calibrate``) and are registered on :data:`app` here. Errors that
cosurgeon raises on purpose, and usage errors, become one line on stderr and exit code 2.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path
from typing import Any

import click

from cosurgeon.cli.backend_options import backend_options
from cosurgeon.cli.bench import bench
from cosurgeon.cli.calibrate import calibrate_cmd, study_power_cmd, study_predict_cmd
from cosurgeon.cli.common import OBSTACLES, TARGETS, emit_json, json_only_stdout
from cosurgeon.cli.demos import demos, expert
from cosurgeon.cli.dvrk import dvrk
from cosurgeon.cli.learn import compare, evaluate, sweep, train
from cosurgeon.cli.registration import study_compare_cmd, study_preregister_cmd
from cosurgeon.cli.study import study
from cosurgeon.cli.trial import teleop, trial_cmd
from cosurgeon.cli.web import bench_web_cmd, web
from cosurgeon.errors import CosurgeonError

__all__ = ["app", "main"]


@click.group(context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(package_name="cosurgeon")
def app() -> None:
    """Human-robot shared control for surgical robotics on a simulated dVRK PSM."""


@app.command()
@click.option(
    "--out",
    type=click.Path(dir_okay=False, path_type=Path),
    default=Path("episode.mp4"),
    show_default=True,
    help="Output video, .mp4 or .gif; a .json sidecar records the run.",
)
@click.option("--target", type=TARGETS, default="far", show_default=True, help="Goal peg.")
@click.option("--obstacle", type=OBSTACLES, default="physical", show_default=True, help="Obstacle variant.")
@click.option("--seed", type=int, default=0, show_default=True, help="Reset seed (the random start tip position).")
@click.option("--camera", type=click.Choice(["endoscope", "overview"]), default="endoscope", show_default=True)
@click.option("--width", type=click.IntRange(64, 1280), default=640, show_default=True, help="Frame width [px].")
@click.option("--height", type=click.IntRange(64, 960), default=480, show_default=True, help="Frame height [px].")
def render(out: Path, target: str, obstacle: str, seed: int, camera: str, width: int, height: int) -> None:
    """Record a scripted-expert peg transfer from the endoscope view to a video file."""
    from cosurgeon.render import record_expert_episode

    if out.suffix.lower() not in (".mp4", ".gif"):
        raise CosurgeonError(f"--out must end in .mp4 or .gif, got {out.name!r}")
    record = record_expert_episode(out, target, obstacle, seed, camera, width, height)
    res = record["result"]
    status = "succeeded" if res["success"] else "did not succeed"
    click.echo(
        f"expert {status} in {res['steps']} steps ({res['sim_time']:.1f} s sim); wrote {out} "
        f"({res['frames']} frames) and {out.with_suffix('.json')}"
    )


@app.command()
@click.option("--db", "db_path", type=click.Path(dir_okay=False, path_type=Path), required=True, help="Study database.")
@click.option(
    "--out",
    type=click.Path(file_okay=False, path_type=Path),
    default=Path("out/report"),
    show_default=True,
    help="Directory for report.html, report.json, stats.csv and the figures.",
)
def report(db_path: Path, out: Path) -> None:
    """Figures (PNG, SVG), a statistics table, a self-contained HTML page and a JSON of every number."""
    from cosurgeon.study.report import write_report
    from cosurgeon.study.report.page import model_lines

    rep = write_report(db_path, out)
    click.echo(f"report of {rep['participants']} participants, {rep['test_trials']} test trials: {out / 'report.html'}")
    for line in model_lines(rep["model"]):
        click.echo(f"  {line}")


@app.command()
@click.option("--csv", "csv_path", type=click.Path(path_type=Path), required=True, help="Long-format CSV file.")
@click.option("--dv", required=True, help="Column of the dependent variable (e.g. completion_time).")
@click.option("--within", required=True, help="Column of the within-subject condition (e.g. mode).")
@click.option("--subject", required=True, help="Column of the participant id.")
@click.option("--control", default=None, help="Condition to report reductions against (e.g. FC).")
@click.option("--alpha", type=click.FloatRange(0.0, 1.0, min_open=True, max_open=True), default=0.05, show_default=True)
@click.option("--json", "as_json", is_flag=True, help="Print one JSON object.")
def stats(csv_path: Path, dv: str, within: str, subject: str, control: str | None, alpha: float, as_json: bool) -> None:
    """The paper's statistics pipeline on any long-format CSV (normality decides parametric or Friedman)."""
    from cosurgeon.study.stats import analyze_csv

    result = analyze_csv(csv_path, dv, within, subject, control=control, alpha=alpha)
    if as_json:
        emit_json(result)
        return
    click.echo(f"{result['path']} path: {result['path_reason']}")
    for name, d in result["descriptives"].items():
        click.echo(f"  {name:12s} n={d['n']:3d}  mean {d['mean']:.4g}  SD {d['sd']:.4g}")
    for note in result.get("notes", []):
        click.echo(f"  note: {note}")


@app.command()
@click.option(
    "--out",
    type=click.Path(file_okay=False, path_type=Path),
    default=Path("out/reproduce"),
    show_default=True,
    help="Output directory; running the same command again resumes.",
)
@click.option("--seed", type=int, default=0, show_default=True)
@click.option("--retrain", is_flag=True, help="Train the four learners from scratch instead of the shipped agents.")
@click.option(
    "--quick", is_flag=True, help="A small budget for CI (40 starts; 1 simulation-study and 2 dVRK-study participants)."
)
@click.option("--n-starts", type=click.IntRange(min=1), default=None, help="Generalisation-test starts [1000].")
@click.option("--sim-participants", type=click.IntRange(min=1), default=None, help="Simulation study [8].")
@click.option("--dvrk-participants", type=click.IntRange(min=1), default=None, help="dVRK study [20].")
@click.option(
    "--surgeons",
    type=click.Choice(["calibrated", "documented"]),
    default="calibrated",
    show_default=True,
    help="Simulated people: calibrated on the paper's FC data only (the shipped calibrations), or the documented "
    "(uncalibrated) population.",
)
@click.option(
    "--predict-participants",
    type=click.IntRange(min=0),
    default=None,
    help="Calibrated participants per prediction variant, both studies [2; --quick 1; 0: no predictions step].",
)
@click.option(
    "--predict-variants",
    default=None,
    help="Comma-separated prediction variants (see `cosurgeon study predict`) [default: no-pedal-in-sup, d-half, "
    "d-double, agent-slow, agent-fast].",
)
@backend_options("Processes for the training, the generalisation test and the studies (the studies run locally)")
def reproduce(
    out: Path,
    seed: int,
    retrain: bool,
    quick: bool,
    n_starts: int | None,
    sim_participants: int | None,
    dvrk_participants: int | None,
    surgeons: str,
    predict_participants: int | None,
    predict_variants: str | None,
    backend: str,
    workers: int | None,
    address: str | None,
) -> None:
    """The paper end to end: demonstrations, agents, generalisation test, both studies and the report."""
    from cosurgeon.backend import DEFAULT_LOCAL_WORKERS, make_backend
    from cosurgeon.reproduce import ReproduceConfig
    from cosurgeon.reproduce import reproduce as run

    make_backend(backend, workers, address)  # a bad combination fails here, before any work
    overrides: dict[str, Any] = {
        "seed": seed,
        "retrain": retrain,
        "workers": workers or DEFAULT_LOCAL_WORKERS,
        "backend": backend,
        "address": address,
        "surgeons": surgeons,
    }
    if predict_variants is not None:
        overrides["predict_variants"] = tuple(v.strip() for v in predict_variants.split(",") if v.strip())
    for key, value in (
        ("n_starts", n_starts),
        ("sim_participants", sim_participants),
        ("dvrk_participants", dvrk_participants),
        ("predict_participants", predict_participants),
    ):
        if value is not None:
            overrides[key] = value
    cfg = ReproduceConfig.quick_budget(**overrides) if quick else ReproduceConfig(**overrides)
    record = run(out, cfg, say=click.echo)
    total = sum(record["seconds"].values())
    click.echo(f"done in {total / 60:.1f} min; report: {record['report']}")


app.add_command(bench)
app.add_command(trial_cmd)
app.add_command(teleop)
app.add_command(study)
app.add_command(expert)
app.add_command(demos)
app.add_command(train)
app.add_command(compare)
app.add_command(sweep)
app.add_command(evaluate)
app.add_command(dvrk)
app.add_command(calibrate_cmd)
app.add_command(web)
bench.add_command(bench_web_cmd)
study.add_command(study_power_cmd)
study.add_command(study_predict_cmd)
study.add_command(study_preregister_cmd)
study.add_command(study_compare_cmd)


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``cosurgeon`` console script; returns the exit code.

    With ``--json``, stdout holds the command's one JSON object and nothing else (:func:`json_only_stdout`).
    """
    args = list(sys.argv[1:] if argv is None else argv)
    if "--json" in args:
        with json_only_stdout():
            return _main(args)
    return _main(args)


def _main(argv: list[str]) -> int:
    try:
        result = app.main(args=argv, prog_name="cosurgeon", standalone_mode=False)
        return int(result) if isinstance(result, int) else 0
    except click.exceptions.NoArgsIsHelpError as exc:
        click.echo(exc.ctx.get_help() if exc.ctx is not None else str(exc))
        return 0
    except click.UsageError as exc:
        hint = f" (see '{exc.ctx.command_path} --help')" if exc.ctx is not None else ""
        click.echo(f"error: {exc.format_message()}{hint}", err=True)
        return 2
    except click.exceptions.Exit as exc:
        return int(exc.exit_code)
    except click.exceptions.Abort:
        click.echo("aborted", err=True)
        return 130
    except KeyboardInterrupt:
        click.echo("interrupted", err=True)
        return 130
    except CosurgeonError as exc:
        click.echo(f"error: {exc}", err=True)
        return 2
    except OSError as exc:
        click.echo(f"error: {exc.strerror or exc}: {exc.filename or ''}".rstrip(": "), err=True)
        return 2
    except Exception as exc:
        if os.environ.get("COSURGEON_DEBUG"):
            raise
        click.echo(
            f"error: internal error ({type(exc).__name__}: {exc}); rerun with COSURGEON_DEBUG=1 for the "
            "traceback and report it",
            err=True,
        )
        return 1


if __name__ == "__main__":
    sys.exit(main())
