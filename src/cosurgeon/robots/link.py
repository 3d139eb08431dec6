"""One dVRK arm's life cycle over ROS (:class:`ArmLink`): its operating state (either crtk_msgs name), its state
commands, and its status, warning and error messages; and the message types an arm advertises
(:func:`arm_message_types`). Used by :class:`~cosurgeon.robots.crtk.CRTKRobot` (the PSM) and
:class:`~cosurgeon.operators.mtm.MTMOperator` (the MTM). ROS is passed in, never imported here."""

from __future__ import annotations

import logging
import math
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from cosurgeon.errors import ConfigError
from cosurgeon.robots.lifecycle import ArmMessage, ArmStateError, ArmStatus, RobotFaultError, fault_of
from cosurgeon.robots.wire import CP_TYPES

__all__ = ["ArmLink", "Latest", "arm_message_types"]

_log = logging.getLogger("cosurgeon.dvrk")


@dataclass
class Latest:
    """The latest message of a topic, with its arrival time [s, time.perf_counter]."""

    msg: Any = None
    arrived: float = -math.inf
    count: int = 0


def arm_message_types(
    ros: Any,
    arm: str,
    timeout: float,
    cp_type: str = "auto",
    uri: str | None = None,
    check_alive: Callable[[], None] | None = None,
) -> tuple[str, str]:
    """The class names of ``arm``'s ``_cp`` topics and of its ``operating_state``, from what the ROS master says it
    advertises: ``("PoseStamped" or "TransformStamped", "OperatingState" or "operating_state")``. ``cp_type`` other
    than ``"auto"`` is taken as given.

    Raises:
        RosTimeoutError: the arm advertises neither within ``timeout`` [s].
        ConfigError: its ``measured_cp`` is of neither ``_cp`` type.
    """
    ns = "/" + arm.strip("/")
    op_topic, cp_topic = f"{ns}/operating_state", f"{ns}/measured_cp"
    end = time.perf_counter() + timeout
    while True:
        types = ros.topic_types(uri, 0.5)
        if op_topic in types and (cp_type != "auto" or cp_topic in types):
            break
        if time.perf_counter() > end:
            raise ros.RosTimeoutError(
                f"{ns} advertises no operating_state and measured_cp within {timeout:g} s: is the dVRK console (or "
                f"`cosurgeon dvrk serve-sim`) running on ROS_MASTER_URI={uri or ros.master_uri()}?"
            )
        if check_alive is not None:
            check_alive()
        time.sleep(0.05)
    op_name = "operating_state" if types.get(op_topic) == "crtk_msgs/operating_state" else "OperatingState"
    if cp_type != "auto":
        return cp_type, op_name
    found = types[cp_topic].rpartition("/")[2]
    if found not in CP_TYPES:
        raise ConfigError(
            f"{cp_topic} is a {types[cp_topic]}, not a PoseStamped (dVRK 2.2+) or a TransformStamped (dVRK 2.0/2.1): "
            "is this a dVRK arm?"
        )
    return found, op_name


