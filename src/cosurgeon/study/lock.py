"""One study database, one running process: an OS file lock on ``STUDY.db.lock`` that names its owner.

``cosurgeon study run`` and ``cosurgeon web serve`` hold :func:`study_lock` while they run trials. A second one on
the same database refuses with one line that names the first: its pid, host, command and since when. The lock is
``fcntl.flock`` on a file beside the database, so it dies with the process that holds it (Ctrl-C, an exception,
``kill -9``): a stale lock file is simply taken over, never trusted for its content. The file holds a JSON of the
owner, for the message only.

Reading a database (``study status``, ``study export``, ``report``) and adding participants (``web invite``) take no
lock: SQLite in WAL mode serves them beside the running process. The lock is POSIX (Linux, macOS).
"""

from __future__ import annotations

import contextlib
import datetime as _dt
import json
import os
import socket
import sys
from collections.abc import Iterator
from pathlib import Path
from typing import IO, Any

from cosurgeon.errors import CosurgeonError

__all__ = ["StudyLockedError", "lock_path", "study_lock"]


class StudyLockedError(CosurgeonError):
    """Another process runs this study database."""


def lock_path(db_path: Path | str) -> Path:
    """The lock file of a study database: ``STUDY.db.lock`` beside it."""
    p = Path(db_path)
    return p.with_name(p.name + ".lock")


def _owner_text(fh: IO[str]) -> str:
    fh.seek(0)
    try:
        owner: dict[str, Any] = json.loads(fh.read() or "{}")
    except ValueError:
        owner = {}
    if not owner:
        return "another process (its owner record is being written)"
    return (
        f"pid {owner.get('pid', '?')} on {owner.get('host', '?')} ({owner.get('command', '?')}) since "
        f"{owner.get('since', '?')}"
    )


@contextlib.contextmanager
def study_lock(db_path: Path | str, command: str | None = None) -> Iterator[dict[str, Any]]:
    """Hold the study database ``db_path`` for this process while the block runs; yields the owner record.

    Args:
        db_path: the study database (its folder is created if missing).
        command: what runs it, for the message of a refused second process; default: this process's command line.

    Raises:
        StudyLockedError: another live process holds it; one line naming that process.
    """
    import fcntl

    path = lock_path(db_path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fh = open(path, "a+", encoding="utf-8")  # noqa: SIM115  (held open for the lifetime of the lock)
    try:
        try:
            fcntl.flock(fh.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            raise StudyLockedError(
                f"{db_path} is in use by {_owner_text(fh)}; one study database is run by one process at a time: "
                "wait for it to end or stop it"
            ) from None
        owner = {
            "pid": os.getpid(),
            "host": socket.gethostname(),
            "command": command or " ".join(["cosurgeon", *sys.argv[1:]]),
            "since": _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds"),
        }
        fh.seek(0)
        fh.truncate()
        fh.write(json.dumps(owner))
        fh.flush()
        try:
            yield owner
        finally:
            fh.seek(0)
            fh.truncate()
            fh.flush()
            fcntl.flock(fh.fileno(), fcntl.LOCK_UN)
    finally:
        fh.close()
