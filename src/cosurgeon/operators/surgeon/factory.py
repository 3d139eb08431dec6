"""Per-participant simulated surgeons: :class:`SurgeonFactory`, the same people with some assumptions changed."""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

from cosurgeon.errors import ConfigError
from cosurgeon.operators.surgeon.params import SurgeonParams
from cosurgeon.operators.surgeon.surgeon import SimulatedSurgeon

__all__ = ["SurgeonFactory"]


@dataclass(frozen=True)
class SurgeonFactory:
    """Makes the simulated surgeon of each participant: the same people (parameters), with some assumptions changed.

    Picklable, so a study can send it to worker processes. The default is the model as documented in
    :mod:`cosurgeon.operators.surgeon`.

    Attributes:
        overrides: ``(field, value)`` pairs replacing participants' :class:`SurgeonParams` (e.g.
            ``(("gain_adaptation", 0.0),)`` for an open-loop surgeon).
        pedal_modes: the modes in which the surgeon uses the take-over pedal.
        scales: ``(field, factor)`` pairs multiplying participants' parameters, applied before ``overrides``; each
            person keeps their own value, scaled (what :mod:`cosurgeon.study.calibration` fits, e.g.
            ``(("planning_time", 3.0),)``). A field may appear more than once; the factors multiply.
    """

    overrides: tuple[tuple[str, float], ...] = ()
    pedal_modes: tuple[str, ...] = ("sup", "seg-s", "seg-a")
    scales: tuple[tuple[str, float], ...] = ()

    def __post_init__(self) -> None:
        names = {f.name for f in fields(SurgeonParams)}
        bad = [k for k, _ in (*self.overrides, *self.scales) if k not in names]
        if bad:
            raise ConfigError(f"unknown SurgeonParams field(s) {bad}; use some of {sorted(names)}")
        neg = [(k, v) for k, v in self.scales if not (math.isfinite(v) and v > 0)]
        if neg:
            raise ConfigError(f"scale factors must be positive finite numbers, got {neg}")

    def params(self, params: SurgeonParams) -> SurgeonParams:
        """The participant's parameters with the scales, then the overrides, applied (validated)."""
        from dataclasses import replace

        if self.scales:
            scaled: dict[str, float] = {}
            for k, v in self.scales:
                scaled[k] = scaled.get(k, float(getattr(params, k))) * float(v)
            params = replace(params, **scaled)  # type: ignore[arg-type]
        return replace(params, **dict(self.overrides)) if self.overrides else params  # type: ignore[arg-type]

    def __call__(self, params: SurgeonParams) -> SimulatedSurgeon:
        """A fresh surgeon for one trial of this participant."""
        return SimulatedSurgeon(self.params(params), pedal_modes=self.pedal_modes)
