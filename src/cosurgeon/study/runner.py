"""Run a study protocol with simulated participants, resumably.

A participant's realised block order comes from their seed. The study seed draws each participant's seed and, for
simulated participants, their parameters (:class:`~cosurgeon.operators.population.SurgeonPopulation`). Trial ``i``
of a participant uses the seed ``hash(study seed, participant, i)``, which fixes its random start and the operator's
per-trial randomness. When the same command runs again, the runner replays the participant's stored trials to find
the first unfinished slot and continues from there. So an interrupted study resumes exactly where it stopped, and no
trial is duplicated or lost.
"""

from __future__ import annotations

import dataclasses
import json
import os
import sqlite3
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, runtime_checkable
from typing import Protocol as TypingProtocol

import numpy as np

from cosurgeon.errors import ConfigError, CosurgeonError, optional_imports, require
from cosurgeon.study.metrics import trial_metrics
from cosurgeon.study.protocol import Block, Protocol, TrialSpec
from cosurgeon.study.records import TrialRecord
from cosurgeon.study.storage import StudyDB

if TYPE_CHECKING:
    from cosurgeon.agents.policy import Policy
    from cosurgeon.backend import Backend
    from cosurgeon.control.controller import SharedControlConfig
    from cosurgeon.operators.base import Operator
    from cosurgeon.operators.simulated import SurgeonFactory
    from cosurgeon.trial.log import TrialResult

    #: ``(SharedControlConfig) -> Policy``: a fresh agent for one trial.
    MakeAgent = Callable[[SharedControlConfig], Policy]
    #: Runs one trial: ``(operator, agent, mode, target, obstacle, seed=, config=[, robot=]) -> TrialResult``.
    RunOne = Callable[..., TrialResult]

__all__ = [
    "ParticipantSource",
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


def trial_seed(study_seed: int, participant: int, trial_index: int) -> int:
    """Deterministic per-trial seed of a block with a fixed number of trials (by the trial's running index)."""
    return int(np.random.SeedSequence([study_seed, participant, trial_index]).generate_state(1)[0])


def slot_seed(study_seed: int, participant: int, block: int, attempt: int, repeated: bool) -> int:
    """The seed of a trial slot, by its block and its number within the block (never by outcomes of other blocks).

    A block that repeats until successes: :func:`attempt_seed`. A fixed block: :func:`trial_seed` of the block index
    for its first trial (which is the running index in protocols of one-trial blocks, as the dVRK protocol's), and of
    ``(block, trial)`` for the others. So skipping or repeating other blocks never changes a slot's seed.
    """
    if repeated:
        return attempt_seed(study_seed, participant, block, attempt)
    if attempt == 0:
        return trial_seed(study_seed, participant, block)
    return int(np.random.SeedSequence([study_seed, participant, 7_334, block, attempt]).generate_state(1)[0])


def attempt_seed(study_seed: int, participant: int, block: int, attempt: int) -> int:
    """Deterministic seed of an attempt in a block that repeats until successes, by its block and attempt number.

    Not by the running trial index: that depends on how many attempts the earlier blocks took, so two studies of the
    same people that differ in one mode (a prediction variant) would give every later block other seeds. Keyed by
    (block, attempt), the later blocks keep their seeds, and the variants stay a paired comparison.
    """
    return int(np.random.SeedSequence([study_seed, participant, 7_333, block, attempt]).generate_state(1)[0])


def next_slot(blocks: list[Block], done: list[dict[str, Any]]) -> tuple[int, TrialSpec] | None:
    """The block index and spec of the next trial, given the participant's stored trials (in order), or None."""
    by_block: dict[int, list[dict[str, Any]]] = {}
    for t in done:
        by_block.setdefault(int(t["block"]), []).append(t)
    for i, b in enumerate(blocks):
        rows = by_block.get(i, [])
        if b.until_successes:
            if sum(int(r["success"]) for r in rows) >= b.until_successes or len(rows) >= b.max_attempts:
                continue
        elif len(rows) >= b.trials:
            continue
        return i, TrialSpec(i, b.phase, b.mode, b.target, b.obstacle)
    return None


def participant_done(db: StudyDB, participant: int) -> bool:
    """Whether a registered participant has no trial left in their stored block order (False when unknown)."""
    for p in db.participants():
        if p["participant"] == participant:
            return next_slot([Block(**b) for b in p["block_order"]], db.trials(participant)) is None
    return False


def _row(
    participant: int,
    index: int,
    spec: TrialSpec,
    seed: int,
    result: TrialResult,
    log_rel: str,
    dt: float,
    alone: TrialResult | None = None,
) -> dict[str, Any]:
    """One ``trials`` row (:class:`~cosurgeon.study.records.TrialRecord`): the slot, the metrics of
    :func:`cosurgeon.study.metrics.trial_metrics`, and the outcome of the agent alone from the same start (``alone``,
    None without an agent)."""
    from cosurgeon.control.modes import as_mode
    from cosurgeon.study.metrics import placed, success

    return TrialRecord(
        participant=participant,
        trial_index=index,
        block=spec.block,
        phase=spec.phase,
        mode=as_mode(spec.mode),
        target=spec.target,
        obstacle=spec.obstacle,
        seed=seed,
        **trial_metrics(result).row(),
        agent_alone_placed=None if alone is None else int(placed(alone)),
        agent_alone_success=None if alone is None else int(success(alone)),
        log_path=log_rel,
    ).row()


def _write_log(path: Path, result: TrialResult) -> None:
    with optional_imports("study", what="a study's per-tick trial logs"):
        import pandas as pd
    require("pyarrow", "study", what="a study's per-tick trial logs (Parquet)")  # to_parquet's engine

    arr = result.log.arrays()
    frame = pd.DataFrame(
        {
            "time": arr["time"],
            "k_alpha": arr["k_alpha"],
            "D": arr["D"],
            "authority": arr["authority"],
            "law": arr["law"],
            "clutch": arr["clutch"],
            "pedal": arr["pedal"],
            "hand_path": arr["hand_path"],
            "human_contribution": arr["human_contribution"],
            **{f"{name}_{ax}": arr[name][:, i] for name in ("dx_h", "dx_a", "dx", "tip") for i, ax in enumerate("xyz")},
        }
    )
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".parquet.tmp")
    frame.to_parquet(tmp, index=False)
    tmp.replace(path)


