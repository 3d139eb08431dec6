"""Run a study protocol with simulated participants, or one person at a device, resumably.

A participant's realised block order comes from their seed. The study seed draws each participant's seed and, for
simulated participants, their parameters (:mod:`cosurgeon.study.participants`). Trial ``i`` of a participant uses
the seed ``hash(study seed, participant, i)`` (:mod:`cosurgeon.study.schedule`), which fixes its random start and the
operator's per-trial randomness. When the same command runs again, the runner replays the participant's stored trials
to find the first unfinished slot and continues from there (:mod:`cosurgeon.study.execution`). So an interrupted
study resumes exactly where it stopped, and no trial is duplicated or lost.
"""

from __future__ import annotations

import dataclasses
import functools
import json
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from cosurgeon.errors import ConfigError
from cosurgeon.study.execution import ParticipantRun, participant_item, run_participant
from cosurgeon.study.execution import write_trial_log as _write_log  # noqa: F401  (kept importable here)
from cosurgeon.study.participants import (
    ParticipantSource,
    SurgeonSource,
    simulated_participants,
    simulated_seeds,
    stored_params,
)
from cosurgeon.study.protocol import Block, Protocol, TrialSpec
from cosurgeon.study.schedule import (
    attempt_seed,
    block_remaining,
    next_slot,
    only_modes,
    person_seed,
    planned_trials,
    slot_seed,
    trial_seed,
    trials_by_block,
)
from cosurgeon.study.storage import StudyDB

if TYPE_CHECKING:
    from rich.progress import Progress, TaskID

    from cosurgeon.backend import Backend
    from cosurgeon.control.controller import SharedControlConfig
    from cosurgeon.operators.base import Operator
    from cosurgeon.operators.simulated import SurgeonFactory
    from cosurgeon.study.execution import MakeAgent, RunOne

__all__ = [
    "ParticipantSource",
    "StudyRunConfig",
    "SurgeonSource",
    "attempt_seed",
    "next_slot",
    "participant_done",
    "planned_trials",
    "run_person",
    "run_study",
    "simulated_participants",
    "slot_seed",
    "study_status",
    "trial_seed",
]


@dataclass(frozen=True)
class StudyRunConfig:
    """What :func:`run_study` runs: the design, the simulated participants, the agent and how the trials run.

    Raises:
        ConfigError: ``workers`` below 1, or both ``surgeons`` and ``source``.
    """

    protocol: Protocol
    """The study design."""
    participants: int
    """Number of simulated participants."""
    seed: int
    """The study seed: it draws the participants and every trial's seed."""
    make_agent: MakeAgent
    """``(SharedControlConfig) -> Policy``, a fresh agent per trial. With ``workers > 1`` it must be picklable (a
    module-level function or a ``functools.partial`` of one)."""
    shared_control: SharedControlConfig
    """The shared-control settings of every trial (control period [s], speed cap [m/s], time limit [s], ...)."""
    agent_name: str = "expert"
    """Recorded in the database."""
    max_trials: int | None = None
    """Stop after this many new trials (for tests and time-boxed runs; the rest resumes later). It runs the
    participants one after another. None: no limit."""
    progress: bool = False
    """Show a progress bar."""
    workers: int = 1
    """Processes that run participants in parallel; each stores its own trials. The results do not depend on it:
    every trial's randomness comes from its own seed."""
    surgeons: SurgeonFactory | None = None
    """A :class:`~cosurgeon.operators.simulated.SurgeonFactory` (the same participants with some assumptions changed,
    e.g. for an ablation); None: the documented model. Short for ``source=SurgeonSource(surgeons)``."""
    agent_alone: bool = True
    """Also run each agent trial's agent alone from the same start, and store its outcome."""
    robot: str = "sim"
    """``"sim"``, or ``crtk:<ARM>`` to drive a dVRK (or the virtual one) over ROS; one arm runs one trial at a time,
    so this runs the participants one after another."""
    backend: Backend | None = None
    """Where parallel participants run (a :class:`cosurgeon.backend.Backend`, e.g. a local Ray); None: local
    processes (``workers``). Its workers write to the database, so it must share this file system."""
    source: ParticipantSource[Any] | None = None
    """Where the participants come from (:class:`ParticipantSource`: their parameters and the operator of each
    trial); None: :class:`SurgeonSource` (the simulated surgeons). Not with ``surgeons``."""
    run_one: RunOne | None = None
    """Runs one trial, as for :func:`run_person`; None: :func:`cosurgeon.trial.loop.run_trial`. Picklable when
    the participants run in parallel."""
    modes: Sequence[str] | None = None
    """Run the test blocks of these modes only (the others stay in each participant's order, empty, so every trial
    has the seed it has in the full study); None: all."""

    def __post_init__(self) -> None:
        if self.workers < 1:
            raise ConfigError("workers must be at least 1")
        if self.surgeons is not None and self.source is not None:
            raise ConfigError("pass surgeons (a SurgeonFactory) or a participant source, not both")

    def participant_source(self) -> ParticipantSource[Any]:
        """``source``, else the simulated surgeons of ``surgeons`` (default: the documented model)."""
        if self.source is not None:
            return self.source
        return SurgeonSource(self.surgeons) if self.surgeons is not None else SurgeonSource()


