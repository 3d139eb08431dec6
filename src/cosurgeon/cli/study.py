"""``cosurgeon study``: run and resume studies, export them, and the forms people fill in.

Thin: parse, call :mod:`cosurgeon.study` (the runner, :mod:`~cosurgeon.study.export`, :mod:`~cosurgeon.study.forms`,
:class:`~cosurgeon.study.storage.StudyDB`), print. :class:`ClickPrompter` is how the forms ask at the terminal.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, TypeVar

import click

from cosurgeon.cli.backend_options import backend_from_options, backend_options
from cosurgeon.cli.common import DEVICES, emit_json
from cosurgeon.cli.person import ClickPrompter, PersonOnRobot, cooked, person_on_robot_options
from cosurgeon.errors import CosurgeonError
from cosurgeon.operators.registry import device_operator

T = TypeVar("T")


# ParamType is generic since click 8.4; pyproject allows 8.1, where subscripting it fails at run time.
if TYPE_CHECKING:
    from cosurgeon.study.model import Population


@click.group()
def study() -> None:
    """User studies: protocols, crash-safe storage, resume."""


@study.command("run")
@click.option("--protocol", type=click.Choice(["simulation", "dvrk"]), required=True, help="Study design.")
@click.option(
    "--participants", type=click.IntRange(min=1), default=8, show_default=True, help="Simulated participants."
)
@click.option(
    "--operator",
    type=click.Choice(["simulated", *DEVICES, "mtm"]),
    default="simulated",
    show_default=True,
    help="simulated: surgeons drawn from the documented population; a device: one person at that device, in the "
    "MuJoCo viewer (needs a display); mtm: a person at the dVRK's MTMR (with --robot crtk:<ARM>).",
)
@click.option(
    "--participant",
    type=click.IntRange(min=0),
    default=None,
    help="The person's participant id (with a device --operator).",
)
@click.option(
    "--db",
    "db_path",
    type=click.Path(dir_okay=False, path_type=Path),
    required=True,
    help="Study database (SQLite); running the same command again resumes it.",
)
@click.option("--seed", type=int, default=0, show_default=True)
@click.option(
    "--agent",
    default=None,
    help="'expert' (the scripted expert, which reads the block's pose), a shipped agent or a checkpoint [default: the "
    "paper's agent of --protocol: tgail for dvrk, maxent-irl for simulation].",
)
@click.option(
    "--time-limit",
    type=click.FloatRange(min=1.0),
    default=None,
    help="Per trial [s]; default: the protocol's (simulation 600, dvrk 300), set not to censor ordinary trials.",
)
@click.option(
    "--max-trials",
    type=click.IntRange(min=1),
    default=None,
    help="Stop after this many new trials (the rest resumes on the next run).",
)
@backend_options("Simulated participants run at the same time (results do not depend on it)")
@click.option(
    "--tlx/--no-tlx",
    default=False,
    show_default=True,
    help="A person also fills in the standard NASA-TLX (weighted) after each test block, besides the protocol's own "
    "questionnaire (the paper's custom TLX and preferences).",
)
@click.option(
    "--robot",
    "robot_spec",
    default="sim",
    show_default=True,
    help="'sim', or 'crtk:<ARM>' to run the trials on a dVRK over ROS (docs/dvrk.md): the simulated participants', "
    "or with --participant one person's, with the experimenter's console in this terminal.",
)
@person_on_robot_options
@click.option(
    "--agent-alone/--no-agent-alone",
    default=True,
    show_default=True,
    help="Also run each agent trial's agent alone from the same start (in simulation) and store its outcome.",
)
@click.option(
    "--surgeons",
    default=None,
    help="Simulated participants: 'calibrated' (the shipped FC-only calibration of --protocol, its posterior median), "
    "'documented' (the uncalibrated population) or a calibration file (cosurgeon calibrate --out) [default: "
    "calibrated; not for a person].",
)
@click.option(
    "--allow-model-change",
    is_flag=True,
    help="Resume a study whose stored model fingerprint differs from the installed model's (the change is recorded "
    "in the database); without it such a resume is refused.",
)
def study_run(
    protocol: str,
    participants: int,
    operator: str,
    participant: int | None,
    db_path: Path,
    seed: int,
    agent: str | None,
    time_limit: float | None,
    max_trials: int | None,
    tlx: bool,
    robot_spec: str,
    scene: str,
    confirm_placement: bool,
    console_keys: Path | None,
    registration: Path | None,
    agent_alone: bool,
    surgeons: str | None,
    allow_model_change: bool,
    backend: str,
    workers: int | None,
    address: str | None,
) -> None:
    """Run or resume a study; every trial is committed as it ends."""
    import functools

    from cosurgeon.agents.registry import shared_control_agent
    from cosurgeon.backend import DEFAULT_LOCAL_WORKERS
    from cosurgeon.control.controller import SharedControlConfig
    from cosurgeon.study.model import DEFAULT_SURGEONS, Population, default_agent, population
    from cosurgeon.study.protocol import get_protocol
    from cosurgeon.study.runner import StudyRunConfig, run_study

    agent = agent or default_agent(protocol)
    cfg = SharedControlConfig(time_limit=get_protocol(protocol).time_limit if time_limit is None else time_limit)
    make_agent = functools.partial(shared_control_agent, agent)
    make_agent(cfg)  # a missing or corrupt agent fails here, before any trial
    simulated_people = operator == "simulated" and participant is None
    if surgeons is not None and operator != "simulated":
        raise click.UsageError("--surgeons is for simulated participants; a device --operator is a person")
    if surgeons is not None and not simulated_people:
        raise click.UsageError("--surgeons is for simulated participants (--participants); --participant is a person")
    if simulated_people:
        people = population(surgeons or DEFAULT_SURGEONS, protocol)
    else:  # one person (or the documented surgeon standing in for one in a rehearsal)
        stand_in = "documented (a stand-in for a person)"
        people = Population(f"person ({operator})" if operator != "simulated" else stand_in)
    factory = people.factory
    model = _ModelRecord(db_path, protocol, seed, agent, people, allow_model_change)
    if registration is not None and (participant is None or robot_spec == "sim"):
        raise click.UsageError("--registration is for a person on a crtk robot: add --participant N --robot crtk:<ARM>")
    if console_keys is not None and (participant is None or robot_spec == "sim"):
        raise click.UsageError("--console-keys is for a person on a crtk robot: add --participant N --robot crtk:<ARM>")
    from cosurgeon.study.lock import study_lock

    with study_lock(db_path):  # a second `study run` or `web serve` on this database refuses, naming this one
        if participant is not None and robot_spec != "sim":
            from cosurgeon.study.runner import study_status
            from cosurgeon.trial.console import ConsoleQuitError

            person = PersonOnRobot(robot_spec, scene, confirm_placement, console_keys, registration)
            person.robot_kwargs()  # a missing, corrupt or foreign registration fails here, before anything is stored
            try:
                status = _run_person_on_robot(person, db_path, protocol, participant, seed, operator, make_agent, cfg,
                                              agent, tlx, model)  # fmt: skip
            except ConsoleQuitError as exc:  # the experimenter's choice, not an error
                click.echo(f"{exc}; run the same command again to go on from it", err=True)
                status = study_status(db_path)
        elif operator == "simulated":
            if participant is not None:
                raise click.UsageError(
                    "--participant is for a person at a device; simulated studies use --participants"
                )
            be = None if backend == "local" else backend_from_options(backend, workers, address)
            try:
                study = StudyRunConfig(
                    get_protocol(protocol),
                    participants,
                    seed,
                    make_agent,
                    cfg,
                    agent_name=agent,
                    max_trials=max_trials,
                    progress=True,
                    workers=workers or DEFAULT_LOCAL_WORKERS,
                    agent_alone=agent_alone,
                    robot=robot_spec,
                    backend=be,
                    surgeons=factory,
                )
                if robot_spec != "sim":
                    from cosurgeon.robots.registry import check_robot_reachable

                    check_robot_reachable(robot_spec)  # before anything is stored (run_study checks it again)
                model(simulated=True)
                status = run_study(db_path, study)
            finally:
                if be is not None:
                    be.close()
        else:
            if robot_spec != "sim":
                raise click.UsageError("--robot is for simulated participants here; a person drives the simulator")
            if participant is None:
                raise click.UsageError(f"--operator {operator} runs one person: pass their id with --participant N")
            status = _run_person_cli(db_path, protocol, participant, seed, operator, make_agent, cfg, agent, tlx,
                                     model)  # fmt: skip
    click.echo(
        f"{status['trials_completed']}/{status['trials_expected']} trials of {status['participants']} "
        f"participants in {db_path}" + (" (complete)" if status["complete"] else " (resume to continue)")
    )


@dataclass(frozen=True)
class _ModelRecord:
    """Records the population, agent and model fingerprint of ``study run`` in its database, or checks them against
    the stored ones when it resumes (:func:`cosurgeon.study.model.record_model`); called just before the first
    trial runs, after the checks that store nothing."""

    db_path: Path
    protocol: str
    seed: int
    agent: str
    people: Population
    allow_change: bool

    def __call__(self, simulated: bool) -> None:
        from cosurgeon.study.model import record_model, study_model

        surgeons = None
        if simulated:  # as the runner records the simulated participants (SurgeonSource.describe)
            from cosurgeon.operators.simulated import SurgeonFactory
            from cosurgeon.provenance import config_dict

            surgeons = config_dict(self.people.factory or SurgeonFactory())
        record = study_model(self.protocol, self.people, self.agent)
        record_model(self.db_path, self.protocol, self.seed, record, surgeons=surgeons, allow_change=self.allow_change)


def _run_person_cli(
    db_path: Path,
    protocol: str,
    participant: int,
    seed: int,
    device: str,
    make_agent: Any,
    cfg: Any,
    agent: str,
    tlx: bool,
    model: _ModelRecord,
) -> dict[str, Any]:
    """One person through the study runner: a prompt before each trial, the viewer, then the forms of
    :func:`cosurgeon.study.forms.after_block_forms` at the terminal."""
    from cosurgeon.study.forms import after_block_forms, trial_announcement
    from cosurgeon.study.protocol import get_protocol
    from cosurgeon.study.runner import run_person
    from cosurgeon.study.storage import StudyDB
    from cosurgeon.trial.teleop import teleop as run_teleop

    if not os.environ.get("DISPLAY"):
        raise CosurgeonError("a person's study needs a display for the viewer: run it on a desktop, or under Xvfb")
    model(simulated=False)

    def before(index: int, spec: Any) -> None:
        click.echo(trial_announcement(index, spec))
        click.prompt("press Enter when ready", default="", show_default=False, prompt_suffix=" ")

    proto = get_protocol(protocol)

    def after(p: int, block_i: int, block: Any) -> None:
        with StudyDB.open(db_path, create=False) as db:
            after_block_forms(db, proto, p, block_i, block.phase, ClickPrompter(err=False), tlx=tlx)

    return run_person(
        db_path,
        proto,
        participant,
        seed,
        lambda: device_operator(device),
        make_agent,
        cfg,
        run_teleop,
        device,
        agent_name=agent,
        before_trial=before,
        after_block=after,
    )


def _run_person_on_robot(
    person: PersonOnRobot,
    db_path: Path,
    protocol: str,
    participant: int,
    seed: int,
    operator: str,
    make_agent: Any,
    cfg: Any,
    agent: str,
    tlx: bool,
    model: _ModelRecord,
) -> dict[str, Any]:
    """One person on a crtk robot through the study runner, with the experimenter's console: the forms of
    :func:`cosurgeon.study.forms.after_block_forms` at the terminal (not for the simulated stand-in)."""
    import functools

    from cosurgeon.robots.registry import check_robot_reachable
    from cosurgeon.study.forms import after_block_forms
    from cosurgeon.study.protocol import get_protocol
    from cosurgeon.study.runner import run_person
    from cosurgeon.study.storage import StudyDB
    from cosurgeon.trial.console import console_trial

    check_robot_reachable(person.robot_spec)  # before anything is stored
    model(simulated=False)
    proto = get_protocol(protocol)
    with person.console() as console:

        def after(p: int, block_i: int, block: Any) -> None:
            if operator == "simulated":
                return  # a rehearsal: the stand-in answers no questionnaire
            with StudyDB.open(db_path, create=False) as db, cooked(console.keys):
                after_block_forms(db, proto, p, block_i, block.phase, ClickPrompter(err=False), tlx=tlx)

        return run_person(
            db_path,
            proto,
            participant,
            seed,
            lambda: person.operator(operator),
            make_agent,
            cfg,
            functools.partial(console_trial, console=console, make_robot=person.make_robot),
            operator,
            agent_name=agent,
            before_trial=console.before_trial,
            after_block=after,
            record=person.record(operator),
        )


def _distances_mm(text: str, name: str) -> list[float]:
    """A comma-separated list of distances in mm, as metres; a one-line error names the flag otherwise."""
    try:
        values = [float(v) / 1000.0 for v in text.split(",") if v.strip()]
    except ValueError:
        raise click.BadParameter(f"{text!r} is not a comma-separated list of numbers [mm]", param_hint=name) from None
    if not values:
        raise click.BadParameter("give at least one distance [mm]", param_hint=name)
    return values


@study.command("sensitivity")
@click.option("--d-min", "d_min", default="2,5,10", show_default=True, help="D_min values of eq. (2) [mm].")
@click.option("--d-max", "d_max", default="10,20,40", show_default=True, help="D_max values of eq. (2) [mm].")
@click.option("--participants", type=click.IntRange(min=1), default=6, show_default=True)
@click.option("--seed", type=int, default=0, show_default=True, help="Study seed (the same people as study run).")
@click.option(
    "--agent",
    default=None,
    help="'expert', a shipped agent or a checkpoint [default: the paper's agent of the dVRK study, tgail].",
)
@click.option(
    "--surgeons",
    default=None,
    help="Simulated participants: 'calibrated' (the shipped FC-only calibration of the dVRK study, its posterior "
    "median), 'documented' (the uncalibrated population) or a calibration file [default: calibrated].",
)
@click.option("--mode", type=click.Choice(["sup", "seg-s"]), default="sup", show_default=True)
@click.option("--workers", type=click.IntRange(min=1), default=2, show_default=True)
@click.option(
    "--out",
    type=click.Path(file_okay=False, path_type=Path),
    default=Path("out/sensitivity"),
    show_default=True,
)
@click.option("--json", "as_json", is_flag=True, help="Print one JSON object.")
def study_sensitivity(
    d_min: str,
    d_max: str,
    participants: int,
    seed: int,
    agent: str | None,
    surgeons: str | None,
    mode: str,
    workers: int,
    out: Path,
    as_json: bool,
) -> None:
    """Sweep eq. (2)'s D_min and D_max over the dVRK study's SUP trials (same participants and seeds)."""
    import functools

    from cosurgeon.agents.registry import shared_control_agent
    from cosurgeon.control.controller import SharedControlConfig
    from cosurgeon.control.modes import as_mode
    from cosurgeon.provenance import config_dict, run_record
    from cosurgeon.study.model import DEFAULT_SURGEONS, default_agent, population
    from cosurgeon.study.protocol import get_protocol
    from cosurgeon.study.sensitivity import band_sweep, write_band_sweep

    lows, highs = _distances_mm(d_min, "--d-min"), _distances_mm(d_max, "--d-max")
    agent = agent or default_agent("dvrk")
    people = population(surgeons or DEFAULT_SURGEONS, "dvrk")
    cfg = SharedControlConfig(time_limit=get_protocol("dvrk").time_limit)
    make_agent = functools.partial(shared_control_agent, agent)
    make_agent(cfg)  # a missing agent fails here
    cells = band_sweep(lows, highs, make_agent, cfg, participants, seed, "dvrk", as_mode(mode), workers,
                       surgeons=people.factory)  # fmt: skip
    record = run_record(
        "study sensitivity",
        {
            "d_min": lows,
            "d_max": highs,
            "participants": participants,
            "agent": agent,
            "mode": mode,
            "population": people.describe(),
        },
        seed,
        metrics={"shared_control": config_dict(cfg)},
    )
    paths = write_band_sweep(cells, out, record)
    if as_json:
        emit_json({**record, "cells": [{k: v for k, v in c.items() if k != "trials_detail"} for c in cells]})
        return
    click.echo((out / "sensitivity.md").read_text())
    click.echo(f"wrote {', '.join(str(p) for p in paths)}")


@study.command("status")
@click.option("--db", "db_path", type=click.Path(dir_okay=False, path_type=Path), required=True)
@click.option("--json", "as_json", is_flag=True, help="Print one JSON object.")
def study_status_cmd(db_path: Path, as_json: bool) -> None:
    """Progress of a study database."""
    from cosurgeon.study.runner import study_status

    status = study_status(db_path)
    if as_json:
        emit_json(status)
        return
    click.echo(
        f"{status['protocol']}: {status['trials_completed']}/{status['trials_expected']} trials, "
        f"{status['participants']} participants"
    )


@study.command("export")
@click.option("--db", "db_path", type=click.Path(dir_okay=False, path_type=Path), required=True)
@click.option(
    "--csv",
    "csv_path",
    type=click.Path(dir_okay=False, path_type=Path),
    required=True,
    help="Long-format CSV, one row per trial (input for `cosurgeon stats`).",
)
@click.option(
    "--phase",
    type=click.Choice(["all", "training", "test"]),
    default="all",
    show_default=True,
    help="Keep only this phase's trials.",
)
def study_export(db_path: Path, csv_path: Path, phase: str) -> None:
    """Write the trials table as a long-format CSV."""
    from cosurgeon.study.export import export_trials

    n = export_trials(db_path, csv_path, phase)
    click.echo(f"wrote {n} trials to {csv_path}")


@study.command("tlx")
@click.option("--db", "db_path", type=click.Path(dir_okay=False, path_type=Path), required=True, help="Study database.")
@click.option("--participant", type=int, required=True, help="The person's participant id (kind 'person').")
@click.option("--block", type=int, required=True, help="Index of the block just finished, in their block order.")
@click.option(
    "--weighted/--raw-only",
    default=True,
    show_default=True,
    help="Ask the 15 pairwise comparisons for the weighted score, or only the six ratings (Raw TLX).",
)
@click.option("--seed", type=int, default=None, help="Seed of the pair order [default: from participant and block].")
@click.option("--json", "as_json", is_flag=True, help="Print one JSON object (the prompts go to stderr).")
def study_tlx(db_path: Path, participant: int, block: int, weighted: bool, seed: int | None, as_json: bool) -> None:
    """A person fills in the NASA-TLX after a block; the answers and scores are stored in the database."""
    from cosurgeon.study.forms import tlx_form
    from cosurgeon.study.storage import StudyDB

    with StudyDB.open(db_path, create=False) as db:
        spec = db.questionnaire_block(participant, block)  # refuses before any question is asked
        answers = tlx_form(db, participant, block, ClickPrompter(err=as_json), weighted=weighted, seed=seed)
    if as_json:
        emit_json({"participant": participant, "block": block, "mode": spec.get("mode"), **answers})
        return
    weighted_text = f", weighted {answers['weighted']:.1f}" if answers["weighted"] is not None else ""
    click.echo(
        f"NASA-TLX stored for participant {participant}, block {block}: raw {answers['raw']:.1f}{weighted_text} "
        f"(in {db_path})"
    )


@study.command("paper-questionnaire")
@click.option("--db", "db_path", type=click.Path(dir_okay=False, path_type=Path), required=True, help="Study database.")
@click.option("--participant", type=int, required=True, help="The person's participant id (kind 'person').")
@click.option(
    "--block",
    type=int,
    default=None,
    help="Index of the test block just finished, for a protocol that asks after each block (simulation); leave it "
    "out where the protocol asks once all trials are done (dvrk).",
)
@click.option("--json", "as_json", is_flag=True, help="Print one JSON object (the prompts go to stderr).")
def study_paper_questionnaire(db_path: Path, participant: int, block: int | None, as_json: bool) -> None:
    """A person fills in the paper's own questionnaire (custom TLX 0..10, preferences), when the protocol asks it."""
    from cosurgeon.study.forms import BlockArgumentError, paper_form, paper_questionnaire_due
    from cosurgeon.study.storage import StudyDB

    with StudyDB.open(db_path, create=False) as db:
        try:
            due = paper_questionnaire_due(db, participant, block)
        except BlockArgumentError as exc:
            raise click.UsageError(str(exc)) from None
        answers = paper_form(db, due.protocol, participant, due.block, due.specs, ClickPrompter(err=as_json))
    if as_json:
        emit_json({"participant": participant, "block": due.block, "answers": answers})
        return
    click.echo(
        f"{', '.join(a['instrument'] for a in answers)} stored for participant {participant}, block {due.block} "
        f"(in {db_path})"
    )


