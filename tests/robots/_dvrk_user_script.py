"""A first PSM script, written the way a dVRK user writes one with dvrk_python (``dvrk.psm(ral, 'PSM1')``, then what
``dvrk_arm_test.py`` does): ``check_connections`` on every topic, ``enable``, ``home``, ``move_jp``, ``move_cp``,
``servo_cp``, the jaw's ``open`` and ``close``, ``measured_cp``.

dvrk_python and crtk_python_client are not on a package registry, so this is their published API re-created with
plain rospy: the 34 topics and the types ``dvrk.psm`` creates (dvrk_python 2.4 ``dvrk/arm.py``, ``dvrk/psm.py``;
crtk_python_client 1.4 ``crtk/utils.py``), crtk's data-age rule (a reading is valid if it is at most
``expected_interval`` old, else wait that long for the next one) and its move handle (``wait_for_busy``: an
``is_busy`` true stamped after the command, then false). The only cosurgeon import makes ``crtk_msgs`` importable,
since Debian does not package it.

Usage: ``python _dvrk_user_script.py <arm namespace>``; prints one JSON line ``{"passed": [...], "failed": [...]}``.
"""

from __future__ import annotations

import json
import math
import sys
import threading
import time
from typing import Any, ClassVar

from cosurgeon.robots import ros

rospy = ros.import_rospy()
crtk_msgs = ros.ensure_crtk_msgs_module()
import geometry_msgs.msg as gm  # noqa: E402
import sensor_msgs.msg as sm  # noqa: E402
import std_msgs.msg as stdm  # noqa: E402

# dvrk.psm's expected_interval [s]: its default is 0.01, and like a user on a busy machine (CI runs the tests two at a
# time on two cores) the script passes a larger one to the arm's constructor, so that a late 100 Hz message is waited
# for rather than reported as missing.
EXPECTED_INTERVAL = 0.05


class Topic:
    """One subscriber, crtk style: keep the latest message and an event."""

    def __init__(self, name: str, cls: Any) -> None:
        self.data: Any = None
        self.event = threading.Event()
        self.sub = rospy.Subscriber(name, cls, self._cb, queue_size=10)

    def _cb(self, msg: Any) -> None:
        self.data = msg
        self.event.set()

    def valid(self) -> Any:
        """crtk's ``__wait_for_valid_data``: cached if at most expected_interval old, else wait that long."""
        self.event.clear()
        if self.data is not None and (rospy.Time.now() - self.data.header.stamp).to_sec() <= EXPECTED_INTERVAL:
            return self.data
        if self.event.wait(EXPECTED_INTERVAL):
            return self.data
        raise RuntimeWarning(f"unable to get {self.sub.name}")


