"""Live teleoperation in the MuJoCo viewer: a person (or a scripted key sequence) at an input device.

The viewer shows the endoscope camera with a heads-up text: mode, k_alpha, authority, clutch, pedal and time. The
trial runs in real time through :func:`cosurgeon.trial.loop.run_trial`. Closing the window ends the trial, which
is then marked ``aborted``. Needs a display: a desktop, or Xvfb for headless smoke tests.
"""

from __future__ import annotations

import os
import subprocess
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from cosurgeon.control.controller import SharedControlConfig
from cosurgeon.control.modes import Mode
from cosurgeon.envs.policy import Policy
from cosurgeon.errors import CosurgeonError
from cosurgeon.operators.base import Operator
from cosurgeon.trial.log import TrialResult
from cosurgeon.trial.loop import run_trial

__all__ = ["KeyScript", "read_key_script", "teleop"]

KeyScript = list[tuple[float, str]]


def read_key_script(path: Path) -> KeyScript:
    """A timed key sequence: one ``TIME KEY`` per line (seconds, and a key of the keyboard map; ``space`` for the
    jaw). Blank lines and lines starting with ``#`` are skipped."""
    try:
        lines = Path(path).read_text().splitlines()
    except OSError as exc:
        raise CosurgeonError(f"cannot read key script {path}: {exc.strerror}") from None
    out: KeyScript = []
    for i, line in enumerate(lines, 1):
        line = line.strip()
        if not line or line.startswith("#"):
            continue
        parts = line.split()
        try:
            t = float(parts[0])
            key = parts[1]
        except (IndexError, ValueError):
            raise CosurgeonError(f"{path}:{i}: expected 'TIME KEY', got {line!r}") from None
        out.append((t, key))
    return sorted(out)


def teleop(
    operator: Operator,
    agent: Policy | None,
    mode: Mode | str,
    target: str,
    obstacle: str,
    seed: int | None = None,
    config: SharedControlConfig | None = None,
    key_script: Sequence[tuple[float, str]] = (),
    screenshot: Path | None = None,
) -> TrialResult:
    """Run one trial with the MuJoCo viewer open.

    Args:
        operator: the device operator; a :class:`~cosurgeon.operators.keyboard.KeyboardOperator` gets the viewer's
            key presses.
        agent: the agent (None in ``fc``).
        mode, target, obstacle, seed, config: as for :func:`~cosurgeon.trial.loop.run_trial`.
        key_script: timed key presses fed to a keyboard operator, for scripted runs and tests.
        screenshot: save a screenshot of the viewer window here at the end (needs ImageMagick's ``import``).
    """
    if not os.environ.get("DISPLAY"):
        raise CosurgeonError("teleop needs a display: run it on a desktop, or under Xvfb (xvfb-run cosurgeon ...)")
    os.environ["MUJOCO_GL"] = "glfw"
    import mujoco
    import mujoco.viewer

    state: dict[str, Any] = {"viewer": None, "script": list(key_script)}
    # The keyboard may be wrapped (e.g. by a RecordingOperator): find its key callback underneath.
    key_cb = getattr(operator, "key_callback", None) or getattr(getattr(operator, "inner", None), "key_callback", None)

    def on_tick(robot: Any, info: dict[str, Any]) -> str | None:
        env = robot.env  # the viewer shows the in-process simulation (cosurgeon.robots.sim.SimRobot)
        v = state["viewer"]
        if v is None:
            v = mujoco.viewer.launch_passive(
                env.sim.model, env.sim.data, key_callback=key_cb, show_left_ui=False, show_right_ui=False
            )
            v.cam.type = mujoco.mjtCamera.mjCAMERA_FIXED
            v.cam.fixedcamid = env.sim.model.camera("endoscope").id
            state["viewer"] = v
        if not v.is_running():
            return "stop"
        while state["script"] and state["script"][0][0] <= info["time"] and key_cb is not None:
            _, key = state["script"].pop(0)
            key_cb(ord(" ") if key.lower() == "space" else ord(key.upper()))
        left = f"mode {info['mode'].upper()}\nk_alpha {info['k_alpha']:.2f}\nauthority {info['authority']}"
        right = (
            f"clutch {'ON' if info['clutch'] else 'off'}\npedal {'ON' if info['pedal'] else 'off'}\n"
            f"t {info['time']:.1f} s  {info['stage']}"
        )
        v.set_texts((None, mujoco.mjtGridPos.mjGRID_TOPLEFT, left, right))
        v.sync()
        return None

    try:
        operator.connect()
        result = run_trial(
            operator, agent, mode, target, obstacle, seed=seed, config=config, realtime=True, on_tick=on_tick
        )
    finally:
        operator.disconnect()
        v = state["viewer"]
        if v is not None:
            if screenshot is not None and v.is_running():
                v.sync()
                subprocess.run(["import", "-window", "root", str(screenshot)], check=False, capture_output=True)
            v.close()
            # Let the viewer's render thread tear its GL context down before the interpreter exits; exiting while it
            # is still running crashes GLFW.
            deadline = time.monotonic() + 2.0
            while v.is_running() and time.monotonic() < deadline:
                time.sleep(0.01)
            time.sleep(0.2)
    return result