def _person_seed(study_seed: int, participant: int) -> int:
    """The randomisation seed of a person's block order."""
    return int(np.random.SeedSequence([study_seed, 7_919, participant]).generate_state(1)[0])


def _simulated_seeds(study_seed: int, participants: int) -> list[int]:
    return [int(x) for x in np.random.SeedSequence(study_seed).generate_state(participants)]


def simulated_participants(study_seed: int, participants: int) -> list[tuple[int, Any]]:
    """The simulated participants of a study: ``(block-order seed, SurgeonParams)`` for each, as :func:`run_study`
    draws them (the same study seed gives the same people)."""
    from cosurgeon.operators.population import SurgeonPopulation

    params = SurgeonPopulation(study_seed).sample(participants)
    return list(zip(_simulated_seeds(study_seed, participants), params, strict=True))


@runtime_checkable
class ParticipantSource(TypingProtocol):
    """Where a simulated study's participants come from: who they are, and the operator for each of their trials.

    :func:`run_study` asks it once for the participants (their parameters are stored in the database) and for a fresh
    operator before every trial, as :func:`run_person` is given its ``make_operator``. With several workers it is sent
    to other processes, so it must be picklable. :class:`SurgeonSource` is the documented one.
    """

    def participants(self, study_seed: int, n: int) -> Sequence[Any]:
        """The parameters of ``n`` participants, the same for the same ``study_seed``: dataclass instances (stored
        as their fields) or dicts."""
        ...

    def operator(self, params: Any) -> Operator:
        """A fresh operator for one trial of the participant with ``params``."""
        ...

    def describe(self) -> dict[str, Any]:
        """JSON-ready settings, recorded in the study's ``config`` under ``surgeons``."""
        ...


def _default_factory() -> SurgeonFactory:
    from cosurgeon.operators.simulated import SurgeonFactory

    return SurgeonFactory()


