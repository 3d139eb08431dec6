"""Robots by name, for configs and the command line: ``sim`` (the in-process MuJoCo PSM) or ``crtk:<ARM>`` (a dVRK
arm over ROS 1, e.g. ``crtk:PSM1``; imported only when asked for, so the rest works without ROS)."""

from __future__ import annotations

from typing import Any

from cosurgeon.errors import ConfigError
from cosurgeon.robots.base import Robot

__all__ = ["ROBOT_SPECS", "check_robot_reachable", "make_robot"]

ROBOT_SPECS = "sim | crtk:<ARM> (e.g. crtk:PSM1)"


def make_robot(
    spec: str,
    target: str,
    obstacle: str,
    control_dt: float,
    max_speed: float = 0.05,
    **kwargs: Any,
) -> Robot:
    """Build the robot named by ``spec`` for a task variant.

    Args:
        spec: ``"sim"`` or ``"crtk:<ARM>"``.
        target, obstacle: the task variant.
        control_dt: control period [s].
        max_speed: the agents' speed scale [m/s] (the simulator's tracking bound; a CRTK robot's step bound).
        **kwargs: passed to the backend (e.g. ``registration``, ``config`` for :class:`CRTKRobot`).

    Raises:
        ConfigError: an unknown spec.
        cosurgeon.robots.ros.RosMissingError: a CRTK robot without ROS installed.
    """
    if spec == "sim":
        from cosurgeon.robots.sim import SimRobot

        return SimRobot(target, obstacle, control_dt, max_speed, **kwargs)
    if spec.startswith("crtk:") or spec.startswith("crtk"):
        from cosurgeon.robots.crtk import CRTKRobot, parse_robot_spec

        arm = parse_robot_spec(spec)
        return CRTKRobot(arm, target, obstacle, control_dt, max_speed=max_speed, **kwargs)
    raise ConfigError(f"unknown robot {spec!r}; use {ROBOT_SPECS}")


def check_robot_reachable(spec: str) -> None:
    """Check, before anything runs, that the robot named by ``spec`` can be driven; nothing to check for ``"sim"``.

    A ``crtk:<ARM>`` spec needs a valid arm name, ROS 1 installed and a ROS master that answers. Each failure is a
    one-line error, so a study fails before it stores anything.

    Raises:
        ConfigError: a spec that is neither ``"sim"`` nor ``crtk:<ARM>``.
        cosurgeon.robots.ros.RosMissingError: ROS is not installed.
        cosurgeon.robots.ros.RosMasterError: no ROS master answers.
    """
    if spec == "sim":
        return
    from cosurgeon.robots import ros
    from cosurgeon.robots.crtk import parse_robot_spec

    parse_robot_spec(spec)
    ros.import_rospy()
    if not ros.master_online():
        raise ros.RosMasterError(f"no ROS master answers at {ros.master_uri()}: start roscore (docs/dvrk.md)")
