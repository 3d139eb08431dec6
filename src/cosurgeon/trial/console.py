"""The experimenter's console: start each trial, mark failures as they happen, confirm the outcome, pause, abort.

A person at a dVRK drives the arm; the experimenter beside them watches the board, which the robot cannot see. The
console is a terminal interface (:mod:`rich`'s live display, and single keys read from the terminal in cbreak mode)
that joins the trial loop through its :data:`~cosurgeon.trial.loop.OnTick` hook:

===========  =====================================================================================================
key          what it does
===========  =====================================================================================================
``s``        start the trial announced (between trials); ``q`` there stops the study (resume it later)
``d``        the block was dropped (a ``drop`` failure; the inferred scene puts it on the board)
``c``        a collision with the board, a peg or the obstacle (a ``collision`` failure)
``o``        the block fell off the board (an ``off_board`` failure)
``y``        the block is on the goal peg (confirms a placement; ends the trial as placed)
``n``        the block is not on the goal peg (overrules a placement the scene reported)
``p``        pause (the arm holds; the trial's clock stops) and resume
``a``        abort the trial: it is not stored, and the same command runs it again
===========  =====================================================================================================

The marks reach the robot (:meth:`cosurgeon.robots.crtk.CRTKRobot.mark` and ``confirm_outcome``) and come back as
events of the next tick (``source: experimenter``), so the trial stores them with its other events and
:mod:`cosurgeon.study.metrics` counts them as failures.

For tests and rehearsals the keys come from a script (:class:`ScriptedKeys`, :func:`read_console_script`), as the
teleoperation's key scripts do (:func:`cosurgeon.trial.teleop.read_key_script`).
"""

from __future__ import annotations

import contextlib
import dataclasses
import os
import queue
import select
import sys
import threading
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, Protocol

from cosurgeon.errors import ConfigError, CosurgeonError
from cosurgeon.operators.base import HumanCommand, Operator, OperatorContext

if TYPE_CHECKING:
    from rich.console import Console
    from rich.live import Live

    from cosurgeon.control.controller import SharedControlConfig
    from cosurgeon.envs.policy import Policy
    from cosurgeon.robots.base import Robot
    from cosurgeon.trial.log import TrialResult

__all__ = [
    "KEYS",
    "ConsoleQuitError",
    "ExperimenterConsole",
    "KeySource",
    "ScriptedKeys",
    "TerminalKeys",
    "console_trial",
    "read_console_script",
]

#: The console's keys and what each does (the module docstring's table).
KEYS: dict[str, str] = {
    "s": "start the trial",
    "q": "stop the study (between trials)",
    "d": "mark a drop",
    "c": "mark a collision",
    "o": "mark the block off the board",
    "y": "placed on the goal peg",
    "n": "not placed",
    "p": "pause / resume",
    "a": "abort the trial",
}
_MARK_KEYS = {"d": "drop", "c": "collision", "o": "off_board"}


class ConsoleQuitError(CosurgeonError):
    """The experimenter stopped the study between two trials (``q``); the same command resumes it."""


class KeySource(Protocol):
    """Where the console's keys come from: a terminal, or a script."""

    def poll(self, state: ConsoleState) -> list[str]:
        """The keys pressed since the last call (never blocks)."""
        ...

    def wait(self, state: ConsoleState, valid: str) -> str:
        """Block until one of the keys in ``valid`` is pressed, and return it."""
        ...


@dataclass
class ConsoleState:
    """What the console shows and what the scripted keys may wait for."""

    trial: int = 0
    label: str = ""
    prompt: bool = False  # waiting for the start of a trial
    time: float = 0.0  # trial time [s]
    stage: str = ""
    block: str = ""
    grasped: bool = False
    pending: bool = False  # a placement waits for y / n
    paused: bool = False
    marks: list[str] = field(default_factory=list)
    last: str = ""  # the last thing the console did, for the display


# ----------------------------------------------------------------------------------------------------- key sources
#: A console script: ``(when, key)`` entries, ``when`` a trial time [s] or ``"start"`` or ``"pending"``.
ConsoleScript = list[tuple[float | str, str]]