@dataclass(frozen=True)
class SurgeonSource:
    """The simulated surgeons: participants drawn from
    :class:`~cosurgeon.operators.population.SurgeonPopulation` with the study seed (as :func:`simulated_participants`
    draws them), each made by ``factory``, a :class:`~cosurgeon.operators.simulated.SurgeonFactory` (the same people
    with some assumptions changed; default: the documented model)."""

    factory: SurgeonFactory = field(default_factory=_default_factory)

    def participants(self, study_seed: int, n: int) -> list[Any]:
        """``n`` surgeons' :class:`~cosurgeon.operators.simulated.SurgeonParams`, the factory's changes applied."""
        return [self.factory.params(p) for _, p in simulated_participants(study_seed, n)]

    def operator(self, params: Any) -> Operator:
        """A fresh :class:`~cosurgeon.operators.simulated.SimulatedSurgeon` for one trial, from :meth:`participants`'
        parameters (the factory's changes are already in them: its scales must not be applied twice)."""
        from cosurgeon.operators.simulated import SimulatedSurgeon

        return SimulatedSurgeon(params, pedal_modes=self.factory.pedal_modes)

    def describe(self) -> dict[str, Any]:
        """The factory's settings."""
        from cosurgeon.provenance import config_dict

        return config_dict(self.factory)


def _only(blocks: list[Block], modes: Sequence[str] | None) -> list[Block]:
    """``blocks`` with the test blocks of modes outside ``modes`` emptied (no trial; training blocks always run).

    They stay in the order, so every other block keeps its index, and so its trials their seeds
    (:func:`slot_seed`): a study of some modes runs the very trials the full study runs for them."""
    if modes is None:
        return blocks
    keep = set(modes)
    return [b if b.phase != "test" or b.mode in keep else dataclasses.replace(b, trials=0, until_successes=0)
            for b in blocks]  # fmt: skip


def _as_fields(params: Any) -> dict[str, Any]:
    """A participant's parameters as stored: a dataclass's fields, or a dict as is."""
    if dataclasses.is_dataclass(params) and not isinstance(params, type):
        return dataclasses.asdict(params)
    return dict(params)


def planned_trials(protocol: Protocol, study_seed: int, participants: int) -> list[dict[str, Any]]:
    """Every trial slot of a fixed-length protocol (no repeat-until-success blocks), with the seed :func:`run_study`
    gives it: ``participant``, ``index``, ``spec`` (:class:`TrialSpec`), ``seed`` and ``params``.

    Raises:
        ConfigError: the protocol repeats blocks until successes, so its slots depend on the outcomes.
    """
    out: list[dict[str, Any]] = []
    for p, (pseed, params) in enumerate(simulated_participants(study_seed, participants)):
        index = 0
        for i, b in enumerate(protocol.blocks(int(pseed))):
            if b.until_successes:
                raise ConfigError(f"protocol {protocol.name!r} repeats blocks until successes; its slots are not fixed")
            for j in range(b.trials):
                spec = TrialSpec(i, b.phase, b.mode, b.target, b.obstacle)
                seed = slot_seed(study_seed, p, i, j, False)
                out.append({"participant": p, "index": index, "spec": spec, "seed": seed, "params": params})
                index += 1
    return out


