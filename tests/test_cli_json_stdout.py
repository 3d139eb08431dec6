"""``--json`` keeps stdout for the one JSON object: whatever else a command's libraries write to file descriptor 1,
from Python or from native code, lands on stderr."""

from __future__ import annotations

import json
import subprocess
import sys

SCRIPT = """
import os, sys
from cosurgeon.cli.common import emit_json, json_only_stdout
with json_only_stdout():
    os.write(1, b"native noise\\n")          # what a C library or a child process writes
    print("python noise")                    # what a Python library prints
    sys.stdout.flush()
    emit_json({"ok": True})
print("after")
"""


def test_json_only_stdout_sends_everything_but_the_object_to_stderr() -> None:
    proc = subprocess.run([sys.executable, "-c", SCRIPT], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0, proc.stderr
    lines = proc.stdout.splitlines()
    assert json.loads(lines[0]) == {"ok": True} and lines[1:] == ["after"]
    assert "native noise" in proc.stderr and "python noise" in proc.stderr


def test_a_json_command_prints_one_object() -> None:
    cmd = [sys.executable, "-m", "cosurgeon.cli.main", "expert", "evaluate", "--episodes", "1", "--json"]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    json.loads(proc.stdout)  # the whole of stdout is one JSON object
