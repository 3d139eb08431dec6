"""The ROS 1 loop-back benchmark: how fast a command gets through to a running (virtual) dVRK and how steady the
client's fixed-rate loop is.

Against a running ``cosurgeon dvrk serve-sim`` (or a real arm, with care: it moves by tenths of a millimetre), per rate:

- **round trip** ``servo_cp`` -> ``setpoint_cp``: each tick sends a setpoint with a distinctive sub-millimetre offset
  and times (on this process's clock) until a ``setpoint_cp`` carrying it arrives; p50/p99 [ms]. For the virtual arm
  this is the transport both ways plus up to one serving period (it applies commands at its physics steps);
- **tick jitter** of :class:`cosurgeon.robots.crtk.RateLoop`, the loop that paces :meth:`CRTKRobot.tick`: wake-up
  lateness p50/p99/max [ms] and missed ticks;
- the arm's ``measured_cp`` publishing rate [Hz] as received.
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Sequence
from typing import Any

import numpy as np

from cosurgeon.errors import ConfigError
from cosurgeon.robots.crtk import (
    OPERATING_STATE_TYPE,
    RateLoop,
    arm_topics,
    matrix_from_quaternion,
    parse_robot_spec,
    quaternion_from_matrix,
    yaw_of,
)
from cosurgeon.sim.psm import tip_down_rotation

__all__ = ["bench_ros_loopback"]

_OFFSET = 2e-4  # [m] alternating x offset of the probes: small, and far above float noise
_TAG = 1e-6  # [m] y step that makes each probe unique (matched within a third of it)


def bench_ros_loopback(
    arm: str = "PSM1",
    rates: Sequence[float] = (100.0, 200.0),
    seconds: float = 2.0,
    spin: float = 0.0005,
    enable: bool = True,
) -> dict[str, Any]:
    """Measure the ``servo_cp`` -> ``setpoint_cp`` round trip and the tick jitter at each rate.

    Args:
        arm: the arm's namespace (``PSM1``).
        rates: client loop rates [Hz].
        seconds: measuring time per rate [s].
        spin: the loop's busy-wait before each deadline [s] (see :class:`RateLoop`).
        enable: send ``enable`` first if the arm is not ``ENABLED``, then ``home`` if it is not homed.

    Returns:
        ``{"arm", "rates": {"100": {...}, ...}, "measured_cp_hz"}`` where each rate has ``rtt_p50_ms``,
        ``rtt_p99_ms``, ``rtt_max_ms``, ``probes``, ``lost`` (probes never seen back: a newer probe reached the arm
        before its next serving cycle applied this one, expected when the loop runs faster than the arm serves),
        ``jitter_p50_ms``, ``jitter_p99_ms``, ``jitter_max_ms`` (tick wake-up lateness), ``missed_ticks``, ``ticks``.

    Raises:
        RosMissingError, RosMasterError: no ROS or no master.
        RosTimeoutError: the arm does not publish, or does not enable.
    """
    from cosurgeon.robots import ros

    arm = parse_robot_spec(f"crtk:{arm}")
    if not (math.isfinite(seconds) and seconds > 0):
        raise ConfigError(f"seconds must be positive, got {seconds!r}")
    if not rates or any(not (math.isfinite(r) and 1.0 <= r <= 2000.0) for r in rates):
        raise ConfigError(f"rates must be within 1..2000 Hz, got {list(rates)!r}")
    m = ros.ros_modules()
    rospy, gm, crtk = m["rospy"], m["geometry_msgs"], m["crtk_msgs"]
    ros.ensure_node("cosurgeon_bench")
    t = arm_topics(arm)

    lock = threading.Lock()
    pending: dict[int, tuple[float, float]] = {}  # probe id -> (y value, send time)
    arrivals: dict[int, float] = {}
    meas_times: list[float] = []
    latest: dict[str, Any] = {}

    def on_setpoint(msg: Any) -> None:
        now = time.perf_counter()
        y = msg.pose.position.y
        with lock:
            for k, (yk, _) in list(pending.items()):
                if abs(y - yk) < _TAG / 3:
                    arrivals[k] = now
                    del pending[k]
                    break

    def on_measured(msg: Any) -> None:
        meas_times.append(time.perf_counter())
        latest["meas"] = msg

    def on_state(msg: Any) -> None:
        latest["state"] = msg.state
        latest["homed"] = bool(getattr(msg, "is_homed", True))

    subs = [
        rospy.Subscriber(t["setpoint_cp"], gm.PoseStamped, on_setpoint, queue_size=50, tcp_nodelay=True),
        rospy.Subscriber(t["measured_cp"], gm.PoseStamped, on_measured, queue_size=50, tcp_nodelay=True),
        rospy.Subscriber(t["operating_state"], getattr(crtk, OPERATING_STATE_TYPE), on_state, queue_size=5),
    ]
    pub = rospy.Publisher(t["servo_cp"], gm.PoseStamped, queue_size=1, tcp_nodelay=True)
    pub_state = rospy.Publisher(t["state_command"], crtk.StringStamped, queue_size=1, latch=True)
    try:
        _wait(lambda: "state" in latest and pub.get_num_connections() > 0, 5.0, arm, ros)
        if latest["state"] != "ENABLED" and enable:
            pub_state.publish(crtk.StringStamped(string="enable"))
            _wait(lambda: latest.get("state") == "ENABLED", 5.0, arm, ros)
        if not latest.get("homed", True) and enable:  # a dVRK 2.x arm streams nothing until it is homed
            pub_state.publish(crtk.StringStamped(string="home"))
            _wait(lambda: bool(latest.get("homed")), 30.0, arm, ros)
        _wait(lambda: "meas" in latest, 5.0, arm, ros)
        meas = latest["meas"]
        p0 = meas.pose.position
        base = (p0.x, p0.y, p0.z)
        q0 = meas.pose.orientation
        yaw0 = yaw_of(matrix_from_quaternion(q0.x, q0.y, q0.z, q0.w))
        quat0 = quaternion_from_matrix(tip_down_rotation(yaw0))
        out: dict[str, Any] = {"arm": arm, "seconds": seconds, "rates": {}}
        probe = 0
        meas_times.clear()
        t_meas0 = time.perf_counter()
        for rate in rates:
            with lock:
                pending.clear()
                arrivals.clear()
            sent: dict[int, float] = {}
            loop = RateLoop(1.0 / rate, spin=spin)
            n_ticks = max(1, round(seconds * rate))
            for i in range(n_ticks):
                loop.sleep()
                probe += 1
                y = base[1] + _TAG * (probe % 200)
                msg = gm.PoseStamped()
                msg.header.stamp = rospy.Time.now()
                msg.pose.position.x = base[0] + (_OFFSET if i % 2 else -_OFFSET)
                msg.pose.position.y = y
                msg.pose.position.z = base[2]
                o = msg.pose.orientation
                o.x, o.y, o.z, o.w = quat0  # tool down at the start yaw: the arm keeps pointing where it did
                with lock:
                    # One probe in flight per y tag: an older one with the same tag is dropped as lost.
                    for k in [k for k, (yk, _) in pending.items() if abs(yk - y) < _TAG / 3]:
                        del pending[k]
                    now = time.perf_counter()
                    pending[probe] = (y, now)
                sent[probe] = now
                pub.publish(msg)
            time.sleep(0.05)  # let the last probes come back
            with lock:
                rtts = np.array([(arrivals[k] - sent[k]) * 1e3 for k in sent if k in arrivals])
            js = loop.stats()
            out["rates"][f"{rate:g}"] = {
                "probes": len(sent),
                "lost": len(sent) - int(rtts.size),
                "rtt_p50_ms": float(np.percentile(rtts, 50)) if rtts.size else math.nan,
                "rtt_p99_ms": float(np.percentile(rtts, 99)) if rtts.size else math.nan,
                "rtt_max_ms": float(rtts.max()) if rtts.size else math.nan,
                "ticks": int(js["ticks"]),
                "missed_ticks": int(js["missed"]),
                "jitter_p50_ms": js["p50_ms"],
                "jitter_p99_ms": js["p99_ms"],
                "jitter_max_ms": js["max_ms"],
            }
        span = time.perf_counter() - t_meas0
        out["measured_cp_hz"] = len(meas_times) / span if span > 0 else 0.0
        # Leave the arm where it started.
        back = gm.PoseStamped()
        back.header.stamp = rospy.Time.now()
        back.pose = meas.pose
        pub.publish(back)
        return out
    finally:
        for s in subs:
            s.unregister()
        pub.unregister()
        pub_state.unregister()


def _wait(cond: Any, timeout: float, arm: str, ros: Any) -> None:
    end = time.perf_counter() + timeout
    while not cond():
        if time.perf_counter() > end:
            raise ros.RosTimeoutError(
                f"/{arm} does not answer (measured_cp, operating_state, servo_cp subscriber, ENABLED) within "
                f"{timeout:g} s: start `cosurgeon dvrk serve-sim --arm {arm}` on ROS_MASTER_URI={ros.master_uri()}"
            )
        time.sleep(0.005)
