"""Planar and angular geometry of the peg-transfer task, as pure typed functions.

The scripted expert (:mod:`cosurgeon.experts.scripted`), the simulated surgeon (:mod:`cosurgeon.operators.simulated`)
and the simulator's obstacle test share these; none of them needs MuJoCo or any state.

- Angles: :func:`yaw_from_quaternion`, :func:`nearest_angle`, :func:`nearest_equivalent_angle`.
- Distances: :func:`point_segment_distance`.
- An oriented rectangle (the obstacle's footprint, a box of half sizes ``(a, b)`` turned by ``yaw`` about its
  centre): :func:`to_box_frame`, :func:`from_box_frame`, :func:`inside_rectangle`, :func:`segment_hits_box`,
  :func:`exit_point`.
- Routes around it: :func:`plan_detour` (planar via-points) and :func:`obstacle_route` (3-D via-points at a height).

Units: lengths in metres, angles in radians; points are numpy arrays in world coordinates unless said otherwise.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = [
    "clamp_to_box",
    "exit_point",
    "from_box_frame",
    "inside_rectangle",
    "nearest_angle",
    "nearest_equivalent_angle",
    "obstacle_route",
    "plan_detour",
    "point_segment_distance",
    "segment_hits_box",
    "to_box_frame",
    "yaw_from_quaternion",
]

Vec = NDArray[np.float64]
#: An axis-aligned box: its (low, high) corners [m].
Box = tuple[tuple[float, float, float], tuple[float, float, float]]


def clamp_to_box(x: float, y: float, z: float, box: Box) -> tuple[float, float, float]:
    """The point ``(x, y, z)`` [m] clipped to ``box``, on plain floats (it runs every control tick).

    The one workspace bound: the shared controller's safety bound and the environment's actions both clip with it.

    Example:
        >>> clamp_to_box(0.2, -0.5, 0.05, ((-0.1, -0.1, 0.0), (0.1, 0.1, 0.1)))
        (0.1, -0.1, 0.05)
    """
    lo, hi = box
    return min(max(x, lo[0]), hi[0]), min(max(y, lo[1]), hi[1]), min(max(z, lo[2]), hi[2])


# ------------------------------------------------------------------------------------------------------------ angles
def yaw_from_quaternion(q: Sequence[float] | ArrayLike) -> float:
    """Yaw [rad], in [-pi, pi], of the unit quaternion ``q = (w, x, y, z)``: the rotation about the world z axis in
    the z-y-x (yaw-pitch-roll) decomposition, i.e. the angle of the rotated x axis in the xy plane when the rotation
    keeps z up.

    ``q`` and ``-q`` give the same yaw.

    Example:
        >>> round(yaw_from_quaternion((math.cos(0.3), 0.0, 0.0, math.sin(0.3))), 12)
        0.6
    """
    w, x, y, z = np.asarray(q, dtype=np.float64).reshape(4).tolist()
    return math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))


def nearest_angle(current: float, candidates: Sequence[float]) -> float:
    """The candidate angle [rad] closest to ``current`` [rad] (plain difference, no wrapping).

    Candidates outside [-pi, pi] are skipped unless none is inside; ties go to the first candidate.
    """
    valid = [c for c in candidates if -math.pi <= c <= math.pi] or list(candidates)
    return min(valid, key=lambda c: abs(c - current))


def nearest_equivalent_angle(current: float, angle: float, period: float = math.pi) -> float:
    """Of ``angle`` and ``angle +- period`` [rad], the one in [-pi, pi] closest to ``current`` [rad].

    With the default period pi this is the tool yaw that grasps a part that is symmetric under a half turn (the
    block's tab): its yaw and the yaw half a turn away are equivalent. See :func:`nearest_angle`.
    """
    return nearest_angle(current, (angle, angle + period, angle - period))


# --------------------------------------------------------------------------------------------------------- distances
def point_segment_distance(p: Vec, a: Vec, b: Vec) -> float:
    """Euclidean distance [m] from point ``p`` to the segment ``a``-``b`` (arrays of the same shape, any dimension);
    the distance to ``a`` when the segment is a point."""
    ab = b - a
    den = float(ab @ ab)
    t = 0.0 if den <= 0.0 else min(1.0, max(0.0, float((p - a) @ ab) / den))
    return float(np.linalg.norm(p - (a + t * ab)))


# ------------------------------------------------------------------------------------------------------- rectangles
def to_box_frame(p: Vec, centre: Vec, yaw: float) -> tuple[float, float]:
    """Coordinates ``(u, v)`` [m] of the point ``p`` [m] in the frame of a rectangle centred at ``centre`` [m] whose
    ``u`` axis is at angle ``yaw`` [rad]. Only the first two entries of ``p`` and ``centre`` are read (the plane)."""
    c, s = math.cos(yaw), math.sin(yaw)
    dx, dy = float(p[0]) - float(centre[0]), float(p[1]) - float(centre[1])
    return c * dx + s * dy, -s * dx + c * dy


def from_box_frame(u: float, v: float, centre: Vec, yaw: float) -> Vec:
    """The planar point (2,) [m] with box-frame coordinates ``(u, v)`` [m]; the inverse of :func:`to_box_frame`."""
    c, s = math.cos(yaw), math.sin(yaw)
    out: Vec = centre[:2] + np.array([c * u - s * v, s * u + c * v])
    return out


def inside_rectangle(p: Vec, centre: Vec, yaw: float, half: tuple[float, float]) -> bool:
    """Whether the point ``p`` [m], projected on the plane, lies in the closed rectangle of half sizes ``half`` =
    (along u, along v) [m] centred at ``centre`` [m] and turned by ``yaw`` [rad]."""
    u, v = to_box_frame(p, centre, yaw)
    return abs(u) <= half[0] and abs(v) <= half[1]


def segment_hits_box(p: tuple[float, float], q: tuple[float, float], a: float, b: float) -> bool:
    """Whether the segment ``p``-``q`` (box-frame coordinates [m]) enters the open box ``|u| < a, |v| < b`` [m]
    (Liang-Barsky clipping); touching the boundary does not count."""
    t0, t1 = 0.0, 1.0
    du, dv = q[0] - p[0], q[1] - p[1]
    for num, den in ((p[0] + a, -du), (a - p[0], du), (p[1] + b, -dv), (b - p[1], dv)):
        if abs(den) < 1e-15:
            if num <= 0:
                return False
            continue
        r = num / den
        if den < 0:
            t0 = max(t0, r)
        else:
            t1 = min(t1, r)
        if t0 >= t1:
            return False
    return t1 - t0 > 1e-9


def exit_point(p: Vec, toward: Vec, centre: Vec, yaw: float, half: tuple[float, float]) -> Vec:
    """The nearest point (2,) [m] just outside the rectangle (0.2 mm beyond its edge) from the planar point ``p``
    [m] inside it.

    It moves ``p`` straight across the nearer pair of edges; on a box axis, towards the side of ``toward`` [m].
    Rectangle as in :func:`inside_rectangle`.
    """
    u, v = to_box_frame(p, centre, yaw)
    gu, gv = to_box_frame(toward, centre, yaw)
    a, b = half[0] + 2e-4, half[1] + 2e-4
    options = [
        (abs(a - abs(u)), (math.copysign(a, u if abs(u) > 1e-9 else gu), v)),
        (abs(b - abs(v)), (u, math.copysign(b, v if abs(v) > 1e-9 else gv))),
    ]
    _, (eu, ev) = min(options, key=lambda o: o[0])
    return from_box_frame(eu, ev, centre, yaw)


# ----------------------------------------------------------------------------------------------------------- routes
def plan_detour(start: Vec, goal: Vec, centre: Vec, yaw: float, half_extent: tuple[float, float]) -> list[Vec]:
    """Shortest planar path around a rectangle, as via-points.

    The path runs through the rectangle's corners (pushed out by 0.1 mm) when the straight segment would cross it:
    a visibility graph over start, goal and the four corners, searched with Dijkstra's rule (six nodes).

    Args:
        start, goal: end points (2,) in the plane [m], outside the rectangle.
        centre: rectangle centre (2,) [m].
        yaw: rectangle orientation [rad]; its local u axis is at angle ``yaw``.
        half_extent: rectangle half sizes (along u, along v) [m], already inflated by any clearance.

    Returns:
        The via-points (2,) to visit between ``start`` and ``goal``; empty if the straight segment is clear.
    """
    a, b = half_extent
    eps = 1e-4
    nodes = [to_box_frame(start, centre, yaw), to_box_frame(goal, centre, yaw)]
    nodes += [(su * (a + eps), sv * (b + eps)) for su in (1.0, -1.0) for sv in (1.0, -1.0)]
    if not segment_hits_box(nodes[0], nodes[1], a, b):
        return []
    dist = [math.inf] * len(nodes)
    prev = [-1] * len(nodes)
    dist[0] = 0.0
    todo = set(range(len(nodes)))
    while todo:
        i = min(todo, key=lambda k: dist[k])
        todo.discard(i)
        if i == 1 or dist[i] == math.inf:
            break
        for j in todo:
            if segment_hits_box(nodes[i], nodes[j], a, b):
                continue
            dj = dist[i] + math.dist(nodes[i], nodes[j])
            if dj < dist[j]:
                dist[j], prev[j] = dj, i
    path = []
    k = prev[1]
    while k > 0:
        u, v = nodes[k]
        path.append(from_box_frame(u, v, centre, yaw))
        k = prev[k]
    return path[::-1]


def obstacle_route(
    start: Vec,
    dest: Vec,
    height: float,
    obstacle: tuple[Vec, float] | None,
    half_extent: tuple[float, float],
    clearance: float,
) -> list[Vec]:
    """3-D via-points (3,) [m] from ``start`` (3,) [m] to above ``dest`` at ``height`` [m], around an obstacle.

    The route rises (or sinks) to ``height`` above ``start``, follows :func:`plan_detour` around the obstacle's
    footprint inflated by ``clearance`` [m] and ends above ``dest`` (its first two entries). A ``start`` above the
    inflated footprint first moves out of it at its own height (:func:`exit_point`), so it never descends onto the
    obstacle.

    Args:
        start: where the route begins (3,) [m]; not itself a via-point.
        dest: the point to end above (2,) or (3,) [m].
        height: height of the route [m].
        obstacle: ``(centre (3,) [m], yaw [rad])`` of the obstacle's footprint, or None for a free plane.
        half_extent: the footprint's half sizes (along its yaw, across it) [m].
        clearance: how far the route keeps from the footprint [m].
    """
    route: list[Vec] = []
    xy = start[:2].copy()
    if obstacle is not None:
        centre, yaw = obstacle
        ht, hw = half_extent
        half = (ht + clearance, hw + clearance)
        if inside_rectangle(xy, centre[:2], yaw, half):  # above the obstacle: leave its footprint before descending
            xy = exit_point(xy, dest[:2], centre[:2], yaw, half)
            route.append(np.array([xy[0], xy[1], start[2]]))
        route.append(np.array([xy[0], xy[1], height]))
        route.extend(np.array([v[0], v[1], height]) for v in plan_detour(xy, dest[:2], centre[:2], yaw, half))
    else:
        route.append(np.array([xy[0], xy[1], height]))
    route.append(np.array([dest[0], dest[1], height]))
    return route
