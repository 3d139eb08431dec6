"""The dVRK's topic names: robot specs, the PSM's, the console's and the MTM's topics (dVRK 2.x, sawIntuitiveResearchKit
wiki "API 2.x"; the lists of :mod:`cosurgeon.robots.wire`), and cosurgeon's own under ``<arm>/cosurgeon/``."""

from __future__ import annotations

import re

from cosurgeon.errors import ConfigError

__all__ = [
    "arm_services",
    "arm_topics",
    "console_topics",
    "default_console",
    "default_pedals",
    "mtm_topics",
    "parse_robot_spec",
]

_ARM_RE = re.compile(r"^[A-Za-z][A-Za-z0-9_]*(/[A-Za-z][A-Za-z0-9_]*)*$")


def parse_robot_spec(spec: str) -> str:
    """The arm name of a robot spec ``"crtk:<ARM>"`` (e.g. ``"crtk:PSM1"`` -> ``"PSM1"``).

    The arm is a ROS namespace such as ``PSM1``, ``PSM2`` or ``dvrk/PSM1`` (letters, digits, ``_``, ``/``).

    Raises:
        ConfigError: not of that form.
    """
    if not isinstance(spec, str) or not spec.startswith("crtk:"):
        raise ConfigError(f"robot spec {spec!r} is not a CRTK arm: use crtk:<ARM>, e.g. crtk:PSM1")
    arm = spec[len("crtk:") :].strip().strip("/")
    if not _ARM_RE.match(arm):
        raise ConfigError(f"robot spec {spec!r} names no valid arm: use crtk:<ARM> with a ROS name, e.g. crtk:PSM1")
    return arm


def arm_topics(arm: str) -> dict[str, str]:
    """The topic names of ``arm`` (``"PSM1"`` -> ``{"measured_cp": "/PSM1/measured_cp", ...}``).

    Keys: every topic of :data:`~cosurgeon.robots.wire.PSM_TOPICS` (what dvrk_python's ``psm`` creates) and
    :data:`~cosurgeon.robots.wire.ARM_EXTRA_TOPICS` (``error``, ``warning``, ``status``...), and cosurgeon's
    (``scene``, ``reset``, ``inject_fault``, ``mute``, ``virtual``, under ``<arm>/cosurgeon/``).
    """
    from cosurgeon.robots.wire import ARM_EXTRA_TOPICS, PSM_TOPICS

    ns = "/" + arm.strip("/")
    names = {k: f"{ns}/{k}" for k, _, _ in (*PSM_TOPICS, *ARM_EXTRA_TOPICS)}
    names.update({k: f"{ns}/cosurgeon/{k}" for k in ("scene", "reset", "inject_fault", "mute", "virtual")})
    return names


def arm_services(arm: str) -> dict[str, str]:
    """The service names of ``arm`` that dvrk_python's ``arm`` calls (``"PSM1"`` -> ``{"forward_kinematics":
    "/PSM1/forward_kinematics", "inverse_kinematics": "/PSM1/inverse_kinematics"}``, of types
    ``crtk_msgs/QueryForwardKinematics`` and ``crtk_msgs/QueryInverseKinematics``)."""
    ns = "/" + arm.strip("/")
    return {k: f"{ns}/{k}" for k in ("forward_kinematics", "inverse_kinematics")}


def default_console(arm: str) -> str:
    """The dVRK console's namespace beside ``arm``: ``"PSM1"`` -> ``"/console"``, ``"lab/PSM1"`` ->
    ``"/lab/console"`` (a dVRK system started under a ROS namespace puts its console there too)."""
    parent = arm.strip("/").rpartition("/")[0]
    return f"/{parent}/console" if parent else "/console"


def default_pedals(arm: str) -> str:
    """The foot pedals' namespace beside ``arm`` (an MTM or a PSM): ``"MTMR"`` -> ``"/footpedals"``, ``"lab/MTMR"`` ->
    ``"/lab/footpedals"`` (as :func:`default_console`)."""
    parent = arm.strip("/").rpartition("/")[0]
    return f"/{parent}/footpedals" if parent else "/footpedals"


def console_topics(console: str = "/console") -> dict[str, str]:
    """Topic names of the dVRK console (:data:`~cosurgeon.robots.wire.CONSOLE_TOPICS`: ``teleop/enable``,
    ``teleop/enabled``, ``teleop/scale``, ``teleop/set_scale``, ``operator_present``, ``clutch``, ``camera``)."""
    from cosurgeon.robots.wire import CONSOLE_TOPICS

    ns = "/" + console.strip("/")
    return {k: f"{ns}/{k}" for k, _, _ in CONSOLE_TOPICS}


def mtm_topics(mtm: str = "MTMR", pedals: str = "/footpedals") -> dict[str, str]:
    """Topic names of an MTM and the foot pedals (dVRK 2.x API: Arms/All, MTM, Console/Foot pedals).

    Keys: every topic of :data:`~cosurgeon.robots.wire.MTM_TOPICS` (what dvrk_python's ``mtm`` creates: ``measured_js``,
    ``measured_cp``, ``gripper/measured_js``, ``servo_jp``, ``use_gravity_compensation``, ``lock_orientation``...),
    ``orientation_locked``, ``error``, ``warning``, ``status``; the pedals
    ``clutch``, ``camera``, ``coag``; and cosurgeon's ``pause`` (under ``<mtm>/cosurgeon/``).

    Args:
        mtm: the MTM's namespace (``MTMR``, ``MTML``).
        pedals: the foot pedals' namespace (the dVRK's is ``/footpedals``).
    """
    from cosurgeon.robots.wire import MTM_TOPICS

    ns = "/" + mtm.strip("/")
    fp = "/" + pedals.strip("/")
    own = (
        "state_command",
        *(k for k, _, _ in MTM_TOPICS),
        "orientation_locked",
        "error",
        "warning",
        "status",
    )
    names = {k: f"{ns}/{k}" for k in own}
    names.update({k: f"{fp}/{k}" for k in ("clutch", "camera", "coag")})
    names["pause"] = f"{ns}/cosurgeon/pause"
    return names
