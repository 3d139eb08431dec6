"""Recorded input logs: write any operator's commands with :class:`InputRecorder`, play them back with
:class:`ReplayOperator`.

Format ``cosurgeon.input_log``, version 1: JSON lines, UTF-8.

- Line 1, the header: ``{"format": "cosurgeon.input_log", "version": 1, "rate_hz": 50.0, "source": "..."}``.
  ``rate_hz`` [Hz] is the nominal control rate at which it was recorded (informative; replay goes by the times).
  ``source`` is free text (e.g. the device or the participant id). Unknown header keys are ignored.
- One line per control tick: ``{"t": 0.02, "dpos": [dx, dy, dz], "dyaw": 0.0, "jaw_closed": false, "clutch": false,
  "pedal": false, "valid": true}`` with ``t`` the trial time of the tick [s] (non-decreasing), ``dpos`` the hand
  displacement since the previous tick [m] and ``dyaw`` the yaw increment [rad], exactly as in
  :class:`~cosurgeon.operators.base.HumanCommand`. All numbers are finite.

A reader accepts any version up to :data:`INPUT_LOG_VERSION` and refuses newer ones. A change of meaning of an existing
field bumps the version.

Replay goes by time, so a log replays at a different control rate without changing the hand path: a tick at time
``t`` returns the sum of the recorded ``dpos`` and ``dyaw`` of all records with ``t_prev < t_i <= t`` (and the
switches of the last of them). A tick with no record in its window returns no motion and the last switches. After the
last record, ``read()`` returns ``valid=False``: the device has "disconnected".
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path
from types import TracebackType
from typing import IO, Any

import numpy as np

from cosurgeon.errors import ConfigError, CosurgeonError
from cosurgeon.operators.base import Connectable, HumanCommand, Operator, OperatorContext
from cosurgeon.operators.device import INVALID

__all__ = [
    "INPUT_LOG_FORMAT",
    "INPUT_LOG_VERSION",
    "InputLog",
    "InputLogError",
    "InputRecorder",
    "RecordingOperator",
    "ReplayOperator",
    "read_input_log",
]

INPUT_LOG_FORMAT = "cosurgeon.input_log"
INPUT_LOG_VERSION = 1
_RECORD_KEYS = ("t", "dpos", "dyaw", "jaw_closed", "clutch", "pedal", "valid")


class InputLogError(CosurgeonError, ValueError):
    """An input log is missing, corrupt, or written by a newer version of cosurgeon."""


@dataclass(frozen=True)
class InputLog:
    """A loaded input log.

    Attributes:
        path: where it was read from.
        version: the format version of the file.
        rate_hz: nominal control rate of the recording [Hz].
        source: free-text origin.
        times: tick times (n,) [s].
        commands: the commands, one per tick.
    """

    path: Path
    version: int
    rate_hz: float
    source: str
    times: np.ndarray  # (n,)
    commands: tuple[HumanCommand, ...]


def _command_record(t: float, cmd: HumanCommand) -> dict[str, Any]:
    dpos = [float(v) for v in np.asarray(cmd.dpos, dtype=np.float64).reshape(3).tolist()]
    return {
        "t": float(t),
        "dpos": dpos,
        "dyaw": float(cmd.dyaw),
        "jaw_closed": bool(cmd.jaw_closed),
        "clutch": bool(cmd.clutch),
        "pedal": bool(cmd.pedal),
        "valid": bool(cmd.valid),
    }


class InputRecorder:
    """Writes an input log, one line per tick, as the ticks come (a crash loses at most the last line).

    Args:
        path: the log file to create (overwritten if it exists).
        rate_hz: nominal control rate [Hz], for the header.
        source: free text for the header (device, participant).

    Example:
        >>> import tempfile, os
        >>> p = os.path.join(tempfile.mkdtemp(), "log.jsonl")
        >>> with InputRecorder(p, rate_hz=10.0, source="doc") as rec:
        ...     rec.record(0.1, HumanCommand(dpos=np.array([0.001, 0.0, 0.0])))
        >>> read_input_log(p).commands[0].dpos.tolist()
        [0.001, 0.0, 0.0]
    """

    def __init__(self, path: str | Path, rate_hz: float, source: str = "") -> None:
        if not (math.isfinite(rate_hz) and rate_hz > 0):
            raise ConfigError(f"rate_hz must be a positive number [Hz], got {rate_hz!r}")
        self.path = Path(path)
        self.rate_hz = float(rate_hz)
        self._last_t = -math.inf
        self._n = 0
        header = {"format": INPUT_LOG_FORMAT, "version": INPUT_LOG_VERSION, "rate_hz": self.rate_hz, "source": source}
        self._fh: IO[str] | None = self.path.open("w", encoding="utf-8")
        self._fh.write(json.dumps(header) + "\n")

    def record(self, time: float, command: HumanCommand) -> None:
        """Append one tick: the command read at trial time ``time`` [s].

        Raises:
            ConfigError: the log is closed, ``time`` went backwards, or the command holds a non-finite number.
        """
        if self._fh is None:
            raise ConfigError(f"input log {self.path} is closed; create a new InputRecorder to record more")
        if not (math.isfinite(time) and time >= self._last_t):
            raise ConfigError(f"input log {self.path}: tick time {time!r} is not finite or goes backwards")
        rec = _command_record(time, command)
        if not all(math.isfinite(v) for v in [*rec["dpos"], rec["dyaw"]]):
            raise ConfigError(
                f"input log {self.path}: command at t={time} holds NaN or inf; record a valid=False command instead"
            )
        self._fh.write(json.dumps(rec) + "\n")
        self._last_t = float(time)
        self._n += 1

    @property
    def n_records(self) -> int:
        """How many ticks were written."""
        return self._n

    def close(self) -> None:
        """Flush and close the file (idempotent)."""
        if self._fh is not None:
            self._fh.close()
            self._fh = None

    def __enter__(self) -> InputRecorder:
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.close()


def _fail(path: Path, problem: str, fix: str) -> InputLogError:
    return InputLogError(f"input log {path}: {problem}; {fix}")


def _parse_record(path: Path, lineno: int, obj: Any) -> tuple[float, HumanCommand]:
    fix = "re-record it or repair that line"
    if not isinstance(obj, dict) or any(k not in obj for k in _RECORD_KEYS):
        raise _fail(path, f"line {lineno} is not a tick record with keys {', '.join(_RECORD_KEYS)}", fix)
    dpos = obj["dpos"]
    if not (isinstance(dpos, list) and len(dpos) == 3 and all(isinstance(v, int | float) for v in dpos)):
        raise _fail(path, f"line {lineno}: dpos must be a list of 3 numbers [m]", fix)
    nums = [obj["t"], obj["dyaw"], *dpos]
    if not all(isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v) for v in nums):
        raise _fail(path, f"line {lineno}: t, dyaw and dpos must be finite numbers", fix)
    flags = [obj[k] for k in ("jaw_closed", "clutch", "pedal", "valid")]
    if not all(isinstance(v, bool) for v in flags):
        raise _fail(path, f"line {lineno}: jaw_closed, clutch, pedal and valid must be true or false", fix)
    cmd = HumanCommand(
        dpos=np.array([float(v) for v in dpos], dtype=np.float64),
        dyaw=float(obj["dyaw"]),
        jaw_closed=flags[0],
        clutch=flags[1],
        pedal=flags[2],
        valid=flags[3],
    )
    return float(obj["t"]), cmd


def read_input_log(path: str | Path) -> InputLog:
    """Load and validate an input log.

    Raises:
        InputLogError: the file is missing or unreadable, is not an input log, is corrupt, or has a newer version.
    """
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise _fail(p, "no such file", "check the path, or record one with InputRecorder") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise _fail(p, f"cannot be read ({exc.__class__.__name__})", "check the file and its permissions") from None
    lines = [ln for ln in text.splitlines() if ln.strip()]
    if not lines:
        raise _fail(p, "the file is empty", "record a log with InputRecorder")
    try:
        header = json.loads(lines[0])
    except json.JSONDecodeError:
        header = None
    if not isinstance(header, dict) or header.get("format") != INPUT_LOG_FORMAT:
        raise _fail(p, f"line 1 is not a {INPUT_LOG_FORMAT} header", "pass a log written by InputRecorder")
    version = header.get("version")
    if not isinstance(version, int) or isinstance(version, bool) or version < 1:
        raise _fail(p, f"bad format version {version!r}", "re-record it with InputRecorder")
    if version > INPUT_LOG_VERSION:
        raise _fail(
            p,
            f"format version {version} is newer than this cosurgeon reads ({INPUT_LOG_VERSION})",
            "upgrade cosurgeon",
        )
    rate = header.get("rate_hz")
    if not (isinstance(rate, int | float) and not isinstance(rate, bool) and math.isfinite(rate) and rate > 0):
        raise _fail(p, f"header rate_hz must be a positive number [Hz], got {rate!r}", "re-record it")
    times: list[float] = []
    cmds: list[HumanCommand] = []
    for lineno, line in enumerate(lines[1:], start=2):
        try:
            obj = json.loads(line)
        except json.JSONDecodeError:
            problem = f"line {lineno} is not valid JSON (truncated file?)"
            raise _fail(p, problem, "re-record it or delete the line") from None
        t, cmd = _parse_record(p, lineno, obj)
        if times and t < times[-1]:
            raise _fail(p, f"line {lineno}: time {t} s goes backwards", "re-record it")
        times.append(t)
        cmds.append(cmd)
    return InputLog(
        path=p,
        version=version,
        rate_hz=float(rate),
        source=str(header.get("source", "")),
        times=np.array(times, dtype=np.float64),
        commands=tuple(cmds),
    )


class ReplayOperator(Connectable):
    """Plays back an input log, by time (see the module docstring); implements
    :class:`~cosurgeon.operators.base.Operator`.

    Args:
        path: the log file; loaded and validated here.

    Raises:
        InputLogError: the log is missing, corrupt or newer than this version reads.
    """

    def __init__(self, path: str | Path) -> None:
        self.log = read_input_log(path)
        self._times = self.log.times
        self.reset()

    def reset(self, seed: int | None = None) -> None:
        """Rewind to the start of the log (``seed`` is ignored: replay is deterministic)."""
        self._next = 0
        self._last: HumanCommand | None = None

    @property
    def finished(self) -> bool:
        """Every record has been played."""
        return self._next >= len(self.log.commands)

    def read(self, context: OperatorContext) -> HumanCommand:
        """The recorded motion of the records in ``(previous tick, context.time]``; ``valid=False`` past the end."""
        cmds = self.log.commands
        t = float(context.time)
        if self._next >= len(cmds) or not math.isfinite(t):
            return INVALID
        end = int(np.searchsorted(self._times, t, side="right"))
        if end <= self._next:  # no record in this window
            last = self._last
            if last is None:
                return HumanCommand()
            return HumanCommand(jaw_closed=last.jaw_closed, clutch=last.clutch, pedal=last.pedal, valid=last.valid)
        window = cmds[self._next : end]
        self._next = end
        last = window[-1]
        self._last = last
        if len(window) == 1:
            return last
        # Motion of clutched or invalid records never reached the robot: keep only the active records' motion.
        moving = [c for c in window if c.valid and not c.clutch]
        dpos = np.sum([c.dpos for c in moving], axis=0) if moving else np.zeros(3)
        dyaw = float(sum(c.dyaw for c in moving))
        return HumanCommand(
            dpos=np.asarray(dpos, dtype=np.float64),
            dyaw=dyaw,
            jaw_closed=last.jaw_closed,
            clutch=last.clutch,
            pedal=any(c.pedal for c in window),
            valid=last.valid,
        )


class RecordingOperator(Connectable):
    """Wraps an operator and writes every command it returns to an :class:`InputRecorder`.

    Args:
        inner: the operator to record.
        recorder: where to write; closed on :meth:`disconnect`.
    """

    def __init__(self, inner: Operator, recorder: InputRecorder) -> None:
        self.inner = inner
        self.recorder = recorder

    def connect(self) -> None:
        """Open the inner operator."""
        self.inner.connect()

    def disconnect(self) -> None:
        """Close the inner operator and the log."""
        self.inner.disconnect()
        self.recorder.close()

    def reset(self, seed: int | None = None) -> None:
        """Reset the inner operator."""
        self.inner.reset(seed)

    def read(self, context: OperatorContext) -> HumanCommand:
        """The inner operator's command, after recording it at ``context.time``."""
        cmd = self.inner.read(context)
        self.recorder.record(float(context.time), cmd)
        return cmd
