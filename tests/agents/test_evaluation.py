"""agents/evaluation.py: the generalisation test's starts and counts, and what its figures draw."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from cosurgeon.agents import evaluation
from cosurgeon.agents.evaluation import (
    GENERALIZATION_BOX,
    evaluate_generalization,
    generalization_starts,
    plot_generalization,
    plot_training_bands,
    plot_training_curves,
    run_generalization,
    write_generalization,
)
from cosurgeon.envs.peg_transfer import PegTransferEnv
from cosurgeon.experts import ScriptedExpert
from cosurgeon.sim.scene import SceneLayout, peg_positions


class Idle:
    """Never moves: it can succeed from no start."""

    stateless = True

    def reset(self) -> None:
        pass

    def act(self, obs: np.ndarray) -> np.ndarray:
        return np.zeros(5, dtype=np.float32)


@pytest.fixture
def figures(monkeypatch: pytest.MonkeyPatch) -> list[Any]:
    """The figures the plot functions save (kept open to inspect), instead of the written files."""
    kept: list[Any] = []

    def keep(plt: Any, fig: Any, out: Path) -> list[Path]:
        kept.append(fig)
        return [out.with_suffix(".png")]

    monkeypatch.setattr(evaluation, "_save", keep)
    return kept


def test_starts_are_seeded_inside_the_box_and_clear_of_the_obstacle() -> None:
    starts = generalization_starts(12, seed=5, target="far", obstacle="physical")
    assert starts == generalization_starts(12, seed=5, target="far", obstacle="physical")
    assert starts != generalization_starts(12, seed=6, target="far", obstacle="physical")
    lo, hi = (np.array(b) for b in GENERALIZATION_BOX)
    env = PegTransferEnv(target="far", obstacle="physical")
    for s in starts:
        p = np.array(s["tip_pos"])
        assert np.all(lo <= p) and np.all(p <= hi) and abs(s["tip_yaw"]) <= math.pi / 2
        assert not env.sim.obstacle_blocks(p, margin=0.012)
        obs, _ = env.reset(options=dict(s))  # every start is reachable
        np.testing.assert_allclose(obs[:3], p, atol=2e-3)
    env.close()


def test_counts_follow_the_per_start_outcomes() -> None:
    starts = generalization_starts(3, seed=0)
    res = evaluate_generalization({"expert": ScriptedExpert(), "idle": Idle()}, starts)
    expert, idle = res["expert"], res["idle"]
    assert expert["n"] == idle["n"] == 3 and len(expert["success"]) == len(expert["steps"]) == 3
    assert expert["successes"] == sum(expert["success"]) == 3 and expert["rate"] == 1.0
    assert expert["mean_steps"] == pytest.approx(np.mean(expert["steps"]))
    # The idle agent never places the block and runs every episode to the time limit (20 s at 10 Hz).
    assert idle["successes"] == 0 and idle["rate"] == 0.0 and idle["steps"] == [200, 200, 200]


def test_run_generalization_matches_the_in_process_evaluation() -> None:
    starts, res = run_generalization(["expert"], 4, seed=3, workers=1)
    assert starts == generalization_starts(4, seed=3)
    direct = evaluate_generalization({"expert": ScriptedExpert()}, starts)["expert"]
    assert res["expert"] == direct


def test_worker_spec_makes_checkpoint_paths_absolute(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    (tmp_path / "ckpt").mkdir()
    monkeypatch.chdir(tmp_path)
    assert evaluation._worker_spec("ckpt") == str(tmp_path / "ckpt")
    assert evaluation._worker_spec("expert") == "expert" and evaluation._worker_spec("tgail") == "tgail"


def test_generalization_figure_marks_each_start(figures: list[Any]) -> None:
    starts = [{"tip_pos": [0.01 * i, 0.0, 0.05], "tip_yaw": 0.0} for i in range(5)]
    results = {"a": {"success": [True, False, True, True, False], "successes": 3, "n": 5}}
    layout = SceneLayout()
    demo = np.array([[0.0, 0.0, 0.05], [0.02, 0.01, 0.05]])
    plot_generalization(results, starts, [demo], peg_positions(layout), layout.far_peg, layout.start_peg, Path("g"))
    (ax,) = figures[0].axes
    assert ax.get_title() == "a: 3/5 successes"
    by_label = {c.get_label(): c.get_offsets() for c in ax.collections}
    np.testing.assert_allclose(by_label["success"][:, 0], [0.0, 20.0, 30.0])  # [mm]
    np.testing.assert_allclose(by_label["failure"][:, 0], [10.0, 40.0])
    np.testing.assert_allclose(ax.lines[0].get_xydata(), demo[:, :2] * 1000.0)  # the demonstration's path


def test_generalization_figure_sets_placed_with_a_failure_apart_and_draws_the_obstacle(figures: list[Any]) -> None:
    starts = [{"tip_pos": [0.01 * i, 0.0, 0.05], "tip_yaw": 0.0} for i in range(3)]
    results = {"a": {"success": [True, True, False], "clean": [True, False, False], "successes": 2, "n": 3}}
    layout = SceneLayout()
    pose = (np.array([0.0, 0.0, 0.0]), 0.0)
    plot_generalization(
        results, starts, [], peg_positions(layout), layout.far_peg, layout.start_peg, Path("o"), obstacle=pose
    )
    (ax,) = figures[0].axes
    assert ax.get_title() == "a\n1/3 successes, 2 placed"
    by_label = {c.get_label(): c.get_offsets() for c in ax.collections}
    np.testing.assert_allclose(by_label["success"][:, 0], [0.0])
    np.testing.assert_allclose(by_label["placed, failure"][:, 0], [10.0])
    np.testing.assert_allclose(by_label["not placed"][:, 0], [20.0])
    box = next(line for line in ax.lines if line.get_label() == "obstacle").get_xydata()
    np.testing.assert_allclose([box[:, 0].max(), box[:, 1].max()], [4.0, 15.0])  # half extents [mm]


def test_training_curve_star_marks_the_kept_policy(figures: list[Any]) -> None:
    curve = [{"timesteps": t, "success_random": s} for t, s in ((100, 0.2), (200, 0.6), (300, 0.4), (400, 0.6))]
    plot_training_curves({"gail": curve, "empty": []}, Path("c"))
    ax = figures[0].axes[0]
    assert [line.get_label() for line in ax.lines] == ["gail"]  # the empty curve is left out
    star = ax.collections[0].get_offsets()
    np.testing.assert_allclose(star, [[400, 0.6]])  # the best, ties to the later one


def test_training_bands_average_the_seeds_on_their_common_steps(figures: list[Any]) -> None:
    runs = [
        [{"timesteps": 100, "success_random": 0.0}, {"timesteps": 200, "success_random": 0.5}],
        [
            {"timesteps": 100, "success_random": 0.2},
            {"timesteps": 200, "success_random": 0.9},
            {"timesteps": 300, "success_random": 1.0},  # only this seed got there: not in the mean
        ],
    ]
    plot_training_bands({"tgail": runs}, Path("b"))
    ax = figures[0].axes[0]
    mean = ax.lines[0]
    assert mean.get_label() == "tgail (mean of 2 seeds)"
    np.testing.assert_allclose(mean.get_xydata(), [[100, 0.1], [200, 0.7]])
    band = ax.collections[0].get_paths()[0].vertices
    assert band[:, 1].min() == pytest.approx(0.0) and band[:, 1].max() == pytest.approx(0.9)


def test_write_generalization_records_every_start(tmp_path: Path) -> None:
    record = write_generalization(["expert"], 2, 1, None, tmp_path, workers=1, progress=False)
    saved = json.loads((tmp_path / "generalization.json").read_text())
    assert saved["starts"] == generalization_starts(2, seed=1)
    assert saved["success"]["expert"] == [True, True]
    assert record["agents"]["expert"] == {
        "successes": 2,
        "clean_successes": 2,
        "n": 2,
        "rate": 1.0,
        "mean_steps": saved["agents"]["expert"]["mean_steps"],
    }
    assert record["config"] == {"agents": ["expert"], "n_starts": 2, "target": "far", "obstacle": "none"}
    for suffix in (".png", ".svg"):
        assert (tmp_path / f"generalization{suffix}").stat().st_size > 1000
