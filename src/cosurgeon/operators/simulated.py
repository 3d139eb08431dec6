"""The simulated novice surgeon, where studies, tests and configs import it from.

The model and its parts live in the package :mod:`cosurgeon.operators.surgeon` (its docstring describes the model);
this module re-exports its public names.
"""

from __future__ import annotations

from cosurgeon.operators.surgeon import (
    PHASES,
    Perception,
    SimulatedSurgeon,
    SurgeonFactory,
    SurgeonParams,
    SurgeonStats,
)

__all__ = ["PHASES", "Perception", "SimulatedSurgeon", "SurgeonFactory", "SurgeonParams", "SurgeonStats"]
