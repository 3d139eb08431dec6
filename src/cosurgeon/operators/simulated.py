"""A simulated novice surgeon for headless studies: an :class:`~cosurgeon.operators.base.Operator` that sees the
observation and moves a hand.

The model, per trial (parameters in :class:`SurgeonParams`, drawn per participant by
:class:`~cosurgeon.operators.population.SurgeonPopulation`):

**Plan.** The same task decomposition as the scripted expert (:mod:`cosurgeon.experts.scripted`, whose heights it
reuses; both plan with :mod:`cosurgeon.geometry`): above the grasp tab (around the physical obstacle when there is
one), descend, close the jaws, lift, above the goal peg (around the obstacle), align over the peg, lower it into the
hole, open the jaws, back off. Phases: :data:`PHASES`.

**Perception.** Targets are seen with a per-trial offset, Gaussian in the endoscope's frame: standard deviation
``perception_sd`` across the view and ``depth_factor`` times that along it (a monocular endoscope view is poor at
depth). The offset shrinks as the tool comes close to its target (the two are then seen together), to
``perception_residual`` of its size at contact, linearly over ``perception_range``. When the visual obstacle hides the
close peg (``context.obstacle == "visual"`` and ``context.target == "close"``) the goal's offset is
``occlusion_factor`` times larger. After a missed grasp or a failed placement the surgeon looks again: a new offset
is drawn, ``relook_factor`` times smaller (learning from the miss).

**Movement.** Each decision plans one sub-movement of the hand towards the perceived waypoint: the tool error divided
by ``context.motion_scale`` (the hand moves 1/scale times the tool). It follows a minimum-jerk profile (Flash & Hogan
1985) whose duration is Fitts' law, ``a + b log2(2 D / W)`` with D the tool distance and W twice the tolerance of the
waypoint, and no shorter than the peak hand speed ``max_hand_speed`` allows. A decision comes one reaction time
(``reaction_time``) after the trial starts and after each sub-movement ends: that is the visual feedback loop. When the
tool (as seen in the observation) is not within tolerance of the waypoint, the next sub-movement is a correction;
after ``max_attempts`` tries at one waypoint the surgeon settles for it or, where that cannot work (the block resting
on the peg top, a grasp far off), looks again. After two grasps in a row that did not lift the block clear (the jaws
closed on nothing, or it slipped out while lifting), it backs off to above the tab before it descends again, instead
of closing the jaws again where it is (measured: a calibrated SEG-A trial repeated the same missed grasp every 4 s for
200 s until it timed out).

**Timing.** A novice does not move all the time: before moving in each new phase it pauses ``planning_time`` to plan,
before closing or opening the jaws on the block it hesitates ``hesitation``, and after a miss it takes
``relook_time`` to look again. (:class:`~cosurgeon.operators.population.SurgeonPopulation` draws them per participant;
all three at 0, with ``gain_adaptation`` 0, give the earlier pause-free, open-loop model.)

**Closed loop on the tool, not the hand.** Under a blended law the tool does not move as the hand does: eq. (1)
scales the hand by ``(1 + k_alpha)`` and adds the agent's motion. After each voluntary sub-movement in SUP or SEG-S
the surgeon compares how far the tool moved along the planned direction with the plan, and moves its estimate of the
tool-per-hand gain towards what it saw, at rate ``gain_adaptation`` (0: open loop). The next sub-movement is planned
with that gain, so a surgeon whose corrections the agent cancels pushes harder, and one whom the agent helps pushes
less. A sub-movement the tool follows less than half-way counts as *unfollowed*; after ``pedal_after`` of them in a
row, a surgeon willing this trial presses the take-over pedal (in the modes of ``pedal_modes``); an unwilling one
still does once it has been stuck for ``reluctant_pedal_s``.

**Noise.** Physiological tremor: a sum of three sinusoids per axis in the 8-12 Hz band, RMS ``tremor_rms`` at the hand
(Elble & Koller 1990). Signal-dependent noise (Harris & Wolpert 1998): a velocity noise with SD ``noise_cv`` times the
planned hand speed, coloured by an Ornstein-Uhlenbeck process with correlation time ``noise_tau``, so it vanishes at
rest and grows with speed.

**Hand workspace.** The hand lives in a sphere of radius ``workspace_radius`` around its home (the ergonomic part of
the MTM workspace). A sub-movement that would leave it is cut short, at 90 % of the way to the boundary; when little
is left of it (under
``min_stroke_fraction`` of the radius), the surgeon presses the clutch, moves the hand back through home to
``recentre_fraction`` of the radius behind it (along the coming movement, so that the next stroke is long), holds the
clutch ``clutch_dwell`` before and after, releases it and goes on. Long transfers at motion scale 0.2 therefore need
clutching, as on the dVRK.

**Shared modes** (``context.mode``):

- ``"fc"``: it does everything itself.
- ``"sup"``: it watches the agent and stays passive (tremor only; jaws as they are seen) while the agent's motion
  agrees with its own plan. It *disagrees* when (1) the motion direction (``context.agent_velocity``, or the tool's
  own motion when the agent's velocity is below 2 mm/s) is more than ``sup_angle`` from both its next waypoint and
  its stage goal (the grasp point, or the insertion point) while that goal is farther than ``sup_deviation``, or (2)
  the motion, extrapolated ``sup_lookahead`` ahead, enters the physical obstacle (inflated by the tool radius, or the
  block's half width while holding it), or (3) the tool has come no closer to the stage goal (by 2 mm) for
  ``sup_patience``: the agent stalls or wanders. A disagreement that lasts a reaction time triggers an intervention:
  it moves its hand towards its own waypoint, as in FC, until a sub-movement ends with the agent agreeing again. Each
  start of an intervention is counted in :attr:`SurgeonStats.interventions`. A tool farther than ``sup_deviation``
  from the surgeon's intended path (the polyline through its waypoints) that breaks none of the rules is an
  acceptable other route (e.g. around the obstacle's other side): the surgeon re-plans its own from where the tool is.
- ``"seg-s"`` / ``"seg-a"``: it lets the agent approach and transfer and acts itself (as in FC, after a reaction
  time) when the tool is within ``takeover_distance`` of the grasp tab (empty) or the block within it of the goal peg
  (holding), or when ``context.authority == "human"``. Away from the targets, in SEG-S it supervises as in SUP; in
  SEG-A it does not move, but when the agent's motion heads into the physical obstacle (rule 2) for a reaction time,
  or breaks any supervision rule for ``sup_patience``, it presses the take-over pedal for ``pedal_hold`` and does the
  rest of the trial itself, if this trial it is willing to: a Bernoulli draw with the participant's
  ``pedal_probability`` at ``reset``. In SUP and SEG-S the same willing surgeon presses the pedal when its
  interventions are not followed (see *Closed loop*). The paper's pedal works in every mode (Sec. III-A);
  ``pedal_modes`` restricts it, e.g. to ``("seg-a",)`` for the earlier model. Whenever the tool comes back to it
  from the agent alone (the hand-over near a target, or its own pedal press), it plans its route from where the tool
  is: the route it planned before the agent moved the tool leads back to where the tool was (measured: without this,
  calibrated surgeons steered the tool back out of the hand-over circle, the authority went back and forth, and 11 of
  16 SEG-A trials ended in a pedal press at about 31 s; docs/study.md).

Unknown modes are treated as ``"fc"``.

**What it reports.** ``read()`` returns the hand displacement since the last tick, the yaw increment (the wrist is
not scaled), the jaws, the clutch and the pedal. A non-finite observation (or a non-positive motion scale) gives
``valid=False`` and leaves its state unchanged. :attr:`SimulatedSurgeon.stats` counts sub-movements, clutch presses,
interventions and pedal presses.

**Determinism.** The same parameters, ``reset(seed)`` and sequence of contexts give the same commands.

The parameter values are taken from the literature ranges cited in :mod:`cosurgeon.operators.population` and from
stated assumptions; none is tuned to reproduce the paper's results.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass, field, fields
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from cosurgeon.envs.observation import OBS_LAYOUT
from cosurgeon.errors import ConfigError
from cosurgeon.experts.scripted import ExpertConfig
from cosurgeon.geometry import (
    inside_rectangle,
    nearest_equivalent_angle,
    obstacle_route,
    point_segment_distance,
    yaw_from_quaternion,
)
from cosurgeon.operators.base import HumanCommand, OperatorContext
from cosurgeon.operators.device import INVALID
from cosurgeon.operators.motor import (
    TremorComponents,
    fitts_movement_time,
    minimum_jerk,
    ou_step,
    tremor_components,
    tremor_displacement,
)
from cosurgeon.sim.scene import SceneLayout, obstacle_pose

__all__ = ["PHASES", "Perception", "SimulatedSurgeon", "SurgeonFactory", "SurgeonParams", "SurgeonStats"]

_S = OBS_LAYOUT
Vec = NDArray[np.float64]

PHASES: tuple[str, ...] = (
    "approach",
    "descend",
    "grasp",
    "lift",
    "transfer",
    "align",
    "lower",
    "release",
    "retreat",
    "done",
)
_HOLDING = ("lift", "transfer", "align", "lower")
_V_MIN = 0.002  # [m/s] tool speed below which the surgeon sees no motion
_TOOL_RADIUS = 0.004  # [m] shaft radius (scene: 8 mm capsule)
_JAW_SETTLE = 0.3  # [s] jaw slew, 40 deg at 240 deg/s = 0.17 s, plus margin (docs/environment.md)
_JAW_SEEN_CLOSED = 0.35  # [rad] measured opening below which the jaws look closed (open is 40 deg = 0.70 rad)
_RECENTRE_WIDTH = 0.04  # [m] "target width" of a re-centring move of the hand: it only has to land roughly
_RETREAT = 0.01  # [m] how far the tool backs off upwards after the release
_PROGRESS = 0.002  # [m] a gain towards the stage goal that counts as progress under supervision


@dataclass(frozen=True)
class SurgeonParams:
    """One simulated participant. Defaults are a typical novice (mid-range of
    :class:`~cosurgeon.operators.population.SurgeonPopulation`'s distributions, where the sources are cited).
    Lengths are hand-level unless marked *tool*."""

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
    """Correlation time of the motor noise [s]."""
    perception_sd: float = 0.002
    """SD of the perceived-target offset across the view, *tool* space [m]."""
    depth_factor: float = 2.0
    """Depth (along the view) SD over lateral SD [-]."""
    occlusion_factor: float = 2.5
    """Goal offset multiplier when the visual obstacle hides the close peg [-]."""
    perception_residual: float = 0.25
    """Fraction of the offset left when the tool touches its target [-]."""
    perception_range: float = 0.03
    """Tool-target distance beyond which the whole offset applies, *tool* [m]."""
    relook_factor: float = 0.6
    """Offset scale after a miss, relative to the previous look [-]."""
    yaw_sd: float = math.radians(3.0)
    """SD of the perceived block yaw [rad]."""
    tolerance: float = 0.001
    """Distance at which a precise waypoint counts as reached, *tool* [m]."""
    via_tolerance: float = 0.004
    """Distance at which a via-point counts as passed, *tool* [m]."""
    yaw_tolerance: float = math.radians(6.0)
    """Yaw error accepted before descending onto the tab [rad]."""
    max_wrist_rate: float = 1.0
    """Peak yaw rate of the wrist [rad/s]."""
    max_attempts: int = 4
    """Sub-movements at one waypoint before settling or looking again."""
    workspace_radius: float = 0.12
    """Radius of the hand workspace around home [m]."""
    recentre_fraction: float = 0.5
    """Where the clutched hand goes: this fraction of the radius behind home, along the coming movement [-]."""
    min_stroke_fraction: float = 0.3
    """Clutch when a stroke cut at the workspace boundary is shorter than this fraction of the radius [-]."""
    clutch_dwell: float = 0.15
    """Clutch held still before and after a re-centring move [s]."""
    sup_angle: float = math.radians(50.0)
    """Direction disagreement that counts as the agent going astray [rad]."""
    sup_deviation: float = 0.015
    """Tool distance from the intended path that counts as astray, *tool* [m]."""
    sup_lookahead: float = 0.6
    """How far ahead the agent's motion is extrapolated to foresee an obstacle hit [s]."""
    sup_patience: float = 2.0
    """How long a stalled agent is tolerated [s]."""
    takeover_distance: float = 0.02
    """Distance to the target under which the surgeon acts itself in SEG modes, *tool* [m]."""
    pedal_probability: float = 0.5
    """Probability, per trial, of pressing the take-over pedal when the SEG-A agent heads into the obstacle [-]."""
    pedal_hold: float = 0.3
    """How long the pedal is pressed [s]."""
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
    surgeon presses the take-over pedal in SUP or SEG-S."""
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


@dataclass
class SurgeonStats:
    """What the simulated surgeon did in the current trial."""

    strokes: int = 0
    """Voluntary sub-movements (clutched re-centring excluded)."""
    corrections: int = 0
    """Sub-movements at a waypoint already tried (the closed loop's corrections)."""
    clutch_presses: int = 0
    """Clutch presses (one per re-centring)."""
    interventions: int = 0
    """Starts of an intervention in SUP / SEG-S."""
    pedal_presses: int = 0
    """Take-over pedal presses."""
    grasp_attempts: int = 0
    """Jaw closures on the block."""
    place_attempts: int = 0
    """Releases over the goal peg."""
    relooks: int = 0
    """New perceptions after a miss."""
    voluntary_path: float = 0.0
    """Planned hand path of the voluntary sub-movements [m]."""
    unfollowed: int = 0
    """Intervention sub-movements that the tool did not follow (under half the planned way)."""


class Perception(NamedTuple):
    """The surgeon's beliefs at one tick.

    Attributes:
        tab: perceived grasp tab (3,) [m].
        goal: perceived top of the goal peg (3,) [m].
        yaw_goal: the tool yaw it aims for to grasp [rad].
    """

    tab: Vec
    goal: Vec
    yaw_goal: float


@dataclass
class _Stroke:
    t_start: float  # [s]
    duration: float  # [s]
    h_from: Vec  # (3,) planned hand position at the start [m]
    disp: Vec  # (3,) hand displacement [m]
    yaw_total: float  # [rad]
    clutched: bool
    t_release: float  # [s] end of the clutch hold (== t_start + duration when not clutched)
    s_prev: float = 0.0
    tip_from: Vec | None = None  # (3,) tool tip at the start [m], for the gain estimate
    tool_disp: Vec | None = None  # (3,) tool displacement the stroke was planned to make [m]


@dataclass
class _Scene:
    """What the surgeon sees at one tick (perceived positions carry the perception offsets)."""

    tip: Vec
    yaw: float
    jaw: float
    block: Vec
    tab: Vec  # true grasp tab
    tab_seen: Vec
    goal_seen: Vec  # perceived top of the goal peg
    grasped: bool
    yaw_goal: float
    tip_above_hole: float  # [m] tip height above the hole bottom (meaningful while holding)
    on_goal: bool


@dataclass
class _Trial:
    """Per-trial state (reset by ``reset``)."""

    rng: np.random.Generator  # motor noise
    seen_rng: np.random.Generator  # perception offsets (the first look and each new look)
    tremor: TremorComponents
    tab_unit: Vec
    goal_unit: Vec
    yaw_err: float
    pedal_willing: bool
    tab_scale: float = 1.0
    goal_scale: float = 1.0
    t0: float | None = None
    phase: str = "approach"
    t_phase: float = 0.0
    route: list[Vec] = field(default_factory=list)  # via-points still ahead
    path: list[Vec] = field(default_factory=list)  # the whole planned route of the phase, for the deviation test
    path_start: Vec | None = None
    lift_target: Vec | None = None
    retreat_target: Vec | None = None
    attempt_key: tuple[str, int] | None = None
    attempts: int = 0
    stroke: _Stroke | None = None
    next_decision: float = 0.0
    plan: Vec = field(default_factory=lambda: np.zeros(3))  # planned hand position (home = 0) [m]
    noise_pos: Vec = field(default_factory=lambda: np.zeros(3))  # integrated motor noise [m]
    ou: Vec = field(default_factory=lambda: np.zeros(3))
    hand_prev: Vec = field(default_factory=lambda: np.zeros(3))
    tip_prev: Vec | None = None
    t_prev: float | None = None
    active: bool = False
    disagree_since: float | None = None
    progress_key: bool = False
    best_dist: float | None = None  # closest the tool has come to the stage goal [m] ...
    best_time: float = 0.0  # ... and when [s]
    danger_since: float | None = None
    took_over: bool = False
    pedal_until: float = -math.inf
    obstacle: tuple[Vec, float] | None = None
    obstacle_known: bool = False
    gain: float = 1.0  # the surgeon's estimate of tool motion per (scaled) hand motion [-]
    missed_grasps: int = 0  # grasps in a row that did not lift the block (reset once it is lifted clear)
    unfollowed: int = 0  # intervention strokes in a row the tool did not follow
    unfollowed_since: float | None = None  # when that streak began [s]
    wait_until: float = -math.inf  # planning / re-look pause: no new sub-movement before this [s]


def _norm(v: Vec) -> float:
    """``float(np.linalg.norm(v))``, bit for bit, without numpy's per-call overhead on (3,) vectors.

    For a float64 vector numpy computes the norm as ``sqrt(v.dot(v))``; so does this. Other arrays go to numpy.
    """
    if v.dtype == np.float64 and v.ndim == 1:
        return math.sqrt(v.dot(v))
    return float(np.linalg.norm(v))


def _finite(v: Vec) -> bool:
    """``bool(np.all(np.isfinite(v)))``, on plain floats for a float64 vector (the per-tick input checks)."""
    if v.dtype == np.float64 and v.ndim == 1:
        return all(map(math.isfinite, v.tolist()))
    return bool(np.all(np.isfinite(v)))


def _unit(v: Vec) -> Vec:
    n = _norm(v)
    return v / n if n > 0 else v


def _fraction_inside(h: Vec, d: Vec, radius: float) -> float:
    """Largest s in [0, 1] with |h + s d| <= radius (0 if h is already outside)."""
    a = float(d @ d)
    c = float(h @ h) - radius * radius
    if c > 0.0:
        return 0.0
    if a <= 0.0:
        return 1.0
    b = 2.0 * float(h @ d)
    s = (-b + math.sqrt(max(0.0, b * b - 4.0 * a * c))) / (2.0 * a)
    return min(1.0, max(0.0, s))


def _angle(u: Vec, v: Vec) -> float:
    nu, nv = _norm(u), _norm(v)
    if nu <= 0 or nv <= 0:
        return 0.0
    return math.acos(max(-1.0, min(1.0, float(u @ v) / (nu * nv))))


class SimulatedSurgeon:
    """A parametrised novice surgeon; see the module docstring for the model.

    Args:
        params: the participant; defaults to a typical novice.
        layout: the scene layout of the environment (for the obstacle, the peg height, the endoscope pose).
        expert_config: heights and clearances of the plan, shared with the scripted expert.

    Example:
        >>> from cosurgeon.envs.peg_transfer import PegTransferEnv
        >>> env = PegTransferEnv(target="close", control_dt=0.04, time_limit=60.0)
        >>> surgeon = SimulatedSurgeon()
        >>> obs, info = env.reset(seed=0); surgeon.reset(seed=0)
        >>> ctx = OperatorContext(time=0.0, dt=0.04, obs=obs, mode="fc", target="close")
        >>> cmd = surgeon.read(ctx)
        >>> cmd.valid, cmd.dpos.shape
        (True, (3,))
    """

    def __init__(
        self,
        params: SurgeonParams | None = None,
        layout: SceneLayout | None = None,
        expert_config: ExpertConfig | None = None,
        pedal_modes: tuple[str, ...] = ("sup", "seg-s", "seg-a"),
    ) -> None:
        self.params = params or SurgeonParams()
        self.pedal_modes = tuple(pedal_modes)
        self.layout = layout or SceneLayout()
        self.cfg = expert_config or ExpertConfig()
        cam = np.array(self.layout.endoscope_pos, dtype=np.float64)
        view = _unit(np.array(self.layout.endoscope_target, dtype=np.float64) - cam)
        lat1 = _unit(np.cross(view, np.array([0.0, 0.0, 1.0])))
        lat2 = np.cross(lat1, view)
        # offset = sd * M @ n, n standard normal: lateral SD sd across the view, depth_factor * sd along it
        self._perception_basis: Vec = np.column_stack([lat1, lat2, self.params.depth_factor * view])  # (3, 3)
        self.stats = SurgeonStats()
        self.reset()

    # ------------------------------------------------------------ Operator
    def connect(self) -> None:
        """Nothing to open."""

    def disconnect(self) -> None:
        """Nothing to close."""

    def reset(self, seed: int | None = None) -> None:
        """Start a trial: draw its tremor, perception offsets and pedal willingness from ``seed``."""
        p = self.params
        # Independent streams, so that e.g. a change of tremor parameters leaves the perception draws alone.
        tremor_rng, seen_rng, noise_rng, choice_rng = (
            np.random.default_rng(c) for c in np.random.SeedSequence(seed).spawn(4)
        )
        self._trial = _Trial(
            rng=noise_rng,
            seen_rng=seen_rng,
            tremor=tremor_components(tremor_rng, p.tremor_rms, p.tremor_hz),
            tab_unit=seen_rng.standard_normal(3),
            goal_unit=seen_rng.standard_normal(3),
            yaw_err=float(seen_rng.normal(0.0, p.yaw_sd)) if p.yaw_sd > 0 else 0.0,
            pedal_willing=bool(choice_rng.random() < p.pedal_probability),
        )
        self.stats = SurgeonStats()

    @property
    def phase(self) -> str:
        """The surgeon's current task phase, one of :data:`PHASES`."""
        return self._trial.phase

    @property
    def active(self) -> bool:
        """Whether the surgeon is moving the tool itself (always in FC; when intervening or in control otherwise)."""
        return self._trial.active

    @property
    def hand_position(self) -> Vec:
        """The hand position relative to home (3,) [m]: everything it reported, integrated."""
        return self._trial.hand_prev.copy()

    @property
    def pedal_willing(self) -> bool:
        """Whether this trial the surgeon would press the take-over pedal in SEG-A."""
        return self._trial.pedal_willing

    def perceived(self, context: OperatorContext) -> Perception | None:
        """What the surgeon believes the targets are at this context (None for an unusable observation). Does not
        advance its state."""
        obs = np.asarray(context.obs, dtype=np.float64)
        if obs.shape != (19,) or not _finite(obs):
            return None
        s = self._perceive(obs, context)
        return Perception(tab=s.tab_seen.copy(), goal=s.goal_seen.copy(), yaw_goal=s.yaw_goal)

    def intended_waypoint(self, context: OperatorContext) -> Vec | None:
        """The tool position (3,) [m] the surgeon currently aims for, as it perceives it; None while only the jaws
        act. Does not advance its state."""
        obs = np.asarray(context.obs, dtype=np.float64)
        if obs.shape != (19,) or not _finite(obs):
            return None
        self._know_obstacle(context)
        s = self._perceive(obs, context)
        tr = self._trial
        saved = list(tr.route), list(tr.path)
        self._ensure_route(s)  # before the first tick the route is not planned yet: plan it, then forget it
        target = self._waypoint(s)
        tr.route, tr.path = saved
        return None if target is None else target[0].copy()

    def read(self, context: OperatorContext) -> HumanCommand:
        """The hand's command for this tick (see the module docstring)."""
        obs = np.asarray(context.obs, dtype=np.float64)
        t, dt, scale = float(context.time), float(context.dt), float(context.motion_scale)
        if (
            obs.shape != (19,)
            or not _finite(obs)
            or not (math.isfinite(t) and math.isfinite(dt) and dt > 0)
            or not (math.isfinite(scale) and scale > 0)
        ):
            return INVALID
        tr = self._trial
        if tr.t0 is None:
            tr.t0 = t
            tr.t_phase = t
            tr.next_decision = t + self.params.reaction_time
            tr.hand_prev = tremor_displacement(0.0, tr.tremor)
        self._know_obstacle(context)
        s = self._perceive(obs, context)
        if tr.path_start is None:
            tr.path_start = s.tip.copy()
        self._update_phase(s, t)
        self._update_mode(s, context, t, dt)
        if tr.active and tr.stroke is None and t >= max(tr.next_decision, tr.wait_until) - 1e-9:
            self._decide(s, t, scale, context)
        cmd = self._motor(s, context, t, dt)
        tr.tip_prev = s.tip
        tr.t_prev = t
        return cmd

    # ---------------------------------------------------------- perception
    def _know_obstacle(self, context: OperatorContext) -> None:
        tr = self._trial
        if not tr.obstacle_known:
            tr.obstacle = obstacle_pose(self.layout, "physical") if context.obstacle == "physical" else None
            tr.obstacle_known = True

    def _seen(self, true: Vec, unit: Vec, sd: float, distance: float) -> Vec:
        p = self.params
        g = p.perception_residual + (1.0 - p.perception_residual) * min(1.0, distance / p.perception_range)
        out: Vec = true + sd * g * (self._perception_basis @ unit)
        return out

    def _perceive(self, obs: Vec, context: OperatorContext) -> _Scene:
        p, tr, lay = self.params, self._trial, self.layout
        tip = obs[_S["tip_pos"]].copy()
        yaw = float(obs[_S["tip_yaw"]][0])
        block = obs[_S["block_pos"]].copy()
        tab = tip + obs[_S["block_rel"]]
        goal = obs[_S["goal_pos"]].copy()
        grasped = bool(obs[_S["grasped"]][0] > 0.5)
        block_yaw = yaw_from_quaternion(obs[_S["block_quat"]])
        yaw_goal = nearest_equivalent_angle(yaw, block_yaw) + tr.yaw_err
        yaw_goal = min(math.pi, max(-math.pi, yaw_goal))
        hole_bottom = block[2] - lay.block_half_height
        hidden = context.obstacle == "visual" and context.target == "close"
        goal_sd = p.perception_sd * tr.goal_scale * (p.occlusion_factor if hidden else 1.0)
        d_goal = _norm(goal - np.array([block[0], block[1], hole_bottom]))
        on_goal = (
            float(np.hypot(block[0] - goal[0], block[1] - goal[1])) < lay.hole_half_width - lay.peg_radius
            and hole_bottom < goal[2] - 0.002
        )
        return _Scene(
            tip=tip,
            yaw=yaw,
            jaw=float(obs[_S["jaw"]][0]),
            block=block,
            tab=tab,
            tab_seen=self._seen(tab, tr.tab_unit, p.perception_sd * tr.tab_scale, _norm(tab - tip)),
            goal_seen=self._seen(goal, tr.goal_unit, goal_sd, d_goal),
            grasped=grasped,
            yaw_goal=yaw_goal,
            tip_above_hole=float(tip[2] - hole_bottom),
            on_goal=on_goal,
        )

    def _relook(self, which: str, t: float) -> None:
        tr, p = self._trial, self.params
        tr.wait_until = max(tr.wait_until, t + p.relook_time)
        if which == "tab":
            tr.tab_scale *= p.relook_factor
            tr.tab_unit = tr.seen_rng.standard_normal(3)
        else:
            tr.goal_scale *= p.relook_factor
            tr.goal_unit = tr.seen_rng.standard_normal(3)
        self.stats.relooks += 1

    # ---------------------------------------------------------------- plan
    def _route(self, tip: Vec, dest: Vec, height: float, clearance: float) -> list[Vec]:
        """Via-points from ``tip`` to above ``dest`` at ``height``, around the physical obstacle (the expert's
        :func:`~cosurgeon.geometry.obstacle_route`)."""
        return obstacle_route(tip, dest, height, self._trial.obstacle, self.layout.obstacle_half, clearance)

    def _above_tab(self, s: _Scene) -> Vec:
        h = max(self.cfg.transit_height, float(s.tab_seen[2]) + 0.015)
        return np.array([s.tab_seen[0], s.tab_seen[1], h])

    def _grasp_point(self, s: _Scene) -> Vec:
        point: Vec = s.tab_seen - np.array([0.0, 0.0, self.cfg.grasp_depth])
        return point

    def _over_goal(self, s: _Scene, height_above_peg: float) -> Vec:
        off = s.tip[:2] - s.block[:2]
        z = self.layout.peg_height + height_above_peg + s.tip_above_hole
        return np.array([s.goal_seen[0] + off[0], s.goal_seen[1] + off[1], z])

    def _stage_goal(self, s: _Scene) -> Vec:
        """Where this stage ends: the grasp point (empty tool) or the insertion point (holding)."""
        return self._over_goal(s, -self.cfg.insert_depth) if s.grasped else self._grasp_point(s)

    def _waypoint(self, s: _Scene) -> tuple[Vec, float] | None:
        """(waypoint (3,) [m], tolerance [m]) of the current phase; None when only the jaws act."""
        tr, p = self._trial, self.params
        ph = tr.phase
        if ph in ("approach", "transfer"):
            if not tr.route:
                return None
            last = len(tr.route) == 1
            tol = 2.0 * p.tolerance if last else p.via_tolerance
            return tr.route[0], tol
        if ph == "descend":
            return self._grasp_point(s), p.tolerance
        if ph == "lift" and tr.lift_target is not None:
            return tr.lift_target, p.via_tolerance
        if ph == "align":
            return self._over_goal(s, 0.004), p.tolerance
        if ph == "lower":
            return self._over_goal(s, -self.cfg.insert_depth), p.tolerance
        if ph == "retreat" and tr.retreat_target is not None:
            return tr.retreat_target, p.via_tolerance
        return None

    def _enter(self, phase: str, s: _Scene, t: float) -> None:
        tr = self._trial
        tr.phase, tr.t_phase = phase, t
        if phase not in ("grasp", "release", "done"):
            tr.wait_until = max(tr.wait_until, t + self.params.planning_time)
        tr.route, tr.path = [], []
        tr.attempt_key, tr.attempts = None, 0
        tr.path_start = s.tip.copy()
        if phase == "lift":
            h = self.layout.peg_height + self.cfg.lift_clearance + s.tip_above_hole
            tr.lift_target = np.array([s.tip[0], s.tip[1], h])
        if phase == "retreat":
            tr.retreat_target = s.tip + np.array([0.0, 0.0, _RETREAT])
        self._ensure_route(s)

    def _ensure_route(self, s: _Scene) -> None:
        tr, cfg, lay = self._trial, self.cfg, self.layout
        if tr.phase == "approach":
            if not tr.route:
                clearance = self.params.obstacle_margin + 0.004
                tr.route = self._route(s.tip, s.tab_seen, float(self._above_tab(s)[2]), clearance)
                tr.path = list(tr.route)
            tr.route[-1] = tr.path[-1] = self._above_tab(s)  # the final point follows the perception as it sharpens
        elif tr.phase == "transfer":
            dest = self._over_goal(s, 0.0)
            height = lay.peg_height + cfg.lift_clearance + s.tip_above_hole
            if not tr.route:
                tr.route = self._route(s.tip, dest, height, self.params.obstacle_margin + lay.block_half_width)[1:]
                tr.path = list(tr.route)
            tr.route[-1] = tr.path[-1] = np.array([dest[0], dest[1], tr.route[-1][2]])

    def _update_phase(self, s: _Scene, t: float) -> None:
        """Phase progress from what is seen (every tick, whoever moves the tool)."""
        tr, p = self._trial, self.params
        if s.grasped and tr.phase in ("approach", "descend", "grasp"):
            self._enter("lift", s, t)
        elif not s.grasped and tr.phase in _HOLDING:
            if tr.phase == "lift":
                tr.missed_grasps += 1  # it slipped out of the jaws before it was clear of the peg
            self._enter("approach", s, t)  # dropped: start over
        self._ensure_route(s)
        ph = tr.phase
        if ph in ("approach", "transfer"):
            while len(tr.route) > 1 and _norm(tr.route[0] - s.tip) < p.via_tolerance:
                tr.route.pop(0)
            final_ok = len(tr.route) == 1 and _norm(tr.route[0] - s.tip) < 2.0 * p.tolerance
            if ph == "approach":
                tab_xy = float(np.hypot(*(s.tab_seen[:2] - s.tip[:2])))
                # After two missed grasps in a row it backs off: up to above the tab, and down again from there.
                over_tab = (
                    tr.missed_grasps < 2
                    and tab_xy < p.via_tolerance
                    and s.tip[2] < self._above_tab(s)[2] + p.via_tolerance
                )
                if (final_ok or over_tab) and abs(s.yaw_goal - s.yaw) < p.yaw_tolerance:
                    self._enter("descend", s, t)
            elif final_ok:
                self._enter("align", s, t)
        elif ph == "descend":
            if _norm(self._grasp_point(s) - s.tip) < p.tolerance:
                self._enter("grasp", s, t)
                self.stats.grasp_attempts += 1
        elif ph == "grasp":
            if t >= tr.t_phase + 2.0 * p.reaction_time + p.hesitation + _JAW_SETTLE:  # closed, waited, looked: missed
                tr.missed_grasps += 1
                self._relook("tab", t)
                self._enter("approach", s, t)
        elif ph == "lift":
            if tr.lift_target is not None and abs(float(s.tip[2] - tr.lift_target[2])) < p.via_tolerance:
                tr.missed_grasps = 0
                self._enter("transfer", s, t)
        elif ph == "align":
            if _norm(self._over_goal(s, 0.004) - s.tip) < p.tolerance:
                self._enter("lower", s, t)
        elif ph == "lower":
            if _norm(self._over_goal(s, -self.cfg.insert_depth) - s.tip) < p.tolerance:
                self._enter("release", s, t)
                self.stats.place_attempts += 1
        elif ph == "release":
            if t >= tr.t_phase + 2.0 * p.reaction_time + p.hesitation + _JAW_SETTLE:
                if s.on_goal:
                    self._enter("retreat", s, t)
                else:  # the block is not on the peg: pick it up again and look harder at the peg
                    self._relook("goal", t)
                    self._enter("approach", s, t)
        elif ph == "retreat" and tr.retreat_target is not None and _norm(tr.retreat_target - s.tip) < p.via_tolerance:
            self._enter("done", s, t)

    def _give_up(self, s: _Scene, t: float) -> None:
        """After ``max_attempts`` sub-movements at one waypoint: settle for it, or look again."""
        tr, p = self._trial, self.params
        ph = tr.phase
        if ph in ("approach", "transfer") and len(tr.route) > 1:
            tr.route.pop(0)
        elif ph == "approach":
            self._enter("descend", s, t)
        elif ph == "transfer":
            self._enter("align", s, t)
        elif ph == "descend":
            if _norm(self._grasp_point(s) - s.tip) < 0.003:  # blocked by the block: close the jaws here
                self._enter("grasp", s, t)
                self.stats.grasp_attempts += 1
            else:
                self._relook("tab", t)
                self._enter("approach", s, t)
        elif ph == "lift":
            self._enter("transfer", s, t)
        elif ph == "align":
            off = self._over_goal(s, 0.004) - s.tip
            if float(np.hypot(off[0], off[1])) < 2.0 * p.tolerance:
                self._enter("lower", s, t)
            else:
                tr.attempts = 0
        elif ph == "lower":
            if float(s.tip[2] - self._over_goal(s, -self.cfg.insert_depth)[2]) > 0.002:  # resting on the peg top
                self._relook("goal", t)
                self._enter("align", s, t)
            else:
                self._enter("release", s, t)
                self.stats.place_attempts += 1
        elif ph == "retreat":
            self._enter("done", s, t)

    # ---------------------------------------------------------------- modes
    def _motion_seen(self, s: _Scene, context: OperatorContext, dt: float) -> Vec | None:
        """The tool motion the surgeon attributes to the agent [m/s], or None if nothing moves."""
        v = np.asarray(context.agent_velocity, dtype=np.float64).reshape(-1)
        if v.shape == (3,) and _finite(v) and _norm(v) > _V_MIN:
            return v
        tr = self._trial
        if tr.tip_prev is not None and tr.t_prev is not None and context.time > tr.t_prev:
            vt: Vec = (s.tip - tr.tip_prev) / (context.time - tr.t_prev)
            if _norm(vt) > _V_MIN:
                return vt
        return None

    def _heads_into_obstacle(self, s: _Scene, v: Vec | None) -> bool:
        tr = self._trial
        if tr.obstacle is None or v is None:
            return False
        centre, yaw = tr.obstacle
        ht, hw = self.layout.obstacle_half
        r = self.layout.block_half_width if s.grasped else _TOOL_RADIUS
        half = (ht + r, hw + r)
        drop = s.tip_above_hole if s.grasped else 0.0  # the held block hangs below the tip
        top = self.layout.obstacle_height + r
        for tau in np.linspace(0.0, self.params.sup_lookahead, 7)[1:]:
            q = s.tip + tau * v
            if q[2] - drop < top and inside_rectangle(q, centre, yaw, half):
                return True
        return False

    def _disagrees(self, s: _Scene, context: OperatorContext, t: float, dt: float) -> bool:
        """The supervision rules of the module docstring; True when the agent's motion is not acceptable."""
        tr, p = self._trial, self.params
        target = self._waypoint(s)
        if target is None or tr.phase in ("grasp", "release", "done"):
            tr.best_dist = None
            return False
        wp, _ = target
        goal = self._stage_goal(s)
        dist = _norm(goal - s.tip)
        if dist < 3.0 * p.tolerance:
            tr.best_dist = None
            return False
        v = self._motion_seen(s, context, dt)
        if self._heads_into_obstacle(s, v):  # rule 2: into the obstacle
            return True
        if tr.best_dist is None or tr.progress_key != s.grasped:
            tr.progress_key, tr.best_dist, tr.best_time = s.grasped, dist, t
        elif dist < tr.best_dist - _PROGRESS:
            tr.best_dist, tr.best_time = dist, t
        if t - tr.best_time > p.sup_patience:  # rule 3: no progress
            return True
        if v is None:
            return False
        far = dist > p.sup_deviation  # near the goal, fine moves go any way
        if far and _angle(v, wp - s.tip) > p.sup_angle and _angle(v, goal - s.tip) > p.sup_angle:  # rule 1: astray
            return True
        start = tr.path_start if tr.path_start is not None else s.tip
        path = [start, *tr.path, goal] if tr.path else [start, wp, goal]
        dev = min(point_segment_distance(s.tip, a, b) for a, b in itertools.pairwise(path))
        if dev > p.sup_deviation:  # another route, breaking no rule: adopt it, plan on from here
            tr.route, tr.path, tr.path_start = [], [], s.tip.copy()
            self._ensure_route(s)
        return False

    def _near_target(self, s: _Scene) -> bool:
        d = self.params.takeover_distance
        if s.grasped:
            return float(np.hypot(*(s.block[:2] - s.goal_seen[:2]))) < d
        return _norm(s.tab_seen - s.tip) < d or self._trial.phase in ("release", "retreat", "done")

    def _supervise(self, s: _Scene, context: OperatorContext, t: float, dt: float) -> tuple[bool, bool]:
        """(act now, without a further reaction delay) under supervision."""
        tr, p = self._trial, self.params
        disagree = self._disagrees(s, context, t, dt)
        tr.disagree_since = (tr.disagree_since if tr.disagree_since is not None else t) if disagree else None
        if tr.active:  # intervening: finish the sub-movement, then stop once the agent agrees again
            return (tr.stroke is not None or disagree), True
        if disagree and tr.disagree_since is not None and t - tr.disagree_since >= p.reaction_time - 1e-9:
            self.stats.interventions += 1
            return True, True
        return False, False

    def _update_mode(self, s: _Scene, context: OperatorContext, t: float, dt: float) -> None:
        tr, p = self._trial, self.params
        mode = context.mode
        immediate = False
        handover = False  # the tool comes back to the surgeon from where the agent alone left it
        if mode not in ("sup", "seg-s", "seg-a") or tr.took_over:
            want = True
        elif mode == "sup":
            want, immediate = self._supervise(s, context, t, dt)
        elif context.authority == "human" or self._near_target(s):
            want = handover = True
        elif mode == "seg-s":
            want, immediate = self._supervise(s, context, t, dt)
        else:  # seg-a: hands off, but the pedal is there
            want = False
            danger = self._heads_into_obstacle(s, self._motion_seen(s, context, dt))
            astray = self._disagrees(s, context, t, dt)
            tr.danger_since = (tr.danger_since if tr.danger_since is not None else t) if danger else None
            tr.disagree_since = (tr.disagree_since if tr.disagree_since is not None else t) if astray else None
            since = min(x for x in (tr.danger_since, tr.disagree_since, math.inf) if x is not None)
            willing_now = tr.pedal_willing and (
                (tr.danger_since is not None and t - tr.danger_since >= p.reaction_time - 1e-9)
                or (tr.disagree_since is not None and t - tr.disagree_since >= p.sup_patience - 1e-9)
            )
            if "seg-a" in self.pedal_modes and (willing_now or t - since >= p.reluctant_pedal_s - 1e-9):
                self._press_pedal(t)
                want = handover = True
        if want and not tr.active:
            tr.active = True
            if handover:  # look where the tool is and plan from there, not along the route planned before
                tr.route, tr.path = [], []
                tr.path_start = s.tip.copy()
                self._ensure_route(s)
            if tr.stroke is None:
                tr.next_decision = max(tr.next_decision, t if immediate else t + p.reaction_time)
        elif not want and tr.active:
            tr.active = False

    # ------------------------------------------------------------- movement
    def _observe_stroke(self, st: _Stroke, s: _Scene, context: OperatorContext, t: float) -> None:
        """After a voluntary sub-movement: how far did the tool follow? Update the gain estimate; escalate."""
        tr, p = self._trial, self.params
        if st.tip_from is None or st.tool_disp is None or context.mode not in ("sup", "seg-s") or tr.took_over:
            return
        planned = _norm(st.tool_disp)
        if planned < 1e-4:
            return
        ratio = float((s.tip - st.tip_from) @ st.tool_disp) / (planned * planned)
        if p.gain_adaptation > 0:
            seen = min(3.0, max(0.2, ratio))
            tr.gain = (1.0 - p.gain_adaptation) * tr.gain + p.gain_adaptation * seen
        if ratio < 0.5:
            tr.unfollowed += 1
            self.stats.unfollowed += 1
            if tr.unfollowed_since is None:
                tr.unfollowed_since = st.t_start
        else:
            tr.unfollowed, tr.unfollowed_since = 0, None
        if context.mode not in self.pedal_modes or tr.unfollowed == 0:
            return
        stuck = t - (tr.unfollowed_since if tr.unfollowed_since is not None else t)
        if (tr.pedal_willing and tr.unfollowed >= p.pedal_after) or stuck >= p.reluctant_pedal_s:
            self._press_pedal(t)

    def _press_pedal(self, t: float) -> None:
        tr = self._trial
        tr.took_over = True
        tr.pedal_until = t + self.params.pedal_hold
        tr.gain = 1.0
        self.stats.pedal_presses += 1

    def _decide(self, s: _Scene, t: float, scale: float, context: OperatorContext) -> None:
        """Plan the next sub-movement (or a clutch cycle) towards the current waypoint."""
        tr, p = self._trial, self.params
        target = self._waypoint(s)
        key = (tr.phase, len(tr.route))
        if target is not None and key == tr.attempt_key and tr.attempts >= p.max_attempts:
            self._give_up(s, t)
            target = self._waypoint(s)
            key = (tr.phase, len(tr.route))
        yaw_d = s.yaw_goal - s.yaw if (tr.phase in ("approach", "descend") and not s.grasped) else 0.0
        if abs(yaw_d) < 0.5 * p.yaw_tolerance:
            yaw_d = 0.0
        if target is None:
            if yaw_d == 0.0:
                tr.next_decision = t + p.reaction_time  # nothing to move: look again later
                return
            wp, tol = s.tip.copy(), p.tolerance
        else:
            wp, tol = target
        err = wp - s.tip
        dist = _norm(err)
        if dist < 0.5 * tol and yaw_d == 0.0:
            tr.next_decision = t + p.reaction_time
            return
        gain = tr.gain if (context.mode in ("sup", "seg-s") and not tr.took_over) else 1.0
        hand_d = err / (scale * gain)
        h = tr.plan + tr.noise_pos
        frac = _fraction_inside(h, hand_d, p.workspace_radius)
        hand_len = _norm(hand_d)
        if frac < 1.0 and frac * hand_len < p.min_stroke_fraction * p.workspace_radius:
            self._start_clutch(h, hand_d, t)
            return
        if frac < 1.0:
            frac *= 0.9  # stop short of the boundary: motor noise would carry the hand out
        elif target is not None:
            if key == tr.attempt_key:
                tr.attempts += 1
                self.stats.corrections += 1
            else:
                tr.attempt_key, tr.attempts = key, 1
        disp = hand_d * frac
        d_hand = _norm(disp)
        duration = max(
            fitts_movement_time(dist * frac, 2.0 * tol, p.fitts_a, p.fitts_b),
            1.875 * d_hand / p.max_hand_speed,  # the peak speed of a minimum-jerk move is 1.875 D / T
            1.875 * abs(yaw_d) / p.max_wrist_rate,
            0.1,
        )
        tr.stroke = _Stroke(
            t, duration, tr.plan.copy(), disp, yaw_d, False, t + duration, tip_from=s.tip.copy(), tool_disp=err * frac
        )
        self.stats.strokes += 1
        self.stats.voluntary_path += d_hand

    def _start_clutch(self, h: Vec, hand_d: Vec, t: float) -> None:
        tr, p = self._trial, self.params
        home_target = -p.recentre_fraction * p.workspace_radius * _unit(hand_d)
        disp = home_target - h
        d = _norm(disp)
        duration = max(fitts_movement_time(d, _RECENTRE_WIDTH, p.fitts_a, p.fitts_b), 1.875 * d / p.max_hand_speed, 0.1)
        start = t + p.clutch_dwell
        tr.stroke = _Stroke(start, duration, tr.plan.copy(), disp, 0.0, True, start + duration + p.clutch_dwell)
        self.stats.clutch_presses += 1

    def _motor(self, s: _Scene, context: OperatorContext, t: float, dt: float) -> HumanCommand:
        tr, p = self._trial, self.params
        st = tr.stroke
        speed = 0.0
        dyaw = 0.0
        clutch = False
        if st is not None:
            if t >= st.t_start:
                sv, dsv, _ = minimum_jerk((t - st.t_start) / st.duration)
                tr.plan = st.h_from + sv * st.disp
                speed = _norm(st.disp) * dsv / st.duration
                dyaw = st.yaw_total * (sv - st.s_prev)
                st.s_prev = sv
            clutch = st.clutched and t < st.t_release - 1e-9
            if t >= st.t_start + st.duration - 1e-9 and t >= st.t_release - 1e-9:
                tr.stroke = None
                tr.next_decision = t + p.reaction_time
                if not st.clutched and tr.active:
                    self._observe_stroke(st, s, context, t)
        if p.noise_cv > 0:
            tr.ou = ou_step(tr.ou, dt, p.noise_tau, tr.rng)
            tr.noise_pos = tr.noise_pos + p.noise_cv * speed * dt * tr.ou
        t0 = tr.t0 if tr.t0 is not None else t
        hand = tr.plan + tr.noise_pos + tremor_displacement(t - t0, tr.tremor)
        dpos = hand - tr.hand_prev
        tr.hand_prev = hand
        if tr.active or context.mode not in ("sup", "seg-s", "seg-a"):
            if tr.phase == "grasp":
                jaw = t >= tr.t_phase + p.reaction_time + p.hesitation
            elif tr.phase == "release":
                jaw = t < tr.t_phase + p.reaction_time + p.hesitation
            else:
                jaw = tr.phase in _HOLDING
        else:
            jaw = s.jaw < _JAW_SEEN_CLOSED  # hands off: the gripper follows what the jaws do
        return HumanCommand(
            dpos=dpos,
            dyaw=float(dyaw),
            jaw_closed=bool(jaw),
            clutch=bool(clutch),
            pedal=t < tr.pedal_until,
        )


@dataclass(frozen=True)
class SurgeonFactory:
    """Makes the simulated surgeon of each participant: the same people (parameters), with some assumptions changed.

    Picklable, so a study can send it to worker processes. The default is the model as documented above.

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
