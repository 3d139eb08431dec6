"""`cosurgeon reproduce --quick` runs the whole pipeline with the shipped agents and resumes without redoing work."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from cosurgeon.reproduce import ReproduceConfig
from cosurgeon.study.runner import study_status


@pytest.mark.e2e
def test_quick_reproduce_end_to_end_and_resume(tmp_path: Path) -> None:
    out = tmp_path / "rep"
    cmd = [sys.executable, "-m", "cosurgeon.cli.main", "reproduce", "--quick", "--out", str(out), "--workers", "2"]
    done = subprocess.run(cmd, capture_output=True, text=True, timeout=900)
    assert done.returncode == 0, done.stderr[-2000:]
    assert "report:" in done.stdout
    rec = json.loads((out / "reproduce.json").read_text())
    assert rec["config"]["quick"] and rec["seed"] == 0 and "mujoco" in rec["versions"]
    assert set(rec["generalization"]) == {"expert", "maxent-irl", "gail", "random-gail", "tgail-paper"}
    assert rec["generalization"]["expert"]["successes"] == rec["generalization"]["expert"]["n"] == 40
    for db in ("study-simulation.db", "study-dvrk.db"):
        assert study_status(out / db)["complete"]
    index = (out / "report" / "index.html").read_text()
    assert "human data from the paper" in index and "simulated operators" in index
    # The calibrated studies are the predictions; one variant at one participant gives each its interval.
    assert rec["config"]["surgeons"] == "calibrated"
    assert index.count("registered predictions from the FC-only calibration") == 2
    # Each study's predictions are frozen as a registered record of the installed model, and the report scores it.
    from cosurgeon.study.fingerprint import model_fingerprint
    from cosurgeon.study.registration import load_record

    for study in ("simulation", "dvrk"):
        record = load_record(out / "registered" / f"{study}.json")
        assert record["fingerprint"]["components"] == model_fingerprint(study)["components"]
        scored = json.loads((out / "registered" / f"{study}-scored.json").read_text())
        assert not scored["post_hoc"] and scored["summary"]["hit"] + scored["summary"]["miss"] > 0
        assert f"registered/{study}.json" in index and "post-hoc" not in scored["record"]
        q = next(q for q in scored["quantities"] if q["id"] == "fc:completion_time_s")
        assert q["interval"] == record["quantities"][[x["id"] for x in record["quantities"]].index(q["id"])]["interval"]
    for study, n in (("simulation", 1), ("dvrk", 2)):
        pred = json.loads((out / "predictions" / f"predictions-{study}.json").read_text())
        assert pred["prediction_participants"] == n and pred["participants"] == 1
        assert set(pred["variants"]) == {"calibrated", "d-double"}
        fc = pred["predictions"]["fc"]["completion_time_s"]["variants"]
        assert fc["d-double"] == fc["calibrated"]  # FC is not re-run: the study's very trials
        assert not (out / "predictions" / f"predict-{study}-calibrated.db").exists()  # the study itself
    for study in ("simulation", "dvrk"):
        assert (out / "report" / study / "report.html").is_file()
        assert (out / "report" / study / "modes.png").stat().st_size > 10_000
    # Run again: every step is reused (the studies are complete), nothing is duplicated.
    again = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    assert again.returncode == 0, again.stderr[-2000:]
    assert "reusing" in again.stdout
    assert study_status(out / "study-dvrk.db")["trials_completed"] == rec["studies"]["dvrk"]["trials_completed"]
    # Another seed into the same directory is refused with one line.
    bad = subprocess.run([*cmd, "--seed", "1"], capture_output=True, text=True, timeout=120)
    assert bad.returncode == 2 and "other settings" in bad.stderr


def test_config_is_checked() -> None:
    from cosurgeon.errors import ConfigError

    with pytest.raises(ConfigError, match="n_starts"):
        ReproduceConfig(n_starts=0)
    with pytest.raises(ConfigError, match="dvrk_agent"):
        ReproduceConfig(dvrk_agent="ppo")
    assert ReproduceConfig.quick_budget().n_starts == 40
    assert ReproduceConfig().surgeons == "calibrated" and ReproduceConfig().predict_participants > 0
    with pytest.raises(ConfigError, match="unknown prediction variant"):
        ReproduceConfig(predict_variants=("posterior-9",))


def test_an_interrupted_run_is_held_to_its_settings(tmp_path: Path) -> None:
    from cosurgeon.errors import CosurgeonError
    from cosurgeon.reproduce import reproduce

    out = tmp_path / "rep"
    cfg = ReproduceConfig.quick_budget(n_starts=2, sim_participants=1, dvrk_participants=1, workers=1)
    lines: list[str] = []

    def stop_after_demos(line: str) -> None:
        lines.append(line)
        if line.startswith("[2/7]"):
            raise KeyboardInterrupt  # Ctrl-C while the agents load

    with pytest.raises(KeyboardInterrupt):
        reproduce(out, cfg, say=stop_after_demos)
    assert json.loads((out / "reproduce.json").read_text())["complete"] is False
    with pytest.raises(CosurgeonError, match="other settings"):
        reproduce(out, ReproduceConfig.quick_budget(seed=3, workers=1), say=lines.append)
