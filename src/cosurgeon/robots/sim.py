"""The in-process robot backend: the MuJoCo PSM of :class:`cosurgeon.envs.peg_transfer.PegTransferEnv` behind the
CRTK-style :class:`~cosurgeon.robots.base.Robot` interface.

``servo_cp`` and ``jaw_servo_jp`` store the setpoint; ``tick`` simulates one control period towards it
(:meth:`PegTransferEnv.step_to`), on the simulation clock. The task frame is the simulator's world frame, so no
registration is needed. ``snapshot`` gives the exact simulator state to the reference-path planner. The robot has no
time limit of its own: a trial's is the loop's (``SharedControlConfig.time_limit``), and the env's truncation is not
read here.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from cosurgeon.robots.base import Stamped, TaskStatus, TipPose

if TYPE_CHECKING:
    from cosurgeon.sim.peg_transfer import SimState

__all__ = ["SimRobot"]


class SimRobot:
    """The simulated PSM as a :class:`~cosurgeon.robots.base.Robot`.

    Args:
        target: ``"close"`` or ``"far"``.
        obstacle: ``"none"``, ``"visual"`` or ``"physical"``.
        control_dt: control period [s], a whole multiple of the 4 ms physics step.
        max_speed: the agents' speed scale [m/s] (also bounds the simulator's tracking lead).
        **env_kwargs: any other ``PegTransferEnv`` argument (``render_mode``, ``layout``, ...).
    """

    def __init__(
        self,
        target: str = "far",
        obstacle: str = "none",
        control_dt: float = 0.02,
        max_speed: float = 0.05,
        **env_kwargs: Any,
    ) -> None:
        from cosurgeon.envs.peg_transfer import PegTransferEnv

        self.env = PegTransferEnv(
            target=target,
            obstacle=obstacle,
            control_dt=control_dt,
            max_speed=max_speed,
            **env_kwargs,
        )
        self.target, self.obstacle = target, obstacle
        self.control_dt = float(control_dt)
        self.max_yaw_rate = float(self.env.max_yaw_rate)
        ws = self.env.sim.workspace
        self.workspace_box: tuple[tuple[float, float, float], tuple[float, float, float]] = (ws.low, ws.high)
        self.env_kwargs: dict[str, Any] = {
            "target": target,
            "obstacle": obstacle,
            "control_dt": control_dt,
            "max_speed": max_speed,
        }
        self._obs: NDArray[np.float32] = np.zeros(19, dtype=np.float32)
        self._goal: tuple[float, float, float] | None = None
        self._yaw_goal = 0.0
        self._jaw_closed = False
        self.terminated = False

    def reset(self, seed: int | None = None, options: dict[str, Any] | None = None) -> TaskStatus:
        """Reset the simulation to a seeded random start or to the start state ``options``."""
        self._obs, info = self.env.reset(seed=seed, options=options)
        sim = self.env.sim
        self._goal, self._yaw_goal = None, sim.yaw_setpoint
        self._jaw_closed = sim.jaw_closed
        self.terminated = False
        return self._status(info, ())

    def operating_state(self) -> str:
        """Always ``ENABLED``: the simulated arm has no life cycle."""
        return "ENABLED"

    def measured_cp(self) -> Stamped:
        """The simulated tool-tip pose, stamped with simulation time [s]."""
        sim = self.env.sim
        return Stamped(TipPose(sim.tip_position(), sim.tip_yaw()), sim.time)

    def setpoint_cp(self) -> Stamped:
        """The simulator's current tool-tip setpoint (after its workspace clip and tracking bound)."""
        sim = self.env.sim
        return Stamped(TipPose(sim.tip_setpoint.copy(), float(sim.yaw_setpoint)), sim.time)

    def measured_jaw(self) -> Stamped:
        """The simulated jaw opening [rad]."""
        sim = self.env.sim
        return Stamped(sim.jaw_angle(), sim.time)

    def observation(self) -> NDArray[np.float32]:
        """The observation after the last tick (19,)."""
        return self._obs

    def servo_cp(self, pose: TipPose) -> None:
        """Set the tool-tip setpoint for the next tick."""
        p = pose.position
        self._goal = (float(p[0]), float(p[1]), float(p[2]))
        self._yaw_goal = float(pose.yaw)

    def jaw_servo_jp(self, closed: bool) -> None:
        """Close or open the jaws from the next tick."""
        self._jaw_closed = bool(closed)

    def hold(self) -> None:
        """Keep the current setpoint."""
        self._goal = None

    def tick(self) -> TaskStatus:
        """Simulate one control period towards the setpoint."""
        sim = self.env.sim
        if self._goal is None:
            sp = sim.tip_setpoint
            self._goal = (float(sp[0]), float(sp[1]), float(sp[2]))
            self._yaw_goal = float(sim.yaw_setpoint)
        self._obs, _, terminated, _, info = self.env.step_to(self._goal, self._yaw_goal, self._jaw_closed)
        self._goal = None
        self.terminated = bool(terminated)
        return self._status(info, tuple(info["events"]))

    def obstacle_pose(self) -> tuple[NDArray[np.float64], float] | None:
        """Where the simulator's obstacle stands now: (base centre (3,) [m], yaw [rad]), or None without one."""
        pose = self.env.sim.obstacle_pose
        return None if pose is None else (np.array(pose[0], dtype=np.float64), float(pose[1]))

    def snapshot(self) -> SimState:
        """The exact simulator state (``PegTransferSim.get_state()``)."""
        return self.env.sim.get_state()

    def close(self) -> None:
        """Close the environment (and its viewer or renderer)."""
        self.env.close()

    @staticmethod
    def _status(info: dict[str, Any], events: tuple[dict[str, Any], ...]) -> TaskStatus:
        return TaskStatus(
            events=events,
            failures=tuple(info.get("failure", ())),
            success=bool(info.get("is_success", False)),
            grasped=bool(info["grasped"]),
            block_location=str(info["block_location"]),
            stage=str(info["stage"]),
        )