def _run_participant(
    db: StudyDB,
    participant: int,
    blocks: list[Block],
    study_seed: int,
    make_operator: Callable[[], Operator],
    make_agent: MakeAgent,
    config: SharedControlConfig,
    run_one: RunOne,
    budget: list[int] | None = None,
    on_trial: Callable[[], None] | None = None,
    before_trial: Callable[[int, TrialSpec], None] | None = None,
    after_block: Callable[[int, int, Block], None] | None = None,
    parent_pid: int | None = None,
    agent_alone: bool = False,
    robot: str = "sim",
) -> bool:
    """Run one participant's unfinished trials; False when stopped early (budget spent or orphaned).

    ``budget`` is a one-element list of trials still allowed (shared across participants); ``parent_pid`` makes a
    worker process stop when the process that started it has gone (after ``kill -9``), so that it cannot race a
    resumed run. With ``agent_alone``, every trial with an agent is followed by the agent alone from the same start
    (in simulation, :func:`cosurgeon.trial.deployed.agent_alone_trial`), stored beside it. ``robot`` is ``"sim"`` or
    a ``crtk:<ARM>`` spec (:func:`cosurgeon.robots.registry.make_robot`), connected for each trial.
    """
    db_dir = db.path.parent
    while True:
        done = db.trials(participant)
        slot = next_slot(blocks, done)
        if slot is None:
            return True
        if budget is not None and budget[0] <= 0:
            return False
        if parent_pid is not None and os.getppid() != parent_pid:
            return False
        block_i, spec = slot
        index = len(done)
        tseed = slot_seed(study_seed, participant, block_i, sum(int(t["block"]) == block_i for t in done),
                          bool(blocks[block_i].until_successes))  # fmt: skip
        if before_trial is not None:
            before_trial(index, spec)
        agent = None if spec.mode == "fc" else make_agent(config)
        arm = None
        if robot != "sim":
            from cosurgeon.robots.registry import make_robot

            arm = make_robot(robot, spec.target, spec.obstacle, config.control_dt, config.max_speed)
        try:
            result = run_one(
                make_operator(),
                agent,
                spec.mode,
                spec.target,
                spec.obstacle,
                seed=tseed,
                config=config,
                **({} if arm is None else {"robot": arm}),
            )
        finally:
            if arm is not None:
                arm.close()
        log_rel = f"{db.path.stem}_logs/p{participant:03d}_t{index:03d}.parquet"
        if result.status == "aborted":
            # A device that dropped out or a closed viewer: keep the log, store no trial, and stop; the same command
            # runs this slot again.
            aborted = db_dir / log_rel.replace(".parquet", f"_aborted_{int(time.time())}.parquet")
            _write_log(aborted, result)
            reason = next((e.get("reason") for e in result.events if e.get("kind") == "abort"), "aborted")
            raise CosurgeonError(
                f"trial {index + 1} of participant {participant} was aborted ({reason}); it is not stored, its log is "
                f"in {aborted}; run the same command again to redo it"
            )
        alone = None
        if agent_alone and spec.mode != "fc":
            from cosurgeon.trial.deployed import agent_alone_trial

            # The counterfactual: the same start without the human. Capped at 120 s: an agent alone that has not
            # placed the block by then is stuck.
            alone_cfg = dataclasses.replace(config, time_limit=min(config.time_limit, 120.0))
            alone = agent_alone_trial(make_agent(config), spec.target, spec.obstacle, tseed, alone_cfg)
        _write_log(db_dir / log_rel, result)
        try:
            db.commit_trial(
                _row(participant, index, spec, tseed, result, log_rel, config.control_dt, alone), result.events
            )
        except sqlite3.IntegrityError:
            continue  # another process stored this very trial (same seed, same result) first: carry on after it
        if budget is not None:
            budget[0] -= 1
        if on_trial is not None:
            on_trial()
        if after_block is not None and next_slot(blocks, db.trials(participant)) != slot:
            after_block(participant, block_i, blocks[block_i])


def _participant_item(
    db_path: Path,
    study_seed: int,
    make_agent: MakeAgent,
    config: SharedControlConfig,
    source: ParticipantSource,
    agent_alone: bool,
    run_one: RunOne,
    item: tuple[int, list[Block], Any],
) -> int:
    """Backend work item: one simulated participant ``(participant, blocks, params)``; returns the trials it stored.

    The worker writes its trials to the study database itself (SQLite in WAL mode takes writers from several
    processes), so an interrupted study keeps every finished trial whatever the backend.
    """
    participant, blocks, params = item
    with StudyDB.open(db_path) as db:
        before = len(db.trials(participant))
        _run_participant(
            db,
            participant,
            blocks,
            study_seed,
            lambda: source.operator(params),
            make_agent,
            config,
            run_one,
            agent_alone=agent_alone,
        )
        return len(db.trials(participant)) - before