class PSM:
    """What ``dvrk.psm`` creates: every topic, with its type (the arm's side is the opposite direction)."""

    SUBSCRIBED: ClassVar[dict[str, Any]] = {  # the script reads these
        "setpoint_js": sm.JointState, "setpoint_cp": gm.PoseStamped, "measured_js": sm.JointState,
        "measured_cp": gm.PoseStamped, "measured_cv": gm.TwistStamped, "spatial/measured_cf": gm.WrenchStamped,
        "spatial/jacobian": stdm.Float64MultiArray, "body/measured_cf": gm.WrenchStamped,
        "body/jacobian": stdm.Float64MultiArray, "local/measured_cp": gm.PoseStamped,
        "local/setpoint_cp": gm.PoseStamped, "jaw/measured_js": sm.JointState, "jaw/setpoint_js": sm.JointState,
    }  # fmt: skip
    PUBLISHED: ClassVar[dict[str, Any]] = {  # the script writes these
        "state_command": crtk_msgs.StringStamped, "hold": stdm.Empty, "free": stdm.Empty,
        "servo_jp": sm.JointState, "servo_jr": sm.JointState, "servo_cp": gm.PoseStamped, "servo_jf": sm.JointState,
        "move_jp": sm.JointState, "move_jr": sm.JointState, "move_cp": gm.PoseStamped,
        "spatial/servo_cf": gm.WrenchStamped, "body/servo_cf": gm.WrenchStamped,
        "body/set_cf_orientation_absolute": stdm.Bool, "use_gravity_compensation": stdm.Bool,
        "trajectory_j/set_ratio": stdm.Float64, "jaw/servo_jp": sm.JointState, "jaw/move_jp": sm.JointState,
        "jaw/servo_jf": sm.JointState, "emulate_tool_present": stdm.Bool,
    }  # fmt: skip

    def __init__(self, ns: str) -> None:
        self.ns = "/" + ns.strip("/")
        self.topics = {k: Topic(f"{self.ns}/{k}", cls) for k, cls in self.SUBSCRIBED.items()}
        self.pubs = {
            k: rospy.Publisher(f"{self.ns}/{k}", cls, queue_size=10, latch=k in ("state_command",))
            for k, cls in self.PUBLISHED.items()
        }
        self.state: Any = crtk_msgs.OperatingState()
        self.state_event = threading.Event()
        self.last_busy = rospy.Time(0)
        self.state_sub = rospy.Subscriber(f"{self.ns}/operating_state", crtk_msgs.OperatingState, self._on_state)
        self.ratio = 1.0
        self.ratio_sub = rospy.Subscriber(f"{self.ns}/trajectory_j/ratio", stdm.Float64, self._on_ratio)

    def _on_ratio(self, msg: Any) -> None:
        self.ratio = float(msg.data)

    def _on_state(self, msg: Any) -> None:
        if msg.is_busy and msg.header.stamp > self.last_busy:
            self.last_busy = msg.header.stamp
        if msg.header.stamp > self.state.header.stamp:
            self.state = msg
        self.state_event.set()

    def check_connections(self, timeout: float = 5.0) -> None:
        handles = [t.sub for t in self.topics.values()] + list(self.pubs.values()) + [self.state_sub, self.ratio_sub]
        end = time.time() + timeout
        while time.time() < end and any(h.get_num_connections() == 0 for h in handles):
            time.sleep(0.01)
        missing = [h.name for h in handles if h.get_num_connections() == 0]
        if missing:
            raise TimeoutError(f"not connected: {missing}")
        if len(handles) != 34:
            raise AssertionError(f"dvrk.psm creates 34 topics, this script {len(handles)}")

    def command(self, cmd: str) -> None:
        self.state_event.clear()
        self.pubs["state_command"].publish(crtk_msgs.StringStamped(string=cmd))

    def wait(self, cond: Any, timeout: float) -> bool:
        end = time.time() + timeout
        while not cond():
            if time.time() > end:
                return False
            self.state_event.wait(0.05)
            self.state_event.clear()
        return True

    def enable(self, timeout: float) -> bool:
        self.command("enable")
        return self.wait(lambda: self.state.state == "ENABLED", timeout)

    def home(self, timeout: float) -> bool:
        self.command("home")
        return self.wait(lambda: self.state.is_homed and not self.state.is_busy, timeout)

    def move(self, topic: str, msg: Any, timeout: float = 30.0) -> bool:
        """A move and crtk's ``wait_move_handle.wait()``: busy after the start, then idle."""
        start = rospy.Time.now()
        self.pubs[topic].publish(msg)
        return self.wait(lambda: self.last_busy > start and not self.state.is_busy, timeout)

    def jp(self, key: str) -> list[float]:
        return list(self.topics[key].valid().position)

    def cp(self, key: str) -> tuple[list[float], Any]:
        m = self.topics[key].valid()
        p = m.pose.position
        return [p.x, p.y, p.z], m.pose.orientation


def pose(p: list[float], q: Any) -> Any:
    m = gm.PoseStamped()
    m.pose.position.x, m.pose.position.y, m.pose.position.z = p
    m.pose.orientation = q
    return m


