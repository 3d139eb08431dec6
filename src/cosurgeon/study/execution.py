"""Run one participant's unfinished trials: each slot's trial, its Parquet log and its stored record.

:func:`run_participant` replays the participant's stored trials to find the first unfinished slot
(:func:`cosurgeon.study.schedule.next_slot`), runs it with its seed, writes the trial's per-tick log and commits one
:class:`~cosurgeon.study.records.TrialRecord` (with its events), then goes on to the next slot. A trial is stored
whole or not at all, so an interrupted participant resumes at the trial in progress. :class:`ParticipantRun` holds
what is the same for every participant of a study: the seed, the agent, the shared-control settings, how one trial
runs, and the hooks.
"""

from __future__ import annotations

import dataclasses
import os
import sqlite3
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from cosurgeon.errors import CosurgeonError, optional_imports, require
from cosurgeon.study.metrics import trial_metrics
from cosurgeon.study.records import TrialRecord
from cosurgeon.study.schedule import next_slot, slot_seed
from cosurgeon.study.storage import StudyDB

if TYPE_CHECKING:
    from cosurgeon.agents.policy import Policy
    from cosurgeon.control.controller import SharedControlConfig
    from cosurgeon.operators.base import Operator
    from cosurgeon.study.participants import ParticipantSource
    from cosurgeon.study.protocol import Block, TrialSpec
    from cosurgeon.trial.log import TrialResult

    #: ``(SharedControlConfig) -> Policy``: a fresh agent for one trial.
    MakeAgent = Callable[[SharedControlConfig], Policy]
    #: Runs one trial: ``(operator, agent, mode, target, obstacle, seed=, config=[, robot=]) -> TrialResult``.
    RunOne = Callable[..., TrialResult]

__all__ = ["ParticipantRun", "participant_item", "run_participant", "trial_record", "write_trial_log"]

#: The agent alone runs at most this long [s]: an agent alone that has not placed the block by then is stuck.
AGENT_ALONE_LIMIT_S = 120.0


@dataclass(frozen=True)
class ParticipantRun:
    """How a study runs a participant's trials (the same for every participant).

    Attributes:
        study_seed: the study seed; each slot's seed comes from it (:func:`~cosurgeon.study.schedule.slot_seed`).
        make_agent: ``(SharedControlConfig) -> Policy``, a fresh agent for each trial with an agent.
        config: the ``SharedControlConfig`` of every trial.
        run_one: runs one trial (:func:`cosurgeon.trial.loop.run_trial`, or a person's teleoperation).
        agent_alone: also run each agent trial's agent alone from the same start (in simulation,
            :func:`cosurgeon.trial.deployed.agent_alone_trial`, for at most :data:`AGENT_ALONE_LIMIT_S`), and store
            its outcome beside the trial.
        robot: ``"sim"`` or a ``crtk:<ARM>`` spec (:func:`cosurgeon.robots.registry.make_robot`), connected for each
            trial.
        budget: a one-element list of the trials still allowed, shared across participants; None: no limit.
        on_trial: called after each stored trial (a progress bar).
        before_trial: called with ``(trial_index, spec)`` before each trial.
        after_block: called with ``(participant, block_index, block)`` when a block is complete.
        parent_pid: stop when the process that started this worker has gone (after ``kill -9``), so that it cannot
            race a resumed run.
        network: called with the trial's result when a trial has ended; its dict (a remote participant's measured
            round-trip latency and dropped input frames, :data:`cosurgeon.study.storage.NETWORK_COLUMNS`) is stored
            beside the trial in the same transaction. None (every local study): nothing more is stored.
    """

    study_seed: int
    make_agent: MakeAgent
    config: SharedControlConfig
    run_one: RunOne
    agent_alone: bool = False
    robot: str = "sim"
    budget: list[int] | None = None
    on_trial: Callable[[], None] | None = None
    before_trial: Callable[[int, TrialSpec], None] | None = None
    after_block: Callable[[int, int, Block], None] | None = None
    parent_pid: int | None = None
    network: Callable[[TrialResult], Mapping[str, Any]] | None = None

    def stopped(self) -> bool:
        """The budget is spent, or the parent process has gone."""
        if self.budget is not None and self.budget[0] <= 0:
            return True
        return self.parent_pid is not None and os.getppid() != self.parent_pid


def trial_record(
    participant: int,
    index: int,
    spec: TrialSpec,
    seed: int,
    result: TrialResult,
    log_rel: str,
    alone: TrialResult | None = None,
) -> TrialRecord:
    """The stored record of one trial: the slot, the metrics of :func:`cosurgeon.study.metrics.trial_metrics`, the
    outcome of the agent alone from the same start (``alone``, None without an
    agent) and the log's path relative to the database."""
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
    )


def write_trial_log(path: Path, result: TrialResult) -> None:
    """Write a trial's per-tick log to the Parquet file ``path``, under a temporary name first, then moved."""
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