def run_study(
    db_path: Path,
    protocol: Protocol,
    participants: int,
    seed: int,
    make_agent: MakeAgent,
    config: SharedControlConfig,
    agent_name: str = "expert",
    max_trials: int | None = None,
    progress: bool = False,
    workers: int = 1,
    surgeons: SurgeonFactory | None = None,
    agent_alone: bool = True,
    robot: str = "sim",
    backend: Backend | None = None,
    source: ParticipantSource | None = None,
    run_one: RunOne | None = None,
    modes: Sequence[str] | None = None,
) -> dict[str, Any]:
    """Run (or resume) a study with ``participants`` simulated participants; returns :func:`study_status`.

    Args:
        db_path: the study database (created if missing).
        protocol: the study design.
        participants: number of simulated participants.
        seed: study seed.
        make_agent: ``(SharedControlConfig) -> Policy``, a fresh agent per trial. With ``workers > 1`` it must be
            picklable (a module-level function or a ``functools.partial`` of one).
        config: the ``SharedControlConfig`` of every trial.
        agent_name: recorded in the database.
        max_trials: stop after this many new trials (for tests and time-boxed runs; the rest resumes later). It
            runs the participants one after another.
        progress: show a progress bar.
        workers: processes that run participants in parallel; each stores its own trials. The results do not
            depend on it: every trial's randomness comes from its own seed.
        surgeons: a :class:`~cosurgeon.operators.simulated.SurgeonFactory` (the same participants with some
            assumptions changed, e.g. for an ablation); default: the documented model. Short for
            ``source=SurgeonSource(surgeons)``.
        agent_alone: also run each agent trial's agent alone from the same start, and store its outcome.
        robot: ``"sim"``, or ``crtk:<ARM>`` to drive a dVRK (or the virtual one) over ROS; one arm runs one trial at a
            time, so this runs the participants one after another.
        backend: where parallel participants run (a :class:`cosurgeon.backend.Backend`, e.g. a local Ray); default
            local processes (``workers``). Its workers write to the database, so it must share this file system.
        source: where the participants come from (:class:`ParticipantSource`: their parameters and the operator of
            each trial); default :class:`SurgeonSource` (the simulated surgeons). Not with ``surgeons``.
        modes: run the test blocks of these modes only (the others stay in each participant's order, empty, so every
            trial has the seed it has in the full study); None: all.
        run_one: runs one trial, as for :func:`run_person`; default
            :func:`cosurgeon.trial.loop.run_trial`. Picklable when the participants run in parallel.
    """
    from rich.progress import Progress

    from cosurgeon.provenance import config_dict, package_versions
    from cosurgeon.trial.loop import run_trial

    if workers < 1:
        raise ConfigError("workers must be at least 1")
    if surgeons is not None and source is not None:
        raise ConfigError("pass surgeons (a SurgeonFactory) or a participant source, not both")
    people = source if source is not None else SurgeonSource(surgeons) if surgeons is not None else SurgeonSource()
    trial = run_one if run_one is not None else run_trial
    if robot != "sim":
        # Fail before anything is stored: a bad spec, ROS missing, or no master (one-line errors).
        from cosurgeon.robots import ros
        from cosurgeon.robots.crtk import parse_robot_spec

        parse_robot_spec(robot)
        ros.import_rospy()
        if not ros.master_online():
            raise ros.RosMasterError(f"no ROS master answers at {ros.master_uri()}: start roscore (docs/dvrk.md)")
        workers = 1
    db = StudyDB.open(db_path)
    try:
        cfg_dict = {
            "participants": participants,
            "operator": "simulated",
            "agent": agent_name,
            "shared_control": config_dict(config),
            "surgeons": people.describe(),
            "agent_alone": agent_alone,
            "robot": robot,
        }
        if modes is not None:
            cfg_dict["modes"] = sorted(set(modes))
        db.bind(protocol.name, seed, cfg_dict, package_versions())
        params = list(people.participants(seed, participants))
        if len(params) != participants:
            raise ConfigError(f"the participant source gave {len(params)} participants, not {participants}")
        pseeds = _simulated_seeds(seed, participants)
        blocks = [_only(protocol.blocks(int(s)), modes) for s in pseeds]
        for p in range(participants):
            _register(db, p, int(pseeds[p]), "simulated", _as_fields(params[p]), blocks[p])
        total_min = sum(sum(b.until_successes or b.trials for b in bl) for bl in blocks)
        with Progress(disable=not progress) as bar:
            task = bar.add_task(f"study {protocol.name}", total=total_min, completed=len(db.trials()))
            if (backend is None and workers == 1) or max_trials is not None or participants == 1:
                budget = None if max_trials is None else [max_trials]
                for p in range(participants):
                    finished = _run_participant(
                        db,
                        p,
                        blocks[p],
                        seed,
                        lambda p=p: people.operator(params[p]),  # type: ignore[misc]
                        make_agent,
                        config,
                        trial,
                        budget=budget,
                        on_trial=lambda: bar.advance(task),
                        agent_alone=agent_alone,
                        robot=robot,
                    )
                    if not finished:
                        break
            else:
                _run_parallel(
                    db,
                    blocks,
                    seed,
                    params,
                    make_agent,
                    config,
                    workers,
                    bar,
                    task,
                    people,
                    agent_alone,
                    trial,
                    backend,
                )
        return study_status(db)
    finally:
        db.close()


