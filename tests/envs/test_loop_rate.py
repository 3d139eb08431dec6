"""The environment at the loop's rate (``PegTransferEnv(decision_ticks=...)``) and the random target: what the
goal-conditioned agents are trained in. The env's episode is the deployed loop's trial, call for call: an agent
in the env and the same agent alone in the 50 Hz shared-control loop (held for five ticks) end in the same state."""

from __future__ import annotations

import math

import numpy as np
import pytest

from cosurgeon.agents.registry import at_loop_rate, load_policy
from cosurgeon.control.controller import SharedControlConfig
from cosurgeon.envs.observation import OBS_LAYOUT
from cosurgeon.envs.peg_transfer import TARGETS, PegTransferEnv
from cosurgeon.envs.policy import HeldPolicy
from cosurgeon.envs.rollout import rollout
from cosurgeon.errors import ConfigError, StartStateError
from cosurgeon.experts.scripted import ScriptedExpert
from cosurgeon.trial.deployed import agent_alone_trial

LOOP = {"control_dt": 0.02, "decision_ticks": 5}


class Drift:
    """A stateless agent with a fixed diagonal command (a norm cap and the workspace box both act on it)."""

    stateless = True

    def reset(self) -> None:
        pass

    def act(self, obs: np.ndarray) -> np.ndarray:
        return np.array([1.0, 1.0, -1.0, 1.0, 1.0], dtype=np.float32)


@pytest.mark.parametrize(
    ("agent", "target", "seeds"),
    [("tgail-paper", "far", range(3)), ("tgail-close", "close", range(3)), ("tgail", "close", range(2))],
)
def test_an_agent_in_the_loop_rate_env_ends_where_the_deployed_loop_ends_it(
    agent: str, target: str, seeds: range
) -> None:
    """Same starts, same outcome, same events, same final tool tip to the bit, same time."""
    limit = 6.0
    env = PegTransferEnv(target=target, time_limit=limit, **LOOP)
    for seed in seeds:
        res = rollout(env, load_policy(agent), seed=seed)
        trial = agent_alone_trial(
            HeldPolicy(load_policy(agent), 5), target, "none", seed, SharedControlConfig(time_limit=limit)
        )
        assert res.success == (trial.status == "success")
        assert np.array_equal(res.observations[-1], trial.log.final_obs)
        env_events = [(e["kind"], round(e["time"], 6)) for e in res.events]
        loop_events = [
            (e["kind"], round(e["time"], 6)) for e in trial.events if e["kind"] in ("grasp", "release", "collision")
        ]
        assert [e for e in env_events if e[0] in ("grasp", "release", "collision")] == loop_events
        assert math.isclose(res.sim_time, len(trial.log.time) * 0.02, abs_tol=1e-9)


def test_the_loop_rate_step_caps_the_length_and_logs_the_workspace_as_the_loop_does() -> None:
    env = PegTransferEnv(target="far", time_limit=20.0, **LOOP)
    env.reset(seed=0, options={"tip_pos": [0.09, 0.05, 0.035], "tip_yaw": 0.0})
    before = env.sim.tip_setpoint.copy()
    _, _, _, _, info = env.step(np.array([1.0, 1.0, 0.0, 0.0, 1.0], dtype=np.float32))
    moved = env.sim.tip_setpoint - before
    # Five ticks of at most max_speed * control_dt each along the diagonal (the loop's norm cap, not a per-axis clip).
    assert np.linalg.norm(moved) <= 5 * 0.05 * 0.02 + 1e-12
    for _ in range(10):
        _, _, _, _, info = env.step(np.array([1.0, 1.0, -1.0, 0.0, 1.0], dtype=np.float32))
    assert "workspace" in info["failure"]
    trial = agent_alone_trial(Drift(), "far", "none", 0, SharedControlConfig(time_limit=1.0))
    res = rollout(PegTransferEnv(target="far", time_limit=1.0, **LOOP), Drift(), seed=0)
    assert np.array_equal(res.observations[-1], trial.log.final_obs)
    assert ("workspace" in res.failures) == ("workspace" in trial.failures)


def test_decision_ticks_are_checked_with_a_one_line_error() -> None:
    for bad in (0, -1, 2.5, True):
        with pytest.raises(ConfigError, match="decision_ticks"):
            PegTransferEnv(decision_ticks=bad)  # type: ignore[arg-type]


def test_a_random_target_is_drawn_at_every_reset_and_shown_in_the_observation() -> None:
    env = PegTransferEnv(target="random")
    seen = set()
    for seed in range(12):
        obs, _ = env.reset(seed=seed)
        assert env.target in TARGETS
        assert np.allclose(obs[OBS_LAYOUT["goal_pos"]], env.goal_position(env.target))
        seen.add(env.target)
    assert seen == set(TARGETS)
    obs, _ = env.reset(seed=0, options={"target": "close"})
    assert env.target == "close" and np.allclose(obs[OBS_LAYOUT["goal_pos"]], env.goal_position("close"))
    with pytest.raises(StartStateError, match="target option"):
        env.reset(options={"target": "middle"})
    with pytest.raises(StartStateError, match="needs target='random'"):
        PegTransferEnv(target="far").reset(options={"target": "close"})
    with pytest.raises(ConfigError, match="unknown target"):
        PegTransferEnv(target="both")


def test_a_fixed_target_env_draws_the_same_starts_as_before() -> None:
    """The random target draws from the env's RNG only when asked: a fixed-target env's starts are unchanged."""
    a = PegTransferEnv(target="far").reset(seed=3)[0]
    b = PegTransferEnv(target="far", **LOOP).reset(seed=3)[0]
    assert np.array_equal(a, b)


def test_the_expert_at_the_loop_rate_steps_per_decision_and_succeeds() -> None:
    env = PegTransferEnv(target="random", **LOOP)
    expert = ScriptedExpert.for_env(env)
    assert math.isclose(expert.max_step, 0.05 * 0.1)
    for seed in range(4):
        assert rollout(env, expert, seed=seed).clean


def test_at_loop_rate_holds_a_loop_rate_agent_and_leaves_the_papers_agents_alone() -> None:
    cfg = SharedControlConfig()
    paper = load_policy("tgail-paper")
    assert at_loop_rate(paper, cfg) is paper  # trained at 10 Hz without a rate: asked every tick, as before
    paper.rate = dict(LOOP)  # type: ignore[attr-defined]
    held = at_loop_rate(paper, cfg)
    assert isinstance(held, HeldPolicy) and held.ticks == 5
    assert isinstance(at_loop_rate(paper, SharedControlConfig(control_dt=0.004)), HeldPolicy)
    with pytest.raises(Exception, match="whole number of the loop's"):
        at_loop_rate(paper, SharedControlConfig(control_dt=0.012))


def test_the_loop_rate_env_with_a_random_target_passes_gymnasiums_check() -> None:
    import gymnasium as gym
    from gymnasium.utils.env_checker import check_env

    env = gym.make("cosurgeon/PegTransfer-v0", target="random", **LOOP)
    check_env(env.unwrapped, skip_render_check=True)
    env.close()
