"""scripts/sup-obstacle-contact.py (docs/study.md, "The far-obstacle SUP miss, by experiment"): it refuses bad input
in one line, runs the dVRK study's own fo SUP slots, and its per-trial record and table agree with each other."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


def _script(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, str(ROOT / "scripts" / "sup-obstacle-contact.py"), *args],
                          capture_output=True, text=True, timeout=300)  # fmt: skip


@pytest.mark.parametrize(
    ("args", "says"),
    [
        (["--agents", "gail"], "unknown agents gail"),
        (["--operators", "person"], "unknown operators person"),
        (["--participants", "0"], "--participants must be >= 1"),
        (["--lookaheads", "0.6,x"], "--lookaheads must be numbers"),
        (["--lookaheads", "-1"], "--lookaheads must be positive"),
        (["--override", "planning_time"], "--override wants FIELD=VALUE"),
        (["--override", "no_such_field=1"], "unknown SurgeonParams field"),
    ],
)
def test_the_script_refuses_bad_input_in_one_line(args: list[str], says: str) -> None:
    res = _script(*args)
    assert res.returncode == 2
    assert says in res.stderr and len(res.stderr.strip().splitlines()) == 1


def test_the_script_runs_the_study_slot_and_its_record_agrees_with_its_table(tmp_path: Path) -> None:
    from cosurgeon.study.participants import simulated_seeds
    from cosurgeon.study.protocol import get_protocol
    from cosurgeon.study.schedule import slot_seed

    out = tmp_path / "c.json"
    res = _script("--participants", "1", "--agents", "tgail", "--operators", "surgeon", "--lookaheads", "0.6",
                  "--override", "planning_time=0", "--out", str(out))  # fmt: skip
    assert res.returncode == 0, res.stderr
    rec = json.loads(out.read_text())
    assert rec["seed"] == 0 and "numpy" in rec["versions"] and rec["config"]["participants"] == 1
    blocks = get_protocol("dvrk").blocks(simulated_seeds(0, 1)[0])
    (slot,) = rec["slots"]
    b = slot["block"]
    assert (blocks[b].mode, blocks[b].target, blocks[b].obstacle) == ("sup", "far", "physical")
    assert slot["seed"] == slot_seed(0, 0, b, 0, False)
    base, probe = rec["cells"]
    assert base["sup_lookahead_s"] == [0.6] and probe["overrides"] == {"planning_time": 0}
    for cell in rec["cells"]:
        (trial,) = cell["trials"]
        s = cell["summary"]
        assert s["contact_trials"] == int(trial["first_contact_s"] is not None)
        assert s["success"] == int(trial["success"]) and s["placed"] == int(trial["placed"])
        if trial["first_contact_s"] is not None:
            at = trial["at_first_contact"]
            assert at["tick_time_s"] < trial["first_contact_s"]
            assert at["agent_leads"] == (at["law"] == "agent" or (at["law"] == "blend" and at["k_alpha"] < 0.5))
            assert {"intervened_before", "intervening", "paused", "pedal_before", "holding_block"} <= set(at)
    assert rec["table_md"] in res.stdout and res.stdout.count("\n| tgail |") == 2