def _run_parallel(
    db: StudyDB,
    blocks: list[list[Block]],
    seed: int,
    params: list[Any],
    make_agent: MakeAgent,
    config: SharedControlConfig,
    workers: int,
    bar: Any,
    task: Any,
    source: ParticipantSource,
    agent_alone: bool,
    run_one: RunOne,
    backend: Backend | None = None,
) -> None:
    import functools

    from cosurgeon.backend import LocalBackend

    todo = [p for p in range(len(blocks)) if next_slot(blocks[p], db.trials(p)) is not None]
    own = backend is None
    be: Backend = LocalBackend(workers) if backend is None else backend
    try:
        if not be.same_machine:
            raise ConfigError(
                "a study's workers write its database: use --backend local, or a Ray cluster on this machine"
            )
        fn = functools.partial(
            _participant_item, db.path.resolve(), seed, make_agent, config, source, agent_alone, run_one
        )
        be.map(
            fn,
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
) -> dict[str, Any]:
    """Run (or resume) the protocol for one person at an input device; returns :func:`study_status`.

    The person goes through the same slots, seeds, storage and resume as simulated participants, beginning with
    the protocol's training block. Their block order is randomised by ``hash(seed, participant)`` and stored.

    Args:
        db_path: the study database (created if missing; a person study binds ``operator: person``).
        protocol, seed: the study design and seed; a resumed database must match them.
        participant: the person's participant id (unique in the database).
        make_operator: returns the device operator for a trial (keyboard, gamepad, SpaceMouse, haptic).
        make_agent, config: as for :func:`run_study`.
        run_one: runs one trial with the person in the loop, e.g. :func:`cosurgeon.trial.teleop.teleop`;
            signature ``(operator, agent, mode, target, obstacle, seed=, config=) -> TrialResult``.
        device: recorded as the participant's device.
        before_trial: called with ``(trial_index, spec)`` before each trial (e.g. to show the next condition and
            wait for the person to be ready).
        after_block: called with ``(participant, block_index, block)`` when a block is complete (e.g. for a
            NASA-TLX form).
    """
    from cosurgeon.provenance import config_dict, package_versions

    db = StudyDB.open(db_path)
    try:
        cfg_dict = {
            "operator": "person",
            "agent": agent_name,
            "shared_control": config_dict(config),
        }
        db.bind(protocol.name, seed, cfg_dict, package_versions())
        pseed = _person_seed(seed, participant)
        blocks = protocol.blocks(pseed)
        _register(db, participant, pseed, "person", {"device": device}, blocks)
        _run_participant(
            db,
            participant,
            blocks,
            seed,
            make_operator,
            make_agent,
            config,
            run_one,
            before_trial=before_trial,
            after_block=after_block,
        )
        return study_status(db)
    finally:
        db.close()


def study_status(db: StudyDB | Path) -> dict[str, Any]:
    """``{"participants", "trials_completed", "trials_expected", ...}``.

    ``trials_expected`` counts, for every participant, the trials stored plus the fewest still needed: blocks that
    repeat until three successes need at least one more trial per missing success.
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
                for p, pseed in enumerate(_simulated_seeds(int(meta["seed"]), int(cfg["participants"]))):
                    orders.setdefault(p, protocol.blocks(pseed))
            for p, blocks in orders.items():
                mine = [t for t in trials if t["participant"] == p]
                remaining = 0
                for i, b in enumerate(blocks):
                    rows = [t for t in mine if t["block"] == i]
                    if b.until_successes:
                        got = sum(int(r["success"]) for r in rows)
                        if got < b.until_successes and len(rows) < b.max_attempts:
                            remaining += min(b.until_successes - got, b.max_attempts - len(rows))
                    else:
                        remaining += max(0, b.trials - len(rows))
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
