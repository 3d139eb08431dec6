"""Operators by name, for configs and the command line: an ``--operator`` spec (:func:`make_operator`) or an input
device (:func:`device_operator`, one of :data:`DEVICES`).

Each operator's module is imported only when asked for: the simulated surgeon pulls in the environment (MuJoCo), and
a device opens its vendor package only in ``connect()``.
"""

from __future__ import annotations

from pathlib import Path

from cosurgeon.errors import ConfigError
from cosurgeon.operators.base import Operator

__all__ = ["DEVICES", "device_operator", "make_operator"]

#: Input devices a person can drive with (``--device``, ``study run --operator``).
DEVICES: tuple[str, ...] = ("keyboard", "gamepad", "spacemouse", "haptic")


def make_operator(spec: str, seed: int = 0) -> Operator:
    """The operator an ``--operator`` spec names.

    Args:
        spec: ``"simulated"`` (a typical novice, :class:`~cosurgeon.operators.simulated.SimulatedSurgeon`),
            ``"population"`` (a participant drawn with ``seed`` from
            :class:`~cosurgeon.operators.population.SurgeonPopulation`), ``"mtm"`` or ``"mtm:<MTM>"`` (a dVRK MTM
            and the foot pedals over ROS 1, :class:`~cosurgeon.operators.mtm.MTMOperator` with
            :func:`~cosurgeon.operators.mtm.mtm_map`: it must be connected, which frees the MTM and turns the
            console's teleoperation off) or the path of an input log (replayed by
            :class:`~cosurgeon.operators.replay.ReplayOperator`).
        seed: the population seed of ``"population"``.

    Raises:
        ConfigError: an ``mtm:`` spec that names no valid MTM.
        InputLogError: the log cannot be read as an input log.
        OSError: the log file cannot be opened.
    """
    from cosurgeon.operators.replay import ReplayOperator

    if spec == "mtm" or spec.startswith("mtm:"):
        from cosurgeon.operators.mtm import MTMOperator, mtm_map

        return MTMOperator(mtm_map(spec))
    if spec in ("simulated", "population"):
        from cosurgeon.operators.population import SurgeonPopulation
        from cosurgeon.operators.simulated import SimulatedSurgeon

        if spec == "simulated":
            return SimulatedSurgeon()
        return SimulatedSurgeon(SurgeonPopulation(seed).sample(1)[0])
    return ReplayOperator(Path(spec))


def device_operator(device: str) -> Operator:
    """A new operator for an input device (one of :data:`DEVICES`, or ``"mtm"``: a dVRK MTMR over ROS 1, as
    ``make_operator("mtm")``); it opens the device in ``connect()``.

    Raises:
        ConfigError: ``device`` is not one of :data:`DEVICES`.
    """
    if device == "keyboard":
        from cosurgeon.operators.keyboard import KeyboardOperator

        return KeyboardOperator()
    if device == "gamepad":
        from cosurgeon.operators.gamepad import GamepadOperator

        return GamepadOperator()
    if device == "spacemouse":
        from cosurgeon.operators.spacemouse import SpaceMouseOperator

        return SpaceMouseOperator()
    if device == "mtm":
        from cosurgeon.operators.mtm import MTMOperator, mtm_map

        return MTMOperator(mtm_map("mtm"))
    if device == "haptic":
        from cosurgeon.operators.haptic import HapticOperator

        return HapticOperator()
    raise ConfigError(f"unknown input device {device!r}; use one of {', '.join(DEVICES)}")
