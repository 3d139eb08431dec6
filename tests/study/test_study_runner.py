"""Study protocols, crash-safe storage and resume (including kill -9)."""

from __future__ import annotations

import math
import signal
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

import pytest

from cosurgeon.control.controller import SharedControlConfig
from cosurgeon.experts import ScriptedExpert
from cosurgeon.study.protocol import get_protocol
from cosurgeon.study.runner import StudyRunConfig, next_slot, run_study, study_status
from cosurgeon.study.storage import StudyDB, StudyDBError

CFG = SharedControlConfig(time_limit=20.0)


def agent(cfg: SharedControlConfig) -> ScriptedExpert:
    return ScriptedExpert(max_step=cfg.max_speed * cfg.control_dt, max_yaw_step=math.pi / 2 * cfg.control_dt)


def test_dvrk_protocol_is_the_papers_design() -> None:
    p = get_protocol("dvrk")
    blocks = p.blocks(seed=5)
    tests = [b for b in blocks if b.phase == "test"]
    assert blocks[0].phase == "training" and len(tests) == 12
    combos = {(b.mode, b.target, b.obstacle) for b in tests}
    assert len(combos) == 12
    for b in tests:
        assert b.obstacle in ("none", "visual" if b.target == "close" else "physical")
    first_round = {b.obstacle != "none" for b in tests[:6]}
    assert len(first_round) == 1  # a round is all with or all without the obstacle
    assert p.blocks(seed=5) == blocks and any(p.blocks(seed=s) != blocks for s in range(6, 12))


def test_simulation_protocol_order() -> None:
    p = get_protocol("simulation")
    orders = {tuple(b.mode for b in p.blocks(seed=s)) for s in range(20)}
    assert orders == {("fc", "sup", "seg-s", "fc"), ("fc", "seg-s", "sup", "fc")}
    blocks = p.blocks(seed=0)
    assert all(b.until_successes == 3 for b in blocks[1:])


def test_next_slot_repeats_until_three_successes() -> None:
    blocks = get_protocol("simulation").blocks(seed=0)
    done = [{"block": 0, "success": 1}]
    assert next_slot(blocks, done)[0] == 1
    done += [{"block": 1, "success": s} for s in (1, 0, 1)]
    assert next_slot(blocks, done)[0] == 1  # two successes so far
    done += [{"block": 1, "success": 1}]
    assert next_slot(blocks, done)[0] == 2


def test_storage_refuses_newer_schema_and_foreign_files(tmp_path: Path) -> None:
    db = tmp_path / "s.db"
    StudyDB.open(db).close()
    conn = sqlite3.connect(db)
    with conn:
        conn.execute("UPDATE meta SET value='99' WHERE key='schema_version'")
    conn.close()
    with pytest.raises(StudyDBError, match="schema version 99"):
        StudyDB.open(db)
    other = tmp_path / "other.db"
    c = sqlite3.connect(other)
    with c:
        c.execute("CREATE TABLE x (a)")
    c.close()
    with pytest.raises(StudyDBError, match="not a cosurgeon study"):
        StudyDB.open(other)
    junk = tmp_path / "junk.db"
    junk.write_bytes(b"not sqlite at all" * 100)
    with pytest.raises(StudyDBError, match="not a readable study database"):
        StudyDB.open(junk)
    with pytest.raises(StudyDBError, match="no study database"):
        study_status(tmp_path / "missing.db")


def test_storage_refuses_a_version_1_database_with_one_line(tmp_path: Path) -> None:
    from cosurgeon.cli.main import main

    db = tmp_path / "old.db"
    StudyDB.open(db).close()
    conn = sqlite3.connect(db)
    with conn:
        conn.execute("UPDATE meta SET value='1' WHERE key='schema_version'")
    conn.close()
    with pytest.raises(StudyDBError, match=r"schema version 1, .*run the study again with another --db") as err:
        StudyDB.open(db)
    assert "\n" not in str(err.value)
    assert main(["study", "status", "--db", str(db)]) == 2
    assert main(["report", "--db", str(db), "--out", str(tmp_path / "rep")]) == 2
    assert not (tmp_path / "rep").exists()


