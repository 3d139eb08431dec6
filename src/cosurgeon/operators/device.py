"""What every hardware operator shares: the device error and the finite-command guard.

Device adapters (:mod:`~cosurgeon.operators.gamepad`, :mod:`~cosurgeon.operators.spacemouse`,
:mod:`~cosurgeon.operators.haptic`) import their vendor package only in ``connect()``, through
:func:`cosurgeon.errors.require`, so ``import cosurgeon.operators.gamepad`` works without pygame and the error names
the extra to install. Each adapter also accepts an injected ``backend`` object, which is how the mapping logic is
tested without hardware.

:class:`BackendDevice` holds that backend: ``connect()`` opens one unless it was injected, ``disconnect()`` closes it
only if ``connect()`` opened it, and the adapter is a context manager.

A read that raises, or that returns a non-finite number, becomes :data:`INVALID` (``valid=False``): the control layer
then holds the tool. ``read()`` never raises and never returns NaN.
"""

from __future__ import annotations

import math
from typing import Generic, Protocol, TypeVar, cast

import numpy as np

from cosurgeon.errors import ConfigError, CosurgeonError
from cosurgeon.operators.base import Connectable, HumanCommand

__all__ = ["INVALID", "BackendDevice", "DeviceError", "checked_command"]

B = TypeVar("B")

#: The command of a device that dropped out: no motion, jaws open, no pedals, ``valid=False``.
INVALID = HumanCommand(valid=False)


class DeviceError(CosurgeonError, RuntimeError):
    """An input device could not be opened (not plugged in, no permission, driver missing)."""


class _Closable(Protocol):
    def close(self) -> None: ...


class BackendDevice(Connectable, Generic[B]):
    """A device adapter read through a backend object of type ``B``: injected (tests, custom drivers) or opened by
    :meth:`connect` through :meth:`_open`; usable as a context manager.

    Args:
        backend: an already-open backend; then :meth:`connect` opens nothing and :meth:`disconnect` closes nothing.
    """

    def __init__(self, backend: B | None) -> None:
        self._backend: B | None = backend
        self._owned = False

    def _open(self) -> B:
        """Open the vendor device: a backend with a ``close()`` method (raises MissingExtraError or DeviceError)."""
        raise NotImplementedError

    def connect(self) -> None:
        """Open the device (unless a backend was injected): see the adapter's :meth:`_open` for what it raises."""
        if self._backend is None:
            self._backend = self._open()
            self._owned = True

    def disconnect(self) -> None:
        """Close the device if this operator opened it."""
        if self._owned and self._backend is not None:
            cast(_Closable, self._backend).close()
            self._backend = None
            self._owned = False


def checked_command(
    dpos: tuple[float, float, float] | list[float] | np.ndarray,
    dyaw: float,
    jaw_closed: bool,
    clutch: bool,
    pedal: bool,
) -> HumanCommand:
    """A :class:`HumanCommand` from raw values, or :data:`INVALID` if any number is not finite.

    Args:
        dpos: hand displacement (3,) [m].
        dyaw: yaw increment [rad].
        jaw_closed, clutch, pedal: the switches.
    """
    values = [float(v) for v in np.asarray(dpos, dtype=np.float64).reshape(-1).tolist()]
    if len(values) != 3 or not all(math.isfinite(v) for v in values) or not math.isfinite(float(dyaw)):
        return INVALID
    return HumanCommand(
        dpos=np.array(values, dtype=np.float64),
        dyaw=float(dyaw),
        jaw_closed=bool(jaw_closed),
        clutch=bool(clutch),
        pedal=bool(pedal),
        valid=True,
    )


def shape_axis(u: float, dead_zone: float) -> float:
    """Dead-zone shaping of a device axis in [-1, 1]: 0 inside ``dead_zone``, then linear to +-1 (NaN propagates)."""
    if not math.isfinite(u):
        return math.nan
    u = min(1.0, max(-1.0, u))
    return 0.0 if abs(u) <= dead_zone else math.copysign((abs(u) - dead_zone) / (1.0 - dead_zone), u)


def validate_axis_map(dead_zone: float, max_hand_speed: float, max_yaw_rate: float) -> None:
    """Check an axis mapping: ``dead_zone`` in [0, 1), speeds positive and finite (raises ConfigError)."""
    if not 0.0 <= dead_zone < 1.0:
        raise ConfigError(f"dead_zone must be in [0, 1), got {dead_zone!r}")
    for name, v in (("max_hand_speed", max_hand_speed), ("max_yaw_rate", max_yaw_rate)):
        if not (math.isfinite(v) and v > 0):
            raise ConfigError(f"{name} must be a positive number, got {v!r}")
