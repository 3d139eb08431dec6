"""The virtual dVRK's surgeon side: an MTM that stays rigid until it is freed, the foot pedals, and the console's own
teleoperation (which, left on, writes the PSM's ``servo_cp`` too, as a real one does). Served by
:class:`cosurgeon.robots.virtual_dvrk.VirtualDVRK`.

After the dVRK 2.x API (sawIntuitiveResearchKit wiki "API 2.x": Arms/All, MTM, Console/Tele-operation, Console/Foot
pedals) and ``mtsIntuitiveResearchKitArm.cpp``:

- **The MTM** has the arm life cycle (:class:`~cosurgeon.robots.lifecycle.ArmStateMachine`): nothing but
  ``operating_state`` is published before it is powered, and no ``measured_cp`` before it is homed. A homed MTM holds
  its position under its joint controller: the hand (:func:`scripted_hand`, or any ``hand(t)``) cannot move it. It is
  freed the way the dVRK's own teleoperation frees it: ``use_gravity_compensation`` true and an effort command
  (``body/servo_cf``, a zero wrench, or ``free``); ``hold`` (or any position command) makes it rigid again. Freed, it
  follows the hand from where it was; ``lock_orientation`` (a ``geometry_msgs/Quaternion``) keeps its orientation
  there until ``unlock_orientation``; ``orientation_locked`` reports it. The gripper is passive: it always follows the
  hand.
- **The pedals** (``sensor_msgs/Joy``, ``buttons[0]`` 1 pressed, 0 released, published on change and latched):
  ``/footpedals/clutch``, ``camera``, ``coag``; the console mirrors them as ``/console/clutch``, ``/console/camera``
  and ``/console/operator_present`` (COAG is the operator-present pedal of a console without a head sensor).
- **The console's teleoperation** (``/console/teleop/enable`` and ``/console/teleop/enabled``, ``std_msgs/Bool``;
  ``teleop/set_scale`` and ``teleop/scale``, ``std_msgs/Float64``, default 0.2): while enabled and the operator is
  present without the clutch, it frees the MTM and writes the PSM's ``servo_cp`` from the MTM's motion times the
  scale (into the arm directly, as the dVRK's teleoperation component does, not over ROS).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from cosurgeon.robots.lifecycle import ArmStateMachine, not_ready_warning

__all__ = [
    "ConsoleTeleop",
    "HandSample",
    "MTMModel",
    "Pedals",
    "quaternion_of_yaw",
    "scripted_hand",
    "yaw_of_quaternion",
]

Message = tuple[str, str]


class HandSample(NamedTuple):
    """What a surgeon's hand does on an MTM at one instant.

    Attributes:
        position: MTM tip position (3,) in its display frame [m].
        yaw: rotation of the MTM tip about the display's z axis [rad].
        gripper: MTM gripper angle [rad] (about 0 when squeezed).
        clutch, camera, coag: foot pedals held (COAG: the operator is present).
    """

    position: tuple[float, float, float]
    yaw: float
    gripper: float
    clutch: bool = False
    camera: bool = False
    coag: bool = False


def scripted_hand(t: float) -> HandSample:
    """A scripted hand motion at time ``t`` [s]: a slow figure in x-y (3 cm by 2 cm), a small z bob, a yaw sway of
    0.3 rad, the gripper closed for 2 s in every 4 s, the clutch held from 8.5 s to 10 s of every 10 s, and the
    operator present (COAG held) throughout."""
    two_pi = 2.0 * math.pi
    pos = (
        0.03 * math.sin(two_pi * 0.2 * t),
        0.02 * math.sin(two_pi * 0.1 * t),
        0.005 * math.sin(two_pi * 0.05 * t),
    )
    return HandSample(
        position=pos,
        yaw=0.3 * math.sin(two_pi * 0.1 * t),
        gripper=0.0 if (t % 4.0) >= 2.0 else 0.8,
        clutch=(t % 10.0) >= 8.5,
        coag=True,
    )


@dataclass
class _Rigid:
    """Where the MTM is held while rigid, and the hand sample when it was last freed."""

    position: NDArray[np.float64]
    yaw: float
    hand_at_free: HandSample | None = None


class MTMModel:
    """The MTM's state (no ROS): life cycle, rigid or freed, orientation lock, and its pose from the hand.

    Args:
        name: the MTM's name in its messages (``MTMR``).
        hand: ``hand(t)`` -> :class:`HandSample`, ``t`` [s] since the model started.
        start_state: ``DISABLED``, ``ENABLED`` or ``HOMED``.
        power_time, calibrate_time, homing_time: the life cycle's durations [s].
        clock: a monotonic clock [s].
    """

    def __init__(
        self,
        name: str = "MTMR",
        hand: Callable[[float], HandSample] | None = None,
        start_state: str = "DISABLED",
        power_time: float = 0.2,
        calibrate_time: float = 0.1,
        homing_time: float = 1.0,
        clock: Callable[[], float] = time.perf_counter,
    ) -> None:
        self.name = name
        self.hand = hand or scripted_hand
        self._clock = clock
        self._t0 = clock()
        self.machine = ArmStateMachine(name, power_time, calibrate_time, homing_time, state=start_state)
        h = self.hand(0.0)
        self._rigid = _Rigid(np.asarray(h.position, dtype=np.float64), float(h.yaw))
        self.gravity_compensation = False
        self.effort_mode = False
        self.following = False  # the console's teleoperation drives it (frees it)
        self.locked_yaw: float | None = None
        self._last_warn = -math.inf
        self._dropped = 0

    def now(self) -> float:
        """Seconds since the model started."""
        return self._clock() - self._t0

    def sample(self) -> HandSample:
        """The hand now."""
        return self.hand(self.now())

    @property
    def freed(self) -> bool:
        """Whether the MTM moves with the hand: homed, and freed (gravity compensation with an effort command) or
        driven by the console's teleoperation."""
        return self.machine.ready and ((self.gravity_compensation and self.effort_mode) or self.following)

    def _update_freedom(self, was_free: bool, t: float) -> None:
        now_free = self.freed
        if now_free and not was_free:
            self._rigid.hand_at_free = self.hand(t)
        elif was_free and not now_free:
            p, yaw = self._pose_at(t, free=True)
            self._rigid = _Rigid(p, yaw)

    def _pose_at(self, t: float, free: bool) -> tuple[NDArray[np.float64], float]:
        r = self._rigid
        if not free or r.hand_at_free is None:
            return r.position.copy(), r.yaw
        h, h0 = self.hand(t), r.hand_at_free
        p = r.position + np.asarray(h.position) - np.asarray(h0.position)
        yaw = r.yaw + (h.yaw - h0.yaw)
        return p, yaw

    def pose(self) -> tuple[NDArray[np.float64], float]:
        """The MTM tip's position (3,) [m] and yaw [rad] in the display frame now (the locked yaw while locked)."""
        p, yaw = self._pose_at(self.now(), free=self.freed)
        return p, (self.locked_yaw if self.locked_yaw is not None else yaw)

    # ------------------------------------------------------------------------------------------------- commands
    def _not_ready(self, command: str) -> list[Message]:
        if self.machine.ready:
            self._dropped, self._last_warn = 0, -math.inf
            return []
        out: list[Message] = []
        t = self.now()
        if t - self._last_warn > 2.0:
            out.append(("warning", not_ready_warning(self.name, command, self._dropped)))
            self._last_warn = t
        self._dropped += 1
        return out

    def _change(self, fn: Callable[[], None]) -> None:
        t = self.now()
        was = self.freed
        fn()
        self._update_freedom(was, t)

    def state_command(self, command: str) -> list[Message]:
        """``state_command`` (as :class:`~cosurgeon.robots.lifecycle.ArmStateMachine`); leaving ``HOMED`` makes the
        MTM rigid (effort mode off)."""
        out: list[Message] = []

        def apply() -> None:
            out.extend(self.machine.command(command, self.now()))
            if not self.machine.ready:
                self.effort_mode = False

        self._change(apply)
        return out

    def step(self) -> list[Message]:
        """Run the life cycle's timed transitions."""
        out: list[Message] = []
        self._change(lambda: out.extend(self.machine.step(self.now())))
        return out

    def use_gravity_compensation(self, on: bool) -> list[Message]:
        """``use_gravity_compensation``."""
        self._change(lambda: setattr(self, "gravity_compensation", bool(on)))
        return []

    def effort(self, command: str) -> list[Message]:
        """An effort command (``body/servo_cf``, ``free``): effort mode, refused before homing."""
        out = self._not_ready(command)
        if not out and self.machine.ready:
            self._change(lambda: setattr(self, "effort_mode", True))
        return out

    def hold(self) -> list[Message]:
        """``hold`` (or any position command): rigid where it is."""
        out = self._not_ready("hold")
        if not out and self.machine.ready:
            self._change(lambda: setattr(self, "effort_mode", False))
        return out

    def set_following(self, on: bool) -> None:
        """The console's teleoperation follows (frees the MTM) or stops."""
        self._change(lambda: setattr(self, "following", bool(on)))

    def lock_orientation(self, yaw: float | None) -> None:
        """``lock_orientation`` at ``yaw`` [rad] (the quaternion's yaw), or ``unlock_orientation`` (None)."""
        self.locked_yaw = None if yaw is None else float(yaw)


