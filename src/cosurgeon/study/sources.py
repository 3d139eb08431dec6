"""Where every parameter of the model comes from: a source, an assumption, a calibration or another part of the code.

:func:`parameter_sources` lists one :class:`ParameterSource` per field of the simulated person
(:class:`~cosurgeon.operators.simulated.SurgeonParams`, :class:`~cosurgeon.operators.simulated.SurgeonFactory`), per
population distribution (:data:`~cosurgeon.operators.population.DISTRIBUTIONS`,
:data:`~cosurgeon.operators.population.TIMING_DISTRIBUTIONS`), per field of the controller
(:class:`~cosurgeon.control.controller.SharedControlConfig` and its
:class:`~cosurgeon.control.deviation.DeviationConfig`) and per calibration knob's prior
(:data:`~cosurgeon.study.calibration.knobs.KNOBS`). The values are read from the code when it is called (the
dataclasses' defaults, the distributions' and knobs' own numbers); only the kind, the unit and the basis are written
here. :func:`markdown` renders them as ``docs/parameters.md`` (``scripts/parameter-table.py`` writes it, ``--check``
compares). A test checks that every field and every knob has exactly one entry, so a new parameter without a basis
fails it.

The kinds (:data:`KINDS`):

- ``source``: the value, or the range it is drawn from, is stated in the paper or in a published reference, cited;
- ``assumption``: no source gives it; the basis says why this value and what it affects;
- ``calibrated``: each participant's value is multiplied by a calibration knob fitted to the paper's manual-control
  (FC) numbers (:mod:`cosurgeon.study.calibration`); the basis is that of the value before the factor;
- ``derived``: the value is fixed by another part of the code (named); where that part is itself an assumption, the
  basis says so.

This module is not one of the model's sources (:data:`~cosurgeon.study.fingerprint.MODEL_SOURCES`): editing a basis
does not change the model's fingerprint.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any, Literal, NamedTuple, get_args

from cosurgeon.errors import ConfigError

__all__ = ["GROUPS", "KINDS", "Kind", "ParameterSource", "coverage", "markdown", "parameter_sources"]

Kind = Literal["source", "assumption", "calibrated", "derived"]
KINDS: tuple[str, ...] = get_args(Kind)


@dataclass(frozen=True)
class ParameterSource:
    """One parameter and where its value comes from.

    Attributes:
        group: the table it belongs to (one of :data:`GROUPS`).
        name: the field, distribution or knob.
        value: its value as text, read from the code.
        unit: its unit (``-`` for a pure number, ``text`` for a choice).
        kind: one of :data:`KINDS`.
        basis: the citation (the paper's section, table or words; a published reference), or for an assumption why
            this value and what it affects.
        knob: the calibration knob that scales it (``calibrated`` entries only, else ``""``).
    """

    group: str
    name: str
    value: str
    unit: str
    kind: Kind
    basis: str
    knob: str = ""


class _Note(NamedTuple):
    unit: str
    kind: Kind
    basis: str
    knob: str = ""


def _a(unit: str, basis: str) -> _Note:
    return _Note(unit, "assumption", "Assumption: " + basis)


def _s(unit: str, basis: str) -> _Note:
    return _Note(unit, "source", basis)


def _c(unit: str, knob: str, basis: str) -> _Note:
    return _Note(unit, "calibrated", f"Scaled by `{knob}` per calibrated population. Before it: {basis}", knob)


def _d(unit: str, basis: str) -> _Note:
    return _Note(unit, "derived", basis)


_PAPER = "the paper"
_POP = "drawn per participant (population table); the default lies in that range"
_TIMING = "D'Angelo et al. 2015 (idle time falls with experience; open surgery) give the form, not a size"

SURGEON_PARAMS: dict[str, _Note] = {
    "reaction_time": _s(
        "s",
        f"Simple visual reaction time of young adults, 0.2-0.3 s (Welford 1980; Woods et al. 2015, "
        f"mean about 0.23 s); {_POP}.",
    ),
    "fitts_a": _c(
        "s", "movement_scale", f"Fitts' law (Fitts 1954) intercept of hand pointing, 0-0.3 s (MacKenzie 1992); {_POP}."
    ),
    "fitts_b": _c(
        "s/bit",
        "movement_scale",
        f"Fitts' law slope of hand pointing 0.1-0.3 s/bit (MacKenzie 1992), about "
        f"0.35 s/bit with a teleoperated replica master (Draper et al. 1999); "
        f"{_POP}.",
    ),
    "max_hand_speed": _c(
        "m/s",
        "movement_scale",
        f"an assumption: a careful novice on a master console, below the 0.5-1 m/s of ballistic hand moves; {_POP}.",
    ),
    "tremor_rms": _s(
        "m",
        "Physiological tremor of tens to a few hundred micrometres at the hand (Elble & Koller 1990), "
        "about 100 um RMS at a hand-held microsurgical instrument (Singh & Riviere 2002); drawn "
        "log-uniform (population table), the default near its geometric centre.",
    ),
    "tremor_hz": _s("Hz", f"Physiological tremor band 8-12 Hz (Elble & Koller 1990); {_POP}."),
    "noise_cv": _a(
        "-",
        "the form, noise SD proportional to the command, is Harris & Wolpert 1998; the size gives "
        f"endpoint errors of a few per cent of the amplitude (cf. van Beers et al. 2004); {_POP}.",
    ),
    "noise_tau": _a(
        "s",
        "no measured correlation time for this setting; 80 ms makes the signal-dependent noise a drift "
        "within one sub-movement (hundreds of ms) rather than white jitter, which the 3.5 Hz tremor "
        "filter would remove. Sets how far the noise carries the hand off its plan.",
    ),
    "perception_sd": _c(
        "m",
        "perception_scale",
        "an assumption: novice position errors of a few mm on a monocular "
        f"endoscope view (no data for this setting); {_POP}.",
    ),
    "depth_factor": _a("-", f"a monocular view is poorer in depth than across it (no data for this setting); {_POP}."),
    "occlusion_factor": _a(
        "-", f"the close peg hidden by the visual obstacle (III-A) is seen worse (no data for how much); {_POP}."
    ),
    "perception_residual": _a(
        "-",
        "with the tool beside its target both are seen together, so most of the offset "
        f"goes (no data for how much); {_POP}.",
    ),
    "perception_range": _a(
        "m",
        "the offset starts shrinking within 30 mm of the target, about two block widths (the "
        "block is 14 mm), where tool and target share the view; sets how late the surgeon's "
        "aim improves on the approach.",
    ),
    "relook_factor": _a(
        "-",
        "a second look after a miss is more careful; 0.6 shrinks the offset to about a third in two "
        "looks. Sets how many misses a noisy surgeon makes in a row.",
    ),
    "yaw_sd": _c("rad", "perception_scale", f"an assumption: a few degrees of error judging the block's yaw; {_POP}."),
    "tolerance": _a(
        "m",
        "aim a little finer than the task's own tolerances (the 3 mm grasp tab, the 2 mm clearance of "
        f"the hole on the peg); {_POP}.",
    ),
    "via_tolerance": _a(
        "m",
        "a via-point (around the obstacle, above the peg) needs no precision; 4 mm, four times the "
        "aiming tolerance, lets the surgeon turn without a correction there. Sets the number of "
        "sub-movements per transfer.",
    ),
    "yaw_tolerance": _a(
        "rad",
        "the surgeon descends once the yaw is within 6 degrees of the tab's, twice the default "
        "yaw perception SD and looser than the scripted expert's 4 degrees; sets how often a "
        "grasp is tried with the jaws askew.",
    ),
    "max_wrist_rate": _a(
        "rad/s",
        "a leisurely wrist roll of about 57 deg/s, below the tool's own limit "
        "(`SharedControlConfig.max_yaw_rate`, 90 deg/s); sets the duration of yaw-only "
        "sub-movements.",
    ),
    "max_attempts": _a(
        "-",
        "after four corrective sub-movements at one waypoint a person settles for it or looks "
        "again instead of correcting forever; sets when a stuck approach is re-planned.",
    ),
    "workspace_radius": _a("m", f"the comfortable part of the dVRK MTM workspace around the rest pose; {_POP}."),
    "recentre_fraction": _a("-", f"the clutched hand goes back past home so that the next stroke is long; {_POP}."),
    "min_stroke_fraction": _a(
        "-",
        "a stroke cut at the workspace boundary to under 30 % of the radius (36 mm of hand, "
        "7 mm of tool at scale 0.2) is not worth making; sets how often the surgeon "
        "clutches.",
    ),
    "clutch_dwell": _c(
        "s",
        "clutch_scale",
        "an assumption: a short hold of the clutch pedal before and after each "
        "re-centring move; the paper measures clutch time (Fig. 6(c)) but not "
        "its parts.",
    ),
    "sup_angle": _a("rad", f"supervision threshold of a novice (no data); {_POP}."),
    "sup_deviation": _a("m", f"supervision threshold of a novice (no data); {_POP}."),
    "sup_lookahead": _a(
        "s",
        "0.6 s, a little over two reaction times, of the agent's motion extrapolated; sets how "
        "early the surgeon intervenes at the physical obstacle in SUP and presses the pedal in "
        "SEG-A.",
    ),
    "sup_patience": _a("s", f"how long a novice tolerates a stalled agent (no data); {_POP}."),
    "takeover_distance": _a(
        "m",
        "the paper's SEG modes switch to the human 'when in close range to the target' "
        f"(II-C) without a distance; {_POP}.",
    ),
    "pedal_probability": _a("-", f"take-over propensity of a novice (no data); {_POP}."),
    "pedal_hold": _a(
        "s",
        "a deliberate foot press; the controller latches the take-over on the press (docs/"
        "shared-control.md), so only its onset matters to the trial.",
    ),
    "obstacle_margin": _d(
        "m",
        "The scripted expert's clearance around the physical obstacle "
        "(`ExpertConfig.obstacle_margin`), so the surgeon plans the expert's route around it.",
    ),
    "planning_time": _c("s", "pause_scale", f"{_TIMING}; the size is an assumption; {_POP}."),
    "hesitation": _c("s", "pause_scale", f"{_TIMING}; the size is an assumption; {_POP}."),
    "relook_time": _c("s", "pause_scale", f"an assumption (time to look again after a miss); {_POP}."),
    "gain_adaptation": _a(
        "-",
        "people learn a changed visuomotor gain quickly (Krakauer et al. 2000) — the form; the "
        f"rate per sub-movement is an assumption; {_POP}.",
    ),
    "pedal_after": _a(
        "-",
        "three interventions in a row that the tool does not follow convince a willing surgeon the "
        "agent is fighting it; sets when SUP and SEG-S trials are taken over.",
    ),
    "reluctant_pedal_s": _a(
        "s",
        "nobody waits forever: an unwilling surgeon still takes over after 30 s stuck (for "
        "scale: the paper's mean dVRK FC trial took 92.1 s, IV-B).",
    ),
}

SURGEON_FACTORY: dict[str, _Note] = {
    "overrides": _d(
        "-",
        "Empty: the model as documented (`cosurgeon.operators.surgeon`); ablations and the "
        "prediction variants set fields here.",
    ),
    "pedal_modes": _s(
        "text",
        "The paper: 'we allow the operator to switch back to manual by pressing a pedal' "
        "(III-A, the dVRK study: SUP, SEG-A). The paper names no pedal in the simulation "
        "study (SUP, SEG-S); its use in SEG-S is an assumption.",
    ),
    "scales": _d(
        "-",
        "Empty: the documented population; a calibrated population's factory gets the knobs' factors "
        "here (`cosurgeon.study.calibration.factory_for`).",
    ),
}

POPULATION: dict[str, _Note] = {
    "reaction_time": _s(
        "s",
        "Simple visual reaction time of young adults, 0.2-0.3 s (Welford 1980, 'Choice reaction "
        "time: basic concepts'; Woods et al. 2015, Front. Hum. Neurosci., mean about 0.23 s).",
    ),
    "fitts_a": _c(
        "s", "movement_scale", "Fitts' law intercept of hand pointing, 0-0.3 s (MacKenzie 1992, HCI review)."
    ),
    "fitts_b": _c(
        "s/bit",
        "movement_scale",
        "Fitts' law slope of hand pointing, 0.1-0.3 s/bit (MacKenzie 1992); "
        "teleoperation is slower, about 2.9 bit/s (b about 0.35 s/bit) with a "
        "replica master (Draper, Jared & Noakes 1999).",
    ),
    "max_hand_speed": _c(
        "m/s",
        "movement_scale",
        "an assumption: careful novice hand speeds on a master console; ballistic hand moves reach 0.5-1 m/s.",
    ),
    "tremor_rms": _s(
        "m",
        "Physiological tremor, tens to a few hundred micrometres at the hand (Elble & Koller 1990, "
        "'Tremor'), about 100 um RMS at a hand-held microsurgical instrument (Singh & Riviere 2002).",
    ),
    "tremor_hz": _s("Hz", "Physiological tremor band, 8-12 Hz (Elble & Koller 1990)."),
    "noise_cv": _a(
        "-",
        "the form, SD proportional to the motor command, is Harris & Wolpert 1998 (Nature); the "
        "coefficient gives endpoint errors of a few per cent of the amplitude (cf. van Beers et al. "
        "2004).",
    ),
    "perception_sd": _c(
        "m",
        "perception_scale",
        "an assumption (no data for this setting): novice position errors of a few mm on a monocular endoscope view.",
    ),
    "depth_factor": _a("-", "monocular depth is worse than lateral position (no data for this setting)."),
    "occlusion_factor": _a("-", "the close peg hidden by the visual obstacle is seen worse (no data)."),
    "perception_residual": _a("-", "with the tool beside its target, most of the offset goes (no data)."),
    "yaw_sd": _c("rad", "perception_scale", "an assumption (no data): a few degrees of yaw error."),
    "tolerance": _a("m", "aim a little finer than the task's own tolerances (3 mm tab, 2 mm hole clearance)."),
    "workspace_radius": _a(
        "m", "the comfortable part of the dVRK MTM workspace, a 0.10-0.15 m radius around the rest pose."
    ),
    "recentre_fraction": _a("-", "where in the workspace a novice re-centres the hand (no data)."),
    "sup_angle": _a("rad", "supervision threshold of a novice (no data)."),
    "sup_deviation": _a("m", "supervision threshold of a novice (no data)."),
    "sup_patience": _a("s", "supervision patience of a novice (no data)."),
    "takeover_distance": _a("m", "the paper's 'close range to the target' (II-C) has no number."),
    "pedal_probability": _a("-", "take-over propensity of a novice (no data)."),
    "planning_time": _c("s", "pause_scale", f"{_TIMING}; the sizes are assumptions, to be calibrated on FC data."),
    "hesitation": _c("s", "pause_scale", f"{_TIMING}; the sizes are assumptions, to be calibrated on FC data."),
    "relook_time": _c("s", "pause_scale", "an assumption: time to look again after a miss (no data)."),
    "gain_adaptation": _a(
        "-",
        "people learn a changed visuomotor gain quickly and generalise it (Krakauer, Pine, "
        "Ghilardi & Ghez 2000, J. Neurosci. 20(23):8916) — the form; the rate per "
        "sub-movement, 0.3-0.7, is an assumption.",
    ),
}

CONTROLLER: dict[str, _Note] = {
    "control_dt": _a(
        "s",
        "the paper gives no control rate; 50 Hz is a whole multiple of the 4 ms physics step and "
        "fast next to voluntary motion (below 2 Hz). Agents trained at 10 Hz lose success at it "
        "(docs/learning.md).",
    ),
    "time_limit": _a(
        "s",
        "a fallback for single trials (`cosurgeon trial`); each study protocol sets its own, from "
        "the paper's FC times (600 s, 300 s; docs/study.md).",
    ),
    "max_speed": _d(
        "m/s",
        "The training environment's `max_speed` (`cosurgeon/PegTransfer-v0`, docs/environment.md): "
        "the agents' actions are fractions of it. That value is itself an assumption (5 mm per "
        "10 Hz step).",
    ),
    "max_yaw_rate": _d(
        "rad/s",
        "The training environment's `max_yaw_rate` (docs/environment.md), the agents' yaw "
        "action scale; itself an assumption.",
    ),
    "motion_scale": _s(
        "-",
        "The dVRK's default PSM teleoperation scale, 0.2 (sawIntuitiveResearchKit, "
        "`mtsIntuitiveResearchKit::TeleOperationPSMScale`; the console's `teleop/scale`).",
    ),
    "d_min": _a(
        "m",
        "the paper's eq. (2) names D_min without a value ('slight trembling will not affect the "
        "agent's task', II-B). Over D_min 2-10 mm and D_max 10-40 mm SUP's success did not change and a "
        "wider band asked less of the human; 5-20 mm lies in the middle (docs/shared-control.md).",
    ),
    "d_max": _a(
        "m",
        "the paper's eq. (2) names D_max without a value (beyond it 'the human receives full "
        "control priority', II-B); measured with D_min above (docs/shared-control.md). Sets how far the "
        "human must pull the tool off the agent's path to steer alone.",
    ),
    "arbiter": _s("text", "The paper's priority law, eqs. (1)-(2) (II-B); the other laws are ablations."),
    "arbiter_alpha": _a(
        "-",
        "an equal share for the `fixed` arbiter (constant-alpha policy blending, Dragan & "
        "Srinivasa 2013), an ablation only; the default arbiter ignores it.",
    ),
    "near_radius": _a(
        "m",
        "the paper's SEG modes hand over 'when in close range to the target' (II-C) without a "
        "distance; 20 mm, a little over the block's 14 mm width, sets where the operator takes over "
        "in SEG-S and SEG-A.",
    ),
    "near_exit_radius": _a(
        "m",
        "hysteresis of 10 mm on the hand-over: without it a SEG-A trial chattered on the "
        "20 mm circle for 240 s (measured, docs/study.md).",
    ),
    "dropout_abort_s": _a("s", "a safety rule: a device silent for a second is treated as lost (docs/dvrk.md)."),
    "tremor_filter": _a(
        "text",
        "the paper's controller 'filters tremors' (II-C) without saying how; a Butterworth "
        "low-pass (order 3, 3.5 Hz) attenuates the 8-12 Hz tremor band (Elble & Koller 1990) "
        "by at least 21.5 dB with about 92 ms of delay at 1 Hz (`cosurgeon.control.tremor`).",
    ),
    "jaw_rule": _a(
        "text",
        "Table I blends the tool's motion, but a jaw is open or closed: whoever asked for a change "
        "last commands it, so either can grasp or release (docs/shared-control.md).",
    ),
    "seg_jaw": _s(
        "text",
        "The paper (III-A): in segmented control 'during movements towards targets' the agent does 'the approach "
        "and repositioning of the block'; 'when in close range to the target' the human 'performs the necessary "
        "physical interactions. This corresponds to picking up and placing down the block'. So the jaw is the "
        "operator's near the target and held during a movement (model r6; r4-r5 gave it to the operator throughout).",
    ),
    "yaw_rule": _a(
        "text",
        "Table I says 'operator + agent' for the tool; the yaw is blended by eq. (1) like the "
        "translation (the paper does not treat the wrist separately).",
    ),
    "clutch_pauses": _s(
        "-",
        "The paper: in SUP and SEG-A 'the clutch served as a pause to observe the environment "
        "or make quick adjustments' (V).",
    ),
    "deviation": _d("-", "`DeviationConfig()`: its fields are in the next table."),
}

DEVIATION: dict[str, _Note] = {
    "horizon_s": _a(
        "s",
        "the paper measures D to 'the path generated by the agent' (II-B) without a length; 4 s "
        "at the agent's 50 mm/s is 200 mm, twice the 100 mm to the far peg. Longer rollouts cost "
        "planning time (docs/shared-control.md).",
    ),
    "idle_regenerate_s": _a(
        "s",
        "once the operator has corrected the tool and let go for a second, the agent plans "
        "anew from where the tool is, so the correction is kept.",
    ),
    "idle_speed": _a(
        "m/s",
        "2 mm/s of (scaled, filtered) human command counts as idle; sets when `idle_regenerate_s` starts counting.",
    ),
    "regenerate_at_end": _a(
        "-",
        "without it a stage longer than the horizon left the tool past the path's end and "
        "the agent's weight went to 0 (measured, docs/shared-control.md).",
    ),
    "end_margin": _a(
        "m",
        "the tool is at a path's end once its closest path point lies within 2 mm of the path's "
        "length; sets when a horizon-cut path is re-planned.",
    ),
}

_NO_RATIONALE = "Assumption; no rationale was recorded with this prior."
_KNOB_BASIS: dict[str, str] = {
    "pause_scale": f"{_NO_RATIONALE} The pauses' sizes have no source (D'Angelo et al. 2015 give only the form), and "
    "the range reaches far upwards: the documented model's FC trial took 38 s against the paper's 92.1 s "
    "(docs/shared-control.md); the dVRK fit's median (r3) is 8.1 (docs/study.md).",
    "movement_scale": f"{_NO_RATIONALE} The documented Fitts' a and b are those of hand pointing (MacKenzie 1992); "
    "teleoperation is slower (Draper et al. 1999), hence more room upwards than downwards. The simulation study's "
    "per-transfer reading piles up at its top (docs/study.md).",
    "perception_scale": f"{_NO_RATIONALE} The perception noise itself has no source for this setting; the range is "
    "about symmetric (in log) around the documented model. The simulation study's block-total posterior presses "
    "against its top (docs/study.md).",
    "clutch_scale": f"{_NO_RATIONALE} The paper reports clutch time (Fig. 6(c)) but not the time per press, so the "
    "dwell's size is free, with more room upwards.",
}


def _text(value: Any, unit: str) -> str:
    """A value as the table shows it: numbers to 6 significant digits, angles also in degrees."""
    if isinstance(value, bool | str):
        return str(value)
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        text = f"{value:.6g}"
        return f"{text} ({math.degrees(value):.4g} deg)" if unit.startswith("rad") else text
    if isinstance(value, tuple):
        return "(" + ", ".join(_text(v, "") for v in value) + ")"
    if dataclasses.is_dataclass(value):
        return f"{type(value).__name__}()"
    return repr(value)


def _defaults(cls: type[Any]) -> dict[str, Any]:
    obj = cls()
    return {f.name: getattr(obj, f.name) for f in dataclasses.fields(obj)}


def _surgeon_params() -> dict[str, str]:
    from cosurgeon.operators.simulated import SurgeonParams

    return {
        k: _text(v, SURGEON_PARAMS[k].unit if k in SURGEON_PARAMS else "") for k, v in _defaults(SurgeonParams).items()
    }


def _surgeon_factory() -> dict[str, str]:
    from cosurgeon.operators.simulated import SurgeonFactory

    return {k: _text(v, "") for k, v in _defaults(SurgeonFactory).items()}


def _population() -> dict[str, str]:
    from cosurgeon.operators.population import DISTRIBUTIONS, TIMING_DISTRIBUTIONS

    out: dict[str, str] = {}
    for d in (*DISTRIBUTIONS, *TIMING_DISTRIBUTIONS):
        unit = POPULATION[d.name].unit if d.name in POPULATION else ""
        if d.kind == "normal":
            out[d.name] = f"normal({_text(d.a, '')}, {_text(d.b, '')}) in [{_text(d.low, '')}, {_text(d.high, '')}]"
        else:
            out[d.name] = f"{d.kind} [{_text(d.a, '')}, {_text(d.b, '')}]"
        if unit.startswith("rad"):
            out[d.name] += f" ({math.degrees(d.low):.4g}-{math.degrees(d.high):.4g} deg)"
    return out


def _controller() -> dict[str, str]:
    from cosurgeon.control.controller import SharedControlConfig

    return {
        k: _text(v, CONTROLLER[k].unit if k in CONTROLLER else "") for k, v in _defaults(SharedControlConfig).items()
    }


def _deviation() -> dict[str, str]:
    from cosurgeon.control.controller import SharedControlConfig

    dev = SharedControlConfig().deviation
    return {f.name: _text(getattr(dev, f.name), "") for f in dataclasses.fields(dev)}


def _knobs() -> dict[str, str]:
    from cosurgeon.study.calibration.knobs import KNOBS

    return {k.name: f"log-uniform [{_text(k.low, '')}, {_text(k.high, '')}]" for k in KNOBS}


def _knob_notes() -> dict[str, _Note]:
    from cosurgeon.operators.simulated import SurgeonParams
    from cosurgeon.study.calibration.knobs import KNOBS

    base = SurgeonParams()
    out: dict[str, _Note] = {}
    for k in KNOBS:
        spans = []
        for f, p in k.fields:
            lo, hi = sorted((getattr(base, f) * k.low**p, getattr(base, f) * k.high**p))
            unit = SURGEON_PARAMS[f].unit if f in SURGEON_PARAMS else ""
            power = "" if p == 1.0 else f" (power {p:g})"
            spans.append(f"`{f}`{power} {_text(lo, unit)} to {_text(hi, unit)} {unit}")
        basis = _KNOB_BASIS.get(k.name, "")
        text = f"{basis} It scales {k.doc}; at its bounds the defaults become: {', '.join(spans)}."
        out[k.name] = _Note("factor", "assumption", text if basis else "")
    return out


class _Group(NamedTuple):
    name: str
    title: str
    values: Callable[[], dict[str, str]]  # name -> value as text, read from the code
    notes: Callable[[], Mapping[str, _Note]]


#: The tables, in order: (name, title, the code's values, the notes).
GROUPS: tuple[_Group, ...] = (
    _Group("SurgeonParams", "The simulated participant (`cosurgeon.operators.simulated.SurgeonParams`, defaults)",
           _surgeon_params, lambda: SURGEON_PARAMS),
    _Group("SurgeonFactory", "The surgeon factory (`cosurgeon.operators.simulated.SurgeonFactory`, defaults)",
           _surgeon_factory, lambda: SURGEON_FACTORY),
    _Group("population", "Per-participant distributions (`cosurgeon.operators.population`, DISTRIBUTIONS and "
           "TIMING_DISTRIBUTIONS)", _population, lambda: POPULATION),
    _Group("SharedControlConfig", "The shared controller (`cosurgeon.control.controller.SharedControlConfig`, "
           "defaults)", _controller, lambda: CONTROLLER),
    _Group("DeviationConfig", "The reference path (`cosurgeon.control.deviation.DeviationConfig`, "
           "`SharedControlConfig().deviation`)", _deviation, lambda: DEVIATION),
    _Group("KNOBS", "The calibration's priors (`cosurgeon.study.calibration.knobs.KNOBS`, log-uniform factors)",
           _knobs, _knob_notes),
)  # fmt: skip


def coverage() -> dict[str, tuple[list[str], list[str]]]:
    """Per group: the parameters in the code without an entry here, and the entries naming no parameter."""
    out: dict[str, tuple[list[str], list[str]]] = {}
    for g in GROUPS:
        names, notes = g.values(), g.notes()
        out[g.name] = ([n for n in names if n not in notes], [n for n in notes if n not in names])
    return out


def parameter_sources() -> tuple[ParameterSource, ...]:
    """Every parameter with its value (read from the code now), unit, kind and basis, in table order.

    Raises:
        ConfigError: a parameter of the code has no entry in this module, or an entry names no parameter; add or
            remove it in :mod:`cosurgeon.study.sources`.
    """
    bad = {g: c for g, c in coverage().items() if c[0] or c[1]}
    if bad:
        lines = "; ".join(f"{g}: without a basis {c[0]}, not in the code {c[1]}" for g, c in bad.items())
        raise ConfigError(f"parameter sources out of date ({lines}); edit cosurgeon/study/sources.py")
    out: list[ParameterSource] = []
    for g in GROUPS:
        notes = g.notes()
        for name, value in g.values().items():
            n = notes[name]
            out.append(ParameterSource(g.name, name, value, n.unit, n.kind, n.basis, n.knob))
    return tuple(out)


_INTRO = """\
# Parameters and their sources

Every parameter of the simulated participants, the shared controller and the calibration's priors, with where its
value comes from. Generated from the code by `scripts/parameter-table.py` (`cosurgeon.study.sources`): the values are
read from the defaults, the distributions and the knobs themselves, so the table cannot disagree with the code; a
test fails when a parameter has no entry or this file is out of date.

Kinds:

- **source**: the value, or the range it is drawn from, is stated in the paper or in a published reference, cited.
- **assumption**: no source gives it; the basis says why this value and what it affects.
- **calibrated**: each participant's value is multiplied by a calibration knob (named) fitted to the paper's
  manual-control (FC) numbers only ([study.md](study.md#calibration-predictions-and-power)); the basis is that of the
  value before the factor.
- **derived**: the value is fixed by another part of the code (named); where that part is an assumption, it says so.

A study draws each participant's own values of the parameters in the population table; their `SurgeonParams`
defaults lie within those ranges (a test checks it).
"""


def _cell(text: str) -> str:
    return text.replace("|", "\\|").replace("\n", " ")


def markdown(sources: tuple[ParameterSource, ...] | None = None) -> str:
    """``docs/parameters.md``: the intro, a count per kind, then one table per group."""
    rows = parameter_sources() if sources is None else sources
    counts = {k: sum(r.kind == k for r in rows) for k in KINDS}
    lines = [_INTRO, "Counts: " + ", ".join(f"{counts[k]} {k}" for k in KINDS) + f" ({len(rows)} in all).", ""]
    for g in GROUPS:
        lines += [f"## {g.title}", "", "| parameter | value | unit | kind | basis |", "|---|---|---|---|---|"]
        for r in (r for r in rows if r.group == g.name):
            kind = f"calibrated (`{r.knob}`)" if r.kind == "calibrated" else r.kind
            lines.append(f"| `{r.name}` | {_cell(r.value)} | {r.unit} | {kind} | {_cell(r.basis)} |")
        lines.append("")
    return "\n".join(lines)