def test_stored_trials_carry_the_schema_2_metrics(tmp_path: Path) -> None:
    import pandas as pd

    db = tmp_path / "s.db"
    run_study(db, StudyRunConfig(get_protocol("dvrk"), 1, seed=0, make_agent=agent, shared_control=CFG, max_trials=2))
    with StudyDB.open(db, create=False) as s:
        rows = s.trials()
        assert s.meta()["schema_version"] == "2"
    assert len(rows) == 2
    for r in rows:
        assert r["placed"] == int(r["status"] == "success") and r["success"] <= r["placed"]
        assert r["success"] == int(r["placed"] == 1 and r["failures"] == "[]")
        assert r["hand_path"] > 0 and r["human_contribution"] >= 0
    log = pd.read_parquet(tmp_path / rows[0]["log_path"])
    assert {"hand_path", "human_contribution", "law"} <= set(log.columns)
    assert log["hand_path"].sum() == pytest.approx(rows[0]["hand_path"])


def test_study_run_takes_the_protocols_time_limit(tmp_path: Path) -> None:
    import json

    from cosurgeon.cli.main import main

    db = tmp_path / "s.db"
    args = ["study", "run", "--protocol", "dvrk", "--participants", "1", "--max-trials", "1", "--workers", "1"]
    assert main([*args, "--db", str(db)]) == 0
    with StudyDB.open(db, create=False) as s:
        assert json.loads(s.meta()["config"])["shared_control"]["time_limit"] == 300.0
    other = tmp_path / "t.db"
    assert main([*args, "--db", str(other), "--time-limit", "25"]) == 0
    with StudyDB.open(other, create=False) as s:
        assert json.loads(s.meta()["config"])["shared_control"]["time_limit"] == 25.0


def test_interrupted_study_resumes_to_the_same_result(tmp_path: Path) -> None:
    p = get_protocol("dvrk")
    straight = run_study(tmp_path / "a.db", StudyRunConfig(p, 1, seed=3, make_agent=agent, shared_control=CFG))
    assert straight["complete"] and straight["trials_completed"] == 13
    part = run_study(
        tmp_path / "b.db", StudyRunConfig(p, 1, seed=3, make_agent=agent, shared_control=CFG, max_trials=5)
    )
    assert part["trials_completed"] == 5 and not part["complete"]
    resumed = run_study(tmp_path / "b.db", StudyRunConfig(p, 1, seed=3, make_agent=agent, shared_control=CFG))
    assert resumed == straight
    with StudyDB.open(tmp_path / "a.db") as a, StudyDB.open(tmp_path / "b.db") as b:
        ta, tb = a.trials(), b.trials()
        keys = ("trial_index", "mode", "target", "obstacle", "seed", "status", "completion_time", "human_input")
        assert [{k: t[k] for k in keys} for t in ta] == [{k: t[k] for k in keys} for t in tb]
        assert all((tmp_path / t["log_path"]).is_file() for t in tb)
    with pytest.raises(StudyDBError, match="resume it with the same"):
        run_study(
            tmp_path / "b.db",
            StudyRunConfig(get_protocol("simulation"), 1, seed=3, make_agent=agent, shared_control=CFG),
        )


def test_kill_9_loses_nothing_and_duplicates_nothing(tmp_path: Path) -> None:
    db = tmp_path / "k.db"
    cmd = [
        sys.executable,
        "-m",
        "cosurgeon.cli.main",
        "study",
        "run",
        "--protocol",
        "dvrk",
        "--participants",
        "1",
        "--db",
        str(db),
        "--seed",
        "4",
        "--time-limit",
        "20",
    ]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.time() + 120
    n = 0
    while time.time() < deadline:
        time.sleep(0.2)
        if db.exists():
            try:
                n = study_status(db)["trials_completed"]
            except (StudyDBError, sqlite3.Error):
                continue
            if n >= 3:
                break
    proc.send_signal(signal.SIGKILL)
    proc.wait(timeout=30)
    assert 3 <= n < 13
    done = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    status = study_status(db)
    assert status["complete"] and status["trials_completed"] == status["trials_expected"] == 13
    with StudyDB.open(db) as s:
        idx = [t["trial_index"] for t in s.trials()]
    assert idx == list(range(13))