def _recorded_config(study: StudyRunConfig, people: ParticipantSource[Any]) -> dict[str, Any]:
    """The study's ``config`` as the database records it."""
    from cosurgeon.provenance import config_dict

    cfg_dict = {
        "participants": study.participants,
        "operator": "simulated",
        "agent": study.agent_name,
        "shared_control": config_dict(study.shared_control),
        "surgeons": people.describe(),
        "agent_alone": study.agent_alone,
        "robot": study.robot,
    }
    if study.modes is not None:
        cfg_dict["modes"] = sorted(set(study.modes))
    return cfg_dict


def run_study(db_path: Path, study: StudyRunConfig) -> dict[str, Any]:
    """Run (or resume) the study ``study`` in the database ``db_path`` (created if missing); returns
    :func:`study_status`."""
    from rich.progress import Progress

    from cosurgeon.provenance import package_versions
    from cosurgeon.robots.registry import check_robot_reachable
    from cosurgeon.trial.loop import run_trial

    people = study.participant_source()
    run_one = study.run_one if study.run_one is not None else run_trial
    run = ParticipantRun(study.seed, study.make_agent, study.shared_control, run_one, agent_alone=study.agent_alone)
    workers = study.workers
    if study.robot != "sim":
        check_robot_reachable(study.robot)  # before anything is stored: a bad spec, ROS missing, or no master
        workers = 1
    db = StudyDB.open(db_path)
    try:
        db.bind(study.protocol.name, study.seed, _recorded_config(study, people), package_versions())
        params = list(people.participants(study.seed, study.participants))
        if len(params) != study.participants:
            raise ConfigError(f"the participant source gave {len(params)} participants, not {study.participants}")
        pseeds = simulated_seeds(study.seed, study.participants)
        blocks = [only_modes(study.protocol.blocks(int(s)), study.modes) for s in pseeds]
        for p in range(study.participants):
            _register(db, p, int(pseeds[p]), "simulated", stored_params(params[p]), blocks[p])
        total_min = sum(sum(b.until_successes or b.trials for b in bl) for bl in blocks)
        with Progress(disable=not study.progress) as bar:
            task = bar.add_task(f"study {study.protocol.name}", total=total_min, completed=len(db.trials()))
            if (study.backend is None and workers == 1) or study.max_trials is not None or study.participants == 1:
                budget = None if study.max_trials is None else [study.max_trials]
                in_turn = dataclasses.replace(run, robot=study.robot, budget=budget, on_trial=lambda: bar.advance(task))
                for p in range(study.participants):
                    if not run_participant(db, p, blocks[p], functools.partial(people.operator, params[p]), in_turn):
                        break
            else:
                _run_parallel(db, blocks, params, people, run, workers, study.backend, (bar, task))
        return study_status(db)
    finally:
        db.close()


def _run_parallel(
    db: StudyDB,
    blocks: list[list[Block]],
    params: list[Any],
    source: ParticipantSource[Any],
    run: ParticipantRun,
    workers: int,
    backend: Backend | None,
    progress: tuple[Progress, TaskID],
) -> None:
    """The participants with trials left, on ``backend`` (default: ``workers`` local processes, closed after)."""
    from cosurgeon.backend import LocalBackend

    bar, task = progress
    todo = [p for p in range(len(blocks)) if next_slot(blocks[p], db.trials(p)) is not None]
    own = backend is None
    be: Backend = LocalBackend(workers) if backend is None else backend
    try:
        if not be.same_machine:
            raise ConfigError(
                "a study's workers write its database: use --backend local, or a Ray cluster on this machine"
            )
        be.map(
            functools.partial(participant_item, db.path.resolve(), run, source),
            [(p, blocks[p], params[p]) for p in todo],
            desc="study",
            label=lambda i, item: f"participant {item[0]}",
            heartbeat=lambda: bar.update(task, completed=len(db.trials())),
        )
        bar.update(task, completed=len(db.trials()))
    finally:
        if own:
            be.close()


def _register(db: StudyDB, p: int, pseed: int, kind: str, params: dict[str, Any], blocks: list[Block]) -> None:
    known = {r["participant"]: r for r in db.participants()}
    if p in known and known[p]["kind"] != kind:
        raise ConfigError(
            f"participant {p} in {db.path} is {known[p]['kind']}, not {kind}; pass another --participant or --db"
        )
    db.add_participant(p, pseed, kind, params, [dataclasses.asdict(b) for b in blocks])