def read_console_script(path: Path | str) -> ConsoleScript:
    """A console script: one ``WHEN KEY`` per line; ``WHEN`` is a trial time [s] (the key is pressed once the trial
    reaches it), ``start`` (at the prompt before a trial) or ``pending`` (when a placement waits for ``y``/``n``).
    The entries fire in order; ``#`` starts a comment.

    Raises:
        CosurgeonError: an unreadable file or a malformed line.
    """
    try:
        lines = Path(path).read_text().splitlines()
    except OSError as exc:
        raise CosurgeonError(f"cannot read console script {path}: {exc.strerror}") from None
    out: ConsoleScript = []
    for i, raw in enumerate(lines, 1):
        line = raw.split("#", 1)[0].strip()
        if not line:
            continue
        parts = line.split()
        if len(parts) != 2 or parts[1] not in KEYS:
            raise CosurgeonError(f"{path}:{i}: expected 'WHEN KEY' with a key of {''.join(KEYS)}, got {raw!r}")
        when: float | str = parts[0]
        if when not in ("start", "pending"):
            try:
                when = float(parts[0])
            except ValueError:
                raise CosurgeonError(
                    f"{path}:{i}: WHEN is a time [s], 'start' or 'pending', got {parts[0]!r}"
                ) from None
        out.append((when, parts[1]))
    return out


class ScriptedKeys:
    """Keys from a :data:`ConsoleScript`, for headless runs: each entry fires, in order, once its condition holds.

    At a start prompt, timed entries left from a trial that ended before them are skipped; a script that has run out
    answers the prompt with ``q`` (the study stops, to be resumed).
    """

    def __init__(self, script: Sequence[tuple[float | str, str]]) -> None:
        self.script = list(script)
        self.pressed: list[str] = []

    def _due(self, state: ConsoleState) -> bool:
        when = self.script[0][0]
        if when == "start":
            return state.prompt
        if when == "pending":
            return state.pending and not state.prompt
        return not state.prompt and isinstance(when, float) and state.time >= when

    def poll(self, state: ConsoleState) -> list[str]:
        out: list[str] = []
        while self.script and self._due(state):
            out.append(self.script.pop(0)[1])
            if out[-1] == "p":
                break  # what follows a pause is for the paused console (resume or abort)
        self.pressed += out
        return out

    def wait(self, state: ConsoleState, valid: str) -> str:
        while self.script and self.script[0][0] not in ("start", "pending") and state.prompt:
            self.script.pop(0)  # a timed key of a trial that ended before it
        while self.script:
            key = self.script.pop(0)[1]
            if key in valid:
                self.pressed.append(key)
                return key
        return "q" if "q" in valid else valid[0]


class TerminalKeys:
    """Single keys from the terminal: stdin in cbreak mode (no Enter, no echo; output unchanged), read by a
    background thread. Use as a context manager; the terminal's settings come back on exit.

    Raises:
        CosurgeonError: stdin is not a terminal (use a console script, ``--console-keys``).
    """

    def __init__(self) -> None:
        if not sys.stdin.isatty():
            raise CosurgeonError(
                "the experimenter's console reads keys from a terminal, and stdin is not one: run it in a terminal, "
                "or give a console script (--console-keys FILE)"
            )
        self._q: queue.Queue[str] = queue.Queue()
        self._stop = threading.Event()
        self._paused = threading.Event()
        self._saved: Any = None
        self._thread: threading.Thread | None = None

    def __enter__(self) -> TerminalKeys:
        import termios
        import tty

        fd = sys.stdin.fileno()
        self._saved = termios.tcgetattr(fd)
        tty.setcbreak(fd)
        self._thread = threading.Thread(target=self._read, name="console-keys", daemon=True)
        self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        import termios

        self._stop.set()
        if self._thread is not None:
            self._thread.join(0.5)
        if self._saved is not None:
            termios.tcsetattr(sys.stdin.fileno(), termios.TCSADRAIN, self._saved)

    @contextlib.contextmanager
    def suspended(self) -> Iterator[None]:
        """The terminal in its normal mode (lines, echo) meanwhile, for a form; the key reader waits."""
        import termios
        import tty

        fd = sys.stdin.fileno()
        self._paused.set()
        time.sleep(0.15)  # the reader's select times out
        termios.tcsetattr(fd, termios.TCSADRAIN, self._saved)
        try:
            yield
        finally:
            tty.setcbreak(fd)
            self._paused.clear()

    def _read(self) -> None:
        fd = sys.stdin.fileno()
        while not self._stop.is_set():
            if self._paused.is_set():
                time.sleep(0.05)
                continue
            ready, _, _ = select.select([fd], [], [], 0.1)
            if ready:
                ch = os.read(fd, 1).decode(errors="ignore").lower()
                if ch:
                    self._q.put(ch)

    def poll(self, state: ConsoleState) -> list[str]:
        out: list[str] = []
        with contextlib.suppress(queue.Empty):
            while True:
                out.append(self._q.get_nowait())
        return out

    def wait(self, state: ConsoleState, valid: str) -> str:
        while True:
            key = self._q.get()
            if key in valid:
                return key