@study.command("questionnaires")
@click.option("--db", "db_path", type=click.Path(dir_okay=False, path_type=Path), required=True, help="Study database.")
@click.option(
    "--csv",
    "csv_path",
    type=click.Path(dir_okay=False, path_type=Path),
    default=None,
    help="Also write a CSV, one row per questionnaire (ratings and weights in columns).",
)
def study_questionnaires(db_path: Path, csv_path: Path | None) -> None:
    """List the stored questionnaires: participant, block, its mode, raw and weighted TLX and every rating.

    The paper's custom TLX gives one row per mode rated (its control, mental, temporal and physical ratings, 0..10),
    and its preference questions one row with the preferred mode as the operator and as a patient.
    """
    from cosurgeon.study.questionnaire import (
        PAPER_COLUMNS,
        PAPER_TLX_INSTRUMENT,
        PREFERENCE_INSTRUMENT,
        TLX_SCALES,
        write_questionnaire_csv,
    )
    from cosurgeon.study.storage import StudyDB

    with StudyDB.open(db_path, create=False) as db:
        stored = db.questionnaires()
        rows = db.questionnaire_table()
    if csv_path is not None:
        write_questionnaire_csv(rows, csv_path)
    if not rows:
        click.echo(f"no questionnaires in {db_path}" + (f"; wrote an empty {csv_path}" if csv_path else ""))
        return

    def fmt(v: Any) -> str:
        return "-" if v is None else f"{v:.1f}" if isinstance(v, float) else str(v)

    header = ["participant", "block", "mode", "instrument", "raw", "weighted", *TLX_SCALES]
    if any(q["instrument"] in (PAPER_TLX_INSTRUMENT, PREFERENCE_INSTRUMENT) for q in stored):
        header += list(PAPER_COLUMNS)
    widths = [max(len(h), 6) for h in header]
    click.echo("  ".join(h.rjust(w) for h, w in zip(header, widths, strict=True)))
    for row in rows:
        click.echo("  ".join(fmt(row[h]).rjust(w) for h, w in zip(header, widths, strict=True)))
    if csv_path is not None:
        click.echo(f"wrote {len(stored)} questionnaires to {csv_path}")