def run_person(
    db_path: Path,
    protocol: Protocol,
    participant: int,
    seed: int,
    make_operator: Callable[[], Operator],
    make_agent: MakeAgent,
    config: SharedControlConfig,
    run_one: RunOne,
    device: str,
    agent_name: str = "expert",
    before_trial: Callable[[int, TrialSpec], None] | None = None,
    after_block: Callable[[int, int, Block], None] | None = None,
    record: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """Run (or resume) the protocol for one person at an input device; returns :func:`study_status`.

    The person goes through the same slots, seeds, storage and resume as simulated participants, beginning with
    the protocol's training block. Their block order is randomised by ``hash(seed, participant)`` and stored.

    Args:
        db_path: the study database (created if missing; a person study binds ``operator: person``).
        protocol, seed: the study design and seed; a resumed database must match them.
        participant: the person's participant id (unique in the database).
        make_operator: returns the device operator for a trial (keyboard, gamepad, SpaceMouse, haptic).
        make_agent, config: as ``make_agent`` and ``shared_control`` of :class:`StudyRunConfig`.
        run_one: runs one trial with the person in the loop, e.g. :func:`cosurgeon.trial.teleop.teleop`;
            signature ``(operator, agent, mode, target, obstacle, seed=, config=) -> TrialResult``.
        device: recorded as the participant's device.
        before_trial: called with ``(trial_index, spec)`` before each trial (e.g. to show the next condition and
            wait for the person to be ready).
        after_block: called with ``(participant, block_index, block)`` when a block is complete (e.g. for a
            NASA-TLX form).
        record: more of the study's configuration to record in the database (e.g. the robot and its scene source).
    """
    from cosurgeon.provenance import config_dict, package_versions

    db = StudyDB.open(db_path)
    try:
        cfg_dict = {
            "operator": "person",
            "agent": agent_name,
            "shared_control": config_dict(config),
            **(record or {}),
        }
        db.bind(protocol.name, seed, cfg_dict, package_versions())
        pseed = person_seed(seed, participant)
        blocks = protocol.blocks(pseed)
        _register(db, participant, pseed, "person", {"device": device}, blocks)
        run = ParticipantRun(seed, make_agent, config, run_one, before_trial=before_trial, after_block=after_block)
        run_participant(db, participant, blocks, make_operator, run)
        return study_status(db)
    finally:
        db.close()


def participant_done(db: StudyDB, participant: int) -> bool:
    """Whether a registered participant has no trial left in their stored block order (False when unknown)."""
    for p in db.participants():
        if p["participant"] == participant:
            return next_slot([Block(**b) for b in p["block_order"]], db.trials(participant)) is None
    return False


def study_status(db: StudyDB | Path) -> dict[str, Any]:
    """``{"participants", "trials_completed", "trials_expected", ...}``.

    ``trials_expected`` counts, for every participant, the trials stored plus the fewest still needed
    (:func:`~cosurgeon.study.schedule.block_remaining`): blocks that repeat until three successes need at least one
    more trial per missing success.
    """
    from cosurgeon.study.protocol import get_protocol

    own = not isinstance(db, StudyDB)
    d = StudyDB.open(db, create=False) if not isinstance(db, StudyDB) else db
    try:
        meta = d.meta()
        people = d.participants()
        trials = d.trials()
        expected = 0
        if "protocol" in meta:
            protocol = get_protocol(meta["protocol"])
            # Registered participants carry their realised block order; a simulated study also expects the
            # participants it has not reached yet.
            orders = {int(r["participant"]): [Block(**b) for b in r["block_order"]] for r in people}
            cfg = json.loads(meta.get("config", "{}"))
            if cfg.get("operator", "simulated") == "simulated" and "participants" in cfg:
                for p, pseed in enumerate(simulated_seeds(int(meta["seed"]), int(cfg["participants"]))):
                    orders.setdefault(p, protocol.blocks(pseed))
            for p, blocks in orders.items():
                mine = [t for t in trials if t["participant"] == p]
                by_block = trials_by_block(mine)
                remaining = sum(block_remaining(b, by_block.get(i, [])) for i, b in enumerate(blocks))
                expected += len(mine) + remaining
        return {
            "participants": len(people),
            "trials_completed": len(trials),
            "trials_expected": expected,
            "protocol": meta.get("protocol"),
            "seed": int(meta["seed"]) if "seed" in meta else None,
            "schema_version": int(meta.get("schema_version", 0)),
            "complete": bool(trials) and expected == len(trials),
        }
    finally:
        if own:
            d.close()
