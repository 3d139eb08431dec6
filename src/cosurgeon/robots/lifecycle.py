"""The life cycle of a dVRK 2.x arm: its states, the CRTK operating status they map to, and the messages that mean a
fault. Pure (no ROS): the virtual dVRK runs :class:`ArmStateMachine`; the CRTK client reads :class:`ArmStatus` and
:func:`fault_of`.

Source: jhu-dvrk/sawIntuitiveResearchKit ``components/code/mtsIntuitiveResearchKitArm.cpp`` (dVRK 2.x). The arm's
own states and the CRTK ``operating_state`` each one reports (``state``, ``is_busy``; ``is_homed`` is a separate flag
that only ``HOMED`` sets):

=================================  =====================  ========
arm state                          CRTK state             is_busy
=================================  =====================  ========
``DISABLED``                       ``DISABLED``           false
``POWERING``                       ``DISABLED``           true
``ENABLED``                        ``ENABLED``            false
``CALIBRATING_ENCODERS_FROM_POTS``  ``ENABLED``           true
``ENCODERS_BIASED``                ``ENABLED``            false
``HOMING``                         ``ENABLED``            true
``HOMED``                          ``ENABLED``            false (``is_homed`` true)
``PAUSED``                         ``PAUSED``             false
``FAULT``                          ``FAULT``              false
=================================  =====================  ========

``state_command``: ``enable`` asks for ``ENABLED`` (``DISABLED`` -> ``POWERING`` -> ``ENABLED``); ``home`` asks for
``HOMED`` (-> ``CALIBRATING_ENCODERS_FROM_POTS`` -> ``ENCODERS_BIASED`` -> ``HOMING`` -> ``HOMED``); ``disable``,
``pause`` and a fault go there at once; ``resume`` returns to the state before the pause; ``unhome`` clears
``is_homed``. Every state change sends the status ``"<arm>: current state <STATE>"``, every request ``"<arm>: desired
state <STATE>"``. A command that is not valid in the current state sends a warning (the CRTK rules of
``prmOperatingState::ValidCommand``, as this module reads them: ``home`` needs ``ENABLED``; only ``disable`` leaves
``FAULT``).

Motion commands are accepted only while the arm is ``ENABLED`` and homed (``mtsIntuitiveResearchKitArm::ArmIsReady``);
otherwise the arm drops them and warns ``"<arm>: <command>, arm not ready"``, at most every 2 s, with ``" (<n>
errors)"`` counting the drops since the last warning.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field
from typing import NamedTuple

from cosurgeon.errors import ConfigError, CosurgeonError
from cosurgeon.robots.base import RobotTimeoutError

__all__ = [
    "ARM_STATES",
    "FAULT_PATTERNS",
    "ArmFaultError",
    "ArmMessage",
    "ArmStateError",
    "ArmStateMachine",
    "ArmStatus",
    "ConsoleTeleopError",
    "RobotFaultError",
    "fault_of",
    "not_ready_warning",
]

#: The dVRK 2.x arm states (``mtsIntuitiveResearchKitArm::Init``), in the order homing passes through them.
ARM_STATES: tuple[str, ...] = (
    "DISABLED",
    "POWERING",
    "ENABLED",
    "CALIBRATING_ENCODERS_FROM_POTS",
    "ENCODERS_BIASED",
    "HOMING",
    "HOMED",
    "PAUSED",
    "FAULT",
)
#: CRTK operating state and is_busy of each arm state (the table in the module docstring).
_CRTK_OF: dict[str, tuple[str, bool]] = {
    "DISABLED": ("DISABLED", False),
    "POWERING": ("DISABLED", True),
    "ENABLED": ("ENABLED", False),
    "CALIBRATING_ENCODERS_FROM_POTS": ("ENABLED", True),
    "ENCODERS_BIASED": ("ENABLED", False),
    "HOMING": ("ENABLED", True),
    "HOMED": ("ENABLED", False),
    "PAUSED": ("PAUSED", False),
    "FAULT": ("FAULT", False),
}
#: What a warning or an error from the arm means for a trial in progress: the patterns (case-insensitive) that make
#: it a fault, with the fault's kind. Sources: ``ArmIsReady`` ("arm not ready"), ``control_servo_cp`` / ``move_cp``
#: ("unable to solve inverse kinematics"), ``SetControlSpaceAndMode`` ("tool/endoscope needs to be inserted past the
#: cannula"), the PSM's tool and adapter detection ("tool", "adapter"). Anything on the ``error`` topic is a fault too.
FAULT_PATTERNS: tuple[tuple[str, str], ...] = (
    ("not ready", "arm not ready"),
    ("inverse kinematics", "inverse kinematics failed"),
    ("cannula", "tool not past the cannula"),
    ("tool", "tool problem"),
    ("adapter", "adapter problem"),
)


# ------------------------------------------------------------------------------------------------------------ errors
class RobotFaultError(CosurgeonError, RuntimeError):
    """The arm is in FAULT, or will not come up: it must be cleared on the dVRK console before a trial."""


class ArmStateError(RobotFaultError):
    """The arm did not reach a state within its timeout (enable, home, a move); the message names where it stuck."""


class ArmFaultError(RobotFaultError, RobotTimeoutError):
    """The arm faulted during a trial (FAULT, not homed any more, a fault message): the client held it and the trial
    aborts. Also a :class:`~cosurgeon.robots.base.RobotTimeoutError`, the error the trial loop aborts a trial on: a
    faulted arm has stopped answering commands."""


class ConsoleTeleopError(RobotFaultError):
    """The dVRK console's own teleoperation drives the arm too (two writers on ``servo_cp``)."""


