"""`cosurgeon evaluate deployed`: an agent alone in the 50 Hz shared-control loop."""

from __future__ import annotations

import json

from click.testing import CliRunner

from cosurgeon.cli.learn import _DEPLOYED_CONDITIONS
from cosurgeon.cli.main import app as cli
from cosurgeon.trial.deployed import ALL_DEPLOYED_VARIANTS, DEPLOYED_VARIANTS


def test_the_cli_knows_the_study_conditions() -> None:
    assert _DEPLOYED_CONDITIONS == ALL_DEPLOYED_VARIANTS
    assert set(DEPLOYED_VARIANTS) <= set(ALL_DEPLOYED_VARIANTS)


def test_one_condition_runs_alone_and_is_recorded() -> None:
    res = CliRunner().invoke(
        cli,
        ["evaluate", "deployed", "--agents", "expert", "--n-starts", "1", "--condition", "far-none",
         "--time-limit", "30", "--json"],
    )  # fmt: skip
    assert res.exit_code == 0, res.output
    record = json.loads(res.output)
    rows = record["metrics"]["expert"]
    assert [(r["target"], r["obstacle"]) for r in rows] == [("far", "none")]
    assert rows[0]["success"] == 1 and record["config"]["conditions"] == ["far-none"]


def test_an_unknown_condition_is_a_usage_error() -> None:
    res = CliRunner().invoke(cli, ["evaluate", "deployed", "--agents", "expert", "--condition", "close-physical"])
    assert res.exit_code == 2 and "close-physical" in res.output
