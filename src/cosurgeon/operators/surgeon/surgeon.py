"""The simulated surgeon as an :class:`~cosurgeon.operators.base.Operator`: its parts, composed per tick.

The parts, each with the trial state it owns (one small dataclass each, made afresh by ``reset``):

- :class:`~cosurgeon.operators.surgeon.perception.Vision`: what it sees (perception offsets, looking again);
- :class:`~cosurgeon.operators.surgeon.planning.Planner`: the task phases, via-points and waypoints;
- :class:`~cosurgeon.operators.surgeon.supervision.Supervisor`: who moves the tool in the shared modes;
- :class:`~cosurgeon.operators.surgeon.servo.Servo`: hand sub-movements, tremor and motor noise;
- :class:`~cosurgeon.operators.surgeon.grasp.Grasp`: the jaws and the grasp attempts;
- :class:`~cosurgeon.operators.surgeon.pedal.Clutch` and :class:`~cosurgeon.operators.surgeon.pedal.Pedal`: the
  clutch and the take-over pedal.

The model itself is described in :mod:`cosurgeon.operators.surgeon`.
"""

from __future__ import annotations

import math

import numpy as np

from cosurgeon.experts.scripted import ExpertConfig
from cosurgeon.operators.base import Connectable, HumanCommand, OperatorContext
from cosurgeon.operators.device import INVALID
from cosurgeon.operators.motor import tremor_components
from cosurgeon.operators.surgeon.grasp import Grasp
from cosurgeon.operators.surgeon.params import SurgeonParams
from cosurgeon.operators.surgeon.pedal import Clutch, Pedal
from cosurgeon.operators.surgeon.perception import Perception, Scene, Vision
from cosurgeon.operators.surgeon.planning import Planner
from cosurgeon.operators.surgeon.servo import Servo
from cosurgeon.operators.surgeon.stats import SurgeonStats
from cosurgeon.operators.surgeon.supervision import Supervisor
from cosurgeon.operators.surgeon.vectors import Vec, finite
from cosurgeon.sim.scene import SceneLayout

__all__ = ["SimulatedSurgeon"]


