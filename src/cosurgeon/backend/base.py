"""The execution seam: one small interface that every fan-out in cosurgeon goes through.

A :class:`Backend` maps a picklable function over work items and returns the results in item order. Each item
carries its own seed, so the results do not depend on the backend, on the number of workers or on the order in
which items finish. Callers that keep results as they arrive (a database, one file per run) pass ``on_result``,
which the backend calls in the calling process as each result lands; a rerun then skips what was kept. That is how
resume works with every backend.
"""

from __future__ import annotations

import abc
from collections.abc import Callable, Sequence
from types import TracebackType
from typing import Any, Generic, TypeVar

from cosurgeon.errors import CosurgeonError

__all__ = ["Backend", "BackendError", "Star", "failure_message", "item_label"]

T = TypeVar("T")
R = TypeVar("R")


class BackendError(CosurgeonError, RuntimeError):
    """A work item failed in a worker, or a worker died and its item could not be retried.

    The message is one line and names the item; ``index`` is the item's position (None when several were running)
    and the original exception, if any, is ``__cause__``.
    """

    def __init__(self, message: str, index: int | None = None) -> None:
        super().__init__(message)
        self.index = index


def item_label(label: Callable[[int, Any], str] | None, index: int, item: object) -> str:
    """``"item 3 (tgail, starts 0-99)"``: the item's index and, if ``label`` is given, its label."""
    if label is None:
        return f"item {index}"
    try:
        return f"item {index} ({label(index, item)})"
    except Exception:  # a label must never hide the error it is naming
        return f"item {index}"


def failure_message(desc: str, what: str, exc: BaseException) -> str:
    """One line: ``"<desc>: <what> failed: <first line of the error>"``.

    A :class:`~cosurgeon.errors.CosurgeonError` already says what to do, so its message is kept as it is; other
    errors are prefixed with their type, and the hint to rerun with ``COSURGEON_DEBUG=1`` for the traceback.
    """
    text = str(exc).strip().splitlines()[0] if str(exc).strip() else ""
    if isinstance(exc, CosurgeonError):
        return f"{desc}: {what} failed: {text or type(exc).__name__}"
    detail = f"{type(exc).__name__}: {text}" if text else type(exc).__name__
    return f"{desc}: {what} failed: {detail} (rerun with COSURGEON_DEBUG=1 for the traceback)"


class Star(Generic[R]):
    """``Star(fn)(args) == fn(*args)``: a picklable adapter for functions of several arguments."""

    def __init__(self, fn: Callable[..., R]) -> None:
        self.fn = fn

    def __call__(self, args: Sequence[Any]) -> R:
        return self.fn(*args)


class Backend(abc.ABC):
    """Runs work items on workers. Use it as a context manager, or call :meth:`close` when done.

    Workers start on the first :meth:`map` and stay up until :meth:`close`, so several maps share them.
    """

    #: The name ``make_backend`` knows this backend by.
    name: str = ""

    @property
    @abc.abstractmethod
    def workers(self) -> int:
        """Items that run at the same time (for sizing chunks of work)."""

    @property
    def in_process(self) -> bool:
        """True when items run in the calling process, one after another (no pool)."""
        return False

    @property
    def same_machine(self) -> bool:
        """True when every worker runs on this machine and sees its files (so a worker may write results itself)."""
        return True

    @abc.abstractmethod
    def map(
        self,
        fn: Callable[[T], R],
        items: Sequence[T],
        *,
        on_result: Callable[[int, R], None] | None = None,
        desc: str = "work",
        label: Callable[[int, T], str] | None = None,
        heartbeat: Callable[[], None] | None = None,
    ) -> list[R]:
        """Run ``fn(item)`` for every item on the workers; return the results in item order.

        Args:
            fn: a picklable callable (a module-level function, or a ``functools.partial`` of one). It runs in a
                worker process, so it must not rely on state of the calling process.
            items: the work items (picklable); each should carry its own seed.
            on_result: called in the calling process as ``on_result(index, result)`` as soon as each result
                arrives (in completion order, before :meth:`map` returns), e.g. to store it or to advance a
                progress bar. If it raises, the map stops and the error propagates.
            desc: what the work is, for error messages (e.g. ``"generalisation test"``).
            label: ``label(index, item)`` names an item in error messages (default: its index).
            heartbeat: called in the calling process about every 0.5 s while results are pending (e.g. to refresh
                a progress bar from a database that workers write to).

        Raises:
            BackendError: an item raised (the first one to fail stops the map; the others are cancelled), or a
                worker died and the item could not be retried. Results already passed to ``on_result`` are kept.
        """

    def starmap(
        self,
        fn: Callable[..., R],
        items: Sequence[Sequence[Any]],
        *,
        on_result: Callable[[int, R], None] | None = None,
        desc: str = "work",
        label: Callable[[int, Sequence[Any]], str] | None = None,
        heartbeat: Callable[[], None] | None = None,
    ) -> list[R]:
        """:meth:`map` with ``fn(*item)`` for each item (a tuple of arguments)."""
        return self.map(Star(fn), items, on_result=on_result, desc=desc, label=label, heartbeat=heartbeat)

    def close(self) -> None:  # noqa: B027  (a backend without resources has nothing to close)
        """Stop the workers; the backend starts new ones if it is used again."""

    def __enter__(self) -> Backend:
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.close()

    def describe(self) -> dict[str, Any]:
        """A JSON-ready description for run records (name and workers; no secrets)."""
        return {"name": self.name, "workers": self.workers}
