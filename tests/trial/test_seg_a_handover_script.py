"""scripts/seg-a-handover.py (docs/study.md, "SEG-A's hand-over release, by experiment"): the jaw-held wrapper
changes only the jaw command and only while the block is held; bad input is one line; a one-person run runs
every arm, and the two that keep the jaws closed while the agent carries release nothing at the hand-over."""

from __future__ import annotations

import importlib.util
import json
import subprocess
import sys
from pathlib import Path
from types import ModuleType

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[2]
SCRIPT = ROOT / "scripts" / "seg-a-handover.py"


def _module() -> ModuleType:
    spec = importlib.util.spec_from_file_location("seg_a_handover", SCRIPT)
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


class _Opens:
    stateless = True

    def reset(self) -> None:
        pass

    def act(self, obs: np.ndarray) -> np.ndarray:
        return np.array([0.1, -0.2, 0.3, 0.4, 1.0], dtype=np.float32)  # jaw > 0: open


def test_the_jaw_is_held_closed_only_while_the_block_is_held() -> None:
    agent = _module().JawHeldWhileGrasped(_Opens())
    free, held = np.zeros(19, dtype=np.float32), np.zeros(19, dtype=np.float32)
    held[18] = 1.0
    assert agent.act(free).tolist() == pytest.approx([0.1, -0.2, 0.3, 0.4, 1.0])
    assert agent.act(held).tolist() == pytest.approx([0.1, -0.2, 0.3, 0.4, -1.0])


def test_bad_input_is_one_line() -> None:
    r = subprocess.run([sys.executable, str(SCRIPT), "--participants", "0"], capture_output=True, text=True,
                       timeout=120)  # fmt: skip
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1 and "--participants" in r.stderr


def test_one_person_runs_every_arm(tmp_path: Path) -> None:
    r = subprocess.run([sys.executable, str(SCRIPT), "--participants", "1", "--workers", "1", "--out", str(tmp_path)],
                       capture_output=True, text=True, timeout=600)  # fmt: skip
    assert r.returncode == 0, r.stderr[-2000:]
    res = json.loads((tmp_path / "seg-a-handover.json").read_text())
    for arm in ("agent", "jaw-held", "operator-jaw", "hold"):
        cells = res["arms"][arm]["seg_a"]
        assert sum(c["trials"] for c in cells.values()) == 4  # one SEG-A trial per condition
    for arm in ("jaw-held", "hold"):  # neither lets the jaws open while the agent carries
        assert sum(c["release_at_handover"] for c in res["arms"][arm]["seg_a"].values()) == 0