class ArmLink:
    """One dVRK arm's life cycle over ROS: its ``operating_state`` (either crtk_msgs name), ``state_command``, and its
    ``status``, ``warning`` and ``error`` messages (logged to the ``cosurgeon.dvrk`` logger, kept, and classified with
    :func:`~cosurgeon.robots.lifecycle.fault_of`). :class:`CRTKRobot` uses one for its PSM,
    :class:`~cosurgeon.operators.mtm.MTMOperator` one for its MTM.

    Args:
        arm: the arm's namespace (``PSM1``).
        ros: :mod:`cosurgeon.robots.ros`.
        op_cls: the operating-state message class to subscribe with.
        wait: ``wait(cond, timeout, message)``: the owner's wait, which also watches the ROS master.
    """

    def __init__(self, arm: str, ros: Any, op_cls: Any, wait: Callable[[Callable[[], bool], float, str], None]) -> None:
        self.arm = arm
        self._ros = ros
        self._op_cls = op_cls
        self._wait = wait
        self.state = Latest()
        self.last_busy_at = -math.inf
        self.messages: deque[ArmMessage] = deque(maxlen=200)
        self.faults: deque[tuple[str, ArmMessage]] = deque(maxlen=50)
        self._pub_state: Any = None

    def handles(self, rospy: Any, std_msgs: Any, crtk_msgs: Any) -> list[Any]:
        """Create the subscriptions and the ``state_command`` publisher (call it inside
        :func:`~cosurgeon.robots.ros.register`)."""
        ns = "/" + self.arm.strip("/")
        subs = [rospy.Subscriber(f"{ns}/operating_state", self._op_cls, self._on_state, queue_size=10)]
        for level in ("status", "warning", "error"):
            subs.append(rospy.Subscriber(f"{ns}/{level}", std_msgs.String, self._on_message, level, queue_size=50))
        self._pub_state = rospy.Publisher(f"{ns}/state_command", crtk_msgs.StringStamped, queue_size=10, latch=True)
        self._cmd_cls = crtk_msgs.StringStamped
        self._rospy = rospy
        return [*subs, self._pub_state]

    def _on_state(self, msg: Any) -> None:
        now = time.perf_counter()
        if msg.is_busy:
            self.last_busy_at = now
        self.state.msg = msg
        self.state.arrived = now
        self.state.count += 1

    def _on_message(self, msg: Any, level: str) -> None:
        text = str(msg.data)
        m = ArmMessage(level, text, time.perf_counter())
        self.messages.append(m)
        {"error": _log.error, "warning": _log.warning}.get(level, _log.info)("/%s %s: %s", self.arm, level, text)
        kind = fault_of(level, text)
        if kind is not None:
            self.faults.append((kind, m))

    # ------------------------------------------------------------------------------------------------- reading
    def status(self) -> ArmStatus:
        """The latest operating status (``DISABLED``, not homed, idle before any message)."""
        msg = self.state.msg
        if msg is None:
            return ArmStatus("DISABLED", False, False)
        return ArmStatus(str(msg.state), bool(msg.is_homed), bool(msg.is_busy))

    def last_message(self, since: float = -math.inf) -> str:
        """The latest error or warning since ``since`` [s, perf_counter], else the latest status; "" if none."""
        for level in ("error", "warning", "status"):
            for m in reversed(self.messages):
                if m.time >= since and m.level == level:
                    return m.text
        return ""

    def fault_since(self, since: float) -> tuple[str, ArmMessage] | None:
        """The first fault message that arrived after ``since`` [s, perf_counter], or None."""
        for kind, m in self.faults:
            if m.time > since:
                return kind, m
        return None

    # ------------------------------------------------------------------------------------------------ commanding
    def command(self, command: str) -> float:
        """Publish a ``state_command``; returns when it was sent [s, perf_counter]."""
        msg = self._cmd_cls()
        msg.header.stamp = self._rospy.Time.now()
        msg.string = command
        sent = time.perf_counter()
        self._pub_state.publish(msg)
        return sent

    def _stuck(self, what: str, limit: float, since: float, hint: str) -> ArmStateError:
        last = self.last_message(since)
        said = f"; it said {last!r}" if last else ""
        return ArmStateError(
            f"/{self.arm} did not {what} within {limit:g} s: stuck in {self.status().describe()}{said}; {hint}"
        )

    def enable(self, timeout: float) -> None:
        """``enable``, then wait until ``ENABLED`` and idle (powered).

        Raises:
            RobotFaultError: the arm is in ``FAULT`` (clear it on the console: disable, then enable).
            ArmStateError: not ``ENABLED`` and idle within ``timeout`` [s]; the message names the state it is in.
        """
        st = self.status()
        if st.state == "FAULT":
            raise RobotFaultError(
                f"/{self.arm} is in FAULT ({self.last_message() or 'no message'}): clear it on the dVRK console "
                "(disable, then enable) before a trial"
            )
        if st.state == "ENABLED" and not (st.is_busy and not st.is_homed):
            return
        sent = self.command("enable")
        try:
            self._wait(lambda: self.status().state == "ENABLED" and not self.status().is_busy, timeout, "")
        except self._ros.RosTimeoutError:
            raise self._stuck(
                "become ENABLED",
                timeout,
                sent,
                "power the arm on the dVRK console (check the e-stop and the controllers), then rerun",
            ) from None

    def home(self, timeout: float) -> None:
        """``home`` (on an ``ENABLED`` arm), then wait until ``is_homed`` and idle.

        Raises:
            ArmStateError: not homed and idle within ``timeout`` [s]; the message names the state it is in.
        """
        st = self.status()
        if st.is_homed and not st.is_busy:
            return
        sent = self.command("home") if not st.is_homed else time.perf_counter()
        try:
            self._wait(lambda: self.status().is_homed and not self.status().is_busy, timeout, "")
        except self._ros.RosTimeoutError:
            raise self._stuck(
                "finish homing", timeout, sent, "home the arm on the dVRK console (Home button), then rerun"
            ) from None
        if self.status().state != "ENABLED":
            raise self._stuck("stay ENABLED after homing", timeout, sent, "check the dVRK console")

    def bring_up(self, enable_timeout: float, home_timeout: float) -> None:
        """Enable, then home, as the dVRK's own scripts do (``dvrk_arm_test.py``: ``enable(10)``, ``home(10)``)."""
        self.enable(enable_timeout)
        self.home(home_timeout)

    def wait_move(self, sent: float, timeout: float, what: str) -> None:
        """Wait for a ``move_*`` sent at ``sent`` [s, perf_counter] to end: ``is_busy`` seen true after it, then
        false (crtk_python_client's ``wait_for_busy``).

        Raises:
            ArmStateError: not done within ``timeout`` [s].
        """
        try:
            self._wait(lambda: self.last_busy_at > sent and not self.status().is_busy, timeout, "")
        except self._ros.RosTimeoutError:
            raise self._stuck(f"finish the {what}", timeout, sent, "check the dVRK console") from None
