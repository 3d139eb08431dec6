"""The scene as the page draws it: the MuJoCo model's geoms once per trial, the bodies' poses every frame.

The physics stays on the server; the page only draws. :func:`scene_message` reads the trial's own model (the
simulated robot's ``env.sim``): every visible geom's type, size, body, pose in its body and colour, and the
endoscope camera (its pose and vertical field of view), the view a person has at the local viewer.
:func:`frame_message` is one frame: every body's position and orientation, and the heads-up display (mode,
``k_alpha``, the human's priority of eq. (2), whose complement is the agent's authority; who drives, clutch, pedal,
time, task stage). Positions are metres, quaternions ``(w, x, y, z)``, in MuJoCo's world frame (z up); the page
converts nothing but the camera convention (MuJoCo's and WebGL's cameras both look along their -z with y up).
"""

from __future__ import annotations

from typing import Any

import numpy as np

__all__ = ["GEOM_TYPES", "frame_message", "scene_message"]

#: MuJoCo geom type codes (mjtGeom) the page draws, by name.
GEOM_TYPES: dict[int, str] = {0: "plane", 2: "sphere", 3: "capsule", 4: "ellipsoid", 5: "cylinder", 6: "box"}


def _sim(robot: Any) -> Any:
    """The in-process simulator of a :class:`~cosurgeon.robots.sim.SimRobot`."""
    return robot.env.sim


def _r(values: Any, digits: int = 5) -> list[float]:
    return [round(float(v), digits) for v in np.asarray(values).reshape(-1)]


def scene_message(robot: Any) -> dict[str, Any]:
    """The geometry of ``robot``'s model and its endoscope camera, as the page's ``scene`` message."""
    import mujoco

    sim = _sim(robot)
    m, d = sim.model, sim.data
    geoms = []
    for g in range(m.ngeom):
        kind = GEOM_TYPES.get(int(m.geom_type[g]))
        mat = int(m.geom_matid[g])
        rgba = m.mat_rgba[mat] if mat >= 0 else m.geom_rgba[g]  # a material's colour overrides the geom's
        if kind is None or float(rgba[3]) <= 0.0:
            continue  # meshes and invisible geoms (there are none in this model)
        geoms.append(
            {
                "type": kind,
                "size": _r(m.geom_size[g]),
                "body": int(m.geom_bodyid[g]),
                "pos": _r(m.geom_pos[g]),
                "quat": _r(m.geom_quat[g]),
                "rgba": _r(rgba, 3),
                "name": mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_GEOM, g) or "",
            }
        )
    cam = m.camera("endoscope").id
    return {
        "type": "scene",
        "geoms": geoms,
        "bodies": int(m.nbody),
        "camera": {"pos": _r(d.cam_xpos[cam]), "xmat": _r(d.cam_xmat[cam]), "fovy": float(m.cam_fovy[cam])},
    }


def frame_message(robot: Any, info: dict[str, Any], ping: float | None = None) -> dict[str, Any]:
    """One frame: every body's ``[x, y, z, qw, qx, qy, qz]`` and the heads-up display of the loop's ``info``."""
    d = _sim(robot).data
    poses = np.concatenate([d.xpos, d.xquat], axis=1).round(5)
    msg: dict[str, Any] = {
        "type": "frame",
        "bodies": poses.tolist(),
        "hud": {
            "time": round(float(info["time"]), 3),
            "mode": str(info["mode"]),
            "k_alpha": round(float(info["k_alpha"]), 3),
            "authority": str(info["authority"]),
            "clutch": bool(info["clutch"]),
            "pedal": bool(info["pedal"]),
            "stage": str(info["stage"]),
        },
    }
    if ping is not None:
        msg["ping"] = ping
    return msg
