"""``cosurgeon sweep``: the override grid, the per-learner statistics over seeds, and a smoke run that resumes."""

from __future__ import annotations

import json
import math
import subprocess
import sys
import time
from pathlib import Path

import pytest

from cosurgeon.agents.sweep import SweepVariant, summarise_seeds, variant_grid
from cosurgeon.errors import ConfigError


def test_a_repeated_key_is_a_grid_axis_crossed_with_the_others() -> None:
    assert variant_grid([]) == [()]
    grid = variant_grid(["ent_coef=0", "disc_updates=4", "ent_coef=0.01", "net_arch=64,64"])
    assert grid == [
        (("ent_coef", "0"), ("disc_updates", "4"), ("net_arch", "64,64")),
        (("ent_coef", "0.01"), ("disc_updates", "4"), ("net_arch", "64,64")),
    ]
    with pytest.raises(ConfigError, match="KEY=VALUE"):
        variant_grid(["ent_coef"])
    v = SweepVariant("tgail", None, grid[1])
    assert v.name == "tgail[ent_coef=0.01,disc_updates=4,net_arch=64,64]" and "/" not in v.slug and "[" not in v.slug


def test_one_at_a_time_makes_each_item_its_own_variant() -> None:
    items = ["disc_replay=4", "reward_norm=true", "target_kl=0.02", "disc_replay=4"]
    assert variant_grid(items, one_at_a_time=True) == [
        (("disc_replay", "4"),),
        (("reward_norm", "true"),),
        (("target_kl", "0.02"),),
    ]
    assert variant_grid([], one_at_a_time=True) == [()]
    names = [SweepVariant("tgail", None, combo).name for combo in variant_grid(items, one_at_a_time=True)]
    assert names == ["tgail[disc_replay=4]", "tgail[reward_norm=true]", "tgail[target_kl=0.02]"]


def test_seed_statistics_are_a_student_t_interval_over_seeds() -> None:
    from scipy import stats

    succ, n = [900, 950, 930, 870, 960], 1000
    row = summarise_seeds(succ, n)
    rates = [s / n for s in succ]
    mean = sum(rates) / 5
    sd = math.sqrt(sum((r - mean) ** 2 for r in rates) / 4)
    half = stats.t.ppf(0.975, 4) * sd / math.sqrt(5)
    assert row["mean"] == pytest.approx(mean) and row["sd"] == pytest.approx(sd)
    assert row["ci95"] == pytest.approx([mean - half, mean + half]) and row["mean_successes"] == pytest.approx(922)
    one = summarise_seeds([500], n)
    assert one["mean"] == 0.5 and one["sd"] is None and one["ci95"] is None


def _sweep(*args: str) -> subprocess.CompletedProcess[str]:
    cmd = [sys.executable, "-m", "cosurgeon.cli.main", "sweep", *args]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=600)


@pytest.fixture(scope="module")
def demos(tmp_path_factory: pytest.TempPathFactory) -> Path:
    from cosurgeon.data.demos import record_demos

    path = tmp_path_factory.mktemp("sweep") / "demos"
    record_demos(path, n=2, seed=4)
    return path


def test_sweep_smoke_writes_the_table_and_resumes(
    tmp_path: Path, demos: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from cosurgeon.cli.main import main

    out = tmp_path / "sweep"
    common = ["sweep", "--learners", "tgail", "--seeds", "2", "--demos", str(demos), "--out", str(out), "--quick"]
    assert main([*common, "--n-starts", "3", "--workers", "1"]) == 0
    rec = json.loads((out / "sweep.json").read_text())
    row = rec["learners"]["tgail"]
    assert row["seeds"] == [0, 1] and row["n"] == 3 and len(row["successes"]) == 2 and row["sd"] is not None
    for s in (0, 1):
        res = json.loads((out / "runs" / "tgail" / f"seed-{s}" / "result.json").read_text())
        assert res["seed"] == s and len(res["success"]) == 3 and res["curve"]
        assert (out / "runs" / "tgail" / f"seed-{s}" / "actor.npz").is_file()
    assert (out / "training_curves.png").is_file() and rec["core_hours"] > 0
    # Fig. 4 of the median seed, drawn from the stored per-start outcomes.
    assert row["median_seed"] in (0, 1) and (out / "generalization_median.png").stat().st_size > 5000
    assert str(out / "generalization_median.png") in rec["figures"]
    capsys.readouterr()
    assert main([*common, "--n-starts", "3", "--workers", "1"]) == 0
    assert "2 done, 0 to run" in capsys.readouterr().out
    assert main([*common, "--n-starts", "4", "--workers", "1"]) == 2
    err = capsys.readouterr().err
    assert "other settings" in err and err.count("\n") == 1
    assert main(["sweep", "--learners", "tgail,nope", "--demos", str(demos), "--out", str(out)]) == 2
    assert "nope" in capsys.readouterr().err


@pytest.mark.slow
def test_quick_sweep_of_two_learners_and_two_seeds_takes_about_a_minute(tmp_path: Path, demos: Path) -> None:
    t0 = time.perf_counter()
    proc = _sweep("--learners", "gail,tgail", "--seeds", "2", "--demos", str(demos), "--out", str(tmp_path), "--quick")
    assert proc.returncode == 0, proc.stderr
    assert set(json.loads((tmp_path / "sweep.json").read_text())["learners"]) == {"gail", "tgail"}
    assert time.perf_counter() - t0 < 150  # about a minute on 2 cores; a loose bound for a shared machine


def test_sweep_deployed_evaluates_each_run_alone_in_the_loop_and_counts_clean_successes(
    tmp_path: Path, demos: Path
) -> None:
    """``--deployed N``: each run's agent alone in the 50 Hz loop, in its trained target's conditions, in the same
    work item; the table counts successes the paper's way with placements beside, in the env and deployed."""
    from cosurgeon.cli.main import main

    out = tmp_path / "sweep"
    args = ["sweep", "--learners", "tgail", "--seeds", "1", "--demos", str(demos), "--out", str(out), "--quick"]
    assert main([*args, "--n-starts", "2", "--workers", "1", "--deployed", "2"]) == 0
    row = json.loads((out / "sweep.json").read_text())["learners"]["tgail"]
    assert set(row["deployed"]) == {"far-none", "far-visual"}
    for d in row["deployed"].values():
        assert d["n"] == 2 and len(d["successes"]) == 1 and d["successes"][0] <= d["placed"][0] <= 2
    assert row["successes"] == row["clean_successes"] and row["successes"][0] <= row["placed"][0]
    # The same run with another --deployed is another run's settings: refused in one line.
    assert main([*args, "--n-starts", "2", "--workers", "1", "--deployed", "3"]) == 2
