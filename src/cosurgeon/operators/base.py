"""The operator interface: one small shape for every source of human commands.

Per control tick, an operator yields a :class:`HumanCommand`: the hand's displacement since the last tick, a yaw
increment, the jaw, and the two pedals (clutch, take-over). Motion scaling, the tremor filter, clutch handling and
arbitration happen downstream in :mod:`cosurgeon.control`; an operator reports what the hand did.

Devices follow LeRobot's teleoperator shape: ``connect()`` / ``read()`` / ``disconnect()``, usable as a context
manager. A device that disconnects or returns garbage yields a command with ``valid=False`` (never NaN); the control
layer then holds the tool and logs an event.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol, Self, runtime_checkable

import numpy as np
from numpy.typing import NDArray

__all__ = ["Connectable", "HumanCommand", "IdleOperator", "Operator", "OperatorContext"]


@dataclass(frozen=True)
class HumanCommand:
    """What the operator's hand did during one control tick.

    Attributes:
        dpos: hand displacement since the previous tick (3,) [m], in the world/tool frame of the task (x right of the
            endoscope view, y away from it, z up), before motion scaling.
        dyaw: tool yaw increment [rad].
        jaw_closed: the operator wants the jaws closed.
        clutch: the clutch pedal is pressed: the hand moves without moving the robot.
        pedal: the take-over pedal is pressed: switch to manual control at once.
        valid: False when the device dropped out or produced a non-finite reading; the robot then holds.
    """

    dpos: NDArray[np.float64] = field(default_factory=lambda: np.zeros(3))
    dyaw: float = 0.0
    jaw_closed: bool = False
    clutch: bool = False
    pedal: bool = False
    valid: bool = True


@dataclass(frozen=True)
class OperatorContext:
    """What an operator can perceive at a tick (a person sees the endoscope view; a simulated one gets this).

    Attributes:
        time: simulation time since the trial began [s].
        dt: control period [s].
        obs: the environment observation (19,), see ``cosurgeon.envs.peg_transfer.OBS_LAYOUT``.
        mode: the control mode: ``"sup"``, ``"seg-s"``, ``"seg-a"`` or ``"fc"``.
        authority: who currently drives: ``"agent"``, ``"shared"`` or ``"human"`` (from the last arbitration).
        agent_velocity: the agent's commanded tool-tip velocity (3,) [m/s] at the last tick (zeros without agent).
        motion_scale: robot motion per unit of hand motion (dVRK default 0.2).
        target: ``"close"`` or ``"far"``.
        obstacle: ``"none"``, ``"visual"`` or ``"physical"``.
    """

    time: float
    dt: float
    obs: NDArray[np.float32]
    mode: str = "fc"
    authority: str = "human"
    agent_velocity: NDArray[np.float64] = field(default_factory=lambda: np.zeros(3))
    motion_scale: float = 0.2
    target: str = "far"
    obstacle: str = "none"


@runtime_checkable
class Operator(Protocol):
    """A source of human commands."""

    def connect(self) -> None:
        """Open the device (no-op for software operators)."""
        ...

    def disconnect(self) -> None:
        """Close the device."""
        ...

    def reset(self, seed: int | None = None) -> None:
        """Start a new trial (simulated operators draw their per-trial randomness from ``seed``)."""
        ...

    def read(self, context: OperatorContext) -> HumanCommand:
        """The command for this tick."""
        ...


class Connectable:
    """The ``connect()`` / ``disconnect()`` pair of an operator, usable as a context manager (``with op: ...``
    connects, and disconnects on the way out). Here both do nothing, as for a software operator with no device to
    open; a device overrides them (:class:`~cosurgeon.operators.device.BackendDevice`)."""

    def connect(self) -> None:
        """Nothing to open."""

    def disconnect(self) -> None:
        """Nothing to close."""

    def __enter__(self) -> Self:
        self.connect()
        return self

    def __exit__(self, *exc: object) -> None:
        self.disconnect()


class IdleOperator(Connectable):
    """An operator whose hand never moves: no motion, jaws open, no pedals. With it, SUP is the agent alone in the
    shared-control loop (its rate, speed cap and arbitration), which is how an agent is evaluated where it is
    deployed."""

    def reset(self, seed: int | None = None) -> None:
        """Nothing to reset."""

    def read(self, context: OperatorContext) -> HumanCommand:
        """The idle command."""
        return HumanCommand()
