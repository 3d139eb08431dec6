"""A gamepad through pygame's joystick module: sticks are hand velocity, trigger and buttons are jaw and pedals.

Default mapping (:class:`GamepadMap`), for an Xbox-style pad in SDL2's game-controller order (pygame 2). Joystick
axis and button numbers differ between pads and drivers: check yours (e.g. with ``pygame.examples.joystick``) and pass
your own :class:`GamepadMap`. Stick "up" reads negative in SDL, hence the signs::

    left stick  x (axis 0)     hand +x (right)            sign +1
    left stick  y (axis 1)     hand +y (away from camera) sign -1 (push up = away)
    right stick y (axis 3)     hand +z (up)               sign -1 (push up = up)
    right stick x (axis 2)     tool yaw rate              sign -1 (push right = clockwise)
    right trigger (axis 5)     jaws closed while pressed beyond the threshold (triggers rest at -1)
    left bumper (button 4)     clutch, while held
    A (button 0)               take-over pedal, while held

A stick deflection ``u`` in [-1, 1] beyond the dead zone moves the hand at ``u * max_hand_speed`` [m/s], so one tick
moves ``u * max_hand_speed * dt`` [m]; the dead zone is removed and the rest rescaled to keep the response continuous.

``pygame`` is imported in :meth:`GamepadOperator.connect`, not at import; without it that raises
:class:`~cosurgeon.errors.MissingExtraError` naming the ``gamepad`` extra. Tests inject a fake backend (an object
with ``get_axis(i)``, ``get_button(i)`` and optionally ``pump()``); that tests the mapping, not the hardware.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Protocol

from cosurgeon.errors import require
from cosurgeon.operators.base import HumanCommand, OperatorContext
from cosurgeon.operators.device import (
    INVALID,
    BackendDevice,
    DeviceError,
    checked_command,
    shape_axis,
    validate_axis_map,
)

__all__ = ["GamepadBackend", "GamepadMap", "GamepadOperator", "gamepad_command"]


class GamepadBackend(Protocol):
    """What the adapter reads from a joystick (``pygame.joystick.Joystick`` has these)."""

    def get_axis(self, index: int) -> float:
        """Axis value in [-1, 1]."""
        ...

    def get_button(self, index: int) -> int | bool:
        """Button state (non-zero = pressed)."""
        ...


@dataclass(frozen=True)
class GamepadMap:
    """Which axis or button does what, and how strongly (see the module docstring)."""

    axis_x: int = 0
    """Axis for hand x."""
    axis_y: int = 1
    """Axis for hand y."""
    axis_z: int = 3
    """Axis for hand z."""
    axis_yaw: int = 2
    """Axis for the yaw rate."""
    axis_jaw: int = 5
    """Trigger axis that closes the jaws."""
    signs: tuple[float, float, float, float] = (1.0, -1.0, -1.0, -1.0)
    """Signs for x, y, z, yaw."""
    button_clutch: int = 4
    """Button held for the clutch."""
    button_pedal: int = 0
    """Button held for the take-over pedal."""
    jaw_threshold: float = 0.0
    """Trigger value above which the jaws close (the trigger rests at -1)."""
    dead_zone: float = 0.1
    """Stick deflection ignored around the centre."""
    max_hand_speed: float = 0.1
    """Hand speed at full deflection [m/s] (0.02 m/s at the tool with motion scale 0.2)."""
    max_yaw_rate: float = 1.0
    """Yaw rate at full deflection [rad/s]."""

    def __post_init__(self) -> None:
        validate_axis_map(self.dead_zone, self.max_hand_speed, self.max_yaw_rate)


def gamepad_command(axes: dict[int, float], buttons: dict[int, bool], dt: float, mapping: GamepadMap) -> HumanCommand:
    """The command for one tick of ``dt`` [s] from axis values and button states (pure; NaN gives ``valid=False``).

    Args:
        axes: axis index -> value in [-1, 1]; missing axes read 0 (the trigger: -1, released).
        buttons: button index -> pressed; missing buttons are released.
        dt: control period [s].
        mapping: the :class:`GamepadMap`.
    """
    m = mapping
    sx, sy, sz, syaw = m.signs
    v = [
        sx * shape_axis(axes.get(m.axis_x, 0.0), m.dead_zone) * m.max_hand_speed,
        sy * shape_axis(axes.get(m.axis_y, 0.0), m.dead_zone) * m.max_hand_speed,
        sz * shape_axis(axes.get(m.axis_z, 0.0), m.dead_zone) * m.max_hand_speed,
    ]
    yaw = syaw * shape_axis(axes.get(m.axis_yaw, 0.0), m.dead_zone) * m.max_yaw_rate
    trigger = float(axes.get(m.axis_jaw, -1.0))
    if not math.isfinite(trigger):
        return INVALID
    return checked_command(
        [c * dt for c in v],
        yaw * dt,
        jaw_closed=trigger > m.jaw_threshold,
        clutch=bool(buttons.get(m.button_clutch, False)),
        pedal=bool(buttons.get(m.button_pedal, False)),
    )


class _PygameJoystick:
    """The real backend: a pygame joystick, with the event pump that refreshes its state."""

    def __init__(self, pygame: Any, index: int) -> None:
        self._pg = pygame
        pygame.init()
        pygame.joystick.init()
        count = pygame.joystick.get_count()
        if count <= index:
            raise DeviceError(f"no gamepad number {index}: pygame sees {count}; plug one in or pass another index")
        self._js = pygame.joystick.Joystick(index)
        self._js.init()

    def pump(self) -> None:
        self._pg.event.pump()

    def get_axis(self, index: int) -> float:
        return float(self._js.get_axis(index)) if index < self._js.get_numaxes() else 0.0

    def get_button(self, index: int) -> bool:
        return bool(self._js.get_button(index)) if index < self._js.get_numbuttons() else False

    def close(self) -> None:
        self._js.quit()


class GamepadOperator(BackendDevice[GamepadBackend]):
    """A gamepad as an :class:`~cosurgeon.operators.base.Operator`.

    Args:
        mapping: axis and button assignment; defaults to :class:`GamepadMap`.
        index: which joystick pygame should open.
        backend: an already-open joystick-like object (for tests, or a custom driver); then pygame is not needed.
    """

    def __init__(
        self, mapping: GamepadMap | None = None, index: int = 0, backend: GamepadBackend | None = None
    ) -> None:
        self.mapping = mapping or GamepadMap()
        self.index = int(index)
        super().__init__(backend)

    def _open(self) -> GamepadBackend:
        """Open the joystick through pygame.

        Raises:
            MissingExtraError: pygame is not installed.
            DeviceError: no joystick with that index.
        """
        pygame = require("pygame", "gamepad", what="GamepadOperator")
        return _PygameJoystick(pygame, self.index)

    def reset(self, seed: int | None = None) -> None:
        """Nothing to reset: the pad's state is read fresh each tick."""

    def read(self, context: OperatorContext) -> HumanCommand:
        """Read the pad; ``valid=False`` if it is not connected, raises, or returns a non-finite value."""
        b = self._backend
        if b is None:
            return INVALID
        m = self.mapping
        try:
            pump = getattr(b, "pump", None)
            if callable(pump):
                pump()
            axes = {i: float(b.get_axis(i)) for i in {m.axis_x, m.axis_y, m.axis_z, m.axis_yaw, m.axis_jaw}}
            buttons = {i: bool(b.get_button(i)) for i in {m.button_clutch, m.button_pedal}}
            dt = float(context.dt)
            if not (math.isfinite(dt) and dt >= 0):
                return INVALID
            return gamepad_command(axes, buttons, dt, m)
        except Exception:  # a read never raises: the robot holds instead
            return INVALID