class SimulatedSurgeon(Connectable):
    """A parametrised novice surgeon; see :mod:`cosurgeon.operators.surgeon` for the model.

    Args:
        params: the participant; defaults to a typical novice.
        layout: the scene layout of the environment (for the obstacle, the peg height, the endoscope pose).
        expert_config: heights and clearances of the plan, shared with the scripted expert.
        pedal_modes: the modes in which the surgeon uses the take-over pedal.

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
        self.vision = Vision(self.params, self.layout)
        self.grasp = Grasp(self.params)
        self.planner = Planner(self.params, self.layout, self.cfg, self.vision, self.grasp)
        self.clutch = Clutch(self.params)
        self.servo = Servo(self.params, self.clutch)
        self.pedal = Pedal(self.params, self.pedal_modes)
        self.supervisor = Supervisor(self.params, self.vision, self.planner, self.pedal)
        self.stats = SurgeonStats()
        self.reset()

    # ------------------------------------------------------------ Operator
    def reset(self, seed: int | None = None) -> None:
        """Start a trial: draw its tremor, perception offsets and pedal willingness from ``seed``."""
        p = self.params
        # Independent streams, so that e.g. a change of tremor parameters leaves the perception draws alone.
        tremor_rng, seen_rng, noise_rng, choice_rng = (
            np.random.default_rng(c) for c in np.random.SeedSequence(seed).spawn(4)
        )
        self.stats = stats = SurgeonStats()
        self.servo.reset(noise_rng, tremor_components(tremor_rng, p.tremor_rms, p.tremor_hz), stats)
        self.vision.reset(seen_rng)
        self.pedal.reset(bool(choice_rng.random() < p.pedal_probability), stats)
        self.grasp.reset(stats)
        self.planner.reset(stats)
        self.clutch.reset(stats)
        self.supervisor.reset(stats)

    @property
    def phase(self) -> str:
        """The surgeon's current task phase, one of :data:`~cosurgeon.operators.surgeon.planning.PHASES`."""
        return self.planner.state.phase

    @property
    def active(self) -> bool:
        """Whether the surgeon is moving the tool itself (always in FC; when intervening or in control otherwise)."""
        return self.supervisor.state.active

    @property
    def hand_position(self) -> Vec:
        """The hand position relative to home (3,) [m]: everything it reported, integrated."""
        return self.servo.state.hand_prev.copy()

    @property
    def pedal_willing(self) -> bool:
        """Whether this trial the surgeon would press the take-over pedal in SEG-A."""
        return self.pedal.state.pedal_willing

    def perceived(self, context: OperatorContext) -> Perception | None:
        """What the surgeon believes the targets are at this context (None for an unusable observation). Does not
        advance its state."""
        obs = np.asarray(context.obs, dtype=np.float64)
        if obs.shape != (19,) or not finite(obs):
            return None
        s = self.vision.scene(obs, context)
        return Perception(tab=s.tab_seen.copy(), goal=s.goal_seen.copy(), yaw_goal=s.yaw_goal)

    def intended_waypoint(self, context: OperatorContext) -> Vec | None:
        """The tool position (3,) [m] the surgeon currently aims for, as it perceives it; None while only the jaws
        act. Does not advance its state."""
        obs = np.asarray(context.obs, dtype=np.float64)
        if obs.shape != (19,) or not finite(obs):
            return None
        self.vision.know_obstacle(context)
        target = self.planner.intended(self.vision.scene(obs, context))
        return None if target is None else target[0].copy()

    def read(self, context: OperatorContext) -> HumanCommand:
        """The hand's command for this tick (see :mod:`cosurgeon.operators.surgeon`)."""
        obs = np.asarray(context.obs, dtype=np.float64)
        t, dt, scale = float(context.time), float(context.dt), float(context.motion_scale)
        if (
            obs.shape != (19,)
            or not finite(obs)
            or not (math.isfinite(t) and math.isfinite(dt) and dt > 0)
            or not (math.isfinite(scale) and scale > 0)
        ):
            return INVALID
        plan = self.planner.state
        if self.servo.state.t0 is None:
            self.servo.start(t)
            plan.t_phase = t
        self.vision.know_obstacle(context)
        s = self.vision.scene(obs, context)
        if plan.path_start is None:
            plan.path_start = s.tip.copy()
        self.planner.update_phase(s, t)
        self._update_mode(s, context, t, dt)
        if self.supervisor.state.active and self.servo.ready(t, plan.wait_until):
            self._decide(s, t, scale, context)
        cmd = self._command(s, context, t, dt)
        self.vision.remember(s, t)
        return cmd

    # ------------------------------------------------------------ per tick
    def _update_mode(self, s: Scene, context: OperatorContext, t: float, dt: float) -> None:
        """Take the tool, or leave it to the agent, as the supervisor decides."""
        sup = self.supervisor.state
        want, immediate, handover = self.supervisor.decide(s, context, t, dt, self.servo.state.stroke is not None)
        if want and not sup.active:
            sup.active = True
            if handover:  # look where the tool is and plan from there, not along the route planned before
                self.planner.replan_from(s)
            self.servo.engage(t, immediate)
        elif not want and sup.active:
            sup.active = False

    def _decide(self, s: Scene, t: float, scale: float, context: OperatorContext) -> None:
        """Plan the next sub-movement (or a clutch cycle) towards the current waypoint."""
        aim = self.planner.aim(s, t)
        whole = self.servo.decide(aim, s, t, scale, self.pedal.gain_for(context.mode))
        if whole and aim is not None and aim.key is not None:
            self.planner.count_attempt(aim.key)

    def _command(self, s: Scene, context: OperatorContext, t: float, dt: float) -> HumanCommand:
        """Move the hand, watch how the tool followed a finished sub-movement, and report."""
        motion = self.servo.move(t, dt)
        active = self.supervisor.state.active
        if motion.finished is not None and not motion.finished.clutched and active:
            self.pedal.observe(motion.finished, s.tip, context.mode, t)
        plan = self.planner.state
        acting = active or context.mode not in ("sup", "seg-s", "seg-a")
        jaw = self.grasp.jaw_closed(acting, plan.phase, plan.t_phase, s.jaw, t)
        return HumanCommand(
            dpos=motion.dpos,
            dyaw=float(motion.dyaw),
            jaw_closed=bool(jaw),
            clutch=bool(motion.clutch),
            pedal=self.pedal.pressed(t),
        )
