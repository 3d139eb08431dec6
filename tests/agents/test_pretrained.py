"""The agents shipped in the package load by name, record how they were trained, and the tGAIL agent still works."""

from __future__ import annotations

import json

import numpy as np
import pytest

from cosurgeon.agents import Policy, load_policy
from cosurgeon.agents.evaluation import evaluate_generalization, generalization_starts
from cosurgeon.agents.registry import PRETRAINED_DIR, SHIPPED


@pytest.mark.parametrize("name", SHIPPED)
def test_shipped_agent_loads_and_records_its_training(name: str) -> None:
    from cosurgeon.envs.peg_transfer import PegTransferEnv
    from cosurgeon.sim.scene import SceneLayout, peg_positions

    meta = json.loads((PRETRAINED_DIR / name / "checkpoint.json").read_text())
    learner = name.removesuffix("-close").removesuffix("-obstacle").removesuffix("-paper")
    assert meta["algo"] == learner and meta["seed"] == 0
    target = "close" if name.endswith("-close") else "random" if name == "tgail" else "far"
    aware = name.endswith("-obstacle")
    loop = {"control_dt": 0.02, "decision_ticks": 5} if name == "tgail" else {}
    if meta["algo"] == "maxent-irl":
        # Its checkpoint records no env; the release pose it learned from the demonstrations is over the far peg.
        assert "env" not in meta
        layout = SceneLayout()
        release = np.asarray(meta["key_poses"]["release_tip"])
        assert np.linalg.norm(release[:2] - peg_positions(layout)[layout.far_peg][:2]) < 0.01
    elif aware:
        aware_env = {"target": "far", "obstacle": "physical", "obstacle_poses": "random", "obs_version": 2}
        assert {k: meta["env"][k] for k in aware_env} == aware_env
    else:
        assert meta["env"] == {"target": target, "obstacle": "none", **loop}
    assert {"numpy", "mujoco"} <= set(meta["versions"])
    assert (PRETRAINED_DIR / name / "README.md").is_file()  # the exact command that trained it

    policy = load_policy(name)
    assert isinstance(policy, Policy) and load_policy(name) is not policy  # a new object per call
    env = PegTransferEnv(**(meta["env"] if aware else {"target": target}))
    obs, _ = env.reset(seed=3)
    env.close()
    assert getattr(policy, "obs_version", 1) == (2 if aware else 1)
    policy.reset()
    first = policy.act(obs)
    assert first.shape == (5,) and first.dtype == np.float32
    assert np.all(np.isfinite(first)) and np.all(np.abs(first) <= 1.0)
    assert np.any(first[:3] != 0.0)  # it moves the tool from a fresh start
    policy.reset()
    np.testing.assert_array_equal(policy.act(obs), first)  # deterministic from the same start


def test_shipped_obstacle_aware_tgail_passes_an_obstacle_pose_it_never_saw() -> None:
    """Starts and obstacle poses from a seed used neither in training nor in selection; counted as the paper counts a
    success, without a failure on the way. The obstacle-unaware tGAIL is run from the same starts."""
    starts = generalization_starts(20, 2024, "far", "physical", "random")
    agents = {"aware": load_policy("tgail-obstacle"), "unaware": load_policy("tgail-paper")}
    res = evaluate_generalization(agents, starts, "far", "physical")
    assert res["aware"]["clean_successes"] >= 6, res["aware"]["clean_successes"]
    assert res["aware"]["clean_successes"] > res["unaware"]["clean_successes"], res


def test_shipped_tgail_paper_succeeds_on_a_seeded_evaluation() -> None:
    # Starts from a seed the agent was neither trained nor selected on (selection used env seeds 10000+).
    starts = generalization_starts(20, seed=2024)
    res = evaluate_generalization({"tgail-paper": load_policy("tgail-paper")}, starts)["tgail-paper"]
    assert res["successes"] >= 16, res["successes"]


@pytest.mark.parametrize("target", ["close", "far", "random"])
def test_shipped_goal_conditioned_tgail_succeeds_cleanly_at_both_pegs(target: str) -> None:
    """The studies' agent, at its own rate, from starts it was neither trained nor selected on: clean successes."""
    starts = generalization_starts(20, seed=2024, target=target)
    res = evaluate_generalization({"tgail": load_policy("tgail")}, starts, target)["tgail"]
    assert res["clean_successes"] >= 18, res["clean_successes"]


def test_shared_control_tgail_serves_both_targets() -> None:
    from cosurgeon.agents.registry import GoalDispatchPolicy, shared_control_agent
    from cosurgeon.control.controller import SharedControlConfig
    from cosurgeon.envs.policy import HeldPolicy
    from cosurgeon.operators.simulated import SimulatedSurgeon
    from cosurgeon.trial.loop import run_trial

    cfg = SharedControlConfig(time_limit=60.0)
    pair = shared_control_agent("tgail-paper", cfg)
    assert isinstance(pair, GoalDispatchPolicy) and pair.stateless and len(pair.agents) == 2
    assert pair.name == "tgail-paper+tgail-close"  # named for what it is, as if that spec had been given
    agent = shared_control_agent("tgail", cfg)
    assert isinstance(agent, HeldPolicy) and agent.ticks == 5  # one agent, deciding at its trained 10 Hz
    for target in ("close", "far"):
        wins = sum(
            run_trial(
                SimulatedSurgeon(), shared_control_agent("tgail", cfg), "sup", target, "none", seed=s, config=cfg
            ).placed
            for s in range(3)
        )
        assert wins >= 2, (target, wins)
