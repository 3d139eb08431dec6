"""A keyboard as a hand: a pure key-state -> command mapper that any key source can feed.

Key map (:data:`KEY_MAP`; letters are case-insensitive)::

    D / A   hand +x / -x (right / left in the endoscope view)
    W / S   hand +y / -y (away from / towards the camera)
    E / Q   hand +z / -z (up / down)
    J / L   tool yaw + / - (counter-clockwise / clockwise seen from above)
    space   toggle the jaws (on each press)
    C       clutch, while held
    P       take-over pedal, while held

Held keys move the hand at ``hand_speed`` [m/s] (and yaw at ``yaw_speed`` [rad/s]), so a tick of ``dt`` [s] moves
``hand_speed * dt`` per axis.

Two ways to feed it:

- **Press and release** (pygame, GLFW with release events): call :meth:`KeyboardOperator.press` and
  :meth:`KeyboardOperator.release`; a key counts as held in between.
- **Press only**: the MuJoCo passive viewer's ``key_callback`` reports presses, not releases (the OS key repeat sends
  presses again while a key is down, typically every 30-50 ms after a 250-500 ms delay). Use
  :meth:`KeyboardOperator.key_callback` (``launch_passive(model, data, key_callback=kb.key_callback)``): each press
  holds the key for ``hold_time`` [s] from the next tick, and a repeat press extends it. Set ``hold_time`` above the
  OS initial repeat delay for smooth motion while a key is held.

Key codes may be GLFW / ASCII integers (``ord("W") == 87``, space 32) or one-character strings. Unknown keys are
ignored. The methods are thread-safe (the viewer calls ``key_callback`` from its own thread).
"""

from __future__ import annotations

import math
import threading

from cosurgeon.errors import ConfigError
from cosurgeon.operators.base import Connectable, HumanCommand, OperatorContext
from cosurgeon.operators.device import INVALID, checked_command

__all__ = ["KEY_MAP", "KeyboardOperator", "keycode_name"]

#: Key -> (action, argument). Motion actions carry the axis and sign.
KEY_MAP: dict[str, tuple[str, int]] = {
    "D": ("move_x", +1),
    "A": ("move_x", -1),
    "W": ("move_y", +1),
    "S": ("move_y", -1),
    "E": ("move_z", +1),
    "Q": ("move_z", -1),
    "J": ("yaw", +1),
    "L": ("yaw", -1),
    " ": ("jaw_toggle", 0),
    "C": ("clutch", 0),
    "P": ("pedal", 0),
}


def keycode_name(key: int | str) -> str | None:
    """The :data:`KEY_MAP` name of a key code (GLFW/ASCII int or 1-char string), or None if unmapped."""
    if isinstance(key, str):
        name = key.upper() if len(key) == 1 else ("" if key.lower() != "space" else " ")
    elif isinstance(key, int) and 0 <= key < 0x110000:
        name = chr(key).upper()
    else:
        return None
    return name if name in KEY_MAP else None


class KeyboardOperator(Connectable):
    """Maps key states to :class:`~cosurgeon.operators.base.HumanCommand`; see the module docstring.

    Args:
        hand_speed: hand speed while a motion key is held [m/s] (before motion scaling).
        yaw_speed: yaw rate while J or L is held [rad/s].
        hold_time: how long one press holds a key in the press-only model [s].
    """

    def __init__(self, hand_speed: float = 0.05, yaw_speed: float = 0.8, hold_time: float = 0.3) -> None:
        for name, v in (("hand_speed", hand_speed), ("yaw_speed", yaw_speed), ("hold_time", hold_time)):
            if not (math.isfinite(v) and v > 0):
                raise ConfigError(f"{name} must be a positive number, got {v!r}")
        self.hand_speed = float(hand_speed)
        self.yaw_speed = float(yaw_speed)
        self.hold_time = float(hold_time)
        self._lock = threading.Lock()
        self.reset()

    def reset(self, seed: int | None = None) -> None:
        """Release every key and open the jaws."""
        with self._lock:
            self._held: set[str] = set()  # press/release model
            self._pending: set[str] = set()  # press-only presses not yet seen by a tick
            self._until: dict[str, float] = {}  # press-only: key -> held until this time [s]
            self._jaw_closed = False
            self._now = -math.inf

    def _key_down(self, key: int | str, held: bool) -> None:
        """A press: the space bar toggles the jaws; another mapped key is held (``held``) or pending (press-only)."""
        name = keycode_name(key)
        if name is None:
            return
        with self._lock:
            if name == " ":
                self._jaw_closed = not self._jaw_closed
            else:
                (self._held if held else self._pending).add(name)

    def press(self, key: int | str) -> None:
        """A key went down (press/release model: held until :meth:`release`)."""
        self._key_down(key, held=True)

    def release(self, key: int | str) -> None:
        """A key went up."""
        name = keycode_name(key)
        if name is None:
            return
        with self._lock:
            self._held.discard(name)
            self._until.pop(name, None)

    def key_callback(self, keycode: int) -> None:
        """Press-only model, for ``mujoco.viewer.launch_passive(..., key_callback=...)``: hold for ``hold_time``."""
        self._key_down(keycode, held=False)

    def _active(self, now: float) -> set[str]:
        for name in self._pending:
            self._until[name] = now + self.hold_time
        self._pending.clear()
        timed = {k for k, until in self._until.items() if now < until}
        for k in [k for k, until in self._until.items() if now >= until]:
            del self._until[k]
        return self._held | timed

    def read(self, context: OperatorContext) -> HumanCommand:
        """The command for the keys held at ``context.time``; never raises (a bad context gives ``valid=False``)."""
        try:
            dt, now = float(context.dt), float(context.time)
            if not (math.isfinite(dt) and dt >= 0 and math.isfinite(now)):
                return INVALID
            with self._lock:
                keys = self._active(now)
                jaw = self._jaw_closed
            vel = [0.0, 0.0, 0.0]
            yaw = 0.0
            for k in keys:
                action, sign = KEY_MAP[k]
                if action.startswith("move_"):
                    vel["xyz".index(action[-1])] += sign * self.hand_speed
                elif action == "yaw":
                    yaw += sign * self.yaw_speed
            return checked_command(
                [v * dt for v in vel], yaw * dt, jaw_closed=jaw, clutch="C" in keys, pedal="P" in keys
            )
        except Exception:  # a read never raises: the robot holds instead
            return INVALID
