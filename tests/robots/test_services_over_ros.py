"""dvrk_python's arm services and mtm topics against the virtual dVRK over a real roscore: ``forward_kinematics``
answers the DH model's pose for the measured joints, ``inverse_kinematics`` round-trips a tip-down pose (and flags an
unreachable one), and every topic of dvrk_python's ``mtm`` has its peer with the right type."""

from __future__ import annotations

import os
import time
import xmlrpc.client
from collections.abc import Iterator
from typing import Any

import numpy as np
import pytest

from cosurgeon.robots import ros
from cosurgeon.robots.wire import MTM_TOPICS, matrix_from_quaternion
from cosurgeon.sim import psm
from tests.robots.conftest import Server, needs_ros, start_server

pytestmark = [
    needs_ros,
    pytest.mark.ros,
    pytest.mark.filterwarnings("ignore:notifyAll:DeprecationWarning"),  # rospy 1.15's own, in its threads
]


@pytest.fixture(scope="module")
def server(ros_master: Any) -> Iterator[Server]:
    s = start_server(dict(os.environ), "--start-state", "HOMED")
    yield s
    s.stop()


def _proxy(name: str, kind: Any) -> Any:
    rospy = ros.ensure_node()
    rospy.wait_for_service(name, timeout=10.0)
    return rospy.ServiceProxy(name, kind)


def _measured_js(arm: str) -> list[float]:
    m = ros.ros_modules()
    ros.ensure_node()
    msg = m["rospy"].wait_for_message(f"/{arm}/measured_js", m["sensor_msgs"].JointState, timeout=10.0)
    return list(msg.position)


def test_forward_kinematics_answers_the_dh_models_pose_of_the_measured_joints(server: Server) -> None:
    srv = ros.ros_modules()["crtk_srv"]
    fk = _proxy(f"/{server.arm}/forward_kinematics", srv.QueryForwardKinematics)
    q = _measured_js(server.arm)
    res = fk(srv.QueryForwardKinematicsRequest(jp=q))
    assert res.result
    want = psm.forward_kinematics(q)
    p, o = res.cp.position, res.cp.orientation
    assert np.allclose([p.x, p.y, p.z], want[:3, 3], atol=1e-9)
    assert np.allclose(matrix_from_quaternion(o.x, o.y, o.z, o.w), want[:3, :3], atol=1e-9)
    bad = fk(srv.QueryForwardKinematicsRequest(jp=[0.0, 0.0]))
    assert not bad.result and "6 finite joint values" in bad.message


def test_inverse_kinematics_round_trips_a_tip_down_pose(server: Server) -> None:
    m = ros.ros_modules()
    srv, gm = m["crtk_srv"], m["geometry_msgs"]
    ik = _proxy(f"/{server.arm}/inverse_kinematics", srv.QueryInverseKinematics)
    fk = _proxy(f"/{server.arm}/forward_kinematics", srv.QueryForwardKinematics)
    q0 = _measured_js(server.arm)
    pose = fk(srv.QueryForwardKinematicsRequest(jp=q0)).cp
    t0 = psm.forward_kinematics(q0)
    assert t0[2, 2] < -0.999  # the virtual PSM starts tip down
    goal = gm.Pose()
    goal.position.x, goal.position.y, goal.position.z = pose.position.x + 0.01, pose.position.y, pose.position.z
    goal.orientation = pose.orientation
    res = ik(srv.QueryInverseKinematicsRequest(cp=goal, jp=q0))
    assert res.result, res.message
    t = psm.forward_kinematics(list(res.jp))
    assert np.allclose(t[:3, 3], [goal.position.x, goal.position.y, goal.position.z], atol=1e-6)
    assert np.allclose(t[:3, :3], t0[:3, :3], atol=1e-6)
    # no reference joints: the measured ones
    assert ik(srv.QueryInverseKinematicsRequest(cp=goal)).result
    far = gm.Pose()
    far.position.z, far.orientation.w = 5.0, 1.0
    out = ik(srv.QueryInverseKinematicsRequest(cp=far, jp=q0))
    assert not out.result and out.message


def test_every_topic_of_dvrk_pythons_mtm_has_its_peer(server: Server) -> None:
    master = xmlrpc.client.ServerProxy(os.environ["ROS_MASTER_URI"])
    expect = {"cp": "geometry_msgs/PoseStamped", "operating_state": "crtk_msgs/OperatingState"}
    end = time.monotonic() + 10.0
    while True:
        pubs, subs, _ = master.getSystemState("/t")[2]
        types = dict(master.getTopicTypes("/t")[2])
        publishers = {t for t, nodes in pubs if any("virtual_dvrk" in n for n in nodes)}
        subscribers = {t for t, nodes in subs if any("virtual_dvrk" in n for n in nodes)}
        missing = []
        for name, kind, direction in MTM_TOPICS:
            topic = f"/{server.mtm}/{name}"
            have = publishers if direction == "pub" else subscribers
            if topic not in have or types.get(topic) != expect.get(kind, kind):
                missing.append((name, direction, types.get(topic)))
        if not missing or time.monotonic() > end:
            break
        time.sleep(0.2)
    assert missing == [] and len(MTM_TOPICS) == 32
