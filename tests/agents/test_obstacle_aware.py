"""Obstacle-aware agents: the features of version 2 observations, the scene hook of the shared-control loop,
tGAIL's worst-start set over obstacle poses, the contact penalty, and demonstrations with randomised obstacles."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from cosurgeon.agents.features import obstacle_task_features, task_features
from cosurgeon.agents.gail import (
    GAILConfig,
    GAILPolicy,
    ObsNormalizer,
    TransverseStarts,
    _vec_reward_wrapper,
    make_selector,
    tgail_obstacle_poses,
    train_gail,
)
from cosurgeon.agents.policy import tell_scene
from cosurgeon.agents.registry import GoalDispatchPolicy, SceneDispatchPolicy
from cosurgeon.agents.weights import Actor
from cosurgeon.data.demos import demos_env_kwargs, load_demos, record_demos
from cosurgeon.envs.peg_transfer import PegTransferEnv
from cosurgeon.errors import CosurgeonError
from cosurgeon.sim.scene import SceneLayout


@pytest.fixture(scope="module")
def obstacle_demos(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("obstacle") / "demos"
    record_demos(out, n=2, obstacle="physical", seed=3, obstacle_poses="random")
    return out


def _v2_obs(seed: int = 0) -> tuple[np.ndarray, PegTransferEnv]:
    env = PegTransferEnv(target="far", obstacle="physical", obs_version=2, obstacle_poses="random")
    obs, _ = env.reset(seed=seed)
    return obs, env


def test_obstacle_features_extend_the_task_features_and_vanish_without_a_physical_obstacle() -> None:
    obs, env = _v2_obs()
    f = obstacle_task_features(obs)
    assert f.shape == (25,)
    np.testing.assert_array_equal(f[:17], task_features(obs[:19]))
    pose = env.sim.obstacle_pose
    assert pose is not None
    tip = obs[:3]
    np.testing.assert_allclose(f[17:19], (pose[0][:2] - tip[:2]) / 0.05, rtol=1e-5)
    assert f[24] == 1.0
    np.testing.assert_allclose(obstacle_task_features(np.stack([obs, obs])), np.stack([f, f]))
    none = PegTransferEnv(target="far", obs_version=2).reset(seed=0)[0]
    assert obstacle_task_features(none)[17:].tolist() == [0.0] * 8
    with pytest.raises(ValueError, match="version 2 observations"):
        obstacle_task_features(obs[:19])


def _aware_policy() -> GAILPolicy:
    rng = np.random.default_rng(0)
    actor = Actor((("linear", rng.normal(0, 0.3, (5, 25)), rng.normal(0, 0.1, 5)),))
    normalizer = ObsNormalizer(np.zeros(25, np.float32), np.ones(25, np.float32), "task-obstacle")
    return GAILPolicy(actor, normalizer, "tgail")


def test_an_aware_agent_refuses_a_19_d_observation_without_its_scene_and_acts_alike_with_it() -> None:
    agent = _aware_policy()
    obs, env = _v2_obs(1)
    assert agent.obs_version == 2
    with pytest.raises(CosurgeonError, match="no scene"):
        agent.act(obs[:19])
    tell_scene(agent, "physical", env.sim.obstacle_pose)
    np.testing.assert_array_equal(agent.act(obs[:19]), agent.act(obs))


def test_the_scene_reaches_agents_inside_dispatchers() -> None:
    aware, plain = _aware_policy(), _aware_policy()
    plain.obs_version = 1  # stands in for an obstacle-unaware agent
    scene = SceneDispatchPolicy({"physical": aware}, plain, "aware|plain")
    goal = GoalDispatchPolicy([((0.028, 0.0, 0.02), scene)], "one")
    obs, env = _v2_obs(2)
    tell_scene(goal, "physical", env.sim.obstacle_pose)
    assert scene.current is aware
    np.testing.assert_array_equal(goal.act(obs[:19]), aware.act(obs))
    tell_scene(goal, "none", None)
    assert scene.current is plain


def test_the_trial_loop_tells_the_agent_where_the_simulated_obstacle_stands() -> None:
    from cosurgeon.robots.sim import SimRobot
    from cosurgeon.trial.loop import scene_obstacle_pose

    robot = SimRobot(target="far", obstacle="physical")
    robot.env.sim.set_obstacle_pose((0.004, 0.01), 0.1)
    centre, yaw = scene_obstacle_pose(robot)  # type: ignore[misc]
    np.testing.assert_allclose(centre, [0.004, 0.01, 0.0])
    assert yaw == pytest.approx(0.1)
    assert scene_obstacle_pose(SimRobot(target="far")) is None


def test_a_scene_message_s_obstacle_pose_is_read_and_a_malformed_one_is_a_one_line_error() -> None:
    from cosurgeon.errors import ConfigError
    from cosurgeon.trial.loop import scene_obstacle_pose

    class Crtk:  # what the CRTK robot offers: the obstacle kind and its latest scene message
        obstacle = "physical"

        def __init__(self, data: dict) -> None:
            self.data = data

        def scene(self) -> dict:
            return self.data

    centre, yaw = scene_obstacle_pose(Crtk({"obstacle_pose": [0.002, -0.01, 0.3]}))  # type: ignore[misc]
    np.testing.assert_allclose(centre, [0.002, -0.01, 0.0])
    assert yaw == pytest.approx(0.3)
    nominal = scene_obstacle_pose(Crtk({}))  # no pose in the scene: the layout's
    assert nominal is not None and np.allclose(nominal[0][:2], 0.0, atol=1e-12)
    for bad in ([0.0, math.nan, 0.0], ["a", 0, 0], [0.0, 0.0]):
        with pytest.raises(ConfigError, match="not 3 finite numbers") as exc:
            scene_obstacle_pose(Crtk({"obstacle_pose": bad}))
        assert "\n" not in str(exc.value)


def test_tgail_candidates_span_obstacle_poses_and_keep_the_demonstrations_own(obstacle_demos: Path) -> None:
    trajs = load_demos(obstacle_demos)
    env_kwargs = demos_env_kwargs(obstacle_demos)
    assert env_kwargs == {"target": "far", "obstacle": "physical", "obstacle_poses": "random", "obs_version": 2}
    cfg = GAILConfig(variant="tgail", tgail_grid=(2, 2, 1, 2), tgail_stride=1000)
    sel = make_selector(trajs, cfg, dict(env_kwargs, time_limit=15.0))
    assert isinstance(sel, TransverseStarts)
    traj_poses = [c["obstacle_pose"] for c in sel.candidates[: len(trajs)]]
    for t, pose in zip(trajs, traj_poses, strict=True):
        assert pose == pytest.approx(t.options["obstacle_pose"], abs=1e-6)
    grid_poses = {tuple(c["obstacle_pose"]) for c in sel.candidates[len(trajs) :]}
    assert grid_poses == {tuple(p) for p in tgail_obstacle_poses(SceneLayout(), 3)}
    assert len(sel.candidates) - len(trajs) <= 2 * 2 * 1 * 2 * 3
    env = PegTransferEnv(**env_kwargs)
    for c in sel.candidates:  # every candidate is a valid start with its obstacle
        env.reset(seed=0, options=c)


def test_demonstrations_with_random_obstacles_are_version_2_and_replayable(obstacle_demos: Path) -> None:
    trajs = load_demos(obstacle_demos)
    assert all(t.observations.shape[1] == 25 for t in trajs)
    first = trajs[0]
    env = PegTransferEnv(**demos_env_kwargs(obstacle_demos))
    obs, _ = env.reset(seed=first.seed, options=first.options)
    np.testing.assert_allclose(obs, first.observations[0], atol=1e-6)
    meta = json.loads((obstacle_demos / "demos.json").read_text())
    assert meta["config"]["obstacle_poses"] == "random"


def test_training_on_obstacle_demos_gives_an_aware_agent(tmp_path: Path, obstacle_demos: Path) -> None:
    cfg = GAILConfig(
        variant="tgail", total_timesteps=300, n_envs=2, n_steps=150, batch_size=150, eval_every=1,
        eval_episodes=1, bc_epochs=2, contact_penalty=1.0, tgail_grid=(2, 2, 1, 2),
    )  # fmt: skip
    agent = train_gail(load_demos(obstacle_demos), cfg, 0, tmp_path / "r", env_kwargs=demos_env_kwargs(obstacle_demos))
    assert agent.obs_version == 2
    assert json.loads((tmp_path / "r" / "normalizer.json").read_text())["kind"] == "task-obstacle"
    assert json.loads((tmp_path / "r" / "checkpoint.json").read_text())["config"]["contact_penalty"] == 1.0


def test_the_contact_penalty_is_taken_off_the_reward_of_each_step_with_a_contact() -> None:
    class Disc:
        def inputs(self, obs: object, act: object, absorbing: float = 0.0) -> object:
            return obs

        def reward(self, x: object) -> np.ndarray:
            return np.zeros(2)

        def absorbing(self, n: int = 1) -> object:
            return None

    class Venv:
        num_envs = 2
        observation_space = action_space = render_mode = None

        def reset(self) -> np.ndarray:
            return np.zeros((2, 3))

        def step_async(self, actions: object) -> None:
            pass

        def step_wait(self) -> tuple:
            infos = [{"events": [{"kind": "collision"}]}, {"events": [{"kind": "grasp"}]}]
            return np.zeros((2, 3)), np.zeros(2), np.array([False, False]), infos

    wrapper = _vec_reward_wrapper()(Venv(), Disc(), 0.98, contact_penalty=0.5)
    wrapper.reset()
    wrapper.step_async(np.zeros((2, 5)))
    _, reward, _, _ = wrapper.step_wait()
    assert reward.tolist() == [-0.5, 0.0]
    assert not math.isnan(reward.sum())


def test_generalisation_starts_at_random_obstacles_are_fixed_by_the_seed_and_count_clean_successes() -> None:
    from cosurgeon.agents.evaluation import evaluate_generalization, generalization_starts
    from cosurgeon.experts.scripted import ScriptedExpert

    starts = generalization_starts(4, 5, "far", "physical", "random")
    assert starts == generalization_starts(4, 5, "far", "physical", "random")
    assert len({tuple(s["obstacle_pose"]) for s in starts}) == 4
    res = evaluate_generalization({"expert": ScriptedExpert()}, starts, "far", "physical")["expert"]
    assert res["clean"] == [ok and clean for ok, clean in zip(res["success"], res["clean"], strict=True)]
    assert res["clean_successes"] == sum(res["clean"]) and res["successes"] == 4


def test_the_aware_study_agent_acts_at_the_physical_obstacle_and_the_plain_one_elsewhere() -> None:
    """`--agent tgail-obstacle` in a study: on the far peg, the aware agent where the physical obstacle stands (told
    by the trial loop) and the shipped goal-conditioned tGAIL elsewhere and at the close peg."""
    from cosurgeon.agents.registry import shared_control_agent
    from cosurgeon.control.controller import SharedControlConfig
    from cosurgeon.trial.deployed import agent_alone_trial

    cfg = SharedControlConfig(time_limit=2.0)
    agent = shared_control_agent("tgail-obstacle", cfg)
    assert isinstance(agent, GoalDispatchPolicy) and agent.name == "tgail-obstacle|tgail+tgail"
    far = agent.agents[0]
    assert isinstance(far, SceneDispatchPolicy)

    def inner(p: object) -> object:  # an agent held for its decision ticks (at_loop_rate)
        return getattr(p, "agent", p)

    agent_alone_trial(agent, "far", "physical", 0, cfg)  # the loop tells it the scene; the aware agent acts
    assert far.current is far.by_obstacle["physical"]
    assert getattr(inner(far.current), "obs_version", 1) == 2
    agent_alone_trial(agent, "far", "none", 0, cfg)
    assert far.current is far.default and getattr(inner(far.current), "obs_version", 1) == 1
