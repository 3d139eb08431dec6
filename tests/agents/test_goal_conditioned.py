"""The goal-conditioned agent's training: demonstrations to both pegs at the loop's rate, tGAIL's candidates at both
targets, the paper's success (no failure on the way) in training, and training that repeats bit for bit."""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import numpy as np
import pytest

from cosurgeon.agents.gail import GAILConfig, train_gail
from cosurgeon.agents.gail.starts import TransverseStarts, make_selector
from cosurgeon.agents.registry import at_loop_rate, load_policy, shared_control_agent
from cosurgeon.control.controller import SharedControlConfig
from cosurgeon.data.demos import demos_env_kwargs, load_demos, record_demos
from cosurgeon.envs.policy import HeldPolicy
from cosurgeon.errors import ConfigError, CosurgeonError

pytest.importorskip("stable_baselines3")

LOOP = {"control_dt": 0.02, "decision_ticks": 5}


@pytest.fixture(scope="module")
def both(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("demos") / "both"
    record_demos(out, n=4, target="random", seed=0, random_starts=True, rate="loop")
    return out


def _tiny(**changes: object) -> GAILConfig:
    base = {"total_timesteps": 2 * 2 * 150, "n_envs": 2, "n_steps": 150, "batch_size": 150, "eval_every": 1,
            "eval_episodes": 2, "bc_epochs": 2}  # fmt: skip
    return GAILConfig(variant="tgail", **{**base, **changes})


def test_demonstrations_to_both_pegs_alternate_and_record_the_loop_rate(both: Path) -> None:
    meta = json.loads((both / "demos.json").read_text())
    assert [e["options"]["target"] for e in meta["episodes"]] == ["close", "far", "close", "far"]
    assert demos_env_kwargs(both) == {"target": "random", "obstacle": "none", **LOOP}
    goals = {tuple(np.round(t.observations[0][15:18], 4)) for t in load_demos(both)}
    assert len(goals) == 2  # two goal pegs in the observations


def test_tgail_candidates_carry_their_target(both: Path) -> None:
    trajs = load_demos(both)
    sel = make_selector(trajs, _tiny(), demos_env_kwargs(both))
    assert isinstance(sel, TransverseStarts)
    targets = [c.get("target") for c in sel.candidates]
    assert None not in targets and set(targets) == {"close", "far"}
    # A trajectory's candidates keep their demonstration's target; the grid is crossed with both.
    first = trajs[0]
    assert (
        sel.candidates[0]["target"] == json.loads((both / "demos.json").read_text())["episodes"][0]["options"]["target"]
    )
    grid = [c for c in sel.candidates if "grasped" not in c][len(first) // 6 :]
    assert sum(c["target"] == "close" for c in grid) > 0 and sum(c["target"] == "far" for c in grid) > 0


def _sha(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def test_training_repeats_bit_for_bit_and_records_its_rate(both: Path, tmp_path: Path) -> None:
    trajs, env = load_demos(both), demos_env_kwargs(both)
    train_gail(trajs, _tiny(), 3, tmp_path / "a", env_kwargs=env)
    train_gail(trajs, _tiny(), 3, tmp_path / "b", env_kwargs=env)
    assert _sha(tmp_path / "a" / "actor.npz") == _sha(tmp_path / "b" / "actor.npz")
    meta = json.loads((tmp_path / "a" / "checkpoint.json").read_text())
    assert meta["env"] == env and meta["config"]["success"] == "clean"
    agent = load_policy(tmp_path / "a")
    assert agent.rate == LOOP  # type: ignore[attr-defined]
    deployed = shared_control_agent(str(tmp_path / "a"), SharedControlConfig())
    assert isinstance(deployed, HeldPolicy) and deployed.ticks == 5
    with pytest.raises(CosurgeonError, match="goal-conditioned"):
        shared_control_agent(f"{tmp_path / 'a'}+tgail-close", SharedControlConfig())
    assert at_loop_rate(agent, None) is agent


def test_the_success_rule_is_checked() -> None:
    with pytest.raises(ConfigError, match="success must be one of"):
        GAILConfig(success="sometimes")
    assert GAILConfig().success == "clean"