def main(ns: str) -> int:
    rospy.init_node("dvrk_user_script", anonymous=True, disable_signals=True)
    arm = PSM(ns)
    time.sleep(0.2)
    passed: list[str] = []
    failed: list[str] = []

    def step(name: str, fn: Any) -> None:
        try:
            ok = fn()
        except Exception as e:  # a step that raises has failed; go on with the next, as a user would
            failed.append(f"{name}: {type(e).__name__}: {e}")
            return
        (passed if ok is not False else failed).append(name)

    step("check_connections", lambda: arm.check_connections(5.0))
    step("enable", lambda: arm.enable(10.0))
    step("home", lambda: arm.home(10.0))
    step("measured_jp", lambda: len(arm.jp("measured_js")) == 6)
    step("setpoint_jp", lambda: len(arm.jp("setpoint_js")) == 6)
    jp0 = arm.jp("setpoint_js")
    step("move_jp to the current position", lambda: arm.move("move_jp", sm.JointState(position=jp0)))
    goal = list(jp0)
    goal[0] += math.radians(10.0)
    goal[1] -= math.radians(10.0)

    def move_jp_there() -> bool:
        ok = arm.move("move_jp", sm.JointState(position=goal))
        return ok and max(abs(a - b) for a, b in zip(arm.jp("measured_js"), goal, strict=True)) < 1e-3

    step("move_jp +-10 deg", move_jp_there)
    step("move_jp back", lambda: arm.move("move_jp", sm.JointState(position=jp0)))

    def slower() -> bool:
        def timed(ratio: float, q: list[float]) -> float:
            arm.pubs["trajectory_j/set_ratio"].publish(stdm.Float64(data=ratio))
            arm.wait(lambda: abs(arm.ratio - ratio) < 1e-9, 2.0)
            t0 = time.time()
            arm.move("move_jp", sm.JointState(position=q))
            return time.time() - t0

        there = list(jp0)
        there[0] += math.radians(20.0)
        slow, fast = timed(0.5, there), timed(1.0, jp0)
        return arm.ratio == 1.0 and slow > 1.5 * fast

    step("trajectory_j/set_ratio 0.5 slows move_jp", slower)
    step("measured_cp", lambda: len(arm.cp("measured_cp")[0]) == 3)
    p0, q0 = arm.cp("setpoint_cp")

    def move_cp_there() -> bool:
        target = [p0[0] - 0.02, p0[1], p0[2]]
        ok = arm.move("move_cp", pose(target, q0))
        here = arm.cp("measured_cp")[0]
        return ok and math.dist(here, target) < 0.002

    step("move_cp 2 cm", move_cp_there)
    step("move_cp back", lambda: arm.move("move_cp", pose(p0, q0)))

    def servo_cp_circle() -> bool:
        rate = rospy.Rate(100)
        worst = 0.0
        n = 200
        for i in range(n):
            a = 2.0 * math.pi * i / n
            target = [p0[0] + 0.01 * (1.0 - math.cos(a)), p0[1] + 0.01 * math.sin(a), p0[2]]
            arm.pubs["servo_cp"].publish(pose(target, q0))
            sp, _ = arm.cp("setpoint_cp")
            if i > 5:
                worst = max(worst, math.dist(sp, target))
            rate.sleep()
        return worst < 0.002 and arm.state.state == "ENABLED"

    step("servo_cp for 2 s", servo_cp_circle)

    def jaw(angle_deg: float) -> bool:
        ok = arm.move("jaw/move_jp", sm.JointState(position=[math.radians(angle_deg)]))
        got = math.degrees(arm.jp("jaw/measured_js")[0])
        if not (ok and abs(got - max(0.0, angle_deg)) < 5.0):  # the measured jaw lags its setpoint by ~16 ms
            raise AssertionError(f"jaw at {got:.1f} deg after a move to {angle_deg} deg (move ended: {ok})")
        return True

    step("jaw open", lambda: jaw(60.0))
    step("jaw close", lambda: jaw(-20.0))

    def kinematics() -> bool:
        j = arm.topics["body/jacobian"].data  # crtk's jacobian(): the latest, no age (the message has no header)
        dims = [d.size for d in j.layout.dim]
        here, _ = arm.cp("measured_cp")
        local, _ = arm.cp("local/measured_cp")
        return dims == [6, 6] and len(j.data) == 36 and len(local) == 3 and math.dist(here, p0) < 0.002

    step("measured_cp at the end, jacobian, local", kinematics)
    print(json.dumps({"passed": passed, "failed": failed}), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1]))
