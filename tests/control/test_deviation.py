"""The deviation distance D: polyline distance, reference-path rollouts in a clone, and the idle rule."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from cosurgeon.control.deviation import DeviationConfig, distance_to_polyline
from cosurgeon.envs.peg_transfer import PegTransferEnv
from cosurgeon.errors import ConfigError
from cosurgeon.experts import ScriptedExpert
from cosurgeon.trial.planner import PathUpkeep, RolloutPlanner

pts = st.lists(st.tuples(*[st.floats(-1, 1)] * 3), min_size=1, max_size=6).map(np.array)


def test_distance_examples() -> None:
    path = np.array([[0.0, 0, 0], [1, 0, 0], [1, 1, 0]])
    assert distance_to_polyline(np.array([0.5, 0.3, 0]), path) == pytest.approx(0.3)
    assert distance_to_polyline(np.array([2.0, 0.5, 0]), path) == pytest.approx(1.0)
    assert distance_to_polyline(np.array([-1.0, 0, 0]), path) == pytest.approx(1.0)
    assert distance_to_polyline(np.array([0.0, 0, 2]), path[:1]) == pytest.approx(2.0)


@settings(max_examples=200, deadline=None)
@given(pts, st.tuples(*[st.floats(-1, 1)] * 3).map(np.array))
def test_distance_is_bounded_by_vertices_and_zero_on_the_path(path: np.ndarray, p: np.ndarray) -> None:
    d = distance_to_polyline(p, path)
    assert 0 <= d <= np.linalg.norm(path - p, axis=1).min() + 1e-12
    if len(path) > 1:
        mid = 0.5 * (path[0] + path[1])
        assert distance_to_polyline(mid, path) < 1e-9


def test_reference_path_is_the_agents_rollout_and_leaves_the_live_env_alone() -> None:
    kwargs = {"target": "far", "obstacle": "none", "control_dt": 0.1}
    env = PegTransferEnv(**kwargs)
    env.reset(seed=2)
    agent = ScriptedExpert.for_env(env)
    before = env.sim.get_state()
    ref = RolloutPlanner(kwargs, agent, DeviationConfig(horizon_s=30.0))
    ref.plan(env.sim.get_state(), env.observation())
    path = ref.points
    np.testing.assert_array_equal(env.sim.get_state().physics, before.physics)  # the clone did the work
    np.testing.assert_allclose(path[0], env.sim.tip_position(), atol=1e-6)
    goal_above = env.goal_pos
    assert np.linalg.norm(path[-1][:2] - goal_above[:2]) < 0.01  # it ends over the goal peg (success)
    assert ref.distance(env.sim.tip_position()) < 1e-6
    assert ref.distance(env.sim.tip_position() + np.array([0, 0, 0.2])) > 0.05
    ref.close()


def test_idle_rule_only_after_a_correction() -> None:
    up = PathUpkeep(DeviationConfig(idle_regenerate_s=0.5, idle_speed=0.01, regenerate_at_end=False), 0.1)
    up.start(False, "peg0")
    tip = np.zeros(3)
    never = [up.update(False, "peg0", 0.0, tip, None) for _ in range(20)]  # type: ignore[arg-type]
    assert never == [None] * 20  # never corrected: no regeneration
    assert up.update(False, "peg0", 0.05, tip, None) is None  # type: ignore[arg-type]  # the operator moves
    flags = [up.update(False, "peg0", 0.0, tip, None) for _ in range(6)]  # type: ignore[arg-type]
    assert flags[:4] == [None] * 4 and flags[4] == "idle"
    assert up.update(True, "held", 0.0, tip, None) == "stage"  # type: ignore[arg-type]  # a grasp: new stage


def test_clutch_time_is_not_idleness_and_the_end_of_a_cut_path_re_plans() -> None:
    class AtEnd:
        def at_end(self, tip: np.ndarray) -> bool:
            return True

    up = PathUpkeep(DeviationConfig(idle_regenerate_s=0.5, idle_speed=0.01, regenerate_at_end=False), 0.1)
    up.start(False, "peg0")
    tip = np.zeros(3)
    assert up.update(False, "peg0", 0.05, tip, AtEnd()) is None  # type: ignore[arg-type]  # a correction
    clutched = [up.update(False, "peg0", 0.0, tip, AtEnd(), clutch=True) for _ in range(10)]  # type: ignore[arg-type]
    assert clutched == [None] * 10  # repositioning the hand for 1 s is not being idle
    ending = PathUpkeep(DeviationConfig(regenerate_at_end=True), 0.1)
    ending.start(False, "peg0")
    assert ending.update(False, "peg0", 0.0, tip, AtEnd()) == "end"  # type: ignore[arg-type]


def test_path_from_an_observation_alone_matches_the_snapshot_path() -> None:
    """A real robot has no simulator snapshot: the planner starts from the observed scene instead."""
    kwargs = {"target": "far", "obstacle": "none", "control_dt": 0.1}
    env = PegTransferEnv(**kwargs)
    obs, _ = env.reset(seed=4)
    agent = ScriptedExpert.for_env(env)
    exact = RolloutPlanner(kwargs, agent, DeviationConfig(horizon_s=30.0))
    exact.plan(env.sim.get_state(), obs)
    observed = RolloutPlanner(kwargs, agent, DeviationConfig(horizon_s=30.0))
    observed.plan(None, obs)
    # Same start and the same agent: the two paths agree to within a few millimetres everywhere.
    gap = max(distance_to_polyline(p, observed.points) for p in exact.points)
    assert gap < 0.005 and not exact.truncated and not observed.truncated
    exact.close()
    observed.close()


def test_threaded_planner_serves_the_last_finished_path() -> None:
    from cosurgeon.trial.planner import ThreadedPlanner

    kwargs = {"target": "far", "obstacle": "none", "control_dt": 0.1}
    env = PegTransferEnv(**kwargs)
    obs, _ = env.reset(seed=5)
    agent = ScriptedExpert.for_env(env)
    inner = RolloutPlanner(kwargs, agent, DeviationConfig(horizon_s=30.0))
    threaded = ThreadedPlanner(inner)
    threaded.plan(env.sim.get_state(), obs)  # the first plan waits for its path
    assert threaded.generations == 1
    assert threaded.distance(obs[:3]) < 1e-6
    threaded.close()


def test_horizon_cut_path_reports_its_end() -> None:
    kwargs = {"target": "far", "obstacle": "none", "control_dt": 0.1}
    env = PegTransferEnv(**kwargs)
    obs, _ = env.reset(seed=2)
    ref = RolloutPlanner(kwargs, ScriptedExpert.for_env(env), DeviationConfig(horizon_s=1.0))
    ref.plan(env.sim.get_state(), obs)
    assert ref.truncated and len(ref.points) == 11  # 1 s at 10 Hz, plus the start
    assert ref.at_end(ref.points[-1]) and not ref.at_end(ref.points[0])
    ref.close()


def test_a_path_that_comes_back_to_its_start_is_not_finished_at_its_start() -> None:
    """The end is reached along the path. A tabular agent's 4-s rollout can circle back to within millimetres of
    where it began; measured as a distance to the end point, the tool at the start would count as at the end, and the
    path be re-planned at every tick (71 of 80 re-plans of one simulation-study SUP trial, before this rule)."""
    from cosurgeon.control.deviation import Polyline
    from cosurgeon.trial.planner import _at_end

    loop = Polyline(np.array([[0.0, 0, 0], [0.05, 0, 0], [0.05, 0.05, 0], [0, 0.05, 0], [0.0, 0.001, 0]]))
    margin = 0.002
    assert not _at_end(np.zeros(3), loop, True, margin)  # at the start, 1 mm from the end point
    assert not _at_end(np.array([0.05, 0.02, 0.0]), loop, True, margin)  # halfway round
    assert not _at_end(np.array([0.0, -0.0005, 0.0]), loop, True, margin)  # nearer the start than the end
    assert _at_end(np.array([0.0, 0.0015, 0.0]), loop, True, margin)  # on the last stretch: at the end
    line = Polyline(np.array([[0.0, 0, 0], [0.05, 0, 0], [0.1, 0, 0]]))
    assert _at_end(np.array([0.0995, 0.001, 0.0]), line, True, margin)
    assert not _at_end(np.array([0.09, 0.0, 0.0]), line, True, margin)
    assert not _at_end(np.array([0.1, 0.0, 0.0]), line, False, margin)  # a finished rollout has no end to reach
    d, point, along = line.closest_along(np.array([0.07, 0.01, 0.0]))
    assert d == pytest.approx(0.01) and along == pytest.approx(0.07) and point == pytest.approx([0.07, 0, 0])


def test_config_validation() -> None:
    with pytest.raises(ConfigError):
        DeviationConfig(horizon_s=0)
