"""EG MaxEnt IRL's layout: the package, the old module name, the grid in envs, checkpoint IO, train-and-evaluate."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

import cosurgeon.agents.maxent as maxent
import cosurgeon.agents.maxent_irl as legacy
from cosurgeon.agents.maxent import (
    CHECKPOINT_FORMAT,
    MaxEntIRLConfig,
    MaxEntIRLPolicy,
    load_checkpoint,
    train_and_evaluate_maxent_irl,
)
from cosurgeon.data.demos import load_demos, record_demos
from cosurgeon.envs import grid
from cosurgeon.errors import ConfigError

TINY = MaxEntIRLConfig(irl_iterations=5, q_episodes=50)


@pytest.fixture(scope="module")
def demos(tmp_path_factory: pytest.TempPathFactory) -> list:
    out = tmp_path_factory.mktemp("maxent-layout") / "demos"
    record_demos(out, n=2, seed=3)
    return load_demos(out)


def test_the_old_module_name_re_exports_the_same_objects() -> None:
    for name in legacy.__all__:
        assert getattr(legacy, name) is getattr(maxent, name), name
    assert legacy.GridSpec is grid.GridSpec and legacy.PegTransferMDP is grid.PegTransferMDP
    assert legacy.ACTIONS is grid.ACTIONS and grid.ACTIONS[grid.CLOSE] == "close" and len(grid.MOVES) == 6


def test_the_maths_does_not_know_the_task() -> None:
    import ast
    import inspect

    from cosurgeon.agents.maxent import mdp, qlearning

    for module in (mdp, qlearning):
        tree = ast.parse(inspect.getsource(module))
        imported = {
            n.module for n in ast.walk(tree) if isinstance(n, ast.ImportFrom) and n.module and "cosurgeon" in n.module
        }
        assert imported <= {"cosurgeon.errors", "cosurgeon.agents.maxent.mdp"}, (module.__name__, imported)


def test_train_and_evaluate_writes_the_checkpoint_and_runs_one_episode(tmp_path: Path, demos: list) -> None:
    run = train_and_evaluate_maxent_irl(demos, tmp_path / "ck", seed=2, config=TINY, env_kwargs={"target": "far"})
    assert run.trained and run.checkpoint == tmp_path / "ck" and isinstance(run.demo_start_success, bool)
    assert run.demo_start_steps > 0 and run.policy.seed == 2 and not MaxEntIRLPolicy.stateless
    loaded = load_checkpoint(tmp_path / "ck")
    np.testing.assert_array_equal(loaded.q_table, run.policy.q_table)
    again = train_and_evaluate_maxent_irl(demos, tmp_path / "ck", seed=2, config=TINY, resume=True)
    assert not again.trained and again.demo_start_success == run.demo_start_success
    np.testing.assert_array_equal(again.policy.q_table, run.policy.q_table)
    with pytest.raises(ConfigError, match="at least one demonstration"):
        train_and_evaluate_maxent_irl([], tmp_path / "none")


def test_a_checkpoint_of_another_format_is_refused_in_one_line(tmp_path: Path, demos: list) -> None:
    run = train_and_evaluate_maxent_irl(demos, tmp_path / "ck", config=TINY)
    meta = json.loads((run.checkpoint / "checkpoint.json").read_text())
    assert meta["format"] == CHECKPOINT_FORMAT
    (run.checkpoint / "checkpoint.json").write_text(json.dumps({**meta, "format": "cosurgeon.maxent-irl/9"}))
    with pytest.raises(ConfigError, match=r"format 'cosurgeon\.maxent-irl/9' is not .*retrain") as err:
        MaxEntIRLPolicy.load(run.checkpoint)
    assert "\n" not in str(err.value)


def test_the_checkpoint_does_not_import_the_policy() -> None:
    """The policy reads and writes its checkpoint; the checkpoint module knows only the fields (no import cycle)."""
    import ast
    import inspect

    from cosurgeon.agents.maxent import checkpoint

    imported = {n.module for n in ast.walk(ast.parse(inspect.getsource(checkpoint))) if isinstance(n, ast.ImportFrom)}
    assert "cosurgeon.agents.maxent.policy" not in imported, imported
    assert maxent.load_checkpoint.__module__ == "cosurgeon.agents.maxent.policy"