def test_parallel_workers_store_the_same_trials_as_one_process(tmp_path: Path) -> None:
    from functools import partial

    from cosurgeon.agents.registry import shared_control_agent

    p = get_protocol("dvrk")
    make = partial(shared_control_agent, "expert")
    one = run_study(tmp_path / "one.db", StudyRunConfig(p, 2, seed=5, make_agent=make, shared_control=CFG, workers=1))
    two = run_study(tmp_path / "two.db", StudyRunConfig(p, 2, seed=5, make_agent=make, shared_control=CFG, workers=2))
    assert one["complete"] and two["complete"] and one["trials_completed"] == two["trials_completed"] == 26
    keys = ("participant", "trial_index", "mode", "target", "obstacle", "seed", "success", "completion_time")
    with StudyDB.open(tmp_path / "one.db") as a, StudyDB.open(tmp_path / "two.db") as b:
        assert [tuple(t[k] for k in keys) for t in a.trials()] == [tuple(t[k] for k in keys) for t in b.trials()]


def test_a_person_goes_through_the_same_runner(tmp_path: Path) -> None:
    from cosurgeon.operators.simulated import SimulatedSurgeon
    from cosurgeon.study.runner import run_person
    from cosurgeon.trial.loop import run_trial

    # A simulated surgeon stands in for the person's device here; the runner treats it as any operator.
    seen: list[tuple[int, str]] = []
    blocks_done: list[int] = []
    db = tmp_path / "person.db"
    status = run_person(
        db,
        get_protocol("dvrk"),
        participant=7,
        seed=1,
        make_operator=SimulatedSurgeon,
        make_agent=agent,
        config=CFG,
        run_one=run_trial,
        device="keyboard",
        before_trial=lambda i, spec: seen.append((i, spec.mode)),
        after_block=lambda p, b, block: blocks_done.append(b),
    )
    assert status["complete"] and status["participants"] == 1 and status["trials_completed"] == 13
    assert [i for i, _ in seen] == list(range(13)) and blocks_done == list(range(13))
    assert seen[0][1] == "fc"  # the training trial comes first
    with StudyDB.open(db) as s:
        (person,) = s.participants()
        assert person["participant"] == 7 and person["kind"] == "person" and person["params"] == {"device": "keyboard"}
        s.add_questionnaire(7, 3, "nasa-tlx", {"raw": 40.0})  # a person may get a questionnaire
        assert len(s.questionnaires(7)) == 1
    # A simulated study cannot reuse a person's database under another design.
    with pytest.raises(StudyDBError):
        run_study(db, StudyRunConfig(get_protocol("simulation"), 1, seed=1, make_agent=agent, shared_control=CFG))


