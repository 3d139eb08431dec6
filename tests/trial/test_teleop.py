"""Keyboard teleoperation in the MuJoCo viewer under a virtual display (Xvfb), driven by a scripted key sequence."""

from __future__ import annotations

import os
import random
import re
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from cosurgeon.errors import CosurgeonError
from cosurgeon.trial.teleop import read_key_script

needs_display = pytest.mark.skipif(
    shutil.which("Xvfb") is None or shutil.which("import") is None,
    reason="needs Xvfb and ImageMagick (apt-get install xvfb imagemagick; .ci/run installs them)",
)


@pytest.fixture
def xvfb() -> str:
    display = f":{random.randint(200, 400)}"
    proc = subprocess.Popen(
        ["Xvfb", display, "-screen", "0", "1024x768x24"], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL
    )
    time.sleep(1.0)
    yield display
    proc.terminate()
    proc.wait(timeout=10)


@needs_display
@pytest.mark.render
def test_keyboard_teleop_under_xvfb(tmp_path: Path, xvfb: str) -> None:
    keys = tmp_path / "keys.txt"
    keys.write_text("# move right, then forward, close the jaws\n0.2 D\n0.5 D\n0.8 D\n1.1 W\n1.4 space\n")
    shot = tmp_path / "shot.png"
    env = dict(os.environ, DISPLAY=xvfb)
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "cosurgeon.cli.main",
            "teleop",
            "--mode",
            "fc",
            "--device",
            "keyboard",
            "--target",
            "far",
            "--obstacle",
            "physical",
            "--time-limit",
            "2.5",
            "--keys",
            str(keys),
            "--screenshot",
            str(shot),
            "--record-input",
            str(tmp_path / "input.jsonl"),
            "--record-demos",
            str(tmp_path / "demos"),
        ],
        capture_output=True,
        text=True,
        timeout=120,
        env=env,
    )
    assert proc.returncode == 0, proc.stderr
    m = re.search(r"human input ([0-9.]+) m", proc.stdout)
    assert m and float(m.group(1)) > 0.005  # the scripted key presses moved the tool
    from cosurgeon.data.demos import load_demos
    from cosurgeon.operators.replay import read_input_log

    (traj,) = load_demos(tmp_path / "demos")  # the person's trial, through the demonstration writer
    assert len(traj) == round(2.5 / 0.02) and np.abs(traj.actions[:, 0]).max() > 0
    read_input_log(tmp_path / "input.jsonl")  # and their raw input, replayable (raises if malformed)
    import imageio.v2 as iio

    img = iio.imread(shot)
    assert img.ndim == 3 and img.shape[0] >= 480
    region = img[:480, :640, :3].astype(float)
    assert region.std() > 20  # the scene is drawn, not a blank window
    hud = img[0:60, 0:200, :3].astype(float)
    assert np.abs(hud - region.mean(axis=(0, 1))).mean() > 5  # the heads-up text box is there


def test_teleop_without_display_is_a_clear_error() -> None:
    env = {k: v for k, v in os.environ.items() if k != "DISPLAY"}
    proc = subprocess.run(
        [sys.executable, "-m", "cosurgeon.cli.main", "teleop", "--time-limit", "1"],
        capture_output=True,
        text=True,
        timeout=60,
        env=env,
    )
    assert proc.returncode == 2 and "needs a display" in proc.stderr and "Traceback" not in proc.stderr


def test_key_script_parsing(tmp_path: Path) -> None:
    f = tmp_path / "k.txt"
    f.write_text("1.0 W\n# comment\n\n0.5 space\n")
    assert read_key_script(f) == [(0.5, "space"), (1.0, "W")]
    f.write_text("soon W\n")
    with pytest.raises(CosurgeonError, match="expected 'TIME KEY'"):
        read_key_script(f)
    with pytest.raises(CosurgeonError, match="cannot read"):
        read_key_script(tmp_path / "missing.txt")
