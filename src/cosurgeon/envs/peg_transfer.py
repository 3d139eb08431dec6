"""``cosurgeon/PegTransfer-v0``: the FLS peg-transfer task with a dVRK PSM, as a Gymnasium environment.

See ``docs/environment.md`` for the full observation, action and start-state reference. In short:

- **Action** ``Box(-1, 1, (5,))`` = ``[vx, vy, vz, yaw_rate, jaw]``: tool-tip velocity in the world frame scaled by
  ``max_speed`` [m/s], yaw rate scaled by ``max_yaw_rate`` [rad/s]; ``jaw < 0`` closes the jaws, ``jaw >= 0`` opens
  them. Values outside [-1, 1] are clipped; NaN or inf raises :class:`~cosurgeon.errors.InvalidActionError` (a
  ``ValueError``) and leaves the simulation untouched.
- **Observation** (19,) float32, see :data:`OBS_LAYOUT`.
- **Reward** sparse: 1 on the step that succeeds, else 0. Dense (``reward_type="dense"``): the sparse reward plus a
  potential-based shaping term ``Phi(s') - Phi(s)`` with ``Phi = -10 [d_reach (1 - grasped) + d_place]`` [1/m].
- ``terminated`` on success (and on a failure event when ``terminate_on_failure``); ``truncated`` at ``time_limit``.

Example:
    >>> import gymnasium as gym, cosurgeon
    >>> env = gym.make("cosurgeon/PegTransfer-v0", target="far", obstacle="physical")
    >>> obs, info = env.reset(seed=0)
    >>> obs.shape, info["stage"]
    ((19,), 'approach')
"""

from __future__ import annotations

import math
from typing import Any, SupportsFloat

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from numpy.typing import NDArray

from cosurgeon.envs.observation import OBS_DIM, OBS_DIMS, OBS_LAYOUT, obs_bounds, obstacle_descriptor
from cosurgeon.errors import ConfigError, InvalidActionError, StartStateError
from cosurgeon.geometry import clamp_to_box
from cosurgeon.sim.events import FAILURE_KINDS, Event
from cosurgeon.sim.peg_transfer import PegTransferSim, Workspace
from cosurgeon.sim.scene import OBSTACLES, SceneLayout, obstacle_pose, sample_obstacle_pose
from cosurgeon.task import ActionCodec, TipPose
from cosurgeon.task.safety import SafetyLimits, bound_command

__all__ = [
    "OBSTACLE_POSES",
    "OBS_LAYOUT",
    "STAGES",
    "START_OPTION_KEYS",
    "TARGETS",
    "TARGET_CHOICES",
    "PegTransferEnv",
    "task_stage",
]

TARGETS: tuple[str, ...] = ("close", "far")
#: What ``PegTransferEnv(target=...)`` accepts: a target, or ``random`` (one drawn at every reset: the goal-conditioned
#: agents' training env; the goal is in the observation).
TARGET_CHOICES: tuple[str, ...] = (*TARGETS, "random")
#: Where the obstacle stands each episode: ``fixed`` (the layout's pose, as in the paper) or ``random`` (the physical
#: obstacle drawn from :data:`~cosurgeon.sim.scene.OBSTACLE_POSE_RANGE` at every reset).
OBSTACLE_POSES: tuple[str, ...] = ("fixed", "random")
STAGES: tuple[str, ...] = ("approach", "grasp", "transfer", "place")


START_OPTION_KEYS: tuple[str, ...] = (
    "tip_pos",
    "tip_yaw",
    "jaw_angle",
    "block_peg",
    "block_pos",
    "block_yaw",
    "grasped",
    "obstacle_pose",
    "target",
)


def task_stage(grasped: bool, tip_to_tab: float, block_to_goal_xy: float, on_goal: bool, near: float = 0.01) -> str:
    """The task stage from distances [m].

    ``approach``: not holding and the tip is farther than ``near`` from the grasp tab; ``grasp``: not holding and
    within ``near`` of it; ``transfer``: holding and the block is farther than ``near`` (horizontally) from the goal
    peg; ``place``: holding within ``near`` of the goal, or the block is released onto the goal peg.
    """
    if grasped:
        return "place" if block_to_goal_xy <= near else "transfer"
    if on_goal:
        return "place"
    return "grasp" if tip_to_tab <= near else "approach"


