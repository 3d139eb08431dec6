"""Touching the peg board for the registration (``cosurgeon dvrk register``): prompt each known point, wait for the
experimenter's confirmation (Enter, or a press of the clutch or COAG pedal), read the tool tip in the arm's base frame,
then fit (:mod:`cosurgeon.robots.registration`).

The experimenter moves the tool with the arm's own clutch button or the console's teleoperation (cosurgeon streams
nothing while touching); :func:`touch_points` only reads ``measured_cp``. Scripted (``--script``, for tests and dry
runs), the arm is moved to each given base-frame position with ``move_cp`` (orientation kept) and each touch is
confirmed at once.
"""

from __future__ import annotations

import contextlib
import math
import sys
import threading
import time
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from cosurgeon.errors import ConfigError

__all__ = ["Confirmation", "describe_peg", "read_tip", "settle", "touch_points"]

#: How far above a point a scripted touch starts its last, straight approach [m].
APPROACH = 0.008
_SIDES = ("right", "far right", "far left", "left", "near left", "near right")  # peg k at 60 deg * k from +x


def describe_peg(name: str) -> str:
    """Where a peg is, for the experimenter (``peg3`` -> ``"the left group's left peg"``), seen from the endoscope
    (+x right, +y away from the camera)."""
    try:
        i = int(name.removeprefix("peg"))
    except ValueError:
        return name
    group = "left" if i < 6 else "right"
    return f"the {group} group's {_SIDES[i % 6]} peg"


class Confirmation:
    """Waits for the experimenter to confirm a touch: Enter on stdin, or a press of one of the pedals (a
    ``sensor_msgs/Joy`` whose ``buttons[0]`` becomes 1).

    Args:
        pedal_topics: the pedals that confirm (e.g. ``/footpedals/clutch``, ``/footpedals/coag``); empty: none.
        keys: read Enter from stdin.
    """

    def __init__(self, pedal_topics: Sequence[str] = (), keys: bool = True) -> None:
        self._event = threading.Event()
        self._pressed: dict[str, bool] = {}
        self._subs: list[Any] = []
        self._keys = keys
        self._reader: threading.Thread | None = None
        if pedal_topics:
            from cosurgeon.robots import ros

            m = ros.ros_modules()
            rospy = ros.ensure_node("cosurgeon_register")
            self._subs = [
                rospy.Subscriber(t, m["sensor_msgs"].Joy, self._on_pedal, t, queue_size=5) for t in pedal_topics
            ]

    def _on_pedal(self, msg: Any, topic: str) -> None:
        down = bool(msg.buttons) and int(msg.buttons[0]) == 1
        was = self._pressed.get(topic)
        self._pressed[topic] = down
        if down and was is False:  # a press, not the latched state at connection
            self._event.set()

    def _read_keys(self) -> None:
        for _ in sys.stdin:
            self._event.set()
        self._keys = False  # stdin closed

    def wait(self) -> None:
        """Block until Enter or a pedal press."""
        self._event.clear()
        if self._keys and self._reader is None:
            self._reader = threading.Thread(target=self._read_keys, name="register-keys", daemon=True)
            self._reader.start()
        if not self._keys and not self._subs:
            raise ConfigError("nothing can confirm a touch: stdin is closed and no pedal is watched")
        while not self._event.wait(0.1):
            if not self._keys and not self._subs:
                raise ConfigError("stdin closed while waiting for a touch to be confirmed")

    def close(self) -> None:
        """Unregister the pedals."""
        for s in self._subs:
            with contextlib.suppress(Exception):
                s.unregister()
        self._subs = []


def read_tip(robot: Any, seconds: float = 0.2) -> NDArray[np.float64]:
    """The tool tip from ``robot.measured_cp()`` averaged over ``seconds`` [s] of fresh messages (3,) [m], in the
    robot's frame (the base frame, for a robot with the identity registration)."""
    samples: list[NDArray[np.float64]] = []
    end = time.perf_counter() + seconds
    last = math.nan
    while time.perf_counter() < end or not samples:
        s = robot.measured_cp()
        if s.stamp != last:
            samples.append(np.asarray(s.value.position, dtype=np.float64))
            last = s.stamp
        time.sleep(0.005)
        if time.perf_counter() > end + 2.0:
            break
    mean: NDArray[np.float64] = np.mean(np.array(samples), axis=0)
    return mean


def settle(robot: Any, still: float = 5e-6, timeout: float = 3.0) -> None:
    """Wait until the tip moves less than ``still`` [m] in 50 ms (a scripted touch resting), at most ``timeout`` [s]."""
    end = time.perf_counter() + timeout
    prev = np.asarray(robot.measured_cp().value.position, dtype=np.float64)
    while time.perf_counter() < end:
        time.sleep(0.05)
        here = np.asarray(robot.measured_cp().value.position, dtype=np.float64)
        if float(np.linalg.norm(here - prev)) < still:
            return
        prev = here


def touch_points(
    robot: Any,
    points: Sequence[tuple[str, NDArray[np.float64]]],
    echo: Callable[[str], None],
    confirm: Confirmation | None = None,
    script: Sequence[Sequence[float]] | None = None,
) -> NDArray[np.float64]:
    """Touch each of ``points`` and return where the tip was, in the robot's frame (N, 3) [m].

    Args:
        robot: a :class:`~cosurgeon.robots.crtk.CRTKRobot` with the identity registration (its frame is the arm's base
            frame), brought up.
        points: ``(name, task-frame point)`` in the order to touch (:func:`~cosurgeon.robots.registration.
            board_points`).
        echo: prints a line for the experimenter.
        confirm: what confirms each touch (not used with ``script``).
        script: instead of a person, the base-frame positions to ``move_cp`` the tip to, one per point.

    Raises:
        ConfigError: ``script`` has the wrong shape, or nothing can confirm.
        ArmStateError, RobotFaultError: a scripted move fails.
    """
    if script is not None and (len(script) != len(points) or any(len(p) != 3 for p in script)):
        raise ConfigError(f"the touch script must hold {len(points)} positions of 3 numbers [m], one per point")
    if script is None and confirm is None:
        raise ConfigError("touching the board needs a confirmation (Enter or a pedal) or a script")
    out = []
    for k, (name, p) in enumerate(points):
        mm = ", ".join(f"{v * 1e3:.1f}" for v in p)
        echo(f"[{k + 1}/{len(points)}] touch the top centre of {name} ({describe_peg(name)}; ({mm}) mm on the board)")
        if script is not None:
            goal = np.asarray(script[k], dtype=np.float64)
            # Come down onto the peg along the shaft, from APPROACH above it, as a person would (sideways the jaws
            # catch on the peg). The shaft is the tool's z axis, which points at the tip.
            shaft = np.asarray(robot.measured_cp_rotation(), dtype=np.float64)[:, 2]
            robot.move_tip(goal - APPROACH * shaft)
            robot.move_tip(goal)
            settle(robot)
        else:
            assert confirm is not None
            echo("      with the tool tip (jaws closed), then press Enter or the clutch/COAG pedal")
            confirm.wait()
        tip = read_tip(robot)
        out.append(tip)
        echo(f"      tip at ({', '.join(f'{v * 1e3:.2f}' for v in tip)}) mm in the arm's base frame")
    return np.array(out)