def _run_slot(run: ParticipantRun, operator: Callable[[], Operator], agent: Policy | None, spec: TrialSpec,
              seed: int) -> TrialResult:  # fmt: skip
    """One trial of the slot ``spec`` with its seed, on the run's robot (connected for this trial only)."""
    arm = None
    if run.robot != "sim":
        from cosurgeon.robots.registry import make_robot

        arm = make_robot(run.robot, spec.target, spec.obstacle, run.config.control_dt, run.config.max_speed)
    try:
        return run.run_one(
            operator(),
            agent,
            spec.mode,
            spec.target,
            spec.obstacle,
            seed=seed,
            config=run.config,
            **({} if arm is None else {"robot": arm}),
        )
    finally:
        if arm is not None:
            arm.close()


def _refuse_aborted(db_dir: Path, log_rel: str, result: TrialResult, participant: int, index: int) -> None:
    """A device that dropped out or a closed viewer: keep the log (``log_rel`` under ``db_dir``, renamed), store no
    trial, and stop; the same command runs this slot again.

    Raises:
        CosurgeonError: always, with where the aborted trial's log is.
    """
    aborted = db_dir / log_rel.replace(".parquet", f"_aborted_{int(time.time())}.parquet")
    write_trial_log(aborted, result)
    reason = next((e.get("reason") for e in result.events if e.get("kind") == "abort"), "aborted")
    raise CosurgeonError(
        f"trial {index + 1} of participant {participant} was aborted ({reason}); it is not stored, its log is "
        f"in {aborted}; run the same command again to redo it"
    )


def _agent_alone(run: ParticipantRun, agent: Policy | None, spec: TrialSpec, seed: int) -> TrialResult:
    """The counterfactual of an agent trial: the same start without the human, with the trial's agent (reset by the
    loop at the start of every trial, so it acts as a fresh one), capped at :data:`AGENT_ALONE_LIMIT_S`."""
    from cosurgeon.trial.deployed import agent_alone_trial

    assert agent is not None, "only a trial with an agent has an agent-alone counterfactual"
    alone_cfg = dataclasses.replace(run.config, time_limit=min(run.config.time_limit, AGENT_ALONE_LIMIT_S))
    return agent_alone_trial(agent, spec.target, spec.obstacle, seed, alone_cfg)


def run_participant(
    db: StudyDB, participant: int, blocks: list[Block], make_operator: Callable[[], Operator], run: ParticipantRun
) -> bool:
    """Run one participant's unfinished trials of ``blocks``, each with a fresh operator from ``make_operator``;
    False when stopped early (:meth:`ParticipantRun.stopped`), True when the participant has no trial left."""
    while True:
        done = db.trials(participant)
        slot = next_slot(blocks, done)
        if slot is None:
            return True
        if run.stopped():
            return False
        block_i, spec = slot
        index = len(done)
        tseed = slot_seed(run.study_seed, participant, block_i, sum(int(t["block"]) == block_i for t in done),
                          bool(blocks[block_i].until_successes))  # fmt: skip
        if run.before_trial is not None:
            run.before_trial(index, spec)
        agent = None if spec.mode == "fc" else run.make_agent(run.config)
        result = _run_slot(run, make_operator, agent, spec, tseed)
        log_rel = f"{db.path.stem}_logs/p{participant:03d}_t{index:03d}.parquet"
        if result.status == "aborted":
            _refuse_aborted(db.path.parent, log_rel, result, participant, index)
        alone = _agent_alone(run, agent, spec, tseed) if run.agent_alone and spec.mode != "fc" else None
        write_trial_log(db.path.parent / log_rel, result)
        record = trial_record(participant, index, spec, tseed, result, log_rel, alone)
        try:
            db.commit_trial(record, result.events, None if run.network is None else run.network(result))
        except sqlite3.IntegrityError:
            continue  # another process stored this very trial (same seed, same result) first: carry on after it
        if run.budget is not None:
            run.budget[0] -= 1
        if run.on_trial is not None:
            run.on_trial()
        if run.after_block is not None and next_slot(blocks, db.trials(participant)) != slot:
            run.after_block(participant, block_i, blocks[block_i])


def participant_item(
    db_path: Path, run: ParticipantRun, source: ParticipantSource[object], item: tuple[int, list[Block], object]
) -> int:
    """Backend work item: one simulated participant ``(participant, blocks, params)``; returns the trials it stored.

    The worker writes its trials to the study database itself (SQLite in WAL mode takes writers from several
    processes), so an interrupted study keeps every finished trial whatever the backend.
    """
    participant, blocks, params = item
    with StudyDB.open(db_path) as db:
        before = len(db.trials(participant))
        run_participant(db, participant, blocks, lambda: source.operator(params), run)
        return len(db.trials(participant)) - before
