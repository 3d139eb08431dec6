"""A remote participant's place in the study, and one trial of theirs running on the server.

:func:`participant_state` is the page's timeline, derived from the study database alone (so a reload, a lost
connection or a restarted server resumes where the participant is): consent, then the due questionnaire
(:func:`cosurgeon.web.forms.due_form`), else the next trial slot (:func:`cosurgeon.study.schedule.next_slot`, the
first unfinished trial), else the finish page.

:class:`TrialSession` runs that trial on a thread of its own, through the study's own execution path:
:func:`cosurgeon.study.execution.run_participant` with a budget of one trial, which picks the slot, its seed and
agent, runs :func:`cosurgeon.trial.loop.run_trial` in real time (the loop paces itself to the server's wall clock at
the protocol's 50 Hz, as the local teleoperation does), writes the per-tick log and commits the trial with its
network measurements in one transaction. The operator is the page's latest input
(:class:`~cosurgeon.web.operator.RemoteOperator`). An aborted trial (the page went away, the experimenter paused the
session, input late for more than the controller's dropout limit) is not stored and runs again next time.
"""

from __future__ import annotations

import functools
import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

from cosurgeon.errors import CosurgeonError
from cosurgeon.study.execution import ParticipantRun, run_participant
from cosurgeon.study.forms import trial_announcement
from cosurgeon.study.protocol import Block, Protocol
from cosurgeon.study.schedule import block_remaining, next_slot, trials_by_block
from cosurgeon.study.storage import StudyDB
from cosurgeon.web.access import participant_by_token
from cosurgeon.web.forms import due_form, form_items
from cosurgeon.web.operator import RemoteOperator, percentile_ms
from cosurgeon.web.scene import frame_message, scene_message

if TYPE_CHECKING:
    from cosurgeon.control.controller import SharedControlConfig
    from cosurgeon.robots.base import Robot
    from cosurgeon.study.execution import MakeAgent
    from cosurgeon.trial.log import TrialResult

__all__ = ["StudySettings", "TrialSession", "participant_blocks", "participant_state", "progress"]


@dataclass(frozen=True)
class StudySettings:
    """What every remote trial of a served study shares."""

    db_path: Path
    """The study database."""
    protocol: Protocol
    """The study design."""
    seed: int
    """The study seed (each slot's seed comes from it)."""
    make_agent: MakeAgent
    """``(SharedControlConfig) -> Policy``: a fresh agent per trial with an agent."""
    shared_control: SharedControlConfig
    """The shared-control settings of every trial (50 Hz control period, speed cap, time limit [s], ...)."""
    tlx: bool = False
    """Also ask the weighted NASA-TLX after each test block."""
    stale_after: float = 0.1
    """The late-input rule's age limit [s] (:mod:`cosurgeon.web.operator`)."""
    ping_every: int = 5
    """Put a ping in every this many frames (10 Hz at 50 Hz)."""
    frame_every: int = 1
    """Send every this many ticks a frame (1: all 50 per second)."""


def participant_blocks(db: StudyDB, participant: int) -> list[Block]:
    """A participant's stored block order."""
    row = next(p for p in db.participants() if p["participant"] == participant)
    return [Block(**b) for b in row["block_order"]]


def progress(db: StudyDB, participant: int) -> dict[str, Any]:
    """``{"trials_done", "trials_expected", "blocks", "block"}``: the fewest trials still needed, counted as
    :func:`cosurgeon.study.runner.study_status` counts them."""
    blocks = participant_blocks(db, participant)
    trials = db.trials(participant)
    by_block = trials_by_block(trials)
    remaining = sum(block_remaining(b, by_block.get(i, [])) for i, b in enumerate(blocks))
    slot = next_slot(blocks, trials)
    return {
        "trials_done": len(trials),
        "trials_expected": len(trials) + remaining,
        "blocks": len(blocks),
        "block": None if slot is None else slot[0],
    }


def participant_state(db: StudyDB, settings: StudySettings, token: str) -> dict[str, Any] | None:
    """Where the participant with link ``token`` is: ``step`` is ``consent``, ``paused``, ``ended``, ``form``,
    ``trial`` or ``done``, with what the page shows for it; None for a wrong token."""
    who = participant_by_token(db, token)
    if who is None:
        return None
    p = who.participant
    base: dict[str, Any] = {"participant": p, "protocol": settings.protocol.name, "progress": progress(db, p)}
    if who.state == "ended":
        return {**base, "step": "ended"}
    if who.consent_utc is None:
        return {
            **base,
            "step": "consent",
            "description": settings.protocol.description,
            "time_limit": settings.shared_control.time_limit,
        }
    if who.state == "paused":
        return {**base, "step": "paused"}
    form = due_form(db, settings.protocol, p, settings.tlx)
    if form is not None:
        items = form_items(db, settings.protocol, p, form)
        return {**base, "step": "form", "form_id": form.form_id, "instrument": form.instrument, "items": items}
    slot = next_slot(participant_blocks(db, p), db.trials(p))
    if slot is None:
        return {**base, "step": "done"}
    index = len(db.trials(p))
    return {
        **base,
        "step": "trial",
        "trial_index": index,
        "spec": slot[1].as_dict(),
        "announcement": trial_announcement(index, slot[1]),
        "time_limit": settings.shared_control.time_limit,
    }


