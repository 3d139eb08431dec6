"""Smoke tests of every ``cosurgeon`` subcommand, run as the user runs them (a subprocess), plus bad input."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest


def run_cli(*args: str, check: bool = True) -> subprocess.CompletedProcess[str]:
    proc = subprocess.run(
        [sys.executable, "-m", "cosurgeon.cli.main", *args], capture_output=True, text=True, timeout=300
    )
    if check:
        assert proc.returncode == 0, proc.stderr
    return proc


def test_help_lists_commands() -> None:
    out = run_cli("--help").stdout
    for cmd in ("render", "bench", "expert"):
        assert cmd in out


@pytest.mark.render
def test_render_gif_and_sidecar(tmp_path: Path) -> None:
    import imageio.v2 as iio

    out = tmp_path / "ep.gif"
    proc = run_cli(
        "render",
        "--out",
        str(out),
        "--target",
        "close",
        "--obstacle",
        "visual",
        "--seed",
        "3",
        "--width",
        "160",
        "--height",
        "120",
    )
    assert "succeeded" in proc.stdout
    frames = iio.mimread(out)
    assert len(frames) > 20 and frames[0].shape[:2] == (120, 160)
    assert np.abs(frames[0].astype(int) - frames[-1].astype(int)).mean() > 1.0  # the scene changed
    meta = json.loads(out.with_suffix(".json").read_text())
    assert meta["seed"] == 3 and meta["config"]["target"] == "close" and meta["config"]["obstacle"] == "visual"
    assert "mujoco" in meta["versions"] and meta["result"]["success"] is True


@pytest.mark.render
def test_render_mp4(tmp_path: Path) -> None:
    out = tmp_path / "ep.mp4"
    run_cli("render", "--out", str(out), "--width", "160", "--height", "128")
    assert out.stat().st_size > 10_000
    assert not list(tmp_path.glob("*.partial*"))


def test_bench_env_json() -> None:
    proc = run_cli("bench", "env", "--quick", "--json")
    data = json.loads(proc.stdout)
    for key in ("env_steps_per_s", "real_time_factor", "mj_step_per_s", "overhead_ratio", "reset_ms"):
        assert data[key] > 0
    assert data["expert_successes"] == data["episodes"]
    assert data["substeps"] == 25 and data["steps_per_round"] > 0  # timings themselves are not asserted (noisy)
    assert "versions" in data


def test_expert_evaluate_json() -> None:
    data = json.loads(
        run_cli("expert", "evaluate", "--episodes", "2", "--target", "far", "--obstacle", "physical", "--json").stdout
    )
    v = data["variants"]["far/physical"]
    assert v["n"] == 2 and v["successes"] == 2 and data["seed"] == 0


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["render", "--bogus"], "No such option"),
        (["render", "--target", "middle"], "Invalid value for '--target'"),
        (["render", "--out", "x.avi"], "must end in .mp4 or .gif"),
        (["expert", "evaluate", "--episodes", "0"], "Invalid value for '--episodes'"),
        (["frobnicate"], "No such command"),
        (["trial", "--registration", "board.json"], "--registration is for a crtk: robot"),
        (["trial", "--operator", "mtm:"], "names no valid MTM: use mtm:<MTM>"),
        (["dvrk", "register", "--robot", "crtk:PSM1", "--out", "b.json", "--points", "3"], "Invalid value"),
    ],
)
def test_bad_input_is_one_line_error(args: list[str], message: str) -> None:
    proc = run_cli(*args, check=False)
    assert proc.returncode == 2
    assert message in proc.stderr
    assert "Traceback" not in proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1


def test_stats_cli_on_a_published_example() -> None:
    data = Path(__file__).parent / "study" / "data" / "bushtucker.csv"
    out = json.loads(
        run_cli(
            "stats", "--csv", str(data), "--dv", "retch", "--within", "animal", "--subject", "celebrity", "--json"
        ).stdout
    )
    assert out["path"] == "parametric"
    assert out["parametric"]["rm_anova"]["f"] == pytest.approx(3.793806, rel=1e-6)  # Field (2013), JASP


def test_stats_cli_bad_column() -> None:
    data = Path(__file__).parent / "study" / "data" / "bushtucker.csv"
    proc = run_cli(
        "stats", "--csv", str(data), "--dv", "nope", "--within", "animal", "--subject", "celebrity", check=False
    )
    assert proc.returncode == 2 and "available columns" in proc.stderr and "Traceback" not in proc.stderr


def test_demos_train_and_generalization_pipeline(tmp_path: Path) -> None:
    demos = tmp_path / "demos"
    run_cli("demos", "record", "--out", str(demos), "--n", "2")
    assert "2 episodes" in run_cli("demos", "info", str(demos)).stdout
    again = run_cli("demos", "record", "--out", str(demos), "--n", "2", check=False)
    assert again.returncode == 2 and "already exists" in again.stderr
    ck = tmp_path / "tgail"
    assert "trained tgail" in run_cli("train", "tgail", "--demos", str(demos), "--out", str(ck), "--quick").stdout
    # a learned agent drives a shared-control trial (its reference path is rolled out without copying it)
    sup = run_cli("trial", "--mode", "sup", "--agent", str(ck), "--time-limit", "2")
    assert "sup far/none" in sup.stdout
    irl = tmp_path / "irl"
    assert "trained maxent-irl" in run_cli("train", "maxent-irl", "--demos", str(demos), "--out", str(irl)).stdout
    assert json.loads((irl / "checkpoint.json").read_text())["algo"] == "maxent-irl"
    gen = tmp_path / "gen"
    data = json.loads(
        run_cli(
            "evaluate",
            "generalization",
            "--agents",
            f"expert,{ck}",
            "--n-starts",
            "3",
            "--demos",
            str(demos),
            "--out",
            str(gen),
            "--json",
        ).stdout
    )
    assert data["agents"]["expert"] == {
        "successes": 3,
        "clean_successes": 3,
        "n": 3,
        "rate": 1.0,
        "mean_steps": pytest.approx(data["agents"]["expert"]["mean_steps"]),
    }
    assert data["agents"][str(ck)]["n"] == 3
    assert (gen / "generalization.png").stat().st_size > 10_000 and (gen / "generalization.svg").is_file()
    missing = run_cli("evaluate", "generalization", "--agents", str(tmp_path / "none"), "--n-starts", "1", check=False)
    assert missing.returncode == 2 and "no checkpoint" in missing.stderr


def test_trial_cli_records_demonstrations(tmp_path: Path) -> None:
    from cosurgeon.data.demos import load_demos

    out = tmp_path / "trial_demos"
    data = json.loads(
        run_cli(
            "trial",
            "--mode",
            "sup",
            "--target",
            "close",
            "--seed",
            "1",
            "--time-limit",
            "30",
            "--record-demos",
            str(out),
            "--json",
        ).stdout
    )
    m = data["metrics"]
    assert m["status"] == "success" and m["completion_time_s"] > 0 and "k_alpha_time_s" in m
    (traj,) = load_demos(out)
    assert traj.success and len(traj) == round(m["completion_time_s"] / 0.02)
    assert traj.observations.shape == (len(traj) + 1, 19)


def test_bench_control_json() -> None:
    data = json.loads(run_cli("bench", "control", "--quick", "--json").stdout)
    assert data["tick_p99_ms"] >= data["tick_p50_ms"] > 0
    assert set(data["stages"]) == {"operator", "agent", "deviation", "controller", "safety"}
    assert 0 < data["controller_step_p50_ms"] <= data["controller_step_p99_ms"]
    assert data["ticks"] > 100 and data["path_regeneration_ms"] > 0


def test_study_cli_run_and_status(tmp_path: Path) -> None:
    db = tmp_path / "study.db"
    out = run_cli(
        "study",
        "run",
        "--protocol",
        "simulation",
        "--participants",
        "1",
        "--db",
        str(db),
        "--max-trials",
        "2",
        "--time-limit",
        "20",
        "--agent",
        "expert",
        "--surgeons",
        "documented",
    )
    assert "resume to continue" in out.stdout
    status = json.loads(run_cli("study", "status", "--db", str(db), "--json").stdout)
    assert status["participants"] == 1 and status["trials_completed"] == 2 and status["trials_expected"] >= 7
    csv = tmp_path / "trials.csv"
    assert "wrote 2 trials" in run_cli("study", "export", "--db", str(db), "--csv", str(csv)).stdout
    header = csv.read_text().splitlines()[0].split(",")
    assert {"participant", "mode", "completion_time", "human_input", "clutch_time", "condition"} <= set(header)
    bad = run_cli("study", "status", "--db", str(tmp_path / "none.db"), check=False)
    assert bad.returncode == 2 and "no study database" in bad.stderr


def test_report_cli(tmp_path: Path) -> None:
    db = tmp_path / "study.db"
    run_cli("study", "run", "--protocol", "dvrk", "--participants", "3", "--db", str(db), "--time-limit", "15",
            "--agent", "expert", "--surgeons", "documented")  # fmt: skip
    out = tmp_path / "report"
    text = run_cli("report", "--db", str(db), "--out", str(out)).stdout
    assert "report of 3 participants" in text
    assert "population: documented" in text and "agent: expert" in text and "model fingerprint: " in text
    rep = json.loads((out / "report.json").read_text())
    assert rep["model"]["population"] == "documented" and rep["model"]["agent"] == "expert"
    assert len(rep["model"]["digest"]) == 64 and rep["model"]["commit"]
    assert rep["participants"] == 3 and rep["test_trials"] == 36 and rep["study"]["protocol"] == "dvrk"
    assert set(rep["statistics"]) == {
        "completion_time",
        "success",
        "hand_path",
        "human_contribution",
        "human_input",
        "clutch_time",
    }
    assert set(rep["completion"]) == {"sup", "seg-a", "fc"} and "ratios_to_fc" in rep
    for name in ("modes", "conditions", "completion", "ratios"):
        assert (out / f"{name}.png").stat().st_size > 10_000 and (out / f"{name}.svg").is_file()
    page = (out / "report.html").read_text()
    assert "data:image/png;base64," in page and "Descriptives" in page and "mujoco" in page
    assert f"model fingerprint: {rep['model']['digest']}" in page
    assert (out / "stats.csv").read_text().startswith("dv,")


def test_study_run_with_calibrated_surgeons_records_their_factors(tmp_path: Path) -> None:
    """`--surgeons calibrated` draws the same participants, scaled by the shipped FC-only calibration's median."""
    from cosurgeon.study.calibration import load_calibration

    db = tmp_path / "cal.db"
    run_cli("study", "run", "--protocol", "dvrk", "--participants", "1", "--db", str(db), "--time-limit", "5",
            "--max-trials", "1", "--surgeons", "calibrated", "--no-agent-alone")  # fmt: skip
    from cosurgeon.study.storage import StudyDB

    with StudyDB.open(db, create=False) as s:
        recorded = json.loads(s.meta()["config"])["surgeons"]
    median = load_calibration("dvrk").median()
    scales = [(k, v) for k, v in recorded["scales"]]  # the factors are in the study's config
    assert ("planning_time", pytest.approx(median["pause_scale"])) in scales
    bad = run_cli("study", "run", "--protocol", "dvrk", "--db", str(tmp_path / "b.db"), "--surgeons",
                  str(tmp_path / "none.json"), check=False)  # fmt: skip
    assert bad.returncode == 2 and len(bad.stderr.strip().splitlines()) == 1 and "does not exist" in bad.stderr