#: The render modes: endoscope frames, or the interactive MuJoCo viewer.
RENDER_MODES: tuple[str, ...] = ("rgb_array", "human")


def _check_choices(
    target: str, obstacle: str, obs_version: int, obstacle_poses: str, render_mode: str | None, reward_type: str
) -> None:
    """One-line errors for the env's named choices (see :class:`PegTransferEnv`)."""
    if target not in TARGET_CHOICES:
        raise ConfigError(f"unknown target {target!r}; use one of {', '.join(TARGET_CHOICES)}")
    if obstacle not in OBSTACLES:
        raise ConfigError(f"unknown obstacle {obstacle!r}; use one of {', '.join(OBSTACLES)}")
    if obs_version not in OBS_DIMS:
        raise ConfigError(f"unknown obs_version {obs_version!r}; use 1 (19-D) or 2 (25-D, with the obstacle)")
    if obstacle_poses not in OBSTACLE_POSES:
        raise ConfigError(f"unknown obstacle_poses {obstacle_poses!r}; use one of {', '.join(OBSTACLE_POSES)}")
    if obstacle_poses == "random" and obstacle != "physical":
        raise ConfigError("obstacle_poses='random' moves the physical obstacle; use it with obstacle='physical'")
    if render_mode is not None and render_mode not in RENDER_MODES:
        raise ConfigError(f"unknown render_mode {render_mode!r}; use rgb_array or human")
    if reward_type not in ("sparse", "dense"):
        raise ConfigError(f"unknown reward_type {reward_type!r}; use sparse or dense")


def _check_rates(
    layout: SceneLayout,
    control_dt: float,
    max_speed: float,
    max_yaw_rate: float,
    time_limit: float,
    decision_ticks: int | None = None,
) -> None:
    """One-line errors for the env's rates: positive numbers, and a control period of whole physics steps."""
    if decision_ticks is not None and (
        isinstance(decision_ticks, bool) or not isinstance(decision_ticks, int) or decision_ticks < 1
    ):
        raise ConfigError(
            f"decision_ticks must be None or a whole number >= 1 of control ticks, got {decision_ticks!r}"
        )
    positive = {"control_dt": control_dt, "max_speed": max_speed, "max_yaw_rate": max_yaw_rate}
    for name, val in {**positive, "time_limit": time_limit}.items():
        if not (math.isfinite(val) and val > 0):
            raise ConfigError(f"{name} must be a positive number, got {val!r}")
    ratio = control_dt / layout.timestep
    if ratio < 1.0 - 1e-9 or abs(ratio - round(ratio)) > 1e-6:
        raise ConfigError(
            f"control_dt {control_dt} s must be a whole multiple of the physics timestep {layout.timestep} s"
        )


