"""Demonstration datasets: Minari round trip, provenance, and clear errors for missing or damaged files."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from cosurgeon.data.demos import DEFAULT_START, DemoFileError, load_demos, record_demos, stack


@pytest.fixture(scope="module")
def demo_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("demos") / "far"
    record_demos(out, n=3, target="far", obstacle="none", seed=7)
    return out


def test_round_trip_through_minari(demo_dir: Path) -> None:
    import minari

    trajs = load_demos(demo_dir)
    assert len(trajs) == 3 and all(t.success for t in trajs)
    ds = minari.MinariDataset(demo_dir / "data")  # a plain Minari dataset, readable without cosurgeon
    assert ds.total_episodes == 3
    assert ds.spec.env_spec is not None and ds.spec.env_spec.kwargs == {"target": "far", "obstacle": "none"}
    for t, ep in zip(trajs, ds.iterate_episodes(), strict=True):
        np.testing.assert_array_equal(t.observations, ep.observations)
        assert t.observations.shape == (len(t) + 1, 19) and t.actions.shape == (len(t), 5)
        assert t.rewards[-1] == 1.0  # each demonstration ends in success


def test_shared_start_and_distinct_paths(demo_dir: Path) -> None:
    trajs = load_demos(demo_dir)
    starts = np.array([t.observations[0, :3] for t in trajs])
    np.testing.assert_allclose(starts, np.tile(DEFAULT_START["tip_pos"], (3, 1)), atol=1e-6)
    ends = np.array([t.observations[-1, 5:7] for t in trajs])  # block on the far peg in every demo
    assert np.ptp(ends, axis=0).max() < 0.003
    assert not np.array_equal(trajs[0].actions[:10], trajs[1].actions[:10])  # the noise made them differ


def test_sidecar_records_provenance(demo_dir: Path) -> None:
    meta = json.loads((demo_dir / "demos.json").read_text())
    assert meta["format"] == "cosurgeon-demos" and meta["format_version"] == 1
    assert meta["seed"] == 7 and meta["config"]["n"] == 3 and "mujoco" in meta["versions"]
    assert [e["seed"] for e in meta["episodes"]] == [7, 8, 9]


def test_stack(demo_dir: Path) -> None:
    trajs = load_demos(demo_dir)
    obs, act = stack(trajs)
    assert obs.shape == (sum(len(t) for t in trajs), 19) and act.shape == (obs.shape[0], 5)


def test_refuses_to_overwrite(demo_dir: Path) -> None:
    with pytest.raises(DemoFileError, match="already exists"):
        record_demos(demo_dir, n=1)


def test_missing_and_corrupt(tmp_path: Path, demo_dir: Path) -> None:
    with pytest.raises(DemoFileError, match="no demonstrations"):
        load_demos(tmp_path / "nothing")
    bad = tmp_path / "bad"
    bad.mkdir()
    (bad / "demos.json").write_text("{not json")
    with pytest.raises(DemoFileError, match="corrupt"):
        load_demos(bad)
    newer = tmp_path / "newer"
    newer.mkdir()
    (newer / "demos.json").write_text(json.dumps({"format": "cosurgeon-demos", "format_version": 99}))
    with pytest.raises(DemoFileError, match="upgrade cosurgeon"):
        load_demos(newer)
    # damaged HDF5
    import shutil

    broken = tmp_path / "broken"
    shutil.copytree(demo_dir, broken)
    (broken / "data" / "main_data.hdf5").write_bytes(b"garbage")
    with pytest.raises(DemoFileError, match="missing or corrupt"):
        load_demos(broken)


def test_relative_output_path(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)
    record_demos(Path("runs/demos"), n=1, seed=5)
    assert len(load_demos("runs/demos")) == 1
    assert not list(Path("runs").glob(".demos-*"))  # the temporary Minari root is gone
