"""The shipped agents are what training gives: ``cosurgeon train`` with the shipped command and seed reproduces the
shipped weights bit for bit (slow: one full training run, about 5 minutes on 2 cores). The fast check of the same
property, on a small budget, is ``tests/agents/test_goal_conditioned.py``."""

from __future__ import annotations

import hashlib
import json
import re
import subprocess
import sys
from pathlib import Path

import pytest

from cosurgeon.agents.registry import PRETRAINED_DIR

pytestmark = pytest.mark.slow


def _commands(name: str) -> tuple[list[str], list[str]]:
    """The shipped README's two commands (demos record, train) as argument lists, DEMOS and OUT left in."""
    text = (PRETRAINED_DIR / name / "README.md").read_text()
    block = re.search(r"```bash\n(.*?)```", text, re.S)
    assert block is not None, text
    demos, train = (line.split()[1:] for line in block.group(1).strip().splitlines())
    return demos, train


@pytest.mark.parametrize("name", ["tgail"])
def test_training_with_the_shipped_command_reproduces_the_shipped_weights(name: str, tmp_path: Path) -> None:
    demos, train = _commands(name)
    sub = {"DEMOS": str(tmp_path / "demos"), "OUT": str(tmp_path / "run")}
    for args in (demos, train):
        cmd = [sys.executable, "-m", "cosurgeon.cli.main", *(sub.get(a, a) for a in args)]
        proc = subprocess.run(cmd, capture_output=True, text=True, timeout=1800)
        assert proc.returncode == 0, proc.stderr[-2000:]
    shipped = json.loads((PRETRAINED_DIR / name / "checkpoint.json").read_text())
    got = json.loads((tmp_path / "run" / "checkpoint.json").read_text())
    assert got["config"] == shipped["config"] and got["env"] == shipped["env"]

    def sha(p: Path) -> str:
        return hashlib.sha256(p.read_bytes()).hexdigest()

    assert sha(tmp_path / "run" / "actor.npz") == sha(PRETRAINED_DIR / name / "actor.npz")
