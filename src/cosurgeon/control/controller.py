"""The shared controller: one control tick as a component, with its state, and no simulator.

:class:`SharedController` holds the controller state (tremor-filter memory, the integrated hand position, the clutch,
the pedal latch, the mode, the device-dropout timer, who set the jaw last) and turns one tick's inputs into a robot
command and a record:

1. **Operator.** An invalid command (device dropout, a non-finite reading) holds the tool and records a
   ``device_dropout`` event. It never reaches the robot. A dropout longer than ``dropout_abort_s`` aborts the trial.
2. **Human command** ``dx_h = filter(p_h)_k - filter(p_h)_{k-1}``. ``p_h`` is the integrated hand position times
   ``motion_scale`` (dVRK default 0.2), frozen while the clutch is pressed, so the hand can be repositioned without
   moving the robot. ``filter`` is the tremor filter; in FC it is the only processing.
3. **Agent command** ``dx_a = action[:3] * max_speed * control_dt`` (and its yaw and jaw) from the agent's action,
   decoded by the one :class:`~cosurgeon.task.action.ActionCodec`.
4. **Mode and law** (:mod:`cosurgeon.control.modes`): Table I and the take-over pedal choose ``blend``, ``human`` or
   ``agent``. In ``blend`` the configured arbiter (eqs. (1)-(2) by default, :mod:`cosurgeon.control.arbitration`)
   combines ``dx_h`` and ``dx_a`` given the deviation distance ``D``. The yaw and jaw rules say who commands the wrist
   and the jaw.
5. **Clutch.** With ``clutch_pauses`` (default), pressing the clutch pauses the robot in every mode, agent included
   (the paper: in SUP and SEG-A "the clutch served as a pause"); otherwise the agent goes on while the hand is
   decoupled.

The controller returns increments; the caller bounds them (:func:`cosurgeon.control.safety.bound_command`) and sends
them to a robot (:mod:`cosurgeon.robots`). Lengths [m], angles [rad], times [s].
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import NDArray

from cosurgeon.control.arbitration import Arbiter, make_arbiter
from cosurgeon.control.deviation import DeviationConfig
from cosurgeon.control.modes import JAW_RULES, SEG_JAW_RULES, YAW_RULES, Mode, as_mode, check_choice, mode_law
from cosurgeon.control.tremor import TREMOR_FILTERS, TremorFilter, make_tremor_filter
from cosurgeon.errors import ConfigError
from cosurgeon.operators.base import HumanCommand
from cosurgeon.task import ActionCodec, TaskView

__all__ = ["ARBITER_NAMES", "RobotCommand", "SharedControlConfig", "SharedController", "TickRecord"]

ARBITER_NAMES: tuple[str, ...] = ("priority", "linear", "fixed", "switch")


@dataclass(frozen=True)
class SharedControlConfig:
    """Settings of the shared controller and of a trial (lengths [m], times [s], angles [rad])."""

    control_dt: float = 0.02
    """Control period [s] (50 Hz); in simulation a whole multiple of the 4 ms physics step."""
    time_limit: float = 120.0
    """A trial ends unsuccessfully after this long [s]."""
    max_speed: float = 0.05
    """Tool-tip speed limit [m/s], also the agents' action scale."""
    max_yaw_rate: float = math.pi / 2
    """Tool yaw-rate limit [rad/s], also the agents' action scale."""
    motion_scale: float = 0.2
    """Robot motion per unit hand motion (dVRK teleoperation default)."""
    d_min: float = 0.005
    """Minimal interference distance of eq. (2) [m]. The paper gives no value; see docs/shared-control.md."""
    d_max: float = 0.02
    """Maximal interference distance of eq. (2) [m]. The paper gives no value; see docs/shared-control.md."""
    arbiter: str = "priority"
    """The blending law: ``priority`` (eqs. 1-2), ``linear``, ``fixed`` or ``switch`` (see
    :mod:`cosurgeon.control.arbitration`). ``priority`` and ``linear`` use d_min/d_max; ``switch`` switches at their
    mid-point; ``fixed`` blends with ``arbiter_alpha``."""
    arbiter_alpha: float = 0.5
    """The human's constant share for the ``fixed`` arbiter."""
    near_radius: float = 0.02
    """Horizontal distance to the current target under which SEG modes hand over to the operator [m]."""
    near_exit_radius: float = 0.03
    """Horizontal distance to the same target beyond which a tool that was near counts as away again [m]: the
    hand-over has hysteresis, so that a tool on the ``near_radius`` circle does not flip the authority between the
    operator and the agent every few ticks (measured: a SEG-A trial that chattered there for 240 s until it timed
    out; docs/study.md). The target changes (tab or goal) when the grasp flag does, and that resets it.
    ``near_exit_radius = near_radius`` switches without hysteresis."""
    dropout_abort_s: float = 1.0
    """A device dropout longer than this aborts the trial [s]."""
    tremor_filter: str = "butterworth"
    """Tremor filter kind (see :func:`cosurgeon.control.tremor.make_tremor_filter`), or ``"none"``."""
    jaw_rule: str = "last-change"
    """Who commands the jaw in the blended law: ``last-change``, ``leader`` or ``human`` (:mod:`~.modes`)."""
    seg_jaw: str = "hold"
    """Who commands the jaw in the SEG modes (SEG-S and SEG-A). The paper (Sec. III-A): "During movements towards
    targets, the agent performs the task under supervision (SEG-S) or autonomously (SEG-A). This corresponds to the
    approach and repositioning of the block. When in close range to the target, the authority is switched to the
    human that performs the necessary physical interactions. This corresponds to picking up and placing down the
    block." ``hold`` (model r6 on): the operator's where the operator alone drives (near the target, or after the
    pedal), and held as it was while the agent drives or blends, so that nobody grasps or releases during a movement;
    ``operator``: the operator's in every segment (models r4-r5: a hands-off operator's gripper then released a
    block at the hand-over, docs/study.md); ``law``: whoever the law gives the tool, the agent in SEG-A's approach and
    ``jaw_rule`` in SEG-S's (model r3 and before)."""
    yaw_rule: str = "blend"
    """Who commands the tool yaw in the blended law: ``blend`` or ``leader`` (:mod:`~.modes`)."""
    clutch_pauses: bool = True
    """Pressing the clutch pauses the robot in every mode, agent included; False: the agent goes on."""
    deviation: DeviationConfig = field(default_factory=DeviationConfig)
    """Reference-path horizon and regeneration rule."""

    def __post_init__(self) -> None:
        for name in ("control_dt", "time_limit", "max_speed", "max_yaw_rate", "motion_scale", "dropout_abort_s"):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and math.isfinite(v) and v > 0):
                raise ConfigError(f"{name} must be a positive number, got {v!r}")
        if not (math.isfinite(self.d_min) and math.isfinite(self.d_max) and 0 <= self.d_min < self.d_max):
            raise ConfigError(
                f"need 0 <= d_min < d_max [m], got d_min={self.d_min}, d_max={self.d_max}; "
                "d_max must exceed d_min (the band over which authority passes from agent to human)"
            )
        if not (math.isfinite(self.near_radius) and self.near_radius > 0 and self.near_exit_radius >= self.near_radius):
            raise ConfigError(
                f"need 0 < near_radius <= near_exit_radius [m], got near_radius={self.near_radius}, "
                f"near_exit_radius={self.near_exit_radius}"
            )
        check_choice("arbiter", self.arbiter, ARBITER_NAMES)
        check_choice("jaw rule", self.jaw_rule, JAW_RULES)
        check_choice("yaw rule", self.yaw_rule, YAW_RULES)
        check_choice("SEG jaw rule", self.seg_jaw, SEG_JAW_RULES)
        if self.tremor_filter != "none":
            check_choice("tremor filter", self.tremor_filter, tuple(TREMOR_FILTERS))
        self.make_arbiter()  # validates the arbiter's own parameters

    @property
    def step_len(self) -> float:
        """Tool-tip translation per tick at action magnitude 1 [m] (``max_speed * control_dt``)."""
        return self.max_speed * self.control_dt

    @property
    def yaw_step(self) -> float:
        """Yaw change per tick at action magnitude 1 [rad] (``max_yaw_rate * control_dt``)."""
        return self.max_yaw_rate * self.control_dt

    @property
    def codec(self) -> ActionCodec:
        """The action codec of this loop (normalised agent actions to increments per tick)."""
        return ActionCodec(self.step_len, self.yaw_step)

    def make_arbiter(self) -> Arbiter:
        """The configured arbitration law."""
        if self.arbiter in ("priority", "linear"):
            return make_arbiter(self.arbiter, d_min=self.d_min, d_max=self.d_max)
        if self.arbiter == "switch":
            return make_arbiter("switch", threshold=0.5 * (self.d_min + self.d_max))
        return make_arbiter("fixed", alpha=self.arbiter_alpha)


