"""A Force Dimension Omega.7 haptic interface (the paper's hand controller) through its Python bindings.

**Untested without hardware.** The vendor calls live in one small class, :class:`_DhdBackend`, written against the
unofficial bindings ``forcedimension_core`` (``pip install forcedimension-core``; ``forcedimension_core.dhd``:
``open``, ``getPosition(out=...)``, ``getGripperAngleRad(out)``, ``getButton(index)``, ``close``), falling back to the
older ``forcedimension`` package. The Force Dimension SDK and its drivers must be installed as well. The tests inject
a fake backend: they check the mapping below, not the device.

Mapping. The Omega is a position device, so the command is the change of the handle position between ticks, rotated
from the device frame to the task frame by ``frame`` (3, 3). The default assumes the device frame of the SDK manual
(x towards the operator, y to the right, z up) and the operator facing the endoscope view: task x = device y, task
y = -device x, task z = device z. The first reading after ``connect()`` or after an invalid reading gives no motion,
so a dropout never becomes a jump. The gripper closes the jaws below ``jaw_close_angle`` [rad]; button 0 (on the
gripper) is the clutch, held; button 1, if wired (e.g. a foot switch on the controller), is the take-over pedal.
Orientation is not read: the task only uses yaw, and the Omega.7's wrist is left for a later version (``dyaw = 0``).
"""

from __future__ import annotations

import math
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

from cosurgeon.errors import ConfigError, require
from cosurgeon.operators.base import HumanCommand, OperatorContext
from cosurgeon.operators.device import INVALID, BackendDevice, DeviceError, checked_command

__all__ = ["DEFAULT_FRAME", "HapticBackend", "HapticOperator"]

#: Device frame (x towards the operator, y right, z up) -> task frame (x right, y away, z up).
DEFAULT_FRAME: NDArray[np.float64] = np.array([[0.0, 1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])


class HapticBackend(Protocol):
    """What the adapter reads from a haptic device."""

    def position(self) -> tuple[float, float, float]:
        """Handle position in the device frame (3,) [m]."""
        ...

    def gripper_angle(self) -> float:
        """Gripper opening [rad]."""
        ...

    def button(self, index: int) -> bool:
        """Whether button ``index`` is pressed."""
        ...


class _DhdBackend:
    """The real backend over ``forcedimension_core.dhd`` (or ``forcedimension.dhd``). Untested without hardware."""

    def __init__(self, dhd: Any) -> None:
        self._dhd = dhd
        if dhd.open() < 0:
            raise DeviceError(f"cannot open the haptic device: {self._last_error()}; check the USB cable and the SDK")

    def _last_error(self) -> str:
        try:
            return str(self._dhd.errorGetLastStr())
        except Exception:
            return "unknown error"

    def position(self) -> tuple[float, float, float]:
        buf = [0.0, 0.0, 0.0]
        if self._dhd.getPosition(out=buf) < 0:
            raise DeviceError(f"haptic getPosition failed: {self._last_error()}")
        return buf[0], buf[1], buf[2]

    def gripper_angle(self) -> float:
        import ctypes

        out = ctypes.c_double()
        try:
            err = self._dhd.getGripperAngleRad(out)
        except TypeError:  # older bindings: getGripperAngleRad() -> (angle, err)
            angle, err = self._dhd.getGripperAngleRad()
            out.value = float(angle)
        if err < 0:
            raise DeviceError(f"haptic getGripperAngleRad failed: {self._last_error()}")
        return float(out.value)

    def button(self, index: int) -> bool:
        state = self._dhd.getButton(index=index)
        if state < 0:
            raise DeviceError(f"haptic getButton failed: {self._last_error()}")
        return bool(state)

    def close(self) -> None:
        self._dhd.close()


def _import_dhd() -> Any:
    try:
        return require("forcedimension_core.dhd", "haptic", what="HapticOperator")
    except ImportError:
        try:
            return require("forcedimension.dhd", "haptic", what="HapticOperator")
        except ImportError:
            raise  # the second MissingExtraError, with the same message


class HapticOperator(BackendDevice[HapticBackend]):
    """An Omega.7 (or any Force Dimension device with a gripper) as an :class:`~cosurgeon.operators.base.Operator`.

    Args:
        frame: rotation (3, 3) from the device frame to the task frame; default :data:`DEFAULT_FRAME`.
        jaw_close_angle: gripper opening below which the jaws close [rad].
        button_clutch, button_pedal: button indices of the clutch and the take-over pedal.
        backend: an open device-like object (tests, custom drivers); then the bindings are not needed.
    """

    def __init__(
        self,
        frame: NDArray[np.float64] | None = None,
        jaw_close_angle: float = 0.2,
        button_clutch: int = 0,
        button_pedal: int = 1,
        backend: HapticBackend | None = None,
    ) -> None:
        r = DEFAULT_FRAME if frame is None else np.asarray(frame, dtype=np.float64)
        if r.shape != (3, 3) or not np.allclose(r @ r.T, np.eye(3), atol=1e-6):
            raise ConfigError("frame must be a 3x3 rotation matrix (device frame -> task frame)")
        if not (math.isfinite(jaw_close_angle) and jaw_close_angle > 0):
            raise ConfigError(f"jaw_close_angle must be a positive angle [rad], got {jaw_close_angle!r}")
        self.frame = r
        self.jaw_close_angle = float(jaw_close_angle)
        self.button_clutch = int(button_clutch)
        self.button_pedal = int(button_pedal)
        super().__init__(backend)
        self.reset()

    def _open(self) -> HapticBackend:
        """Open the first Force Dimension device.

        Raises:
            MissingExtraError: the bindings are not installed.
            DeviceError: the device cannot be opened.
        """
        return _DhdBackend(_import_dhd())

    def connect(self) -> None:
        """Open the device (unless a backend was injected; see :meth:`_open`) and forget the last position."""
        super().connect()
        self.reset()

    def reset(self, seed: int | None = None) -> None:
        """Forget the last position: the next reading gives no motion."""
        self._prev: NDArray[np.float64] | None = None

    def read(self, context: OperatorContext) -> HumanCommand:
        """Read the handle; ``valid=False`` if it is not connected, raises, or returns a non-finite value."""
        b = self._backend
        if b is None:
            return INVALID
        try:
            p = np.asarray(b.position(), dtype=np.float64).reshape(3)
            angle = float(b.gripper_angle())
            clutch = bool(b.button(self.button_clutch))
            pedal = bool(b.button(self.button_pedal))
            if not (np.all(np.isfinite(p)) and math.isfinite(angle)):
                self._prev = None
                return INVALID
            d = np.zeros(3) if self._prev is None else self.frame @ (p - self._prev)
            self._prev = p
            return checked_command(d, 0.0, jaw_closed=angle < self.jaw_close_angle, clutch=clutch, pedal=pedal)
        except Exception:  # a read never raises: the robot holds instead
            self._prev = None
            return INVALID
