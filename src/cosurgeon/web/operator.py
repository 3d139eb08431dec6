"""A participant in a browser as an :class:`~cosurgeon.operators.base.Operator`: the latest input message is the hand.

The page sends its input state about every 20 ms, and at once when a frame carries a ping (:mod:`cosurgeon.web.app`).
Each message is the *whole* state, not an event, so a lost message loses nothing but time:

- ``keys``: the keys held now, of the keyboard map :data:`cosurgeon.operators.keyboard.KEY_MAP` (W/S, A/D, E/Q move
  the hand, J/L yaw, C the clutch, P the take-over pedal);
- ``jaw``: how many times the space bar has been pressed since the page opened (each press toggles the jaws, as at a
  local keyboard; a count survives lost messages where a toggle event would not);
- ``pad``: a gamepad through the browser's Gamepad API, in its standard mapping (sticks ``axes[0..3]``, right trigger,
  left bumper = clutch, A = pedal), read by :func:`cosurgeon.operators.gamepad.gamepad_command` with its default
  :class:`~cosurgeon.operators.gamepad.GamepadMap` (the standard mapping has SDL2's stick order);
- ``seq``: a counter, +1 per message (the gaps are the dropped input frames);
- ``echo``: the last ping the page received, sent back (the round-trip latency).

The keys drive a :class:`~cosurgeon.operators.keyboard.KeyboardOperator` through its press/release model, so a held
key moves the hand exactly as at a local keyboard; the pad's command is added to it. So the browser's input becomes the
same :class:`HumanCommand` as a local device's.

**The late-input rule.** At each tick the operator uses the latest message received. When it is older than
``stale_after`` [s] (default 0.1 s, five ticks), or no message has arrived yet, the tick's command is *invalid*
(``valid=False``): the controller holds the tool, keeps the jaws as they were, releases nothing else and records a
``device_dropout`` event, as for a local device that drops out; input that is late for longer than the controller's
``dropout_abort_s`` (1 s) aborts the trial, which is then not stored and runs again when the participant is back
(:mod:`cosurgeon.study.execution`). Messages that arrive out of order (a lower ``seq``) are ignored.
"""

from __future__ import annotations

import math
import threading
import time
from collections import OrderedDict
from collections.abc import Callable
from typing import Annotated, Any, Literal

import numpy as np

from cosurgeon.errors import ConfigError, optional_imports

with optional_imports("web", what="the study server"):
    from pydantic import BaseModel, ConfigDict, Field

from cosurgeon.operators.base import Connectable, HumanCommand, OperatorContext
from cosurgeon.operators.gamepad import GamepadMap, gamepad_command
from cosurgeon.operators.keyboard import KeyboardOperator

__all__ = ["InputMessage", "PadState", "ReadyMessage", "RemoteOperator", "percentile_ms"]

#: Keys a page may report held (the keyboard map without the space bar, which is the ``jaw`` count).
HELD_KEYS = "WASDQEJLCP"

_Axis = Annotated[float, Field(ge=-1.0, le=1.0)]


class PadState(BaseModel):
    """A gamepad's state in the Gamepad API's standard mapping."""

    model_config = ConfigDict(extra="forbid", strict=True)

    axes: list[_Axis] = Field(min_length=4, max_length=4)
    """Left stick x, y; right stick x, y; each in [-1, 1] (up reads negative)."""
    trigger: float = Field(ge=0.0, le=1.0)
    """Right trigger, 0 released .. 1 pressed: closes the jaws beyond half-way."""
    clutch: bool
    """Left bumper."""
    pedal: bool
    """Button A."""


class InputMessage(BaseModel):
    """One input message from the page (see the module docstring)."""

    model_config = ConfigDict(extra="forbid", strict=True)

    type: Literal["input"]
    seq: int = Field(ge=0, le=2**53)
    keys: str = Field(max_length=len(HELD_KEYS), pattern=f"^[{HELD_KEYS}]*$")
    jaw: int = Field(ge=0, le=2**31)
    pad: PadState | None = None
    echo: float | None = Field(default=None, ge=0.0, le=1e12)


class ReadyMessage(BaseModel):
    """The participant is ready: start the trial."""

    model_config = ConfigDict(extra="forbid", strict=True)

    type: Literal["ready"]


def percentile_ms(values: list[float], q: float) -> float | None:
    """The ``q``-th percentile of ``values`` [ms], or None without any."""
    return float(np.percentile(np.asarray(values, dtype=np.float64), q)) if values else None