# ------------------------------------------------------------------------------------------------------------ status
class ArmStatus(NamedTuple):
    """The CRTK operating status of an arm (``crtk_msgs/OperatingState``).

    Attributes:
        state: ``DISABLED``, ``ENABLED``, ``PAUSED`` or ``FAULT``.
        is_homed: the arm has been homed.
        is_busy: the arm is powering, homing or running a trajectory (``move_*``).
    """

    state: str
    is_homed: bool
    is_busy: bool

    @property
    def ready(self) -> bool:
        """ENABLED, homed and not busy: the arm accepts ``servo_*`` and ``move_*`` (CRTK; ``ArmIsReady``)."""
        return self.state == "ENABLED" and self.is_homed and not self.is_busy

    def describe(self) -> str:
        """E.g. ``"ENABLED (not homed, busy)"``."""
        return f"{self.state} ({'homed' if self.is_homed else 'not homed'}, {'busy' if self.is_busy else 'idle'})"


class ArmMessage(NamedTuple):
    """A message the arm sent on its ``status``, ``warning`` or ``error`` topic (``std_msgs/String``)."""

    level: str  # "status", "warning" or "error"
    text: str
    time: float  # when it arrived [s, the receiver's clock]


def fault_of(level: str, text: str) -> str | None:
    """The fault a message from the arm reports, or None when it reports none.

    An ``error`` is always a fault; a ``warning`` is one when it matches :data:`FAULT_PATTERNS`; a ``status`` never.

    Example:
        >>> fault_of("warning", "PSM1: servo_cp, arm not ready (3 errors)")
        'arm not ready'
        >>> fault_of("warning", "PSM1: PID position limit") is None
        True
        >>> fault_of("error", "PSM1: received [tracking error]")
        'error'
    """
    low = text.lower()
    if level == "warning":
        for pattern, kind in FAULT_PATTERNS:
            if pattern in low:
                return kind
        return None
    if level == "error":
        for pattern, kind in FAULT_PATTERNS:
            if pattern in low:
                return kind
        return "error"
    return None


def not_ready_warning(arm: str, command: str, dropped: int) -> str:
    """The dVRK's warning for a motion command it drops (``ArmIsReady``): ``"PSM1: servo_cp, arm not ready"``, with
    ``" (<n> errors)"`` when more than one was dropped since the last warning."""
    suffix = f" ({dropped} errors)" if dropped > 1 else ""
    return f"{arm}: {command}, arm not ready{suffix}"


