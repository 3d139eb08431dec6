"""Task-frame features: invariant to where the task happens, precise near the tab, yaw error modulo pi."""

from __future__ import annotations

import math

import numpy as np
import pytest

from cosurgeon.agents.features import TASK_FEATURE_DIM, task_features
from cosurgeon.envs.peg_transfer import OBS_LAYOUT, PegTransferEnv


def _obs(seed: int) -> np.ndarray:
    env = PegTransferEnv(target="far")
    obs, _ = env.reset(seed=seed)
    return obs


def test_shape_and_batch() -> None:
    o = _obs(0)
    f = task_features(o)
    assert f.shape == (TASK_FEATURE_DIM,) and f.dtype == np.float32
    batch = task_features(np.stack([o, o]))
    assert batch.shape == (2, TASK_FEATURE_DIM)
    np.testing.assert_array_equal(batch[0], f)
    with pytest.raises(ValueError, match="size 19"):
        task_features(np.zeros(7))


def test_horizontal_translation_of_the_whole_scene_changes_nothing() -> None:
    o = _obs(1).astype(np.float64)
    moved = o.copy()
    shift = np.array([0.03, -0.02, 0.0])
    for key in ("tip_pos", "block_pos", "goal_pos"):
        moved[OBS_LAYOUT[key]] += shift
    np.testing.assert_allclose(task_features(moved), task_features(o), atol=1e-6)


def test_yaw_error_is_taken_modulo_pi() -> None:
    o = _obs(2).astype(np.float64)
    a, b = o.copy(), o.copy()
    yaw = o[OBS_LAYOUT["tip_yaw"]][0]
    b[OBS_LAYOUT["tip_yaw"]] = yaw - math.pi if yaw > 0 else yaw + math.pi  # jaws turned half a turn: same grasp
    np.testing.assert_allclose(task_features(a)[12], task_features(b)[12], atol=1e-6)
    assert -1.0 <= task_features(a)[12] < 1.0


def test_fine_channel_resolves_millimetres_near_the_tab() -> None:
    o = _obs(3).astype(np.float64)
    o[OBS_LAYOUT["block_rel"]] = [0.0, 0.0, 0.0]
    near = o.copy()
    near[OBS_LAYOUT["block_rel"]] = [0.001, 0.0, 0.0]
    df = task_features(near) - task_features(o)
    assert df[3] > 0.2  # fine channel: tanh(1 mm / 4 mm)
    assert df[0] == pytest.approx(0.02, abs=1e-6)  # coarse channel: 1 mm / 50 mm
