"""A 3Dconnexion SpaceMouse through ``pyspacemouse``: a rate-controlled 6-DoF puck.

Default mapping (:class:`SpaceMouseMap`). ``pyspacemouse.read()`` returns translations ``x, y, z`` and rotations
``roll, pitch, yaw`` in [-1, 1] and a list of buttons; the axis signs depend on the model, so check yours::

    x (push right)         hand +x          sign +1
    y (push away)          hand +y          sign +1
    z (pull up)            hand +z          sign +1
    yaw (twist clockwise)  tool yaw rate    sign -1 (clockwise seen from above = negative yaw)
    button 0 (left)        clutch, while held
    button 1 (right)       toggle the jaws, on each press
    button 2 (if any)      take-over pedal, while held (two-button models have no pedal: use a foot switch)

A deflection ``u`` beyond the dead zone moves the hand at ``u * max_hand_speed`` [m/s]: one tick moves
``u * max_hand_speed * dt`` [m].

``pyspacemouse`` is imported in :meth:`SpaceMouseOperator.connect`; without it that raises
:class:`~cosurgeon.errors.MissingExtraError` naming the ``spacemouse`` extra. Tests inject a fake backend (an object
whose ``read()`` returns such a state); that tests the mapping, not the hardware.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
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

__all__ = ["SpaceMouseBackend", "SpaceMouseMap", "SpaceMouseOperator", "SpaceMouseState", "spacemouse_motion"]


class SpaceMouseState(Protocol):
    """One reading of the puck (``pyspacemouse``'s state has these): deflections in [-1, 1], and the buttons, as
    ``buttons`` (or ``button``), a sequence of pressed flags."""

    @property
    def x(self) -> float:
        """Push right."""
        ...

    @property
    def y(self) -> float:
        """Push away."""
        ...

    @property
    def z(self) -> float:
        """Pull up."""
        ...

    @property
    def yaw(self) -> float:
        """Twist about the vertical axis."""
        ...


class SpaceMouseBackend(Protocol):
    """What the adapter reads: ``read()`` returns a :class:`SpaceMouseState`."""

    def read(self) -> SpaceMouseState:
        """The current device state."""
        ...


@dataclass(frozen=True)
class SpaceMouseMap:
    """Signs, gains and buttons of the SpaceMouse mapping (see the module docstring)."""

    signs: tuple[float, float, float, float] = (1.0, 1.0, 1.0, -1.0)
    """Signs for x, y, z, yaw."""
    button_clutch: int = 0
    """Button held for the clutch."""
    button_jaw: int = 1
    """Button that toggles the jaws."""
    button_pedal: int = 2
    """Button held for the take-over pedal (ignored if the device has fewer buttons)."""
    dead_zone: float = 0.05
    """Deflection ignored around rest."""
    max_hand_speed: float = 0.1
    """Hand speed at full deflection [m/s]."""
    max_yaw_rate: float = 1.0
    """Yaw rate at full twist [rad/s]."""

    def __post_init__(self) -> None:
        validate_axis_map(self.dead_zone, self.max_hand_speed, self.max_yaw_rate)


def spacemouse_motion(
    x: float, y: float, z: float, yaw: float, dt: float, mapping: SpaceMouseMap
) -> tuple[list[float], float]:
    """Hand displacement (3,) [m] and yaw increment [rad] for one tick of ``dt`` [s] (pure; NaN propagates)."""
    m = mapping
    sx, sy, sz, syaw = m.signs
    d = [s * shape_axis(u, m.dead_zone) * m.max_hand_speed * dt for s, u in ((sx, x), (sy, y), (sz, z))]
    return d, syaw * shape_axis(yaw, m.dead_zone) * m.max_yaw_rate * dt


class _PySpaceMouse:
    def __init__(self, module: Any) -> None:
        self._mod = module
        dev = module.open()
        if not dev:
            raise DeviceError("no SpaceMouse found: plug one in and check the hidraw permissions (see pyspacemouse)")
        self._dev = dev

    def read(self) -> SpaceMouseState:
        state: SpaceMouseState = self._mod.read()
        return state

    def close(self) -> None:
        self._mod.close()


class SpaceMouseOperator(BackendDevice[SpaceMouseBackend]):
    """A SpaceMouse as an :class:`~cosurgeon.operators.base.Operator`.

    Args:
        mapping: signs, gains and buttons; defaults to :class:`SpaceMouseMap`.
        backend: an open device-like object (tests, custom drivers); then pyspacemouse is not needed.
    """

    def __init__(self, mapping: SpaceMouseMap | None = None, backend: SpaceMouseBackend | None = None) -> None:
        self.mapping = mapping or SpaceMouseMap()
        super().__init__(backend)
        self.reset()

    def _open(self) -> SpaceMouseBackend:
        """Open the first SpaceMouse.

        Raises:
            MissingExtraError: pyspacemouse is not installed.
            DeviceError: no device found.
        """
        mod = require("pyspacemouse", "spacemouse", what="SpaceMouseOperator")
        return _PySpaceMouse(mod)

    def reset(self, seed: int | None = None) -> None:
        """Open the jaws and forget the button history."""
        self._jaw_closed = False
        self._jaw_button_was_down = False

    def read(self, context: OperatorContext) -> HumanCommand:
        """Read the puck; ``valid=False`` if it is not connected, raises, or returns a non-finite value."""
        b = self._backend
        if b is None:
            return INVALID
        m = self.mapping
        try:
            state = b.read()
            buttons: Sequence[Any] = getattr(state, "buttons", None) or getattr(state, "button", None) or ()
            dt = float(context.dt)
            if not (math.isfinite(dt) and dt >= 0):
                return INVALID
            d, dyaw = spacemouse_motion(
                float(state.x), float(state.y), float(state.z), float(state.yaw), dt, self.mapping
            )

            def pressed(i: int) -> bool:
                return i < len(buttons) and bool(buttons[i])

            jaw_down = pressed(m.button_jaw)
            cmd = checked_command(
                d,
                dyaw,
                jaw_closed=self._jaw_closed != (jaw_down and not self._jaw_button_was_down),
                clutch=pressed(m.button_clutch),
                pedal=pressed(m.button_pedal),
            )
            if cmd.valid:  # only a good reading changes the jaw toggle
                self._jaw_closed = cmd.jaw_closed
                self._jaw_button_was_down = jaw_down
            return cmd
        except Exception:  # a read never raises: the robot holds instead
            return INVALID
