"""The registration's maths and file, no ROS: random rigid transforms with touch noise are recovered, degenerate
touches are refused, and the file round-trips with one-line errors for a missing, corrupt or wrong-version file."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from cosurgeon.robots.frames import Registration
from cosurgeon.robots.registration import (
    PEG_ORDER,
    BadRegistrationError,
    RegistrationFileError,
    board_points,
    check_fit,
    fit_registration,
    load_registration,
    make_registration_file,
    save_registration,
)

rotations = st.integers(0, 2**32 - 1).map(lambda s: Rotation.random(random_state=s).as_matrix())
translations = st.tuples(*[st.floats(-0.5, 0.5)] * 3).map(np.array)


def _touch(reg: Registration, task: np.ndarray) -> np.ndarray:
    """Where a tip at the task-frame points reads in the base frame."""
    return (task - np.asarray(reg.translation)) @ reg.matrix  # R^T (p - t), row-wise


@settings(max_examples=60, deadline=None)
@given(rotations, translations, st.integers(4, 12), st.integers(0, 2**32 - 1))
def test_a_random_rigid_transform_is_recovered(r: np.ndarray, t: np.ndarray, n: int, seed: int) -> None:
    truth = Registration(rotation=tuple(map(tuple, r)), translation=tuple(t))  # type: ignore[arg-type]
    task = np.array([p for _, p in board_points(n=n)])
    exact = fit_registration(task, _touch(truth, task))
    assert exact.max < 1e-9
    assert np.allclose(exact.registration.matrix, r, atol=1e-9)
    assert np.allclose(exact.registration.translation, t, atol=1e-9)
    # 0.1 mm of touch noise: the transform within a fraction of a mm over the board, residuals of the noise's size.
    noise = np.random.default_rng(seed).normal(0.0, 1e-4, (n, 3))
    fit = fit_registration(task, _touch(truth, task) + noise)
    assert fit.rms < 4e-4

    def error(points: np.ndarray) -> float:  # the fitted frame's error at task-frame points [m]
        mapped = _touch(truth, points) @ fit.registration.matrix.T + np.asarray(fit.registration.translation)
        return float(np.max(np.linalg.norm(mapped - points, axis=1)))

    # On the board, any N >= 4 does. The peg tops all lie in one plane and the first pegs in a strip 38 mm wide, so the
    # tilt about the board's long axis is weakly determined by few points: 9 cm above the board, 4 points gave up to
    # 1.7 mm in 3000 simulated registrations, 6 (the default) up to 0.92 mm (docs/dvrk.md).
    assert error(np.array([[0.08, 0.04, 0.02], [-0.08, -0.04, 0.02], [0.0, 0.0, 0.02]])) < 1.0e-3
    if n >= 6:
        assert error(np.array([[0.1, 0.07, 0.0], [-0.1, -0.07, 0.09], [0.0, 0.0, 0.05]])) < 1.5e-3


def test_the_rotation_is_proper_never_a_reflection() -> None:
    task = np.array([p for _, p in board_points(n=6)])
    task[:, 2] += [0.0, 0.01, 0.0, 0.02, 0.005, 0.0]  # not coplanar (a planar set's mirror image is a rotation of it)
    mirrored = task * np.array([1.0, -1.0, 1.0])  # a reflection: no rotation fits it exactly
    fit = fit_registration(task, mirrored)
    assert math.isclose(np.linalg.det(fit.registration.matrix), 1.0, abs_tol=1e-9)
    assert fit.max > 1e-3


def test_degenerate_touches_are_refused() -> None:
    line = np.array([[0.01 * i, 0.0, 0.02] for i in range(6)])
    with pytest.raises(BadRegistrationError, match="collinear"):
        fit_registration(line, line)
    same = np.zeros((5, 3))
    with pytest.raises(BadRegistrationError, match="collinear"):
        fit_registration(np.array([p for _, p in board_points(n=5)]), same)
    with pytest.raises(BadRegistrationError, match="at least 4"):
        fit_registration(line[:3], line[:3])
    with pytest.raises(BadRegistrationError, match="N known points"):
        fit_registration(line, line[:5])
    bad = line.copy()
    bad[2, 0] = math.nan
    with pytest.raises(BadRegistrationError, match="not finite"):
        fit_registration(bad, bad)


def test_a_wrong_touch_is_over_the_threshold_and_named() -> None:
    task = np.array([p for _, p in board_points(n=5)])
    base = _touch(Registration(), task)
    base[2] += [0.006, 0.0, 0.0]  # one peg missed by 6 mm
    fit = fit_registration(task, base)
    with pytest.raises(BadRegistrationError, match=r"peg1.*touch the points again") as e:
        check_fit(fit, 0.002, [n for n, _ in board_points(n=5)])
    assert len(str(e.value).splitlines()) == 1
    check_fit(fit_registration(task, _touch(Registration(), task)), 0.002)


def test_board_points_spread_and_range() -> None:
    pts = board_points(n=4)
    assert [n for n, _ in pts] == [f"peg{i}" for i in PEG_ORDER[:4]]
    assert all(math.isclose(p[2], 0.02) for _, p in pts)
    with pytest.raises(Exception, match="4 to 12"):
        board_points(n=3)


def _file(tmp_path: Path) -> Path:
    names = [n for n, _ in board_points(n=4)]
    task = np.array([p for _, p in board_points(n=4)])
    truth = Registration(rotation=tuple(map(tuple, Rotation.from_euler("z", 30, degrees=True).as_matrix())))  # type: ignore[arg-type]
    base = _touch(truth, task) + 1e-5
    fit = fit_registration(task, base)
    path = tmp_path / "board.json"
    save_registration(path, make_registration_file("PSM1", names, task, base, fit, 0.002))
    return path


def test_the_file_round_trips(tmp_path: Path) -> None:
    path = _file(tmp_path)
    d = json.loads(path.read_text())
    assert d["format"] == "cosurgeon.registration" and d["version"] == 1 and d["arm"] == "PSM1"
    assert {"points", "rotation", "translation", "rms_mm", "max_mm", "created_utc", "cosurgeon_version"} <= set(d)
    f = load_registration(path, arm="PSM1")
    assert np.allclose(f.registration.matrix, Rotation.from_euler("z", 30, degrees=True).as_matrix(), atol=1e-6)
    assert f.names[0] == "peg3" and f.rms < 1e-4


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (None, "no registration file"),
        ("{not json", "not valid JSON"),
        ('{"format": "other"}', "not a cosurgeon registration file"),
        ("version", "version 2; this cosurgeon reads version 1"),
        ("points", "corrupt registration file"),
        ("translation", "does not match its touched points"),
        ("arm", "registers /PSM2, not /PSM1"),
    ],
)
def test_the_loader_refuses_in_one_line(tmp_path: Path, edit: str | None, message: str) -> None:
    path = _file(tmp_path)
    if edit is None:
        path = tmp_path / "missing.json"
    elif edit.startswith("{"):
        path.write_text(edit)
    else:
        d = json.loads(path.read_text())
        if edit == "version":
            d["version"] = 2
        elif edit == "points":
            del d["points"][0]["base"]
        elif edit == "translation":
            d["translation"][0] += 0.01
        elif edit == "arm":
            d["arm"] = "PSM2"
        path.write_text(json.dumps(d))
    with pytest.raises(RegistrationFileError, match=message) as e:
        load_registration(path, arm="PSM1")
    assert len(str(e.value).splitlines()) == 1
