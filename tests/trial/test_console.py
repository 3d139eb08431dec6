"""The experimenter's console, headless: a scripted key source against a stand-in robot."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest

from cosurgeon.errors import ConfigError, CosurgeonError
from cosurgeon.operators.base import HumanCommand, OperatorContext
from cosurgeon.study.protocol import TrialSpec
from cosurgeon.trial.console import ConsoleQuitError, ExperimenterConsole, ScriptedKeys, read_console_script

SPEC = TrialSpec(block=1, phase="test", mode="sup", target="far", obstacle="physical")


class _Robot:
    """What the console needs of a robot: its scene, the experimenter's inputs, hold."""

    def __init__(self) -> None:
        self.marks: list[tuple[str, float]] = []
        self.outcomes: list[tuple[bool, float]] = []
        self.held = 0
        self.pending = False

    def scene(self) -> dict[str, Any]:
        return {"block_location": "peg9", "grasped": False, "pending": self.pending}

    def mark(self, kind: str, t: float | None = None) -> None:
        self.marks.append((kind, float(t or 0.0)))

    def confirm_outcome(self, placed: bool, t: float | None = None) -> None:
        self.outcomes.append((placed, float(t or 0.0)))

    def hold(self) -> None:
        self.held += 1


def _run(console: ExperimenterConsole, robot: _Robot, ticks: int, dt: float = 0.1) -> str | None:
    for k in range(ticks):
        if console.on_tick(robot, {"time": (k + 1) * dt, "stage": "transfer"}) == "stop":  # type: ignore[arg-type]
            return "stop"
    return None


def test_a_script_starts_the_trial_marks_failures_and_confirms_the_placement() -> None:
    keys = ScriptedKeys([("start", "s"), (0.3, "c"), (0.5, "d"), ("pending", "y")])
    console = ExperimenterConsole(keys)
    robot = _Robot()
    console.before_trial(2, SPEC)
    assert console.state.label == "SUP far/physical (test)"
    assert _run(console, robot, 8) is None
    assert robot.marks == [("collision", pytest.approx(0.3)), ("drop", pytest.approx(0.5))]
    assert robot.outcomes == []  # nothing pending yet
    robot.pending = True
    console.on_tick(robot, {"time": 0.9})  # type: ignore[arg-type]
    assert robot.outcomes == [(True, pytest.approx(0.9))]
    assert keys.pressed == ["s", "c", "d", "y"]


def test_abort_stops_the_trial_and_q_stops_the_study() -> None:
    console = ExperimenterConsole(ScriptedKeys([("start", "s"), (0.2, "a"), ("start", "q")]))
    robot = _Robot()
    console.before_trial(0, SPEC)
    assert _run(console, robot, 5) == "stop"
    with pytest.raises(ConsoleQuitError, match="before trial 2"):
        console.before_trial(1, SPEC)


def test_a_script_that_runs_out_stops_at_the_next_prompt_and_skips_leftover_keys() -> None:
    console = ExperimenterConsole(ScriptedKeys([("start", "s"), (50.0, "c"), ("pending", "y"), ("start", "s")]))
    console.before_trial(0, SPEC)
    assert _run(console, _Robot(), 3) is None
    console.before_trial(1, SPEC)  # the timed and pending keys of trial 1 never fired: skipped
    with pytest.raises(ConsoleQuitError):
        console.before_trial(2, SPEC)


def test_pause_holds_and_the_first_reading_after_it_moves_nothing() -> None:
    console = ExperimenterConsole(ScriptedKeys([("start", "s"), (0.2, "p"), (0.2, "p")]))
    robot = _Robot()

    class Hand:
        def connect(self) -> None: ...
        def disconnect(self) -> None: ...
        def reset(self, seed: int | None = None) -> None: ...
        def read(self, context: OperatorContext) -> HumanCommand:
            return HumanCommand(dpos=np.array([0.001, 0.0, 0.0]), dyaw=0.01, jaw_closed=True)

    op = console.wrap(Hand())
    op.reset(0)
    ctx = OperatorContext(time=0.0, dt=0.02, obs=np.zeros(19, dtype=np.float32))
    assert op.read(ctx).dpos[0] == 0.001
    console.before_trial(0, SPEC)
    assert _run(console, robot, 3) is None
    assert robot.held == 1 and console.pauses == 1
    first = op.read(ctx)
    assert np.all(first.dpos == 0.0) and first.dyaw == 0.0 and first.jaw_closed
    assert op.read(ctx).dpos[0] == 0.001


def test_a_robot_without_marks_is_one_line() -> None:
    console = ExperimenterConsole(ScriptedKeys([("start", "s"), (0.1, "d")]))
    console.before_trial(0, SPEC)

    class Bare:
        def scene(self) -> dict[str, Any]:
            return {}

    with pytest.raises(ConfigError, match="takes no experimenter marks"):
        console.on_tick(Bare(), {"time": 0.2})  # type: ignore[arg-type]


def test_console_scripts_are_read_and_checked(tmp_path: Path) -> None:
    p = tmp_path / "keys.txt"
    p.write_text("# a rehearsal\nstart s\n12.5 c  # the obstacle\npending y\n")
    assert read_console_script(p) == [("start", "s"), (12.5, "c"), ("pending", "y")]
    p.write_text("start x\n")
    with pytest.raises(CosurgeonError, match=r"keys\.txt:1"):
        read_console_script(p)
    p.write_text("soon s\n")
    with pytest.raises(CosurgeonError, match="WHEN is a time"):
        read_console_script(p)


def test_the_live_display_renders(tmp_path: Path) -> None:
    import io

    from rich.console import Console

    buf = io.StringIO()
    console = ExperimenterConsole(ScriptedKeys([("start", "s")]), out=Console(file=buf, width=120))
    console.before_trial(0, SPEC)
    robot = _Robot()
    robot.pending = True
    with console.live():
        console.on_tick(robot, {"time": 1.0, "stage": "place"})  # type: ignore[arg-type]
    text = buf.getvalue()
    assert "press s to start" in text and "on the goal peg?" in text and "experimenter" in text
