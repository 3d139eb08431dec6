"""agents/registry.py: load_policy's errors, the goal-dispatching agent and what shared control gets for a spec."""

from __future__ import annotations

import json
import math
import shutil
from pathlib import Path

import numpy as np
import pytest

from cosurgeon.agents import Policy
from cosurgeon.agents.registry import (
    PER_TARGET,
    PRETRAINED_DIR,
    SHIPPED,
    GoalDispatchPolicy,
    goal_dispatch,
    load_policy,
    resolve_agent,
    shared_control_agent,
)
from cosurgeon.control.controller import SharedControlConfig
from cosurgeon.envs.observation import OBS_LAYOUT
from cosurgeon.errors import CosurgeonError
from cosurgeon.experts import ScriptedExpert

GOAL = OBS_LAYOUT["goal_pos"]


class Const:
    """A policy that always answers ``value`` and counts its resets."""

    def __init__(self, value: float, stateless: bool = True) -> None:
        self.value, self.stateless, self.resets = value, stateless, 0

    def reset(self) -> None:
        self.resets += 1

    def act(self, obs: np.ndarray) -> np.ndarray:
        return np.full(5, self.value, dtype=np.float32)


def _obs(goal: tuple[float, float, float]) -> np.ndarray:
    obs = np.zeros(19, dtype=np.float32)
    obs[GOAL] = goal
    return obs


def test_dispatch_goes_to_the_agent_trained_for_the_nearest_goal() -> None:
    far, close = Const(1.0), Const(-1.0)
    agent = GoalDispatchPolicy([((0.028, 0.0, 0.0), far), ((-0.061, 0.019, 0.0), close)], name="pair")
    assert isinstance(agent, Policy)
    assert agent.act(_obs((0.027, 0.001, 0.0)))[0] == 1.0
    assert agent.act(_obs((-0.055, 0.015, 0.0)))[0] == -1.0
    assert agent.agent_for(_obs((-0.016, 0.0, 0.0))) == 0  # nearer the first goal (4.4 cm against 4.9 cm)
    agent.reset()
    assert far.resets == close.resets == 1
    assert repr(agent) == "GoalDispatchPolicy('pair', 2 agents)"


def test_dispatch_is_stateless_only_when_every_agent_is() -> None:
    g = ((0.0, 0.0, 0.0), (0.1, 0.0, 0.0))
    assert GoalDispatchPolicy([(g[0], Const(0)), (g[1], Const(0))]).stateless is True
    mixed = GoalDispatchPolicy([(g[0], Const(0)), (g[1], Const(0, stateless=False))])
    assert mixed.stateless is False and mixed.name == "dispatch of 2"


def test_dispatch_refuses_no_agents_and_bad_goals() -> None:
    with pytest.raises(CosurgeonError, match="at least one agent"):
        GoalDispatchPolicy([])
    with pytest.raises(CosurgeonError, match=r"\(x, y, z\)"):
        GoalDispatchPolicy([((0.0, 0.0), Const(0))])


def test_load_policy_expert_and_shipped_names() -> None:
    assert isinstance(load_policy("expert"), ScriptedExpert)
    assert resolve_agent("tgail") == PRETRAINED_DIR / "tgail"
    assert resolve_agent("some/dir") == Path("some/dir")  # anything else is a path
    assert set(PER_TARGET) <= set(SHIPPED) and all(set(v) <= set(SHIPPED) for v in PER_TARGET.values())


def test_load_policy_errors_name_the_problem(tmp_path: Path) -> None:
    with pytest.raises(CosurgeonError, match=r"missing checkpoint\.json") as err:
        load_policy(tmp_path / "nothing")
    assert "tgail" in str(err.value)  # lists the shipped names
    corrupt = tmp_path / "corrupt"
    corrupt.mkdir()
    (corrupt / "checkpoint.json").write_text("{not json")
    with pytest.raises(CosurgeonError, match="is corrupt"):
        load_policy(corrupt)
    unknown = tmp_path / "unknown"
    unknown.mkdir()
    (unknown / "checkpoint.json").write_text(json.dumps({"algo": "dqn"}))
    with pytest.raises(CosurgeonError, match="unknown algorithm 'dqn'; known: gail"):
        load_policy(unknown)


def test_a_rewritten_checkpoint_is_read_again(tmp_path: Path) -> None:
    ckpt = tmp_path / "agent"
    shutil.copytree(PRETRAINED_DIR / "gail", ckpt)
    load_policy(ckpt)
    meta = json.loads((ckpt / "checkpoint.json").read_text())
    (ckpt / "checkpoint.json").write_text(json.dumps({**meta, "algo": "ppo-from-elsewhere"}))
    with pytest.raises(CosurgeonError, match="unknown algorithm 'ppo-from-elsewhere'"):
        load_policy(ckpt)  # not the cached answer of the first load


def test_goal_dispatch_places_each_agent_at_the_goal_it_was_trained_for() -> None:
    from cosurgeon.envs.peg_transfer import PegTransferEnv

    agent = goal_dispatch(["tgail-paper", "tgail-close"])
    assert agent.name == "tgail-paper+tgail-close"
    for i, target in enumerate(("far", "close")):
        env = PegTransferEnv(target=target)
        obs, _ = env.reset(seed=4)
        env.close()
        np.testing.assert_allclose(agent.goals[i], obs[GOAL], atol=1e-6)
        assert agent.agent_for(obs) == i


def test_goal_dispatch_needs_checkpoints_that_record_their_target() -> None:
    with pytest.raises(CosurgeonError, match="does not record its target peg"):
        goal_dispatch(["maxent-irl", "tgail-close"])


def test_shared_control_agent_per_spec() -> None:
    cfg = SharedControlConfig()
    tgail = shared_control_agent("tgail-paper", cfg)
    assert isinstance(tgail, GoalDispatchPolicy) and tgail.name == "+".join(PER_TARGET["tgail-paper"])
    joined = shared_control_agent("gail+tgail-close", cfg)
    assert isinstance(joined, GoalDispatchPolicy) and joined.name == "gail+tgail-close"
    single = shared_control_agent("gail", cfg)
    assert not isinstance(single, GoalDispatchPolicy) and single.stateless
    expert = shared_control_agent("expert", cfg)
    assert isinstance(expert, ScriptedExpert) and expert.obstacle == "none"
    assert expert.max_step == pytest.approx(cfg.max_speed * cfg.control_dt)
    assert expert.max_yaw_step == pytest.approx(math.pi / 2 * cfg.control_dt)


def test_the_registry_does_not_import_the_controller() -> None:
    """shared_control_agent reads a StepBudget (max_speed, control_dt): agents/ stays below control/."""
    import ast
    import inspect

    from cosurgeon.agents import registry

    imported = {
        n.module if isinstance(n, ast.ImportFrom) else a.name
        for n in ast.walk(ast.parse(inspect.getsource(registry)))
        if isinstance(n, ast.Import | ast.ImportFrom)
        for a in n.names
    }
    assert not {m for m in imported if m and m.startswith("cosurgeon.control")}, imported
    expert = shared_control_agent("expert", SharedControlConfig(max_speed=0.04, control_dt=0.05))
    assert isinstance(expert, ScriptedExpert)
    assert expert.max_step == 0.04 * 0.05 and expert.max_yaw_step == math.pi / 2 * 0.05
