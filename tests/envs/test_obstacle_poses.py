"""The movable physical obstacle: the simulator's pose, the env's randomised poses, version 2 observations, and the
expert that detours around the obstacle where it stands."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from cosurgeon.data.demos import DEFAULT_START
from cosurgeon.envs.observation import OBS_LAYOUT_V2, obstacle_descriptor
from cosurgeon.envs.peg_transfer import PegTransferEnv
from cosurgeon.envs.rollout import rollout
from cosurgeon.errors import ConfigError, StartStateError
from cosurgeon.experts.scripted import ScriptedExpert
from cosurgeon.sim.peg_transfer import PegTransferSim
from cosurgeon.sim.scene import OBSTACLE_POSE_RANGE, SceneLayout, obstacle_pose, shifted_obstacle_pose


def test_moving_the_obstacle_moves_its_geometry_and_the_clearance_test() -> None:
    sim = PegTransferSim(obstacle="physical")
    body = sim.model.body("obstacle").id
    assert sim.obstacle_blocks((0.0, 0.0, 0.02), 0.0)
    sim.set_obstacle_pose((0.005, 0.03), 0.3)
    np.testing.assert_allclose(sim.data.xpos[body], [0.005, 0.03, 0.0])
    np.testing.assert_allclose(sim.data.xquat[body], [math.cos(0.15), 0, 0, math.sin(0.15)], atol=1e-12)
    assert sim.obstacle_blocks((0.005, 0.03, 0.02), 0.0) and not sim.obstacle_blocks((0.0, -0.01, 0.02), 0.0)


def test_a_snapshot_restores_where_the_obstacle_stood() -> None:
    a, b = PegTransferSim(obstacle="physical"), PegTransferSim(obstacle="physical")
    a.reset(tip_pos=(0.0, -0.03, 0.06))
    a.set_obstacle_pose((0.004, -0.01), -0.2)
    b.set_state(a.get_state())
    assert b.obstacle_pose is not None
    np.testing.assert_allclose(b.obstacle_pose[0], [0.004, -0.01, 0.0])
    assert b.obstacle_pose[1] == pytest.approx(-0.2)
    assert b.obstacle_blocks((0.004, -0.01, 0.02), 0.0)


def test_a_scene_without_an_obstacle_has_none_to_move() -> None:
    with pytest.raises(ConfigError, match="no obstacle to move"):
        PegTransferSim().set_obstacle_pose((0.0, 0.0), 0.0)


def test_version_2_observations_carry_the_obstacle_and_pass_gymnasiums_checker() -> None:
    env = PegTransferEnv(target="far", obstacle="physical", obs_version=2, obstacle_poses="random")
    check_env(env, skip_render_check=True)
    obs, _ = env.reset(seed=3)
    assert obs.shape == (25,) and env.observation_space.contains(obs)
    pose = env.sim.obstacle_pose
    assert pose is not None
    np.testing.assert_allclose(obs[OBS_LAYOUT_V2["obstacle_pos"]], pose[0], atol=1e-7)
    assert obs[OBS_LAYOUT_V2["obstacle_kind"]].tolist() == [1.0, 0.0]
    v1 = PegTransferEnv(target="far", obstacle="physical").reset(seed=3)[0]
    v2 = PegTransferEnv(target="far", obstacle="physical", obs_version=2).reset(seed=3)[0]
    np.testing.assert_array_equal(v2[:19], v1)  # the first 19 values are version 1's, the same episode
    assert PegTransferEnv(obstacle="none", obs_version=2).reset(seed=0)[0][19:].tolist() == [0.0] * 6
    assert PegTransferEnv(obstacle="visual", obs_version=2).reset(seed=0)[0][23:25].tolist() == [0.0, 1.0]


def test_random_poses_are_drawn_per_episode_within_the_range_and_repeat_with_the_seed() -> None:
    env = PegTransferEnv(target="far", obstacle="physical", obstacle_poses="random")
    nominal = obstacle_pose(env.layout, "physical")
    assert nominal is not None
    poses = []
    for seed in range(20):
        env.reset(seed=seed)
        centre, yaw = env.sim.obstacle_pose  # type: ignore[misc]
        d = centre - nominal[0]
        along = d[0] * math.cos(nominal[1]) + d[1] * math.sin(nominal[1])
        across = -d[0] * math.sin(nominal[1]) + d[1] * math.cos(nominal[1])
        a, b, w = OBSTACLE_POSE_RANGE
        assert abs(along) <= a + 1e-12 and abs(across) <= b + 1e-12 and abs(yaw - nominal[1]) <= w + 1e-12
        assert not env.sim.obstacle_blocks(env.sim.tip_position(), 0.0)  # the start tip is clear of it
        poses.append(env.obstacle_option())
    assert len({tuple(p) for p in poses}) == 20  # type: ignore[arg-type]
    env.reset(seed=4)
    assert env.obstacle_option() == poses[4]


def test_the_obstacle_pose_option_places_it_for_one_episode_only() -> None:
    env = PegTransferEnv(target="far", obstacle="physical")
    env.reset(seed=0, options={"obstacle_pose": [0.003, 0.01, 0.2]})
    assert env.obstacle_option() == pytest.approx([0.003, 0.01, 0.2])
    env.reset(seed=0)
    nominal = obstacle_pose(env.layout, "physical")
    assert nominal is not None
    assert env.obstacle_option() == pytest.approx([nominal[0][0], nominal[0][1], nominal[1]])


@pytest.mark.parametrize(
    ("kwargs", "options", "message"),
    [
        ({"obstacle": "none"}, {"obstacle_pose": [0, 0, 0]}, "needs obstacle='physical'"),
        ({"obstacle": "physical"}, {"obstacle_pose": [0, 0]}, "must be \\(x, y, yaw\\)"),
        ({"obstacle": "physical"}, {"obstacle_pose": [0, math.nan, 0]}, "must be finite"),
    ],
)
def test_a_bad_obstacle_pose_option_is_a_one_line_error(kwargs: dict, options: dict, message: str) -> None:
    with pytest.raises(StartStateError, match=message):
        PegTransferEnv(**kwargs).reset(seed=0, options=options)


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"obs_version": 3}, "unknown obs_version"),
        ({"obstacle_poses": "wander"}, "unknown obstacle_poses"),
        ({"obstacle": "visual", "obstacle_poses": "random"}, "use it with obstacle='physical'"),
    ],
)
def test_bad_obstacle_settings_are_refused(kwargs: dict, message: str) -> None:
    with pytest.raises(ConfigError, match=message):
        PegTransferEnv(**kwargs)


def test_the_expert_detours_around_the_obstacle_where_a_version_2_observation_says_it_stands() -> None:
    """Moved 20 mm to the detour's side, the obstacle stops the expert that plans around its nominal pose (version 1
    observations) and not the one that reads its pose (version 2)."""
    centre, yaw = shifted_obstacle_pose(SceneLayout(), 0.0, -0.02, 0.0)
    options = dict(DEFAULT_START, obstacle_pose=[centre[0], centre[1], yaw])
    outcome = {}
    for version in (1, 2):
        env = gym.make("cosurgeon/PegTransfer-v0", target="far", obstacle="physical", obs_version=version)
        res = rollout(env, ScriptedExpert.for_env(env), seed=0, options=options)
        outcome[version] = (res.success, "collision" in res.failures)
    assert outcome == {1: (False, True), 2: (True, False)}


def test_obstacle_descriptor_wraps_the_symmetric_yaw() -> None:
    d = obstacle_descriptor("physical", (np.array([0.01, 0.0, 0.0]), math.pi * 0.9))
    assert d[3] == pytest.approx(-0.1 * math.pi) and d[4:].tolist() == [1.0, 0.0]
    assert obstacle_descriptor("none", None).tolist() == [0.0] * 6
