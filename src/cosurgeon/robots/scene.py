"""A scene source that needs no tracker: the block's state inferred from the registered board and the jaw.

A real arm cannot see the block. :class:`InferredScene` follows it from what the arm reports, the tool tip in the
task frame (through the registration) and the jaw, with the board's geometry
(:class:`~cosurgeon.sim.scene.SceneLayout`):

- the block sits on the **start peg** until the jaws close (the measured jaw angle falls below ``jaw_closed_below``)
  with the tip within ``grasp_radius`` of its grasp tab: a ``grasp`` event;
- while grasped it moves **with the tool**, rigidly, as it was when the jaws closed (turning with the tool's yaw);
- when the jaws open (the angle rises above ``jaw_open_above``) it is released (``release``): over a peg (its hole
  within ``place_radius`` of the peg's axis, horizontally) it lands on that peg; over the **goal peg** that is a
  placement, and the trial's ``success`` once the tool has let go; anywhere else it is **dropped** (``drop``, or
  ``off_board`` beyond the board's edge) and lies on the board where it fell, where the jaws can grasp it again.

The experimenter confirms or corrects it (:meth:`InferredScene.mark`, :meth:`InferredScene.confirm`): a drop or a
collision marked as it happens, the outcome confirmed (``placed``) or rejected (``not placed``). With
``confirm_placement`` a placement waits for the experimenter's confirmation before it counts as ``success``.

Everything here is pure logic on numbers (no ROS, no MuJoCo): a state machine fed tip positions and jaw angles.
:meth:`InferredScene.scene` gives a dict in the scene message's schema (``docs/dvrk.md``), so a
:class:`~cosurgeon.robots.crtk.CRTKRobot` with ``scene="inferred"`` builds its observation and task status from it
exactly as from a scene topic.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from cosurgeon.errors import ConfigError, StartStateError
from cosurgeon.sim.scene import SceneLayout, peg_positions

__all__ = ["MARKS", "SCENE_SOURCES", "InferredScene", "InferredSceneConfig", "seeded_start", "tab_offset"]

#: Where a :class:`~cosurgeon.robots.crtk.CRTKRobot` gets the block's state: a scene topic (a tracker, the virtual
#: dVRK's physics) or :class:`InferredScene`.
SCENE_SOURCES: tuple[str, ...] = ("topic", "inferred")

#: What the experimenter may mark: the failure kinds (:data:`~cosurgeon.sim.events.FAILURE_KINDS`) a person sees.
MARKS: tuple[str, ...] = ("drop", "collision", "off_board")


@dataclass(frozen=True)
class InferredSceneConfig:
    """The thresholds of :class:`InferredScene`. Lengths in metres, angles in radians."""

    grasp_radius: float = 0.01
    """The jaws close on the block when the tip is this close to its grasp tab [m] (the environment's ``grasp``
    stage radius; the simulator grasps the tab up to 9 mm deep between the jaws)."""
    place_radius: float = 0.004
    """A released block lands on a peg when its hole is this close to the peg's axis, horizontally [m] (the hole's
    half width, 3.5 mm, plus a little)."""
    jaw_closed_below: float = math.radians(25.0)
    """The jaws are closed below this measured angle [rad] (above the simulator's 18 deg holding angle on the tab)."""
    jaw_open_above: float = math.radians(32.0)
    """The jaws are open again above this angle [rad] (hysteresis; the open command is 40 deg)."""
    confirm_placement: bool = False
    """A placement counts as ``success`` only once the experimenter confirms it (:meth:`InferredScene.confirm`)."""

    def __post_init__(self) -> None:
        for name in ("grasp_radius", "place_radius"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ConfigError(f"InferredSceneConfig.{name} must be a positive length [m], got {v!r}")
        if not (math.isfinite(self.jaw_closed_below) and math.isfinite(self.jaw_open_above)):
            raise ConfigError("InferredSceneConfig's jaw thresholds must be finite angles [rad]")
        if self.jaw_open_above <= self.jaw_closed_below:
            raise ConfigError("InferredSceneConfig.jaw_open_above must exceed jaw_closed_below (hysteresis)")


def tab_offset(layout: SceneLayout) -> NDArray[np.float64]:
    """The grasp tab's centre in the block's frame (3,) [m]: on top of its +x wall (as in the simulator's block)."""
    h, w, hh = layout.hole_half_width, layout.block_half_width, layout.block_half_height
    c = h + (w - h) / 2.0
    return np.array([c, 0.0, hh + layout.handle_half[2]])


def _rz(yaw: float) -> NDArray[np.float64]:
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _wrap(a: float) -> float:
    return (a + math.pi) % (2.0 * math.pi) - math.pi


class InferredScene:
    """The block's state from the tool tip and the jaw (see the module docstring).

    Feed it every control period with :meth:`update`; read the state with :meth:`scene` (the scene message's
    fields) and the events since the last read with :meth:`take_events`. Times are the trial's [s].

    Args:
        target: ``"close"`` or ``"far"``: the goal peg.
        layout: the board (the registered board's peg positions in the task frame).
        config: the thresholds.
    """

    def __init__(self, target: str = "far", layout: SceneLayout | None = None,
                 config: InferredSceneConfig | None = None) -> None:  # fmt: skip
        if target not in ("close", "far"):
            raise ConfigError(f"unknown target {target!r}; use close or far")
        self.layout = layout or SceneLayout()
        self.config = config or InferredSceneConfig()
        self.target = target
        self._pegs = peg_positions(self.layout)
        self.goal_peg = self.layout.close_peg if target == "close" else self.layout.far_peg
        self._tab = tab_offset(self.layout)
        self._events: list[dict[str, Any]] = []
        self.reset()

    # ------------------------------------------------------------------------------------------------- state
    def reset(self, block_peg: int | None = None, block_yaw: float = 0.0) -> None:
        """A new trial: the block on ``block_peg`` (default the layout's start peg) at ``block_yaw`` [rad], nothing
        held, the jaw's state unknown until the first :meth:`update`, no events.

        Raises:
            StartStateError: ``block_peg`` is not a peg index, or ``block_yaw`` is not finite.
        """
        peg = self.layout.start_peg if block_peg is None else block_peg
        if not (isinstance(peg, int | np.integer) and 0 <= int(peg) < len(self._pegs)):
            raise StartStateError(f"block_peg must be a peg index in 0..{len(self._pegs) - 1}, got {block_peg!r}")
        if not math.isfinite(block_yaw):
            raise StartStateError(f"block_yaw must be a finite angle [rad], got {block_yaw!r}")
        self.block_pos = self._pegs[int(peg)] + np.array([0.0, 0.0, self.layout.block_half_height])
        self.block_yaw = float(block_yaw)
        self.location = f"peg{int(peg)}"
        self.grasped = False
        self.pending = False  # placed on the goal peg, waiting for the experimenter (confirm_placement)
        self.jaw_closed: bool | None = None
        self.tip = np.full(3, math.nan)
        self.tip_yaw = 0.0
        self._held: tuple[NDArray[np.float64], float] | None = None  # block offset and yaw in the tool's yaw frame
        self._events = []

    @property
    def grasp_point(self) -> NDArray[np.float64]:
        """The grasp tab's centre (3,) in the task frame [m]."""
        out: NDArray[np.float64] = self.block_pos + _rz(self.block_yaw) @ self._tab
        return out

    @property
    def goal_pos(self) -> NDArray[np.float64]:
        """The goal peg's top centre (3,) [m]."""
        p: NDArray[np.float64] = self._pegs[self.goal_peg].copy()
        p[2] = self.layout.peg_height
        return p

    @property
    def success(self) -> bool:
        """The block rests on the goal peg, the tool has let go, and (with ``confirm_placement``) it is confirmed."""
        return (not self.grasped) and self.location == f"peg{self.goal_peg}" and not self.pending

    @property
    def stage(self) -> str:
        """The task stage, as the environment names it (:func:`cosurgeon.envs.peg_transfer.task_stage`)."""
        from cosurgeon.envs.peg_transfer import task_stage

        tip_to_tab = float(np.linalg.norm(self.tip - self.grasp_point)) if np.all(np.isfinite(self.tip)) else math.inf
        goal = self.goal_pos
        to_goal_xy = float(math.hypot(self.block_pos[0] - goal[0], self.block_pos[1] - goal[1]))
        on_goal = (not self.grasped) and self.location == f"peg{self.goal_peg}"
        return task_stage(self.grasped, tip_to_tab, to_goal_xy, on_goal)

    def _event(self, kind: str, t: float, **detail: Any) -> None:
        self._events.append({"kind": kind, "time": float(t), **detail})

    def take_events(self) -> list[dict[str, Any]]:
        """The events since the last call (``{"kind", "time", "source", ...}``), oldest first."""
        out, self._events = self._events, []
        return out

    # ------------------------------------------------------------------------------------------------ updates
    def _jaw_state(self, jaw: float) -> bool | None:
        """Closed (True), open (False), or as before between the thresholds (None before any reading)."""
        cfg = self.config
        if not math.isfinite(jaw):
            return self.jaw_closed
        if jaw < cfg.jaw_closed_below:
            return True
        if jaw > cfg.jaw_open_above:
            return False
        return self.jaw_closed

    def update(self, tip: ArrayLike, tip_yaw: float, jaw: float, t: float) -> list[dict[str, Any]]:
        """One control period: the tool tip (3,) [m] and yaw [rad] in the task frame, the measured jaw angle [rad]
        (NaN: unknown, the jaw keeps its state), at trial time ``t`` [s]. Returns the events it caused (also kept
        for :meth:`take_events`)."""
        p = np.asarray(tip, dtype=np.float64).reshape(3)
        if not (np.all(np.isfinite(p)) and math.isfinite(tip_yaw)):
            return []
        self.tip, self.tip_yaw = p.copy(), float(tip_yaw)
        before = len(self._events)
        closed = self._jaw_state(float(jaw))
        was = self.jaw_closed
        self.jaw_closed = closed
        if was is not None and closed is not None and closed != was:
            if closed:
                self._close(t)
            else:
                self._open(t)
        if self.grasped and self._held is not None:
            off, dyaw = self._held
            self.block_pos = p + _rz(self.tip_yaw) @ off
            self.block_yaw = _wrap(self.tip_yaw + dyaw)
        return self._events[before:]

    def _close(self, t: float) -> None:
        """The jaws closed: a grasp when the tip is at the tab (and the block is not already on the goal, confirmed)."""
        if self.grasped or self.location == "off_board":
            return
        if float(np.linalg.norm(self.tip - self.grasp_point)) > self.config.grasp_radius:
            return  # closed on nothing
        rot_t = _rz(self.tip_yaw).T
        self._held = (rot_t @ (self.block_pos - self.tip), _wrap(self.block_yaw - self.tip_yaw))
        self.grasped, self.pending = True, False
        self.location = "held"
        self._event("grasp", t, source="inferred", tip=[round(float(v), 5) for v in self.tip])

    def _open(self, t: float) -> None:
        """The jaws opened: a release; the block lands on a peg below it, or is dropped."""
        if not self.grasped:
            return
        self.grasped, self._held = False, None
        self._event("release", t, source="inferred", tip=[round(float(v), 5) for v in self.tip])
        peg = self.peg_below(self.block_pos)
        if peg is not None:
            self._land_on(peg)
            if peg == self.goal_peg and self.config.confirm_placement:
                self.pending = True
            return
        self._fall(t, source="inferred")

    def peg_below(self, p: ArrayLike) -> int | None:
        """The peg whose axis passes within ``place_radius`` of the block centre ``p`` (3,), horizontally, or None."""
        q = np.asarray(p, dtype=np.float64)
        d = np.hypot(self._pegs[:, 0] - q[0], self._pegs[:, 1] - q[1])
        k = int(np.argmin(d))
        return k if float(d[k]) <= self.config.place_radius else None

    def _land_on(self, peg: int) -> None:
        self.block_pos = self._pegs[peg] + np.array([0.0, 0.0, self.layout.block_half_height])
        self.location = f"peg{peg}"

    def _fall(self, t: float, source: str, event: bool = True) -> None:
        """The block falls where it is: onto the board (a ``drop``) or off it (``off_board``)."""
        bx, by, _ = self.layout.board_half
        x, y = float(self.block_pos[0]), float(self.block_pos[1])
        off = abs(x) > bx or abs(y) > by
        self.block_pos = np.array([x, y, -0.01 if off else self.layout.block_half_height])
        prev, self.location = self.location, "off_board" if off else "board"
        self.grasped, self._held, self.pending = False, None, False
        if event:
            self._event("off_board" if off else "drop", t, source=source, **{"from": prev})

    # ---------------------------------------------------------------------------------------- the experimenter
    def mark(self, kind: str, t: float) -> None:
        """The experimenter saw a failure at trial time ``t`` [s]: ``drop`` (the block fell: it lies on the board
        where it was, or under the tool), ``off_board``, or ``collision`` (only the event).

        Raises:
            ConfigError: an unknown kind.
        """
        if kind not in MARKS:
            raise ConfigError(f"unknown mark {kind!r}; use one of {', '.join(MARKS)}")
        if kind == "collision":
            self._event("collision", t, source="experimenter")
            return
        self._fall(t, source="experimenter", event=False)
        if kind == "off_board":
            self.location = "off_board"
        self._event(kind, t, source="experimenter")

    def confirm(self, placed: bool, t: float) -> None:
        """The experimenter's outcome at trial time ``t`` [s]: ``placed`` (the block is on the goal peg and the tool
        has let go: ``success``), or not (a placement the scene inferred is wrong: the block lies on the board)."""
        if placed:
            self.grasped, self._held, self.pending = False, None, False
            self._land_on(self.goal_peg)
            self._event("outcome", t, source="experimenter", placed=True)
            return
        if self.location == f"peg{self.goal_peg}" or self.pending:
            self._fall(t, source="experimenter", event=False)
        self.pending = False
        self._event("outcome", t, source="experimenter", placed=False)

    # --------------------------------------------------------------------------------------------------- reads
    def scene(self) -> dict[str, Any]:
        """The state as a scene message's fields (``docs/dvrk.md``; positions in the task frame [m])."""
        half = self.block_yaw / 2.0
        return {
            "version": 1,
            "frame": "task",
            "source": "inferred",
            "target": self.target,
            "block_pos": [float(v) for v in self.block_pos],
            "block_quat": [math.cos(half), 0.0, 0.0, math.sin(half)],
            "grasp_point": [float(v) for v in self.grasp_point],
            "goal_pos": [float(v) for v in self.goal_pos],
            "grasped": self.grasped,
            "block_location": self.location,
            "stage": self.stage,
            "success": self.success,
            "pending": self.pending,
        }


def seeded_start(seed: int | None, target: str, obstacle: str, layout: SceneLayout | None = None) -> tuple[
        NDArray[np.float64], float]:  # fmt: skip
    """The tool's start pose of a seeded trial (tip (3,) [m], yaw [rad], task frame): the environment's own draw
    (:meth:`cosurgeon.envs.peg_transfer.PegTransferEnv.reset` with ``seed``), so a trial on an arm with this scene
    starts where the same seed starts in simulation and in the virtual dVRK."""
    from cosurgeon.envs.peg_transfer import PegTransferEnv

    env = PegTransferEnv(target=target, obstacle=obstacle, layout=layout)
    try:
        env.reset(seed=seed)
        return env.sim.tip_position(), float(env.sim.tip_yaw())
    finally:
        env.close()