@dataclass
class _Outbox:
    """Messages from the trial thread to the page: control messages in order, and only the latest frame (a frame
    the connection could not send in time is replaced, never queued, so that a slow page does not fall behind)."""

    wake: Callable[[], None]
    control: deque[dict[str, Any]] = field(default_factory=deque)
    frame: dict[str, Any] | None = None
    replaced: int = 0
    lock: threading.Lock = field(default_factory=threading.Lock)

    def put(self, msg: dict[str, Any]) -> None:
        with self.lock:
            if msg["type"] == "frame":
                if self.frame is not None:
                    self.replaced += 1
                self.frame = msg
            else:
                self.control.append(msg)
        self.wake()

    def take(self) -> list[dict[str, Any]]:
        with self.lock:
            out = list(self.control)
            self.control.clear()
            if self.frame is not None:
                out.append(self.frame)
                self.frame = None
        return out


class _Timed(RemoteOperator):
    """The remote operator that also notes when each tick read it (the start of the tick's work)."""

    read_at: float = 0.0

    def read(self, context: Any) -> Any:
        self.read_at = time.perf_counter()
        return super().read(context)


class TrialSession:
    """One remote participant's next trial, on its own thread (see the module docstring).

    Args:
        settings: the served study.
        participant: whose trial.
        wake: called (from the trial thread) when a message is ready in :meth:`take`.
    """

    def __init__(self, settings: StudySettings, participant: int, wake: Callable[[], None]) -> None:
        self.settings = settings
        self.participant = participant
        self.operator = _Timed(settings.stale_after)
        self.outbox = _Outbox(wake)
        self.stop_reason: str | None = None
        self.thread: threading.Thread | None = None
        self.finished = threading.Event()
        self.tick_ms: list[float] = []
        self.period_ms: list[float] = []
        self.frames_sent = 0
        self._ticks = 0
        self._last_read = 0.0

    # ------------------------------------------------------------------ control (event loop)
    def start(self) -> None:
        """Run the trial on a new thread (once)."""
        if self.thread is None:
            self.thread = threading.Thread(target=self._run, name=f"trial-p{self.participant}", daemon=True)
            self.thread.start()

    def stop(self, reason: str) -> None:
        """Stop the trial at its next tick (it is then not stored)."""
        if self.stop_reason is None:
            self.stop_reason = reason

    def take(self) -> list[dict[str, Any]]:
        """The messages to send now."""
        return self.outbox.take()

    # ------------------------------------------------------------------ the trial thread
    def _on_tick(self, robot: Robot, info: dict[str, Any]) -> str | None:
        k = self._ticks
        self._ticks += 1
        if k == 0:
            self.outbox.put(scene_message(robot))
        s = self.settings
        if k % s.frame_every == 0:
            ping = self.operator.ping() if (k // s.frame_every) % s.ping_every == 0 else None
            self.outbox.put(frame_message(robot, info, ping))
            self.frames_sent += 1
        read_at = self.operator.read_at
        self.tick_ms.append((time.perf_counter() - read_at) * 1e3)
        if self._last_read:
            self.period_ms.append((read_at - self._last_read) * 1e3)
        self._last_read = read_at
        return "stop" if self.stop_reason is not None else None

    def _network(self, result: TrialResult) -> dict[str, Any]:
        return {
            "transport": "web",
            **self.operator.stats(),
            "tick_p99_ms": percentile_ms(self.tick_ms, 99),
            "frames_sent": self.frames_sent,
        }

    def timing(self) -> dict[str, Any]:
        """The loop's timing so far: tick work p50/p99 and max [ms], tick period p99 [ms], ticks over the budget."""
        budget = self.settings.shared_control.control_dt * 1e3
        return {
            "ticks": len(self.tick_ms),
            "tick_p50_ms": percentile_ms(self.tick_ms, 50),
            "tick_p99_ms": percentile_ms(self.tick_ms, 99),
            "tick_max_ms": max(self.tick_ms) if self.tick_ms else None,
            "period_p99_ms": percentile_ms(self.period_ms, 99),
            "over_budget": sum(t > budget for t in self.tick_ms),
            "budget_ms": budget,
            "frames_sent": self.frames_sent,
            "frames_replaced": self.outbox.replaced,
        }

    def _wait_for_input(self, timeout: float = 5.0) -> bool:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline and self.stop_reason is None:
            if self.operator.input_frames > 0:
                return True
            time.sleep(0.005)
        return False

    def _run(self) -> None:
        from cosurgeon.trial.loop import run_trial

        s = self.settings
        end: dict[str, Any] = {"type": "trial_end", "stored": False}
        try:
            if not self._wait_for_input():
                raise CosurgeonError("no input arrived from the page within 5 s; the trial did not start")
            with StudyDB.open(s.db_path, create=False) as db:
                before = len(db.trials(self.participant))
                run = ParticipantRun(
                    s.seed,
                    s.make_agent,
                    s.shared_control,
                    functools.partial(run_trial, realtime=True, on_tick=self._on_tick),
                    budget=[1],
                    network=self._network,
                )
                run_participant(db, self.participant, participant_blocks(db, self.participant), lambda: self.operator,
                                run)  # fmt: skip
                rows = db.trials(self.participant)
                if len(rows) > before:
                    row = rows[-1]
                    end.update(
                        stored=True,
                        status=row["status"],
                        mode=row["mode"],
                        placed=bool(row["placed"]),
                        success=bool(row["success"]),
                        completion_time=row["completion_time"],
                        trial_index=row["trial_index"],
                        network={k: v for k, v in db.network(self.participant)[-1].items() if k != "created_utc"},
                        progress=progress(db, self.participant),
                    )
        except CosurgeonError as exc:
            reason = self.stop_reason or str(exc)
            end.update(message=f"the trial was stopped and not stored ({reason}); it runs again when you go on")
        except Exception as exc:  # the page must hear of it; the server goes on
            end.update(message=f"internal error ({type(exc).__name__}: {exc}); the trial was not stored")
        end["timing"] = self.timing()
        self.outbox.put(end)
        self.finished.set()