class RobotCommand(NamedTuple):
    """What the controller asks of the robot for one tick: increments, before safety bounds them.

    ``dx`` (3,) [m], ``dyaw`` [rad]; ``hold``: send no new motion (a dropout, or the clutch pausing the robot).
    """

    dx: NDArray[np.float64]
    dyaw: float
    jaw_closed: bool
    hold: bool


class TickRecord(NamedTuple):
    """What the controller decided on one tick (for logs, metrics and the HUD).

    Attributes:
        time: tick start [s] since the trial began.
        dx_h, dx_a, dx: the human command (scaled, filtered), the agent command and the combined command (3,) [m].
        k_alpha: the human's priority in [0, 1] (1 when the operator alone drives, 0 for the agent alone).
        D: the deviation distance used [m] (NaN when no reference path is kept).
        law: ``"blend"``, ``"human"`` or ``"agent"``.
        authority: ``"agent"``, ``"shared"`` or ``"human"``.
        clutch: the clutch pedal is pressed. pedal: the take-over pedal is pressed (raw). pedal_latched: taken over.
        hand_path: master-side hand path this tick while coupled (clutch released), unscaled [m].
        human_contribution: the tool motion the human contributed under the active law, ``w_h |dx_h|`` [m].
        jaw_closed: the executed jaw command. jaw_by: who set it (``"human"`` or ``"agent"``).
        events: events of this tick (authority switches, pedal, dropouts).
        abort: why the trial must stop, or None.
    """

    time: float
    dx_h: NDArray[np.float64]
    dx_a: NDArray[np.float64]
    dx: NDArray[np.float64]
    k_alpha: float
    D: float
    law: str
    authority: str
    clutch: bool
    pedal: bool
    pedal_latched: bool
    hand_path: float
    human_contribution: float
    jaw_closed: bool
    jaw_by: str
    events: tuple[dict[str, Any], ...]
    abort: str | None