class PegTransferEnv(gym.Env[NDArray[np.float32], NDArray[np.float32]]):
    """Peg transfer with a simulated dVRK PSM.

    Args:
        target: ``"close"`` (a neighbouring peg), ``"far"`` (a peg in the other group) or ``"random"`` (one of the
            two drawn at every reset, or given by the ``target`` reset option; :attr:`target` is then the episode's).
        obstacle: ``"none"``, ``"visual"`` (hides the close peg from the endoscope) or ``"physical"`` (across the
            path to the far peg).
        render_mode: ``None``, ``"rgb_array"`` (endoscope frames, headless via EGL/OSMesa) or ``"human"`` (MuJoCo
            viewer).
        control_dt: control period [s], a whole multiple of the physics timestep; default 0.1 s (10 Hz,
            25 physics steps of 4 ms).
        max_speed: tool-tip speed at action magnitude 1 [m/s]; default 0.05 m/s.
        max_yaw_rate: yaw rate at action magnitude 1 [rad/s]; default pi/2 rad/s.
        time_limit: episode length before truncation [s]; default 20 s.
        reward_type: ``"sparse"`` or ``"dense"``.
        terminate_on_failure: also end the episode on the first failure event.
        collision_force: force above which a tool contact is a collision [N]; default 2 N.
        start_low, start_high: box from which random start tip positions are drawn [m].
        width, height: rendered frame size [px].
        camera: camera for ``rgb_array``: ``"endoscope"`` or ``"overview"``.
        layout: scene geometry; defaults to :class:`~cosurgeon.sim.scene.SceneLayout`.
        obs_version: 1 (the 19-D observation of :data:`OBS_LAYOUT`) or 2 (25-D, :data:`OBS_LAYOUT_V2`: the same
            followed by the obstacle's pose and kind).
        obstacle_poses: ``"fixed"`` or ``"random"`` (:data:`OBSTACLE_POSES`; ``random`` needs the physical obstacle).
        max_tracking_error: how far the arm's setpoint may lead the measured tip [m]; None (default): two steps'
            travel, ``2 * max_speed * control_dt`` (10 mm at 10 Hz, 2 mm at 50 Hz).
        decision_ticks: None (default): one :meth:`step` is one control period, its action clipped per component
            (the env the paper's agents were trained in). An integer ``k``: one :meth:`step` is ``k`` ticks of the
            shared-control loop at ``control_dt``, the action held over them, each tick decoded by the loop's
            :class:`~cosurgeon.task.ActionCodec` and bounded by its
            :func:`~cosurgeon.task.safety.bound_command` (the translation's length capped, the yaw step capped, the
            workspace box), exactly as the loop drives the simulated arm. ``control_dt=0.02, decision_ticks=5`` is
            an agent deciding at 10 Hz inside the 50 Hz loop (:class:`~cosurgeon.envs.policy.HeldPolicy`): what
            the agents are trained in and what they are deployed in are then the same sequence of simulator calls
            (docs/learning.md, "One loop").
    """

    metadata: dict[str, Any] = {"render_modes": list(RENDER_MODES), "render_fps": 10}  # noqa: RUF012

    def __init__(
        self,
        target: str = "close",
        obstacle: str = "none",
        render_mode: str | None = None,
        control_dt: float = 0.1,
        max_speed: float = 0.05,
        max_yaw_rate: float = math.pi / 2,
        time_limit: float = 20.0,
        reward_type: str = "sparse",
        terminate_on_failure: bool = False,
        collision_force: float = 2.0,
        start_low: tuple[float, float, float] = (-0.09, -0.055, 0.03),
        start_high: tuple[float, float, float] = (0.09, 0.055, 0.08),
        width: int = 480,
        height: int = 360,
        camera: str = "endoscope",
        layout: SceneLayout | None = None,
        obs_version: int = 1,
        obstacle_poses: str = "fixed",
        max_tracking_error: float | None = None,
        decision_ticks: int | None = None,
    ) -> None:
        _check_choices(target, obstacle, obs_version, obstacle_poses, render_mode, reward_type)
        self.layout = layout or SceneLayout()
        _check_rates(self.layout, control_dt, max_speed, max_yaw_rate, time_limit, decision_ticks)
        #: The constructor's target choice (:data:`TARGET_CHOICES`); :attr:`target` is the current episode's.
        self.target_choice = target
        self.target = "far" if target == "random" else target
        self.decision_ticks = decision_ticks
        self.obstacle = obstacle
        self.obs_version = int(obs_version)
        self.obstacle_poses = obstacle_poses
        self.render_mode = render_mode
        self.control_dt = float(control_dt)
        self.max_speed = float(max_speed)
        self.max_yaw_rate = float(max_yaw_rate)
        #: The one action codec (normalised action <-> increments per step), shared with the shared controller.
        self.codec = ActionCodec.for_rate(self.max_speed, self.max_yaw_rate, self.control_dt)
        self.time_limit = float(time_limit)
        self.reward_type = reward_type
        self.terminate_on_failure = bool(terminate_on_failure)
        self.max_steps = math.ceil(self.time_limit / self.control_dt - 1e-9)
        self.start_low = np.array(start_low, dtype=np.float64)
        self.start_high = np.array(start_high, dtype=np.float64)
        if np.any(self.start_low > self.start_high):
            raise ConfigError("start_low must not exceed start_high")
        # The setpoint may lead the measured tip by two steps' travel: enough never to slow free motion, little
        # enough to bound the push (and the wind-up) when the tool is blocked.
        self.sim = PegTransferSim(
            self.layout,
            obstacle,
            Workspace(),
            collision_force=collision_force,
            max_tracking_error=2.0 * self.max_speed * self.control_dt
            if max_tracking_error is None
            else float(max_tracking_error),
        )
        if not (self.sim.workspace.contains(self.start_low) and self.sim.workspace.contains(self.start_high)):
            raise ConfigError("the random start box must lie inside the workspace")
        self._workspace_box = (self.sim.workspace.low, self.sim.workspace.high)
        self._set_target(self.target)
        decision_dt = self.control_dt * (decision_ticks or 1)
        self.metadata = dict(self.metadata, render_fps=round(1.0 / decision_dt))
        if decision_ticks is not None:
            self._limits = SafetyLimits(self.codec.step_len, self.codec.yaw_step, self._workspace_box)

        self.action_space = spaces.Box(-1.0, 1.0, shape=(5,), dtype=np.float32)
        low, high = obs_bounds(self.obs_version)
        self.observation_space = spaces.Box(low, high, dtype=np.float32)
        self._obs_low, self._obs_high = low, high

        self.width, self.height, self.camera = int(width), int(height), camera
        self._renderer: Any = None
        self._viewer: Any = None
        self._steps = 0
        self._phi = 0.0
        self._moved = False  # the obstacle stands elsewhere than the layout says (an obstacle_pose option)
        self.events: list[Event] = []

    # ----------------------------------------------------------------- API
    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[NDArray[np.float32], dict[str, Any]]:
        """Start an episode.

        Without ``options`` the tool tip starts at a random point of the start box (yaw uniform in [-pi/2, pi/2], jaw
        open) and the block sits on the start peg. ``options`` may fix any of :data:`START_OPTION_KEYS`; the rest is
        drawn as without options. ``obstacle_pose`` is ``(x, y, yaw)`` [m, m, rad] of the physical obstacle's base;
        without it the obstacle stands where ``obstacle_poses`` puts it (drawn first, before the tool's start).

        Raises:
            StartStateError: an unknown key, a malformed value, or a start state out of reach.
        """
        super().reset(seed=seed)
        opts = dict(options or {})
        unknown = set(opts) - set(START_OPTION_KEYS)
        if unknown:
            raise StartStateError(
                f"unknown start-state option(s) {sorted(unknown)}; allowed: {', '.join(START_OPTION_KEYS)}"
            )
        self._choose_target(opts.get("target"))
        self._place_obstacle(opts.get("obstacle_pose"))
        tip = opts.get("tip_pos")
        if tip is None:
            tip = self._sample_tip()
        yaw = opts.get("tip_yaw")
        if yaw is None:
            yaw = float(self.np_random.uniform(-math.pi / 2, math.pi / 2))
        try:
            self.sim.reset(
                tip_pos=np.asarray(tip, dtype=np.float64),
                tip_yaw=float(yaw),
                jaw_angle=None if opts.get("jaw_angle") is None else float(opts["jaw_angle"]),
                block_peg=opts.get("block_peg"),
                block_pos=opts.get("block_pos"),
                block_yaw=float(opts.get("block_yaw", 0.0)),
                grasped=bool(opts.get("grasped", False)),
            )
        except (TypeError, ValueError) as exc:
            if isinstance(exc, StartStateError):
                raise
            raise StartStateError(f"malformed start state: {exc}") from None
        self._steps = 0
        self.events = []
        obs = self._obs()
        dist = self._distances()
        self._phi = self._potential(dist)
        info = self._info([], False, dist)
        if self.render_mode == "human":
            self.render()
        return obs, info

    def step(
        self, action: NDArray[np.float32] | Any
    ) -> tuple[NDArray[np.float32], SupportsFloat, bool, bool, dict[str, Any]]:
        """Apply one normalised velocity command for ``control_dt`` seconds (``decision_ticks`` ticks of it with
        ``decision_ticks``). See the module docstring."""
        a = np.asarray(action, dtype=np.float64)
        if a.shape != (5,):
            raise InvalidActionError(f"action must have shape (5,) = [vx, vy, vz, yaw_rate, jaw], got {a.shape}")
        vals = a.tolist()
        if not all(math.isfinite(v) for v in vals):
            raise InvalidActionError(f"action contains NaN or inf: {vals}; the simulation state was not changed")
        if self.decision_ticks is not None:
            return self._loop_ticks(vals, self.decision_ticks)
        (dx, dy, dz), _, close_jaw = self.codec.decode(vals)
        sim = self.sim
        sp = sim.tip_setpoint
        target = (float(sp[0]) + dx, float(sp[1]) + dy, float(sp[2]) + dz)
        # The yaw keeps the env's own order of operations, (a * rate) * dt, where the codec computes a * (rate * dt):
        # the two differ in the last bit for some actions, which changes training runs and the reference-path rollouts
        # of SUP and SEG-S trials (measured with scripts/fingerprint.py). Moving the env to the codec's yaw is a model
        # revision, left for the next re-calibration (docs/architecture.md).
        wz = min(1.0, max(-1.0, vals[3]))
        yaw = min(math.pi, max(-math.pi, sim.yaw_setpoint + wz * self.max_yaw_rate * self.control_dt))
        return self.step_to(target, yaw, close_jaw)

    def _loop_ticks(
        self, vals: list[float], ticks: int
    ) -> tuple[NDArray[np.float32], SupportsFloat, bool, bool, dict[str, Any]]:
        """``ticks`` ticks of the shared-control loop with the action ``vals`` held (``decision_ticks``).

        Each tick does what the loop does with an agent's command (:mod:`cosurgeon.trial.loop`, ``_send``): decode it
        with the codec, bound it from the current setpoint with :func:`~cosurgeon.task.safety.bound_command`, log a
        ``workspace`` event when the box clipped it, and drive the arm to the bounded pose for one tick. The episode
        ends at the tick it succeeds (or fails, with ``terminate_on_failure``), as a trial does.
        """
        inc = self.codec.decode(vals)
        dx = np.asarray(inc.dx, dtype=np.float64)
        sim = self.sim
        total = 0.0
        events: list[dict[str, Any]] = []
        failures: list[str] = []
        for _ in range(ticks):
            setpoint = TipPose(sim.tip_setpoint.copy(), float(sim.yaw_setpoint))
            safe = bound_command(setpoint, dx, inc.dyaw, self._limits)
            pre: list[Event] = []
            if "workspace" in safe.limited:
                target = [float(v) for v in setpoint.position + dx]
                pre.append(Event("workspace", sim.time, {"target": target}))
                self.events.extend(pre)
            p = safe.pose.position
            obs, reward, terminated, truncated, info = self.step_to(
                (float(p[0]), float(p[1]), float(p[2])), float(safe.pose.yaw), inc.jaw_closed
            )
            total += float(reward)
            events.extend({"kind": e.kind, "time": e.time, **e.detail} for e in pre)
            events.extend(info["events"])
            failures.extend(e.kind for e in pre)
            failures.extend(info["failure"])
            if terminated or truncated:
                break
        info = dict(info, events=events, failure=tuple(failures))
        return obs, total, terminated, truncated, info

    def step_to(
        self, tip_target: tuple[float, float, float], yaw_target: float, close_jaw: bool
    ) -> tuple[NDArray[np.float32], SupportsFloat, bool, bool, dict[str, Any]]:
        """Step with an absolute setpoint instead of a normalised action (what :meth:`step` computes from one).

        The robot backend :class:`cosurgeon.robots.sim.SimRobot` streams CRTK-style absolute setpoints through this;
        the caller has bounded them (:func:`cosurgeon.control.safety.bound_command`). Returns what :meth:`step` does.

        Args:
            tip_target: tool-tip setpoint (3,) in the world [m].
            yaw_target: tool yaw setpoint [rad].
            close_jaw: close (True) or open (False) the jaws.
        """
        sim = self.sim
        if len(tip_target) != 3:
            raise ValueError(f"tip_target must be 3 numbers [m], got {len(tip_target)}")
        tx, ty, tz = (float(v) for v in tip_target)
        inside = clamp_to_box(tx, ty, tz, self._workspace_box)
        t0 = sim.time
        events = sim.advance(inside, yaw_target, close_jaw, self.control_dt)
        if inside != (tx, ty, tz) and not any(e.kind == "workspace" for e in events):
            events.insert(0, Event("workspace", t0, {"target": [tx, ty, tz]}))
        self._steps += 1
        self.events.extend(events)
        success = (not sim.grasped) and sim.block_location == self._goal_location
        obs = self._obs()
        dist = self._distances()
        reward = 1.0 if success else 0.0
        if self.reward_type == "dense":
            phi = self._potential(dist)
            reward += phi - self._phi
            self._phi = phi
        failed = any(e.kind in FAILURE_KINDS for e in events)
        terminated = success or (self.terminate_on_failure and failed)
        truncated = (not terminated) and self._steps >= self.max_steps
        info = self._info(events, success, dist)
        if self.render_mode == "human":
            self.render()
        return obs, reward, terminated, truncated, info

    def render(self) -> NDArray[np.uint8] | None:
        """An endoscope frame (``rgb_array``), or an update of the interactive viewer (``human``)."""
        if self.render_mode == "rgb_array":
            if self._renderer is None:
                import mujoco

                self._renderer = mujoco.Renderer(self.sim.model, self.height, self.width)
            self._renderer.update_scene(self.sim.data, camera=self.camera)
            return np.asarray(self._renderer.render())
        if self.render_mode == "human":
            if self._viewer is None:
                import mujoco.viewer

                self._viewer = mujoco.viewer.launch_passive(self.sim.model, self.sim.data)
            self._viewer.sync()
        return None

    def close(self) -> None:
        """Release the renderer and the viewer."""
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
        if self._viewer is not None:
            self._viewer.close()
            self._viewer = None

    def observation(self) -> NDArray[np.float32]:
        """The current observation (19,), without stepping (e.g. after ``sim.set_state``)."""
        return self._obs()

    def task_info(self) -> dict[str, Any]:
        """The current ``info`` dict without events (as ``reset`` returns it)."""
        return self._info([], False, self._distances())

    # ------------------------------------------------------------- helpers
    def _place_obstacle(self, pose: Any) -> None:
        """Stand the obstacle at ``pose`` (x, y, yaw), or where ``obstacle_poses`` says for this episode."""
        if pose is None:
            if self.obstacle_poses == "random":
                centre, yaw = sample_obstacle_pose(self.layout, self.np_random)
                self.sim.set_obstacle_pose(centre, yaw)
            elif self._moved:  # back to the layout's pose after an episode with the option
                nominal = obstacle_pose(self.layout, self.obstacle)
                assert nominal is not None
                self.sim.set_obstacle_pose(*nominal)
                self._moved = False
            return
        if self.obstacle != "physical":
            raise StartStateError(f"the obstacle_pose option needs obstacle='physical', not {self.obstacle!r}")
        try:
            x, y, yaw = (float(v) for v in pose)
        except (TypeError, ValueError):
            raise StartStateError(f"obstacle_pose must be (x, y, yaw) [m, m, rad], got {pose!r}") from None
        if not all(math.isfinite(v) for v in (x, y, yaw)):
            raise StartStateError(f"obstacle_pose must be finite, got {(x, y, yaw)}")
        self.sim.set_obstacle_pose((x, y), yaw)
        self._moved = True

    def goal_position(self, target: str) -> NDArray[np.float64]:
        """The goal position (the top of the goal peg) that observations show for ``target`` [m], (3,)."""
        return np.asarray(self.sim.peg_top(self.layout.close_peg if target == "close" else self.layout.far_peg))

    def _set_target(self, target: str) -> None:
        """Point the goal at ``target``'s peg (``close`` or ``far``)."""
        self.target = target
        self.goal_peg = self.layout.close_peg if target == "close" else self.layout.far_peg
        self.goal_pos = self.sim.peg_top(self.goal_peg)
        self._goal_location = f"peg{self.goal_peg}"
        self._goal_xyz = tuple(float(v) for v in self.goal_pos)

    def _choose_target(self, given: Any) -> None:
        """The episode's target: the ``target`` option, else (``target="random"``) one drawn from the env's RNG."""
        if given is not None:
            if given not in TARGETS:
                raise StartStateError(f"the target option must be one of {', '.join(TARGETS)}, got {given!r}")
            if self.target_choice != "random" and given != self.target_choice:
                raise StartStateError(
                    f"this env's target is {self.target_choice!r}; a target option {given!r} needs target='random'"
                )
            self._set_target(str(given))
        elif self.target_choice == "random":
            self._set_target(TARGETS[int(self.np_random.integers(len(TARGETS)))])

    def obstacle_option(self) -> list[float] | None:
        """The current obstacle pose as a reset option ``[x, y, yaw]`` (None without a physical obstacle)."""
        pose = self.sim.obstacle_pose
        if pose is None or self.obstacle != "physical":
            return None
        return [float(pose[0][0]), float(pose[0][1]), float(pose[1])]

    def _sample_tip(self) -> NDArray[np.float64]:
        for _ in range(1000):
            p = self.np_random.uniform(self.start_low, self.start_high)
            if not self.sim.obstacle_blocks(p, margin=0.012):
                return p
        raise StartStateError("could not sample a start tip position clear of the obstacle; widen start_low/high")

    def _obs(self) -> NDArray[np.float32]:
        sim = self.sim
        obs = np.empty(OBS_DIM, dtype=np.float32)
        tip = sim.tip_position()
        obs[0:3] = tip
        obs[3] = sim.tip_yaw()
        obs[4] = sim.jaw_angle()
        obs[5:8] = sim.block_position()
        obs[8:12] = sim.block_quaternion()
        obs[12:15] = sim.grasp_point() - tip
        obs[15:18] = self.goal_pos
        obs[18] = 1.0 if sim.grasped else 0.0
        if self.obs_version == 2:
            obs = np.concatenate([obs, obstacle_descriptor(self.obstacle, sim.obstacle_pose)])
        return obs.clip(self._obs_low, self._obs_high, out=obs)

    def _distances(self) -> tuple[float, float, float]:
        """(tip to grasp tab, hole bottom to goal peg top, the same horizontally) [m]."""
        sim = self.sim
        tx, ty, tz = sim.tip_position().tolist()
        gx, gy, gz = sim.grasp_point().tolist()
        hx, hy, hz = sim.hole_bottom().tolist()
        px, py, pz = self._goal_xyz
        reach = math.sqrt((gx - tx) ** 2 + (gy - ty) ** 2 + (gz - tz) ** 2)
        place_xy = math.hypot(hx - px, hy - py)
        return reach, math.hypot(place_xy, hz - pz), place_xy

    def _potential(self, dist: tuple[float, float, float]) -> float:
        reach, place, _ = dist
        g = 1.0 if self.sim.grasped else 0.0
        return -10.0 * (reach * (1.0 - g) + place)

    def _info(self, events: list[Event], success: bool, dist: tuple[float, float, float]) -> dict[str, Any]:
        reach, _, place_xy = dist
        sim = self.sim
        on_goal = sim.block_location == self._goal_location
        return {
            "is_success": bool(success),
            "failure": tuple(e.kind for e in events if e.kind in FAILURE_KINDS),
            "events": [{"kind": e.kind, "time": e.time, **e.detail} for e in events],
            "stage": task_stage(sim.grasped, reach, place_xy, on_goal),
            "time": sim.time,
            "grasped": sim.grasped,
            "block_location": sim.block_location,
            "tool_force": sim.max_tool_force(),
        }
