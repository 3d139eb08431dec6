"""The parameters of one simulated participant: :class:`SurgeonParams`, validated on construction.

:class:`~cosurgeon.operators.population.SurgeonPopulation` draws them per participant; the model they parametrise is
described in :mod:`cosurgeon.operators.surgeon`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

from cosurgeon.errors import ConfigError

__all__ = ["SurgeonParams"]


@dataclass(frozen=True)
class SurgeonParams:
    """One simulated participant. Defaults are a typical novice (mid-range of
    :class:`~cosurgeon.operators.population.SurgeonPopulation`'s distributions, where the sources are cited).
    Lengths are hand-level unless marked *tool*. Each field's source, or its "assumption" mark, is in
    :mod:`cosurgeon.study.sources` (docs/parameters.md)."""

    reaction_time: float = 0.25
    """Visual reaction time before each decision [s]."""
    fitts_a: float = 0.2
    """Fitts' law intercept [s]."""
    fitts_b: float = 0.25
    """Fitts' law slope [s/bit]."""
    max_hand_speed: float = 0.2
    """Peak hand speed of a sub-movement [m/s]."""
    tremor_rms: float = 120e-6
    """Tremor RMS amplitude per axis at the hand [m]."""
    tremor_hz: float = 10.0
    """Tremor centre frequency [Hz], in 8-12 Hz."""
    noise_cv: float = 0.1
    """Signal-dependent noise: velocity-noise SD per unit of planned speed [-]."""
    noise_tau: float = 0.08
    """Correlation time of the motor noise [s]. Assumption (:mod:`cosurgeon.study.sources`)."""
    perception_sd: float = 0.002
    """SD of the perceived-target offset across the view, *tool* space [m]."""
    depth_factor: float = 2.0
    """Depth (along the view) SD over lateral SD [-]."""
    occlusion_factor: float = 2.5
    """Goal offset multiplier when the visual obstacle hides the close peg [-]."""
    perception_residual: float = 0.25
    """Fraction of the offset left when the tool touches its target [-]."""
    perception_range: float = 0.03
    """Tool-target distance beyond which the whole offset applies, *tool* [m].
    Assumption (:mod:`cosurgeon.study.sources`)."""
    relook_factor: float = 0.6
    """Offset scale after a miss, relative to the previous look [-]. Assumption (:mod:`cosurgeon.study.sources`)."""
    yaw_sd: float = math.radians(3.0)
    """SD of the perceived block yaw [rad]."""
    tolerance: float = 0.001
    """Distance at which a precise waypoint counts as reached, *tool* [m]."""
    via_tolerance: float = 0.004
    """Distance at which a via-point counts as passed, *tool* [m]. Assumption (:mod:`cosurgeon.study.sources`)."""
    yaw_tolerance: float = math.radians(6.0)
    """Yaw error accepted before descending onto the tab [rad]. Assumption (:mod:`cosurgeon.study.sources`)."""
    max_wrist_rate: float = 1.0
    """Peak yaw rate of the wrist [rad/s]. Assumption (:mod:`cosurgeon.study.sources`)."""
    max_attempts: int = 4
    """Sub-movements at one waypoint before settling or looking again. Assumption (:mod:`cosurgeon.study.sources`)."""
    workspace_radius: float = 0.12
    """Radius of the hand workspace around home [m]."""
    recentre_fraction: float = 0.5
    """Where the clutched hand goes: this fraction of the radius behind home, along the coming movement [-]."""
    min_stroke_fraction: float = 0.3
    """Clutch when a stroke cut at the workspace boundary is shorter than this fraction of the radius [-].
    Assumption (:mod:`cosurgeon.study.sources`)."""
    clutch_dwell: float = 0.15
    """Clutch held still before and after a re-centring move [s]. Assumption, scaled by the calibration's
    ``clutch_scale`` (:mod:`cosurgeon.study.sources`)."""
    sup_angle: float = math.radians(50.0)
    """Direction disagreement that counts as the agent going astray [rad]."""
    sup_deviation: float = 0.015
    """Tool distance from the intended path that counts as astray, *tool* [m]."""
    sup_lookahead: float = 0.6
    """How far ahead the agent's motion is extrapolated to foresee an obstacle hit [s].
    Assumption (:mod:`cosurgeon.study.sources`)."""
    sup_patience: float = 2.0
    """How long a stalled agent is tolerated [s]."""
    takeover_distance: float = 0.02
    """Distance to the target under which the surgeon acts itself in SEG modes, *tool* [m]."""
    pedal_probability: float = 0.5
    """Probability, per trial, of pressing the take-over pedal when the SEG-A agent heads into the obstacle [-]."""
    pedal_hold: float = 0.3
    """How long the pedal is pressed [s]. Assumption (:mod:`cosurgeon.study.sources`)."""
    obstacle_margin: float = 0.009
    """Clearance planned around the physical obstacle, *tool* [m] (the scripted expert's)."""
    planning_time: float = 0.9
    """Pause to plan before moving in each new task phase [s] (0: none)."""
    hesitation: float = 0.6
    """Extra dwell before closing or opening the jaws on the block [s] (0: none)."""
    relook_time: float = 1.25
    """Time to look again after a missed grasp or placement [s] (0: none)."""
    gain_adaptation: float = 0.5
    """How fast the surgeon's estimate of the tool-per-hand gain follows what it sees, per sub-movement, in [0, 1]
    (0: open loop, it plans with the nominal motion scale and never notices the agent or eq. (1)'s gain)."""
    pedal_after: int = 3
    """Interventions in a row that the tool does not follow (it moves under half the planned way) before a willing
    surgeon presses the take-over pedal in SUP or SEG-S. Assumption (:mod:`cosurgeon.study.sources`)."""
    reluctant_pedal_s: float = 30.0
    """A surgeon unwilling to take over this trial still presses the pedal once it has been stuck this long [s]:
    interventions not followed (SUP, SEG-S), or the agent heading astray (SEG-A). Assumption: nobody waits forever."""

    def __post_init__(self) -> None:
        positive = (
            "reaction_time",
            "fitts_b",
            "max_hand_speed",
            "tremor_hz",
            "noise_tau",
            "depth_factor",
            "occlusion_factor",
            "perception_range",
            "relook_factor",
            "tolerance",
            "via_tolerance",
            "yaw_tolerance",
            "max_wrist_rate",
            "workspace_radius",
            "sup_angle",
            "sup_deviation",
            "sup_lookahead",
            "sup_patience",
            "takeover_distance",
            "pedal_hold",
            "reluctant_pedal_s",
        )
        non_negative = (
            "fitts_a",
            "tremor_rms",
            "noise_cv",
            "perception_sd",
            "yaw_sd",
            "clutch_dwell",
            "planning_time",
            "hesitation",
            "relook_time",
        )
        for f in fields(self):
            v = getattr(self, f.name)
            if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
                raise ConfigError(f"SurgeonParams.{f.name} must be a finite number, got {v!r}")
        for name in positive:
            if getattr(self, name) <= 0:
                raise ConfigError(f"SurgeonParams.{name} must be > 0, got {getattr(self, name)!r}")
        for name in non_negative:
            if getattr(self, name) < 0:
                raise ConfigError(f"SurgeonParams.{name} must be >= 0, got {getattr(self, name)!r}")
        for name in (
            "perception_residual",
            "pedal_probability",
            "recentre_fraction",
            "min_stroke_fraction",
            "gain_adaptation",
        ):
            if not 0.0 <= getattr(self, name) <= 1.0:
                raise ConfigError(f"SurgeonParams.{name} must be in [0, 1], got {getattr(self, name)!r}")
        if not 8.0 <= self.tremor_hz <= 12.0:
            raise ConfigError(f"SurgeonParams.tremor_hz must be in the 8-12 Hz tremor band, got {self.tremor_hz!r}")
        if self.relook_factor > 1.0:
            raise ConfigError(f"SurgeonParams.relook_factor must be in (0, 1], got {self.relook_factor!r}")
        if not isinstance(self.max_attempts, int) or self.max_attempts < 1:
            raise ConfigError(f"SurgeonParams.max_attempts must be an integer >= 1, got {self.max_attempts!r}")
        if not isinstance(self.pedal_after, int) or self.pedal_after < 1:
            raise ConfigError(f"SurgeonParams.pedal_after must be an integer >= 1, got {self.pedal_after!r}")
