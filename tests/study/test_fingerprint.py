"""The model fingerprint: each part of the model changes its own hash, and only that one."""

from __future__ import annotations

import shutil
from pathlib import Path
from typing import Any

import pytest

from cosurgeon.study import fingerprint as fp

PKG = Path(fp.__file__).resolve().parent.parent


@pytest.fixture(scope="module")
def base() -> dict[str, Any]:
    return fp.model_fingerprint("dvrk")


def _changed(a: dict[str, Any], b: dict[str, Any]) -> set[str]:
    return {k for k in fp.COMPONENTS if a["components"][k] != b["components"][k]}


def test_the_fingerprint_is_stable_and_names_the_version(base: dict[str, Any]) -> None:
    again = fp.model_fingerprint("dvrk")
    assert again["components"] == base["components"] and again["digest"] == base["digest"]
    assert set(base["components"]) == set(fp.COMPONENTS)
    assert base["package_version"] and base["commit"]
    assert "dvrk.json" in base["files"]["calibrations"] and "tgail/actor.npz" in base["files"]["agents"]
    assert not any(k.endswith("README.md") for k in base["files"]["agents"])
    assert fp.differences(base, again) == []


def test_a_changed_surgeon_default_changes_only_the_surgeon(monkeypatch: pytest.MonkeyPatch,
                                                           base: dict[str, Any]) -> None:  # fmt: skip
    from cosurgeon.operators.simulated import SurgeonParams

    defaults = list(SurgeonParams.__init__.__defaults__ or ())
    defaults[0] = defaults[0] * 1.5  # reaction_time
    monkeypatch.setattr(SurgeonParams.__init__, "__defaults__", tuple(defaults))
    assert SurgeonParams().reaction_time == pytest.approx(0.375)
    new = fp.model_fingerprint("dvrk")
    assert _changed(base, new) == {"surgeon"} and new["digest"] != base["digest"]
    assert fp.differences(base, new) == ["surgeon"]


def test_a_changed_controller_default_changes_only_the_controller(monkeypatch: pytest.MonkeyPatch,
                                                                 base: dict[str, Any]) -> None:  # fmt: skip
    from cosurgeon.control.controller import SharedControlConfig

    defaults = list(SharedControlConfig.__init__.__defaults__ or ())
    defaults[1] = 99.0  # time_limit
    monkeypatch.setattr(SharedControlConfig.__init__, "__defaults__", tuple(defaults))
    assert _changed(base, fp.model_fingerprint("dvrk")) == {"controller"}


def test_a_changed_calibration_or_agent_file_changes_only_its_component(tmp_path: Path,
                                                                        base: dict[str, Any]) -> None:  # fmt: skip
    cal = tmp_path / "cal"
    shutil.copytree(PKG / "study" / "calibrations", cal)
    assert fp.model_fingerprint("dvrk", calibrations=cal)["components"] == base["components"]
    (cal / "dvrk.json").write_text((cal / "dvrk.json").read_text().replace('"seed": 0', '"seed": 1', 1))
    new = fp.model_fingerprint("dvrk", calibrations=cal)
    assert _changed(base, new) == {"calibrations"}
    assert fp.differences(base, new) == ["calibrations (dvrk.json)"]

    agents = tmp_path / "agents"
    shutil.copytree(PKG / "agents" / "pretrained", agents)
    (agents / "tgail" / "README.md").write_text("docs only")
    assert fp.model_fingerprint("dvrk", agents=agents)["components"] == base["components"]
    weights = agents / "tgail" / "actor.npz"
    weights.write_bytes(weights.read_bytes() + b"\0")
    new = fp.model_fingerprint("dvrk", agents=agents)
    assert _changed(base, new) == {"agents"} and fp.differences(base, new) == ["agents (tgail/actor.npz)"]


def test_the_protocol_and_the_code_each_change_their_own_hash(tmp_path: Path, base: dict[str, Any]) -> None:
    assert _changed(base, fp.model_fingerprint("simulation")) == {"protocol"}
    pkg = tmp_path / "cosurgeon"
    for rel in fp.MODEL_SOURCES:
        src = PKG / rel
        if src.is_dir():
            shutil.copytree(src, pkg / rel)
        elif src.is_file():
            (pkg / rel).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy(src, pkg / rel)
    assert fp.model_fingerprint("dvrk", package=pkg)["components"]["code"] == base["components"]["code"]
    params = pkg / "operators" / "surgeon" / "params.py"
    params.write_text(params.read_text() + "\n# a comment changes nothing\n")
    assert fp.model_fingerprint("dvrk", package=pkg)["components"]["code"] == base["components"]["code"]
    params.write_text(params.read_text() + "\n_EXTRA = 1\n")
    new = fp.model_fingerprint("dvrk", package=pkg)
    assert _changed(base, new) == {"code"}
    assert fp.differences(base, new) == ["code (operators/surgeon/params.py)"]


def test_outside_a_checkout_the_commit_is_unknown(tmp_path: Path) -> None:
    assert fp.git_commit(tmp_path) == "unknown"


def test_hashes_are_of_the_data() -> None:
    assert fp.hash_data({"a": 1, "b": [1, 2]}) == fp.hash_data({"b": (1, 2), "a": 1})
    assert fp.hash_data({"a": 1.0}) != fp.hash_data({"a": 1.0000001})
    assert fp.hash_source("def f():\n    'doc'\n    return 1\n") == fp.hash_source("def f():\n    return 1\n")
