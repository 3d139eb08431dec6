"""The calibration's free parameters (:data:`KNOBS`), their log-uniform prior, and the surgeon factory they make."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from cosurgeon.errors import ConfigError

if TYPE_CHECKING:
    from cosurgeon.operators.simulated import SurgeonFactory

__all__ = ["KNOBS", "Knob", "factory_for"]


@dataclass(frozen=True)
class Knob:
    """One free parameter: a factor applied to a group of :class:`SurgeonParams` fields.

    Attributes:
        name: the knob's name.
        fields: ``(field, power)`` pairs: the field is multiplied by ``value ** power``.
        low, high: the log-uniform prior's support [dimensionless factor].
        doc: what it means.
    """

    name: str
    fields: tuple[tuple[str, float], ...]
    low: float
    high: float
    doc: str


KNOBS: tuple[Knob, ...] = (
    Knob(
        "pause_scale",
        (("planning_time", 1.0), ("hesitation", 1.0), ("relook_time", 1.0)),
        0.5,
        20.0,
        "cognitive pauses: planning before each phase, hesitating before the jaws, looking again after a miss",
    ),
    Knob(
        "movement_scale",
        (("fitts_a", 1.0), ("fitts_b", 1.0), ("max_hand_speed", -1.0)),
        0.5,
        4.0,
        "duration of every hand movement (Fitts' a and b times it, the peak hand speed divided by it)",
    ),
    Knob(
        "perception_scale",
        (("perception_sd", 1.0), ("yaw_sd", 1.0)),
        0.3,
        3.0,
        "position and angle estimation noise on the endoscope view",
    ),
    Knob("clutch_scale", (("clutch_dwell", 1.0),), 0.5, 10.0, "time spent at each clutch press"),
)
_KNOB_NAMES = tuple(k.name for k in KNOBS)


def _check_theta(theta: Mapping[str, float]) -> dict[str, float]:
    out: dict[str, float] = {}
    for k in KNOBS:
        if k.name not in theta:
            raise ConfigError(f"calibration parameter {k.name!r} is missing; give all of {', '.join(_KNOB_NAMES)}")
        v = theta[k.name]
        if isinstance(v, bool) or not isinstance(v, int | float) or not (math.isfinite(v) and v > 0):
            raise ConfigError(f"calibration parameter {k.name} must be a positive finite factor, got {v!r}")
        out[k.name] = float(v)
    extra = sorted(set(theta) - set(_KNOB_NAMES))
    if extra:
        raise ConfigError(f"unknown calibration parameter(s) {extra}; use {', '.join(_KNOB_NAMES)}")
    return out


def factory_for(theta: Mapping[str, float], base: SurgeonFactory | None = None) -> SurgeonFactory:
    """The surgeon factory of a calibrated population: ``base`` (default the documented model) with the knobs'
    factors added to its ``scales``.

    Raises:
        ConfigError: a knob is missing, unknown, or not a positive finite number.
    """
    from cosurgeon.operators.simulated import SurgeonFactory

    th = _check_theta(theta)
    base = base or SurgeonFactory()
    scales = tuple((f, th[k.name] ** p) for k in KNOBS for f, p in k.fields)
    return dataclasses.replace(base, scales=(*base.scales, *scales))


def _prior_draws(n: int, seed: int) -> np.ndarray:
    """``(n, len(KNOBS))`` draws from the log-uniform prior."""
    rng = np.random.default_rng([int(seed), 7])
    lo = np.log([k.low for k in KNOBS])
    hi = np.log([k.high for k in KNOBS])
    return np.exp(rng.uniform(lo, hi, size=(n, len(KNOBS))))