# --------------------------------------------------------------------------------------------------- the console
class _PausableOperator:
    """An operator whose first reading after a pause moves nothing (its hand moved while the arm held)."""

    def __init__(self, inner: Operator, console: ExperimenterConsole) -> None:
        self.inner, self.console = inner, console
        self._seen_pauses = 0

    def connect(self) -> None:
        self.inner.connect()

    def disconnect(self) -> None:
        self.inner.disconnect()

    def reset(self, seed: int | None = None) -> None:
        self._seen_pauses = self.console.pauses
        self.inner.reset(seed)

    def read(self, context: OperatorContext) -> HumanCommand:
        cmd = self.inner.read(context)
        if self.console.pauses != self._seen_pauses:
            self._seen_pauses = self.console.pauses
            return dataclasses.replace(cmd, dpos=cmd.dpos * 0.0, dyaw=0.0)
        return cmd


class ExperimenterConsole:
    """The experimenter's console (see the module docstring): a :class:`KeySource` and, at a terminal, a live display.

    Args:
        keys: where the keys come from (:class:`TerminalKeys`, :class:`ScriptedKeys`).
        out: the rich console to draw on; None: no display (headless).
        refresh: display updates per second.
    """

    def __init__(self, keys: KeySource, out: Console | None = None, refresh: float = 4.0) -> None:
        self.keys, self.out, self.refresh = keys, out, refresh
        self.state = ConsoleState()
        self.pauses = 0
        self.history: list[tuple[int, float, str]] = []  # (trial, time, what) of every key acted on
        self._live: Live | None = None
        self._drawn = -1.0

    # ------------------------------------------------------------------------------------------ between trials
    def before_trial(self, index: int, spec: Any) -> None:
        """Announce trial ``index`` (0-based) of ``spec`` (a :class:`~cosurgeon.study.protocol.TrialSpec`, or
        anything with ``mode``, ``target``, ``obstacle``) and wait for ``s``; ``q`` raises :class:`ConsoleQuitError`."""
        st = self.state
        st.trial, st.prompt, st.pending, st.paused, st.marks, st.time = index, True, False, False, [], 0.0
        phase = getattr(spec, "phase", "")
        st.label = f"{str(spec.mode).upper()} {spec.target}/{spec.obstacle}" + (f" ({phase})" if phase else "")
        self._say(f"trial {index + 1}: {st.label}: put the block on the start peg, then press s to start (q stops)")
        key = self.keys.wait(st, "sq")
        st.prompt = False
        self.history.append((index, 0.0, key))
        if key == "q":
            raise ConsoleQuitError(f"the experimenter stopped before trial {index + 1}")

    def wrap(self, operator: Operator) -> Operator:
        """``operator``, with its first reading after each pause zeroed (the hand moved while the arm held)."""
        return _PausableOperator(operator, self)

    # ----------------------------------------------------------------------------------------------- in a trial
    def on_tick(self, robot: Robot, info: dict[str, Any]) -> str | None:
        """The trial loop's hook: act on the keys pressed since the last tick; ``"stop"`` aborts the trial."""
        st = self.state
        st.time = float(info.get("time", st.time))
        st.stage = str(info.get("stage", ""))
        scene = getattr(robot, "scene", None)
        sc = scene() if callable(scene) else {}
        st.block, st.grasped = str(sc.get("block_location", "")), bool(sc.get("grasped", False))
        st.pending = bool(sc.get("pending", False))
        for key in self.keys.poll(st):
            if self._act(robot, key) == "stop":
                return "stop"
            if key == "p" and self._pause(robot) == "stop":
                return "stop"
        self._draw()
        return None

    def _act(self, robot: Robot, key: str) -> str | None:
        st = self.state
        self.history.append((st.trial, st.time, key))
        if key in _MARK_KEYS:
            _experimenter(robot).mark(_MARK_KEYS[key], st.time)
            st.marks.append(_MARK_KEYS[key])
            st.last = f"{_MARK_KEYS[key]} marked at {st.time:.1f} s"
        elif key in "yn":
            _experimenter(robot).confirm_outcome(key == "y", st.time)
            st.last = f"{'placed' if key == 'y' else 'not placed'} at {st.time:.1f} s"
            st.pending = False
        elif key == "a":
            st.last = f"aborted at {st.time:.1f} s"
            self._say(f"trial {st.trial + 1} aborted by the experimenter at {st.time:.1f} s")
            return "stop"
        return None

    def _pause(self, robot: Robot) -> str | None:
        """Hold the loop (the arm keeps its last setpoint) until ``p`` again, or ``a``."""
        st = self.state
        st.paused, st.last = True, f"paused at {st.time:.1f} s"
        self._draw(force=True)
        self._say("paused: p resumes, a aborts the trial")
        robot.hold()
        key = self.keys.wait(st, "pa")
        st.paused = False
        self.pauses += 1
        if key == "a":
            return self._act(robot, "a")
        self.history.append((st.trial, st.time, "p"))
        st.last = f"resumed at {st.time:.1f} s"
        return None

    @contextlib.contextmanager
    def live(self) -> Iterator[None]:
        """Show the live display while a trial runs (nothing when headless)."""
        if self.out is None:
            yield
            return
        from rich.live import Live

        with Live(self._render(), console=self.out, refresh_per_second=self.refresh, transient=False) as live:
            self._live = live
            try:
                yield
            finally:
                live.update(self._render())
                self._live = None

    def after_trial(self, result: TrialResult) -> None:
        """Say how the trial ended."""
        outcome = "placed" if result.placed else result.status
        fails = sorted(set(result.failures))
        self._say(f"trial {self.state.trial + 1}: {outcome} in {result.completion_time:.1f} s, failures {fails or '-'}")

    # ------------------------------------------------------------------------------------------------- display
    def _say(self, text: str) -> None:
        if self.out is not None:
            self.out.print(text)

    def _draw(self, force: bool = False) -> None:
        if self._live is None:
            return
        now = time.monotonic()
        if force or now - self._drawn >= 1.0 / self.refresh:
            self._drawn = now
            self._live.update(self._render())

    def _render(self) -> Any:
        from rich.panel import Panel
        from rich.table import Table

        st = self.state
        t = Table.grid(padding=(0, 2))
        t.add_column(justify="right", style="bold")
        t.add_column()
        t.add_row("trial", f"{st.trial + 1}  {st.label}")
        t.add_row("time", f"{st.time:6.1f} s" + ("  PAUSED" if st.paused else ""))
        t.add_row("stage", st.stage or "-")
        t.add_row("block", (st.block or "-") + ("  (held)" if st.grasped else ""))
        if st.pending:
            t.add_row("placed?", "[bold yellow]on the goal peg? y yes / n no[/]")
        t.add_row("marks", ", ".join(st.marks) or "-")
        t.add_row("last", st.last or "-")
        legend = "  ".join(f"{k} {v}" for k, v in KEYS.items() if k not in "sq")
        return Panel(t, title="experimenter", subtitle=legend)


