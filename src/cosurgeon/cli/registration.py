"""``cosurgeon study preregister`` and ``cosurgeon study compare``: freeze predictions, then score them.

Thin: parse, call :mod:`cosurgeon.study.registration`, print.
"""

from __future__ import annotations

import shlex
import sys
from pathlib import Path

import click

from cosurgeon.cli.backend_options import backend_from_options, backend_options
from cosurgeon.cli.calibrate import PROTOCOLS
from cosurgeon.cli.common import emit_json


@click.command("preregister")
@click.option("--protocol", type=PROTOCOLS, required=True, help="The study whose results are predicted.")
@click.option(
    "--out",
    type=click.Path(dir_okay=False, path_type=Path),
    required=True,
    help="The record (JSON), e.g. registered/<name>.json; an existing one is refused.",
)
@click.option("--participants", type=click.IntRange(min=1), default=4, show_default=True, help="Per variant.")
@click.option(
    "--prediction-participants",
    type=click.IntRange(min=1),
    default=None,
    help="People of the prediction itself (the calibrated variant; the variants use its first --participants) "
    "[default: the paper's study size: dvrk 20, simulation 8].",
)
@click.option("--variants", default=None, help="Comma-separated subset of the variants [default: all].")
@click.option("--seed", type=int, default=0, show_default=True, help="Study seed (the same people in every variant).")
@click.option(
    "--work",
    type=click.Path(file_okay=False, path_type=Path),
    default=None,
    help="Folder of the variants' study databases (resumable) [default out/preregister-<protocol>].",
)
@click.option("--force", is_flag=True, help="Replace an existing record (it is no longer the one registered first).")
@backend_options("Simulated participants run at the same time (results do not depend on it)")
@click.option("--json", "as_json", is_flag=True, help="Print the record as one JSON object.")
def study_preregister_cmd(
    protocol: str,
    out: Path,
    participants: int,
    prediction_participants: int | None,
    variants: str | None,
    seed: int,
    work: Path | None,
    force: bool,
    backend: str,
    address: str | None,
    workers: int | None,
    as_json: bool,
) -> None:
    """Run the installed model's predictions and freeze them, with its fingerprint, into a record.

    The record holds every predicted quantity with its interval and each declared comparison with its expected
    direction, and nothing of the paper; commit it before comparing (`cosurgeon study compare`).
    """
    from cosurgeon.cli.calibrate import chosen_variants
    from cosurgeon.study.predict import STUDY_SIZES
    from cosurgeon.study.registration import preregister

    chosen = chosen_variants(variants)
    n_pred = max(participants, prediction_participants or STUDY_SIZES[protocol])
    if prediction_participants is not None and prediction_participants < participants:
        raise click.UsageError(f"--prediction-participants ({prediction_participants}) must be at least "
                               f"--participants ({participants})")  # fmt: skip
    command = "cosurgeon " + " ".join(shlex.quote(a) for a in sys.argv[1:])
    with backend_from_options(backend, workers, address) as be:
        record = preregister(out, protocol, participants, seed, chosen, work, be, command, force, not as_json,
                             prediction_participants=n_pred)  # fmt: skip
    if as_json:
        emit_json({"out": str(out), **record})
        return
    fp = record["fingerprint"]
    click.echo(f"registered {len(record['quantities'])} predicted quantities and {len(record['comparisons'])} "
               f"comparisons of the {protocol} study -> {out}")  # fmt: skip
    click.echo(f"  model {fp['digest'][:16]} (cosurgeon {fp['package_version']}, commit {fp['commit']})")
    for c in record["comparisons"]:
        click.echo(f"  declared: {c['statement'] or c['id'] + ' (no expectation: an interval is missing)'}")


@click.command("compare")
@click.argument("record_path", metavar="PRED.json", type=click.Path(dir_okay=False, path_type=Path))
@click.option(
    "--against",
    default="paper",
    show_default=True,
    help="'paper' (its published means and verdicts) or a study database (the paper's statistics run on it).",
)
@click.option("--post-hoc", "post_hoc", is_flag=True, help="Score a record of another model; every line says so.")
@click.option("--json", "as_json", is_flag=True, help="Print one JSON object.")
def study_compare_cmd(record_path: Path, against: str, post_hoc: bool, as_json: bool) -> None:
    """Score a pre-registered record: per quantity hit or miss, per comparison agree or disagree, and a summary.

    A record made with another model than the installed one is refused unless --post-hoc.
    """
    from cosurgeon.study.registration import load_record, score, score_lines

    scored = score(load_record(record_path), against, post_hoc)
    if as_json:
        emit_json({"record": str(record_path), **scored})
        return
    for line in score_lines(scored):
        click.echo(line)
