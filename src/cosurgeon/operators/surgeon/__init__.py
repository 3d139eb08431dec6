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

**The parts** (one module each, with the trial state each owns): :mod:`~cosurgeon.operators.surgeon.params`
(:class:`SurgeonParams`), :mod:`~cosurgeon.operators.surgeon.perception` (what it sees),
:mod:`~cosurgeon.operators.surgeon.planning` (phases, via-points, waypoints),
:mod:`~cosurgeon.operators.surgeon.supervision` (who moves the tool in the shared modes),
:mod:`~cosurgeon.operators.surgeon.servo` (hand motion), :mod:`~cosurgeon.operators.surgeon.grasp` (the jaws),
:mod:`~cosurgeon.operators.surgeon.pedal` (clutch and take-over pedal), composed by
:mod:`~cosurgeon.operators.surgeon.surgeon` (:class:`SimulatedSurgeon`); :mod:`~cosurgeon.operators.surgeon.factory`
makes one per participant (:class:`SurgeonFactory`). :mod:`cosurgeon.operators.simulated` re-exports them.
"""

from __future__ import annotations

from cosurgeon.operators.surgeon.factory import SurgeonFactory
from cosurgeon.operators.surgeon.params import SurgeonParams
from cosurgeon.operators.surgeon.perception import Perception
from cosurgeon.operators.surgeon.planning import PHASES
from cosurgeon.operators.surgeon.stats import SurgeonStats
from cosurgeon.operators.surgeon.surgeon import SimulatedSurgeon

__all__ = ["PHASES", "Perception", "SimulatedSurgeon", "SurgeonFactory", "SurgeonParams", "SurgeonStats"]
