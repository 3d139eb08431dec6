"""Operators: where the human command comes from (input devices, recorded logs, simulated surgeons).

- :mod:`~cosurgeon.operators.base`: the interface (:class:`HumanCommand`, :class:`OperatorContext`, :class:`Operator`).
- :mod:`~cosurgeon.operators.replay`: recorded input logs (:class:`InputRecorder`, :class:`ReplayOperator`).
- Devices, each importing its vendor package only in ``connect()``: :mod:`~cosurgeon.operators.keyboard`,
  :mod:`~cosurgeon.operators.gamepad` (pygame), :mod:`~cosurgeon.operators.spacemouse` (pyspacemouse),
  :mod:`~cosurgeon.operators.haptic` (Force Dimension bindings).
- :mod:`~cosurgeon.operators.simulated` (the package :mod:`~cosurgeon.operators.surgeon`, one module per part of the
  model) and :mod:`~cosurgeon.operators.population`: the simulated novice surgeon and its participant distributions
  (loaded on first use: ``SimulatedSurgeon``, ``SurgeonParams``, ``SurgeonPopulation``).
- :mod:`~cosurgeon.operators.motor`: the motor-control maths (minimum jerk, Fitts' law, tremor).
- :mod:`~cosurgeon.operators.registry`: operators by name, for configs and the command line (:func:`make_operator`,
  :func:`device_operator`).
"""

from __future__ import annotations

import importlib
from typing import Any

from cosurgeon.operators.base import HumanCommand, Operator, OperatorContext
from cosurgeon.operators.device import INVALID, DeviceError
from cosurgeon.operators.gamepad import GamepadMap, GamepadOperator
from cosurgeon.operators.haptic import HapticOperator
from cosurgeon.operators.keyboard import KEY_MAP, KeyboardOperator
from cosurgeon.operators.replay import InputLogError, InputRecorder, RecordingOperator, ReplayOperator
from cosurgeon.operators.spacemouse import SpaceMouseMap, SpaceMouseOperator

__all__ = [
    "INVALID",
    "KEY_MAP",
    "DeviceError",
    "GamepadMap",
    "GamepadOperator",
    "HapticOperator",
    "HumanCommand",
    "InputLogError",
    "InputRecorder",
    "KeyboardOperator",
    "Operator",
    "OperatorContext",
    "RecordingOperator",
    "ReplayOperator",
    "SimulatedSurgeon",
    "SpaceMouseMap",
    "SpaceMouseOperator",
    "SurgeonParams",
    "SurgeonPopulation",
]

# The simulated surgeon pulls in the environment (MuJoCo); load it only when asked for.
_LAZY = {
    "SimulatedSurgeon": "cosurgeon.operators.simulated",
    "SurgeonParams": "cosurgeon.operators.simulated",
    "SurgeonPopulation": "cosurgeon.operators.population",
}


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