@dataclass
class Pedals:
    """The foot pedals' last published state (None: never published)."""

    clutch: bool | None = None
    camera: bool | None = None
    coag: bool | None = None

    def changes(self, s: HandSample) -> list[tuple[str, bool]]:
        """The pedals whose state differs from the last published one, updating it."""
        out: list[tuple[str, bool]] = []
        for k in ("clutch", "camera", "coag"):
            v = bool(getattr(s, k))
            if getattr(self, k) != v:
                setattr(self, k, v)
                out.append((k, v))
        return out


@dataclass
class ConsoleTeleop:
    """The console's MTM-to-PSM teleoperation (no ROS): on or off, the scale, and whether it follows now.

    :meth:`step` returns the PSM displacement [m] (base frame) to apply this cycle, or None.
    """

    enabled: bool = False
    scale: float = 0.2
    _prev: NDArray[np.float64] | None = None

    def step(self, mtm: MTMModel, operator_present: bool, clutch: bool, arm_ready: bool) -> NDArray[np.float64] | None:
        """The PSM displacement of this cycle (the MTM's motion since the last cycle times the scale), while enabled,
        the operator present, the clutch released and the PSM ready; also frees (or stops freeing) the MTM."""
        following = self.enabled and operator_present and not clutch and arm_ready and mtm.machine.ready
        mtm.set_following(following)
        if not following:
            self._prev = None
            return None
        p, _ = mtm.pose()
        prev, self._prev = self._prev, p
        if prev is None:
            return None
        out: NDArray[np.float64] = self.scale * (p - prev)
        return out


def yaw_of_quaternion(x: float, y: float, z: float, w: float) -> float:
    """The yaw [rad] of a quaternion ``(x, y, z, w)`` (its rotated x axis in the xy plane)."""
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def quaternion_of_yaw(yaw: float) -> tuple[float, float, float, float]:
    """The quaternion ``(x, y, z, w)`` of a rotation ``yaw`` [rad] about z."""
    return 0.0, 0.0, math.sin(yaw / 2.0), math.cos(yaw / 2.0)
