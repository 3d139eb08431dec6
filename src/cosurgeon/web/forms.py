"""The questionnaires on the page: the same forms, checks, scores and storage as at the terminal.

:mod:`cosurgeon.study.forms` asks its questions through a :class:`~cosurgeon.study.forms.Prompter`. Here that form
runs twice. To show it, it runs against an in-memory copy of the database with a prompter that records every
question (and answers each with a valid placeholder), so the page lists exactly the questions the terminal asks, in
its order. To store it, it runs against the real database with a prompter that answers each question from the page's
submitted answers, in the same order, each one checked by the form's own parser; a refused answer raises before
anything is stored (the form stores only once every answer is in).

What is due (:func:`due_form`) follows from the database alone, so a reload shows the same form again: after each
complete test block the protocol's ``after_block`` instruments (and with ``tlx`` the weighted NASA-TLX), once every
trial is done the protocol's ``after_study`` instruments, stored under the last block (as
:func:`cosurgeon.study.forms.paper_questionnaire_due` does).
"""

from __future__ import annotations

import functools
import sqlite3
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any, TypeVar

from cosurgeon.errors import ConfigError
from cosurgeon.study.forms import paper_form, parse_tlx_rating, tlx_form
from cosurgeon.study.protocol import Block, Protocol, QuestionnaireSpec
from cosurgeon.study.questionnaire import TLX_INSTRUMENT
from cosurgeon.study.schedule import block_remaining, next_slot, trials_by_block
from cosurgeon.study.storage import StudyDB

__all__ = ["DueForm", "FormAnswerError", "due_form", "form_items", "submit_form"]

T = TypeVar("T")


class FormAnswerError(ConfigError):
    """An answer of a submitted form is refused (its message says what to give instead); nothing was stored."""


@dataclass(frozen=True)
class DueForm:
    """One instrument due for a participant, stored under ``block``."""

    instrument: str
    block: int
    when: str

    @property
    def form_id(self) -> str:
        """What the page sends back with the answers, so that a stale page cannot answer another form."""
        return f"{self.instrument}@{self.block}"


def _blocks(db: StudyDB, participant: int) -> list[Block]:
    row = next(p for p in db.participants() if p["participant"] == participant)
    return [Block(**b) for b in row["block_order"]]


def due_form(db: StudyDB, protocol: Protocol, participant: int, tlx: bool = False) -> DueForm | None:
    """The first questionnaire due for ``participant`` that is not stored yet, or None."""
    blocks = _blocks(db, participant)
    trials = db.trials(participant)
    stored = {(q["block"], q["instrument"]) for q in db.questionnaires(participant)}
    by_block = trials_by_block(trials)
    after_block = [q.instrument for q in protocol.questionnaires_at("after_block")] + ([TLX_INSTRUMENT] if tlx else [])
    for i, b in enumerate(blocks):
        rows = by_block.get(i, [])
        if not rows or block_remaining(b, rows):
            break  # blocks complete in order: nothing after an unfinished block is due
        if b.phase == "test":
            for inst in after_block:
                if (i, inst) not in stored:
                    return DueForm(inst, i, "after_block")
    if next_slot(blocks, trials) is None:
        last = len(blocks) - 1
        for q in protocol.questionnaires_at("after_study"):
            if (last, q.instrument) not in stored:
                return DueForm(q.instrument, last, "after_study")
    return None


def _run_form(db: StudyDB, protocol: Protocol, participant: int, form: DueForm, prompter: Any) -> None:
    if form.instrument == TLX_INSTRUMENT:
        tlx_form(db, participant, form.block, prompter, weighted=True)
    else:
        paper_form(db, protocol, participant, form.block, (QuestionnaireSpec(form.instrument, form.when),), prompter)


class _Recorder:
    """Records the form's questions; answers each with a valid placeholder."""

    def __init__(self) -> None:
        self.items: list[dict[str, Any]] = []

    def say(self, text: str) -> None:
        self.items.append({"kind": "text", "text": text})

    def ask(self, question: str, parse: Callable[[Any], T]) -> T:
        tlx = isinstance(parse, functools.partial) and parse.func is parse_tlx_rating
        lo, hi, step = (0, 100, 5) if tlx else (0, 10, 1)
        self.items.append({"kind": "rating", "text": question, "min": lo, "max": hi, "step": step})
        return parse(str(lo))

    def choose(
        self, question: str, options: Sequence[str], *, show_options: bool = True, case_sensitive: bool = True
    ) -> str:
        self.items.append({"kind": "choice", "text": question, "options": list(options)})
        return options[0]


class _Replayer:
    """Answers the form from the page's answers, question by question, checking that the questions are the same."""

    def __init__(self, items: list[dict[str, Any]], answers: Sequence[str]) -> None:
        self.questions = [it for it in items if it["kind"] != "text"]
        self.answers = list(answers)
        if len(self.answers) != len(self.questions):
            raise FormAnswerError(f"the form has {len(self.questions)} questions; {len(self.answers)} answers came")
        self.i = 0

    def _next(self, question: str) -> str:
        if self.i >= len(self.questions) or self.questions[self.i]["text"] != question:
            raise FormAnswerError("the form changed while it was answered; reload the page")
        answer = self.answers[self.i]
        self.i += 1
        return answer

    def say(self, text: str) -> None:
        pass

    def ask(self, question: str, parse: Callable[[Any], T]) -> T:
        n = self.i + 1
        answer = self._next(question)
        try:
            return parse(answer)
        except ConfigError as exc:
            raise FormAnswerError(f"answer {n}: {exc}") from None

    def choose(
        self, question: str, options: Sequence[str], *, show_options: bool = True, case_sensitive: bool = True
    ) -> str:
        n = self.i + 1
        answer = self._next(question)
        for o in options:
            if answer == o or (not case_sensitive and answer.lower() == o.lower()):
                return o
        raise FormAnswerError(f"answer {n}: {answer!r} is not one of {', '.join(options)}")


def form_items(db: StudyDB, protocol: Protocol, participant: int, form: DueForm) -> list[dict[str, Any]]:
    """The questions of ``form`` as the page shows them: ``text``, ``rating`` (``min``, ``max``, ``step``) and
    ``choice`` (``options``) items, in the form's order. The real database is not written."""
    mem = sqlite3.connect(":memory:")
    try:
        db.conn.backup(mem)
        recorder = _Recorder()
        _run_form(StudyDB(db.path, mem), protocol, participant, form, recorder)
        return recorder.items
    finally:
        mem.close()


def submit_form(db: StudyDB, protocol: Protocol, participant: int, form: DueForm, answers: Sequence[str]) -> None:
    """Check and store the page's ``answers`` to ``form`` (one per rating or choice item, in order).

    Raises:
        FormAnswerError: a refused answer, or the wrong number of answers; nothing is stored.
    """
    items = form_items(db, protocol, participant, form)
    _run_form(db, protocol, participant, form, _Replayer(items, answers))