class RemoteOperator(Connectable):
    """The latest browser input as the hand of a trial; thread-safe (the server's event loop writes, the trial reads).

    Args:
        stale_after: input older than this is late (the late-input rule of the module docstring) [s].
        clock: monotonic clock [s] (the server's; tests may inject one).
    """

    def __init__(self, stale_after: float = 0.1, clock: Callable[[], float] = time.perf_counter) -> None:
        if not (math.isfinite(stale_after) and stale_after > 0):
            raise ConfigError(f"stale_after must be a positive time [s], got {stale_after!r}")
        self.stale_after = float(stale_after)
        self._clock = clock
        self._lock = threading.Lock()
        self._keyboard = KeyboardOperator()
        self._pad_map = GamepadMap()
        self._new_trial()

    def _new_trial(self) -> None:
        self._keyboard.reset()
        self._held: set[str] = set()
        self._jaw_count: int | None = None
        self._pad: PadState | None = None
        self._last_seq: int | None = None
        self._last_at: float | None = None
        self._pings: OrderedDict[float, float] = OrderedDict()
        self.rtt_ms: list[float] = []
        self.input_frames = 0
        self.dropped_frames = 0
        self.late_ticks = 0

    # ------------------------------------------------------------------ the page's side (event loop)
    def receive(self, msg: InputMessage) -> None:
        """Take one validated input message."""
        now = self._clock()
        with self._lock:
            if self._last_seq is not None and msg.seq <= self._last_seq:
                return  # out of order or repeated: the newer state is already in
            if self._last_seq is not None:
                self.dropped_frames += msg.seq - self._last_seq - 1
            self._last_seq = msg.seq
            self._last_at = now
            self.input_frames += 1
            keys = set(msg.keys)
            for k in self._held - keys:
                self._keyboard.release(k)
            for k in keys - self._held:
                self._keyboard.press(k)
            self._held = keys
            if self._jaw_count is None:
                self._jaw_count = msg.jaw  # the page's count so far; toggles from here on
            for _ in range((msg.jaw - self._jaw_count) % 2 if msg.jaw > self._jaw_count else 0):
                self._keyboard.press(" ")
            self._jaw_count = max(self._jaw_count, msg.jaw)
            self._pad = msg.pad
            if msg.echo is not None:
                sent = self._pings.pop(msg.echo, None)
                if sent is not None:
                    self.rtt_ms.append((now - sent) * 1e3)

    def ping(self) -> float:
        """A ping value to put in the next frame [ms, server clock]; its echo gives one round-trip sample."""
        now = self._clock()
        value = round(now * 1e3, 3)
        with self._lock:
            self._pings[value] = now
            while len(self._pings) > 64:
                self._pings.popitem(last=False)
        return value

    # ------------------------------------------------------------------ the trial's side
    def reset(self, seed: int | None = None) -> None:
        """Start a new trial: release everything, clear the measurements (the last input stays, so a page that is
        already sending is not late at the first tick)."""
        with self._lock:
            last_at, last_seq = self._last_at, self._last_seq
            self._new_trial()
            self._last_at, self._last_seq = last_at, last_seq

    def read(self, context: OperatorContext) -> HumanCommand:
        """The command of the latest input, or ``valid=False`` when it is late (the late-input rule)."""
        now = self._clock()
        with self._lock:
            if self._last_at is None or now - self._last_at > self.stale_after:
                self.late_ticks += 1
                return HumanCommand(valid=False)
            pad = self._pad
        kb = self._keyboard.read(context)
        if pad is None or not kb.valid:
            return kb
        axes = {0: pad.axes[0], 1: pad.axes[1], 2: pad.axes[2], 3: pad.axes[3], 5: 2.0 * pad.trigger - 1.0}
        gp = gamepad_command(axes, {4: pad.clutch, 0: pad.pedal}, context.dt, self._pad_map)
        if not gp.valid:
            return gp
        return HumanCommand(
            dpos=kb.dpos + gp.dpos,
            dyaw=kb.dyaw + gp.dyaw,
            jaw_closed=kb.jaw_closed or gp.jaw_closed,
            clutch=kb.clutch or gp.clutch,
            pedal=kb.pedal or gp.pedal,
        )

    def stats(self) -> dict[str, Any]:
        """This trial's measurements: ``rtt_p50_ms``, ``rtt_p99_ms`` (None without a sample), ``rtt_samples``,
        ``input_frames``, ``dropped_frames`` and ``late_ticks``."""
        with self._lock:
            rtt = list(self.rtt_ms)
            return {
                "rtt_p50_ms": percentile_ms(rtt, 50),
                "rtt_p99_ms": percentile_ms(rtt, 99),
                "rtt_samples": len(rtt),
                "input_frames": self.input_frames,
                "dropped_frames": self.dropped_frames,
                "late_ticks": self.late_ticks,
            }