def test_person_study_cli_checks_its_arguments(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    from cosurgeon.cli.main import main

    db = str(tmp_path / "p.db")
    base = ["study", "run", "--protocol", "dvrk", "--db", db]
    assert main([*base, "--operator", "keyboard"]) == 2  # no --participant
    assert main([*base, "--participant", "3"]) == 2  # --participant with simulated participants
    monkeypatch.delenv("DISPLAY", raising=False)
    assert main([*base, "--operator", "keyboard", "--participant", "3"]) == 2  # no display for the viewer
    assert not (tmp_path / "p.db").exists() or study_status(tmp_path / "p.db")["trials_completed"] == 0


def test_an_aborted_trial_is_not_stored_and_runs_again(tmp_path: Path) -> None:
    from cosurgeon.errors import CosurgeonError
    from cosurgeon.operators.simulated import SimulatedSurgeon
    from cosurgeon.study.runner import run_person
    from cosurgeon.trial.loop import run_trial

    class Unplugged(SimulatedSurgeon):
        """A device that stops answering after one second."""

        def read(self, context):  # type: ignore[no-untyped-def]
            if context.time > 1.0:
                raise OSError("device unplugged")
            return super().read(context)

    db = tmp_path / "abort.db"
    args = dict(participant=1, seed=2, make_agent=agent, config=CFG, run_one=run_trial, device="gamepad")
    with pytest.raises(CosurgeonError, match="aborted"):
        run_person(db, get_protocol("dvrk"), make_operator=Unplugged, **args)  # type: ignore[arg-type]
    assert study_status(db)["trials_completed"] == 0
    assert list((tmp_path / "abort_logs").glob("p001_t000_aborted_*.parquet"))  # the aborted trial's log is kept
    done = run_person(db, get_protocol("dvrk"), make_operator=SimulatedSurgeon, **args)  # type: ignore[arg-type]
    assert done["complete"] and done["trials_completed"] == 13


def test_kill_9_of_study_run_leaves_no_worker_behind(tmp_path: Path) -> None:
    """The issue's scenario: `kill -9` of `cosurgeon study run` while its workers run participants."""
    import os
    import signal
    import subprocess
    import sys
    import time

    from tests.backend.orphans import session_members

    db = tmp_path / "killed.db"
    proc = subprocess.Popen(
        [sys.executable, "-m", "cosurgeon.cli.main", "study", "run", "--protocol", "dvrk", "--participants", "2",
         "--workers", "2", "--db", str(db), "--time-limit", "30", "--no-agent-alone"],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        start_new_session=True,
    )  # fmt: skip
    try:
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline and len(session_members(proc.pid)) < 3:  # the parent and two workers
            time.sleep(0.2)
        assert len(session_members(proc.pid)) >= 3, session_members(proc.pid)
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(10)
        deadline = time.monotonic() + 10
        while time.monotonic() < deadline and session_members(proc.pid):
            time.sleep(0.2)
        assert session_members(proc.pid) == {}
    finally:
        for pid in session_members(proc.pid):
            os.kill(pid, signal.SIGKILL)


def test_repeated_blocks_seed_each_attempt_by_block_and_attempt_so_variants_stay_paired(tmp_path: Path) -> None:
    """In the simulation protocol a block repeats until three successes. Its attempts are seeded by (block, attempt),
    not by the running trial index: a study in which one mode needs more attempts (a prediction variant) gives the
    later blocks the same seeds, so they are the same trials."""
    from cosurgeon.operators.simulated import SimulatedSurgeon, SurgeonParams
    from cosurgeon.trial.loop import run_trial

    ok = run_trial(SimulatedSurgeon(SurgeonParams()), None, "fc", "far", "none", seed=1,
                   config=SharedControlConfig(time_limit=200.0))  # fmt: skip
    bad = run_trial(SimulatedSurgeon(SurgeonParams()), None, "fc", "far", "none", seed=1,
                    config=SharedControlConfig(time_limit=0.1))  # fmt: skip
    assert ok.status == "success" and bad.status == "timeout"

    def study(db: Path, sup_failures: int) -> list[tuple[str, int]]:
        seen: list[tuple[str, int]] = []

        def fake(operator: object, agent: object, mode: str, target: str, obstacle: str, seed: int,
                 **kw: object) -> object:  # fmt: skip
            seen.append((mode, int(seed)))
            failed_sups = sum(1 for m, _ in seen[:-1] if m == "sup")
            return bad if mode == "sup" and failed_sups < sup_failures else ok

        run_study(db, StudyRunConfig(get_protocol("simulation"), 1, 3, agent, CFG, agent_alone=False, run_one=fake))
        return seen

    quick, slow = study(tmp_path / "a.db", 0), study(tmp_path / "b.db", 2)
    assert sum(m == "sup" for m, _ in slow) == sum(m == "sup" for m, _ in quick) + 2  # two more SUP attempts
    later = [s for m, s in quick if m != "sup"]
    assert later == [s for m, s in slow if m != "sup"]  # the other blocks: the same seeds, in the same order
    assert len(set(s for _, s in slow)) == len(slow)  # every attempt its own seed


@pytest.mark.parametrize("protocol", ["dvrk", "simulation"])
def test_a_study_of_some_modes_runs_the_full_studys_very_trials(tmp_path: Path, protocol: str) -> None:
    """`modes=` empties the other test blocks but keeps them in the order, so each trial keeps its seed: the SUP
    trials of a SUP-only study are the full study's SUP trials (what the prediction variants rely on)."""
    cfg = SharedControlConfig(time_limit=4.0)
    full_db, sup_db = tmp_path / "full.db", tmp_path / "sup.db"
    run_study(full_db, StudyRunConfig(get_protocol(protocol), 1, 5, agent, cfg, agent_alone=False))
    status = run_study(
        sup_db, StudyRunConfig(get_protocol(protocol), 1, 5, agent, cfg, agent_alone=False, modes=("sup",))
    )
    keys = ("mode", "target", "obstacle", "seed", "status", "completion_time", "hand_path")
    with StudyDB.open(full_db, create=False) as a, StudyDB.open(sup_db, create=False) as b:
        full, sup = a.trials(), b.trials()
        assert "modes" in b.meta()["config"]
    pick = [{k: r[k] for k in keys} for r in full if r["mode"] == "sup" or r["phase"] == "training"]
    assert [{k: r[k] for k in keys} for r in sup] == pick and any(r["mode"] == "sup" for r in sup)
    assert status["complete"] and status["trials_completed"] == len(pick)