_ZERO3 = np.zeros(3)


class SharedController:
    """The per-tick logic of shared control (see the module docstring). Knows no simulator and no ROS.

    Args:
        mode: ``"sup"``, ``"seg-s"``, ``"seg-a"`` or ``"fc"``.
        config: the controller settings.

    Example:
        >>> import numpy as np
        >>> from cosurgeon.operators.base import HumanCommand
        >>> c = SharedController("sup")
        >>> c.reset()
        >>> view = TaskView((0.0, 0.0, 0.0), 0.0, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), False, time=0.0)
        >>> cmd, rec = c.step(HumanCommand(), np.array([1.0, 0, 0, 0, 1.0]), view, D=0.0)
        >>> rec.law, rec.authority, round(float(cmd.dx[0]), 6)
        ('blend', 'agent', 0.001)
    """

    def __init__(self, mode: Mode | str, config: SharedControlConfig | None = None) -> None:
        self.mode: Mode = as_mode(mode)
        self.config = config or SharedControlConfig()
        cfg = self.config
        self.arbiter = cfg.make_arbiter()
        self._codec = cfg.codec
        self._filter: TremorFilter | None = (
            None if cfg.tremor_filter == "none" else make_tremor_filter(1.0 / cfg.control_dt, cfg.tremor_filter)
        )
        self.reset()

    def reset(self) -> None:
        """Start a trial: clear the filter, the hand position, the pedal latch, the timers."""
        self._p_h = np.zeros(3)
        self._filtered_prev = np.zeros(3)
        if self._filter is not None:
            self._filter.reset(self._p_h)
        self.pedal_latched = False
        self.authority = ""
        self.agent_velocity = np.zeros(3)
        self._dropout_since: float | None = None
        self._last_jaw_h = False
        self._last_human_jaw: bool | None = None
        self._last_agent_jaw: bool | None = None
        self._jaw_by = "agent"
        self._jaw = False
        self._near: tuple[bool, bool] = (False, False)  # (near, grasped): the hand-over's hysteresis state

    def step(
        self,
        human: HumanCommand,
        agent_action: NDArray[np.floating] | None,
        view: TaskView,
        D: float,
    ) -> tuple[RobotCommand, TickRecord]:
        """One control tick.

        Args:
            human: the operator's command this tick (``valid=False`` for a dropout).
            agent_action: the agent's normalised action (5,) ``[vx, vy, vz, yaw_rate, jaw]`` in [-1, 1], or None
                (no agent; the agent's command is zero and it never holds the jaw).
            view: the tick's task view: its time [s] (the trial's clock), the tip and the current target.
            D: distance from the tool tip to the agent's reference path [m]; NaN when no path is kept.

        Returns:
            The robot command and the tick's record.
        """
        cfg = self.config
        t = view.time
        events: list[dict[str, Any]] = []
        human, valid, abort = self._check_operator(human, t, events)
        hand_path, dx_h = self._human_command(human, valid)
        dx_a, dyaw_a, jaw_a = self._agent_command(agent_action, human.jaw_closed)

        # Mode and law.
        law = mode_law(self.mode, self._near_target(view), self.pedal_latched)
        if law == "blend":
            dx, rec = self.arbiter.arbitrate(dx_h, dx_a, D)
            k, w_h, w_a = float(rec.k_alpha), float(rec.human_weight), float(rec.agent_weight)
            authority = rec.authority
        elif law == "human":
            dx, k, w_h, w_a, authority = dx_h, 1.0, 1.0, 0.0, "human"
        else:
            dx, k, w_h, w_a, authority = dx_a, 0.0, 0.0, 1.0, "agent"
        if authority != self.authority:
            events.append({"kind": "authority", "time": t, "from": self.authority or None, "to": authority})
            self.authority = authority

        # Wrist and jaw.
        human_leads = law == "human" or (law == "blend" and k >= 0.5)
        if law == "blend" and cfg.yaw_rule == "blend":
            dyaw = w_h * human.dyaw + w_a * dyaw_a
        else:
            dyaw = human.dyaw if human_leads else dyaw_a
        jaw, jaw_by = self._jaw_rule(law, human_leads, human.jaw_closed, jaw_a)

        hold = not valid
        if human.clutch and cfg.clutch_pauses and law != "human":
            hold = True  # the clutch pauses the robot; in "human" dx_h is already zero while clutched
        contribution = 0.0 if hold else w_h * math.sqrt(float(dx_h @ dx_h))
        if hold:
            dx, dyaw, jaw = _ZERO3, 0.0, self._jaw
        self._jaw = jaw
        record = TickRecord(
            time=t,
            dx_h=dx_h,
            dx_a=dx_a,
            dx=dx,
            k_alpha=k,
            D=D,
            law=law,
            authority=authority,
            clutch=bool(human.clutch),
            pedal=bool(human.pedal),
            pedal_latched=self.pedal_latched,
            hand_path=hand_path,
            human_contribution=contribution,
            jaw_closed=jaw,
            jaw_by=jaw_by,
            events=tuple(events),
            abort=abort,
        )
        return RobotCommand(dx, float(dyaw), jaw, hold), record

    def _check_operator(
        self, human: HumanCommand, t: float, events: list[dict[str, Any]]
    ) -> tuple[HumanCommand, bool, str | None]:
        """The dropout timer and the pedal latch: (the command to use, whether it was valid, why to abort or None)."""
        abort: str | None = None
        valid = human.valid and _finite(human.dpos) and math.isfinite(human.dyaw)
        if not valid:
            if self._dropout_since is None:
                self._dropout_since = t
                events.append({"kind": "device_dropout", "time": t})
            if t - self._dropout_since >= self.config.dropout_abort_s - 1e-12:
                abort = "device dropout"
                events.append({"kind": "abort", "time": t, "reason": abort})
            human = HumanCommand(jaw_closed=self._last_jaw_h)
        elif self._dropout_since is not None:
            events.append({"kind": "device_restored", "time": t})
            self._dropout_since = None
        self._last_jaw_h = human.jaw_closed
        if human.pedal and not self.pedal_latched:
            self.pedal_latched = True
            events.append({"kind": "pedal", "time": t})
        return human, valid, abort

    def _human_command(self, human: HumanCommand, valid: bool) -> tuple[float, NDArray[np.float64]]:
        """(hand path this tick [m], dx_h (3,) [m]): clutch-aware, scaled, tremor-filtered."""
        hand_path = 0.0
        if not human.clutch and valid:
            dpos = human.dpos
            hand_path = math.sqrt(float(dpos[0]) ** 2 + float(dpos[1]) ** 2 + float(dpos[2]) ** 2)
            self._p_h = self._p_h + self.config.motion_scale * np.asarray(dpos, dtype=np.float64)
        filtered = self._filter.filter(self._p_h) if self._filter is not None else self._p_h
        dx_h = filtered - self._filtered_prev
        self._filtered_prev = filtered
        return hand_path, dx_h

    def _agent_command(
        self, agent_action: NDArray[np.floating] | None, jaw_h: bool
    ) -> tuple[NDArray[np.float64], float, bool]:
        """(dx_a (3,) [m], dyaw_a [rad], jaw closed) of the agent's action; zero motion and the human's jaw without."""
        if agent_action is not None and self.mode != "fc":
            inc = self._codec.decode(agent_action)
            dx_a, dyaw_a, jaw_a = np.array(inc.dx), inc.dyaw, inc.jaw_closed
        else:
            dx_a, dyaw_a, jaw_a = _ZERO3, 0.0, jaw_h
        self.agent_velocity = dx_a / self.config.control_dt
        return dx_a, dyaw_a, jaw_a

    def _near_target(self, view: TaskView) -> bool:
        """Near the current target (:meth:`TaskView.target_distance`), with the hand-over's hysteresis."""
        cfg = self.config
        grasped = view.grasped
        was_near = self._near == (True, grasped)  # near the same target on the last tick
        near = view.target_distance() <= (cfg.near_exit_radius if was_near else cfg.near_radius)
        self._near = (near, grasped)
        return near

    def _jaw_rule(self, law: str, human_leads: bool, jaw_h: bool, jaw_a: bool) -> tuple[bool, str]:
        rule = self.config.jaw_rule
        changed_h = self._last_human_jaw is not None and jaw_h != self._last_human_jaw
        changed_a = self._last_agent_jaw is not None and jaw_a != self._last_agent_jaw
        self._last_human_jaw, self._last_agent_jaw = jaw_h, jaw_a
        if self.config.seg_jaw != "law" and self.mode in ("seg-s", "seg-a"):
            # Segmented control: picking up and placing down are the operator's, near the target.
            if law == "human" or self.config.seg_jaw == "operator":
                return jaw_h, "human"
            return self._jaw, "human"  # "hold": a movement segment keeps the jaw as the operator left it
        if law != "blend":
            return (jaw_h, "human") if law == "human" else (jaw_a, "agent")
        if rule == "human":
            return jaw_h, "human"
        if rule == "leader":
            return (jaw_h, "human") if human_leads else (jaw_a, "agent")
        # last-change: whoever last asked for a change of the executed jaw decides (the operator wins a tie). A change
        # that only agrees with the jaw as it is (an operator mirroring what it sees) passes nothing over.
        if changed_h and jaw_h != self._jaw:
            self._jaw_by = "human"
        elif changed_a and jaw_a != self._jaw:
            self._jaw_by = "agent"
        return (jaw_h, "human") if self._jaw_by == "human" else (jaw_a, "agent")


def _finite(v: NDArray[np.floating]) -> bool:
    """``bool(np.isfinite(v).all())``, on plain floats for a float64 vector (once per tick)."""
    if type(v) is np.ndarray and v.dtype == np.float64 and v.ndim == 1:
        return all(map(math.isfinite, v.tolist()))
    return bool(np.isfinite(v).all())