def _experimenter(robot: Robot) -> Any:
    """The robot's experimenter inputs (``mark``, ``confirm_outcome``: :class:`~cosurgeon.robots.crtk.CRTKRobot`).

    Raises:
        ConfigError: the robot takes no marks.
    """
    if not (callable(getattr(robot, "mark", None)) and callable(getattr(robot, "confirm_outcome", None))):
        raise ConfigError(f"{type(robot).__name__} takes no experimenter marks: use a crtk:<ARM> robot")
    return robot


def console_trial(
    operator: Operator,
    agent: Policy | None,
    mode: str,
    target: str,
    obstacle: str,
    seed: int | None = None,
    config: SharedControlConfig | None = None,
    *,
    console: ExperimenterConsole,
    make_robot: Callable[[str, str, SharedControlConfig], Robot],
) -> TrialResult:
    """One trial on a robot with a person and the experimenter's console: a run-one function for
    :func:`cosurgeon.study.runner.run_person` (bind ``console`` and ``make_robot`` with :func:`functools.partial`).

    The robot is built for the trial (``make_robot(target, obstacle, config)``) and closed after it; the operator is
    connected for it; the console's hook runs every tick, and its live display is up while the trial runs.
    """
    from cosurgeon.control.controller import SharedControlConfig
    from cosurgeon.trial.loop import run_trial

    cfg = config or SharedControlConfig()
    robot = make_robot(target, obstacle, cfg)
    op = console.wrap(operator)
    try:
        op.connect()
        with console.live():
            result = run_trial(op, agent, mode, target, obstacle, seed=seed, config=cfg, robot=robot,
                               on_tick=console.on_tick)  # fmt: skip
    finally:
        op.disconnect()
        robot.close()
    console.after_trial(result)
    return result