# ------------------------------------------------------------------------------------------------- the state machine
@dataclass
class ArmStateMachine:
    """The dVRK arm's state machine on an injected clock (the virtual dVRK runs one per arm).

    Args:
        name: the arm's name in its messages (``PSM1``).
        power_time: how long ``POWERING`` lasts [s].
        calibrate_time: how long ``CALIBRATING_ENCODERS_FROM_POTS`` lasts [s].
        homing_time: how long ``HOMING`` lasts [s].
        state: the state to start in (``DISABLED`` as a dVRK does; ``ENABLED`` or ``HOMED`` to start further on).

    :meth:`command` applies a ``state_command``, :meth:`step` the timed transitions; both return the messages the arm
    sends, as ``(level, text)``. :meth:`status` is the CRTK operating status.
    """

    name: str = "PSM1"
    power_time: float = 0.2
    calibrate_time: float = 0.1
    homing_time: float = 1.0
    state: str = "DISABLED"
    desired: str = field(init=False, default="DISABLED")
    entered: float = field(init=False, default=0.0)
    _resume: tuple[str, str] = field(init=False, default=("ENABLED", "ENABLED"))
    _homed: bool = field(init=False, default=False)

    def __post_init__(self) -> None:
        for t in ("power_time", "calibrate_time", "homing_time"):
            v = getattr(self, t)
            if not (math.isfinite(v) and v >= 0):
                raise ConfigError(f"ArmStateMachine.{t} must be a time >= 0 [s], got {v!r}")
        if self.state not in ("DISABLED", "ENABLED", "HOMED"):
            raise ConfigError(f"an arm starts DISABLED, ENABLED or HOMED, not {self.state!r}")
        self.desired = self.state
        self._homed = self.state == "HOMED"

    # ------------------------------------------------------------------------------------------------ reading
    def status(self) -> ArmStatus:
        """The CRTK operating status (module docstring's table)."""
        state, busy = _CRTK_OF[self.state]
        return ArmStatus(state, self._homed, busy)

    @property
    def homed(self) -> bool:
        """``is_homed``."""
        return self._homed

    @property
    def ready(self) -> bool:
        """The arm accepts motion commands: ``HOMED`` (ENABLED and homed)."""
        return self.state == "HOMED"

    # ------------------------------------------------------------------------------------------------ changing
    def _enter(self, state: str, now: float, out: list[tuple[str, str]]) -> None:
        if state == self.state:
            return
        self.state = state
        self.entered = now
        if state == "HOMED":
            self._homed = True
        elif state in ("DISABLED", "POWERING"):
            self._homed = False  # power off loses the homing (the encoders stay biased on a dVRK; not modelled)
        out.append(("status", f"{self.name}: current state {state}"))

    def _want(self, state: str, now: float, out: list[tuple[str, str]]) -> None:
        self.desired = state
        out.append(("status", f"{self.name}: desired state {state}"))
        if state in ("DISABLED", "PAUSED", "FAULT"):  # direct transitions (SetDesiredState)
            self._enter(state, now, out)

    def command(self, cmd: str, now: float) -> list[tuple[str, str]]:
        """Apply the ``state_command`` ``cmd`` at time ``now`` [s]; returns the messages sent."""
        out: list[tuple[str, str]] = []
        c = cmd.strip().lower()
        crtk = self.status().state
        if c == "disable":
            self._want("DISABLED", now, out)
        elif c == "enable":
            if crtk in ("DISABLED", "ENABLED"):
                if self.state in ("DISABLED", "POWERING"):
                    self._want("ENABLED", now, out)
                else:
                    out.append(("status", f"{self.name}: desired state ENABLED"))  # already powered: nothing to do
            else:
                out.append(("warning", f"{self.name}: enable, not valid in state {crtk} (disable first)"))
        elif c == "home":
            if crtk == "ENABLED":
                self._want("HOMED", now, out)
            else:
                out.append(("warning", f"{self.name}: home, not valid in state {crtk} (enable first)"))
        elif c == "unhome":
            if crtk == "ENABLED":
                self._homed = False
                self.desired = "ENABLED"
                self._enter("ENCODERS_BIASED", now, out)
            else:
                out.append(("warning", f"{self.name}: unhome, not valid in state {crtk}"))
        elif c == "pause":
            if crtk == "ENABLED":
                self._resume = (self.state, self.desired)
                self._want("PAUSED", now, out)
            else:
                out.append(("warning", f"{self.name}: pause, not valid in state {crtk}"))
        elif c == "resume":
            if self.state == "PAUSED":
                current, desired = self._resume
                self.desired = desired
                self._enter(current, now, out)
            else:
                out.append(("warning", f"{self.name}: resume, not valid in state {crtk}"))
        else:
            out.append(("warning", f"{self.name}: {cmd} doesn't seem to be a valid state_command"))
        return out

    def fault(self, reason: str, now: float) -> list[tuple[str, str]]:
        """Go to ``FAULT`` (a tracking error, a power loss...): sends ``reason`` as an error, then the state change."""
        out: list[tuple[str, str]] = [("error", f"{self.name}: {reason}")]
        if self.state != "FAULT":
            self._want("FAULT", now, out)
        return out

    def step(self, now: float) -> list[tuple[str, str]]:
        """Run the timed transitions up to ``now`` [s]; returns the messages sent."""
        out: list[tuple[str, str]] = []
        for _ in range(len(ARM_STATES)):  # at most one pass through the chain per call
            s, since = self.state, now - self.entered
            if s == "DISABLED" and self.desired not in ("DISABLED", "FAULT", "PAUSED"):
                out.append(("status", f"{self.name}: power requested"))
                self._enter("POWERING", now, out)
            elif s == "POWERING" and since >= self.power_time:
                out.append(("status", f"{self.name}: power on"))
                self._enter("ENABLED", now, out)
            elif s == "ENABLED" and self.desired == "HOMED":
                self._enter("CALIBRATING_ENCODERS_FROM_POTS", now, out)
            elif s == "CALIBRATING_ENCODERS_FROM_POTS" and since >= self.calibrate_time:
                self._enter("ENCODERS_BIASED", now, out)
            elif s == "ENCODERS_BIASED" and self.desired == "HOMED":
                self._enter("HOMING", now, out)
            elif s == "HOMING" and since >= self.homing_time:
                self._enter("HOMED", now, out)
            else:
                break
        return out


_NAME_RE = re.compile(r"[^/]+$")


def arm_display_name(arm: str) -> str:
    """The name a dVRK arm uses in its messages: the last part of its namespace (``"ns/PSM1"`` -> ``"PSM1"``)."""
    m = _NAME_RE.search(arm.strip("/"))
    return m.group(0) if m else arm
