"""What several ``cosurgeon`` command modules share: option choices and JSON output.

The operators that ``--operator`` and ``--device`` name are built by :mod:`cosurgeon.operators.registry`.
"""

from __future__ import annotations

import json
import os
import sys
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any, TextIO

import click

from cosurgeon.operators.registry import DEVICES

__all__ = ["DEVICES", "MODES", "OBSTACLES", "TARGETS", "emit_json", "json_only_stdout"]

TARGETS = click.Choice(["close", "far"])
OBSTACLES = click.Choice(["none", "visual", "physical"])
MODES = click.Choice(["sup", "seg-s", "seg-a", "fc"])


#: The real standard output while :func:`json_only_stdout` holds it (only :func:`emit_json` writes there).
_JSON_OUT: TextIO | None = None


@contextmanager
def json_only_stdout() -> Iterator[None]:
    """Keep standard output for the one JSON object of a ``--json`` command.

    While the command runs, file descriptor 1 points at standard error, so whatever a library prints, from Python or
    from native code (Ray's raylet and worker logs among them, and the processes it starts, which inherit the
    descriptor), lands on stderr; :func:`emit_json` writes to the real stdout. Nothing changes when stdout is not
    file descriptor 1 (a test's captured stream).
    """
    global _JSON_OUT
    try:
        real = sys.stdout.fileno() == 1
    except (AttributeError, OSError, ValueError):
        real = False
    if not real or _JSON_OUT is not None:
        yield
        return
    sys.stdout.flush()
    saved = os.dup(1)
    os.dup2(2, 1)
    _JSON_OUT = os.fdopen(os.dup(saved), "w", encoding="utf-8")
    try:
        yield
    finally:
        sys.stdout.flush()
        out, _JSON_OUT = _JSON_OUT, None
        out.close()
        os.dup2(saved, 1)
        os.close(saved)


def emit_json(obj: dict[str, Any]) -> None:
    """Print one JSON object (indented at a terminal, one line into a pipe), to the real stdout under
    :func:`json_only_stdout`."""
    out = _JSON_OUT
    if out is None:
        click.echo(json.dumps(obj, indent=2 if sys.stdout.isatty() else None))
        return
    out.write(json.dumps(obj, indent=2 if out.isatty() else None) + "\n")
    out.flush()
