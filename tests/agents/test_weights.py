"""Agents load to act from plain weights and JSON: no pickle is read, no PyTorch imported, and the NumPy actor gives
SB3's deterministic actions; loads are cached per process but every call returns its own policy."""

from __future__ import annotations

import base64
import hashlib
import json
import os
import pickle
import shutil
import subprocess
import sys
import time
import zipfile
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from cosurgeon.agents import load_policy
from cosurgeon.agents.gail import GAILPolicy
from cosurgeon.agents.registry import PRETRAINED_DIR, SHIPPED
from cosurgeon.agents.weights import (
    ACTOR_JSON,
    ACTOR_NPZ,
    WEIGHTS_FORMAT,
    Actor,
    UnsafeCheckpointError,
    read_actor,
    write_actor,
)
from cosurgeon.errors import CosurgeonError

GAIL_SHIPPED = [n for n in SHIPPED if n != "maxent-irl"]


class _Payload:
    """Unpickling this runs ``os.mkdir(marker)``: the stand-in for a checkpoint author's code."""

    def __init__(self, marker: Path) -> None:
        self.marker = str(marker)

    def __reduce__(self) -> tuple[Any, tuple[str]]:
        return os.mkdir, (self.marker,)


def _copy_shipped(name: str, tmp_path: Path) -> Path:
    out = tmp_path / name
    shutil.copytree(PRETRAINED_DIR / name, out)
    return out


def _assert_refused_one_line(exc: pytest.ExceptionInfo[CosurgeonError], marker: Path) -> None:
    msg = str(exc.value)
    assert "\n" not in msg and len(msg) < 400, msg
    assert not marker.exists(), "the refusal ran the checkpoint's code"


def test_loading_to_act_imports_neither_torch_nor_sb3() -> None:
    code = (
        "import sys\n"
        "from cosurgeon.agents import SHIPPED, load_policy\n"
        "from cosurgeon.envs.peg_transfer import PegTransferEnv\n"
        "obs = PegTransferEnv(obstacle='physical', obs_version=2).reset(seed=0)[0]\n"
        "for name in SHIPPED:\n"
        "    p = load_policy(name)\n"
        "    p.reset()\n"
        "    assert p.act(obs).shape == (5,)\n"
        "print(sorted(m for m in ('torch', 'stable_baselines3') if m in sys.modules))\n"
    )
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, check=False)
    assert res.returncode == 0, res.stderr
    assert res.stdout.strip().splitlines()[-1] == "[]"


def test_shipped_agents_hold_plain_weights_only() -> None:
    for name in GAIL_SHIPPED:
        d = PRETRAINED_DIR / name
        assert json.loads((d / ACTOR_JSON).read_text())["format"] == WEIGHTS_FORMAT
        assert not list(d.glob("*.zip")) and not list(d.glob("*.pt")) and not list(d.glob("*.pkl"))


def test_a_checkpoint_with_only_an_sb3_zip_is_refused_without_running_its_code(tmp_path: Path) -> None:
    d = tmp_path / "foreign"
    d.mkdir()
    shutil.copy(PRETRAINED_DIR / "tgail" / "checkpoint.json", d)
    shutil.copy(PRETRAINED_DIR / "tgail" / "normalizer.json", d)
    marker = tmp_path / "pwned"
    payload = pickle.dumps(_Payload(marker))
    with zipfile.ZipFile(d / "policy.zip", "w") as z:  # laid out as SB3 writes it: a pickle inside the "data" JSON
        z.writestr("data", json.dumps({"policy_class": {":serialized:": base64.b64encode(payload).decode()}}))
        z.writestr("pytorch_variables.pth", payload)
    live = tmp_path / "live"
    pickle.loads(pickle.dumps(_Payload(live)))  # the payload is real: unpickling it runs code
    assert live.is_dir()

    with pytest.raises(UnsafeCheckpointError, match=r"python -m cosurgeon\.agents\.export") as exc:
        load_policy(d)
    _assert_refused_one_line(exc, marker)
    assert "policy.zip" in str(exc.value) and "trust" in str(exc.value)


def test_pickled_object_arrays_in_the_weights_are_refused_without_running_code(tmp_path: Path) -> None:
    d = _copy_shipped("tgail", tmp_path)
    marker = tmp_path / "pwned"
    with np.load(d / ACTOR_NPZ, allow_pickle=False) as z:
        arrays: dict[str, Any] = {k: z[k] for k in z.files}
    arrays["layer0.weight"] = np.array([_Payload(marker)], dtype=object)
    np.savez(d / ACTOR_NPZ, **arrays)  # allow_pickle defaults to True when saving
    with np.load(d / ACTOR_NPZ, allow_pickle=True) as z:  # the payload is real when pickles are allowed
        z["layer0.weight"]
    assert marker.is_dir()
    marker.rmdir()
    # Make the hash match, so that it is the pickle that is refused and not a mismatched file.
    record = json.loads((d / ACTOR_JSON).read_text())
    record["sha256"] = hashlib.sha256((d / ACTOR_NPZ).read_bytes()).hexdigest()
    (d / ACTOR_JSON).write_text(json.dumps(record))

    with pytest.raises(UnsafeCheckpointError, match="pickled object arrays") as exc:
        load_policy(d)
    _assert_refused_one_line(exc, marker)
    assert "python -m cosurgeon.agents.export" in str(exc.value)


def test_maxent_irl_weights_with_a_pickle_are_refused_without_running_code(tmp_path: Path) -> None:
    d = _copy_shipped("maxent-irl", tmp_path)
    marker = tmp_path / "pwned"
    with np.load(d / "policy.npz", allow_pickle=False) as z:
        arrays: dict[str, Any] = {k: z[k] for k in z.files}
    arrays["q_table"] = np.array([_Payload(marker)], dtype=object)
    np.savez(d / "policy.npz", **arrays)
    with pytest.raises(CosurgeonError, match=r"allow_pickle=False.*retrain") as exc:
        load_policy(d)
    _assert_refused_one_line(exc, marker)


def test_a_mismatched_or_unknown_weights_file_is_a_clear_error(tmp_path: Path) -> None:
    d = _copy_shipped("gail", tmp_path)
    record = json.loads((d / ACTOR_JSON).read_text())
    (d / ACTOR_JSON).write_text(json.dumps({**record, "version": 2}))
    with pytest.raises(CosurgeonError, match="version 2 is not"):
        load_policy(d)
    (d / ACTOR_JSON).write_text(json.dumps({**record, "sha256": "0" * 64}))
    with pytest.raises(CosurgeonError, match="SHA-256"):
        load_policy(d)
    (d / ACTOR_JSON).write_text(json.dumps({**record, "in_dim": 19}))
    with pytest.raises(CosurgeonError, match="does not fit"):
        load_policy(d)
    (d / ACTOR_JSON).unlink()
    with pytest.raises(CosurgeonError, match=r"actor\.json is missing"):
        load_policy(d)


def test_loads_are_cached_but_each_call_returns_its_own_policy() -> None:
    a, b = load_policy("tgail"), load_policy("tgail")
    assert isinstance(a, GAILPolicy) and isinstance(b, GAILPolicy)
    assert a is not b and a.actor is b.actor and a.normalizer is b.normalizer  # shared weights, read-only
    w = a.actor.layers[0][1]
    assert w is not None
    with pytest.raises(ValueError, match="read-only"):
        w[0, 0] = 1.0
    times = []
    for _ in range(50):
        t0 = time.perf_counter()
        load_policy("tgail")
        times.append(time.perf_counter() - t0)
    assert float(np.median(times)) < 2e-3, np.median(times)  # microseconds on an idle core; loose for shared CI


def test_a_rewritten_checkpoint_is_read_again(tmp_path: Path) -> None:
    d = _copy_shipped("tgail", tmp_path)
    obs = np.random.default_rng(0).normal(0, 0.05, 19).astype(np.float32)
    first = load_policy(d)
    assert isinstance(first, GAILPolicy)
    layers = [(k, None if w is None else 0.5 * w, b) for k, w, b in first.actor.layers]
    write_actor(d, Actor(tuple(layers), first.actor.log_std), algo="tgail", source="test")
    second = load_policy(d)
    assert isinstance(second, GAILPolicy) and second.actor is not first.actor
    assert not np.allclose(first.act(obs), second.act(obs))
    assert read_actor(d) is second.actor


def test_numpy_actor_gives_the_sb3_models_actions(tmp_path: Path) -> None:
    """The weights exported from an SB3 zip act as ``PPO.load`` of that zip does, to 1e-6, on 400 observations."""
    pytest.importorskip("stable_baselines3")
    import gymnasium as gym
    import torch
    from stable_baselines3 import PPO

    from cosurgeon.agents.export import export_checkpoint, main

    class Box19(gym.Env[Any, Any]):
        observation_space = gym.spaces.Box(-np.inf, np.inf, (19,), np.float32)
        action_space = gym.spaces.Box(-1.0, 1.0, (5,), np.float32)

    model = PPO("MlpPolicy", Box19(), policy_kwargs={"net_arch": [128, 128], "log_std_init": -1.2}, device="cpu")
    gen = torch.Generator().manual_seed(0)
    with torch.no_grad():  # weights away from the fresh initialisation (zero biases, a near-zero action head)
        for p in model.policy.parameters():
            p.add_(0.05 * torch.randn(p.shape, generator=gen))
    d = tmp_path / "run"
    d.mkdir()
    model.save(d / "policy.zip")
    rng = np.random.default_rng(1)
    norm = {"kind": "raw", "mean": rng.normal(0, 0.05, 19).tolist(), "std": rng.uniform(0.01, 0.1, 19).tolist()}
    (d / "normalizer.json").write_text(json.dumps(norm))
    (d / "checkpoint.json").write_text(json.dumps({"algo": "gail", "config": {"variant": "gail"}}))
    with pytest.raises(UnsafeCheckpointError):
        load_policy(d)
    assert main([str(d)]) == 0 and main([str(tmp_path)]) == 1  # the second has no zip: a one-line error, status 1
    assert export_checkpoint(d) == d / ACTOR_JSON

    policy = load_policy(d)
    ref_model = PPO.load(d / "policy.zip", device="cpu")
    obs = rng.normal(norm["mean"], np.asarray(norm["std"]) * 2, (400, 19)).astype(np.float32)
    ours = np.array([policy.act(o) for o in obs])
    x = (obs - np.float32(norm["mean"])) / np.float32(norm["std"])
    with torch.no_grad():
        mean = ref_model.policy.get_distribution(torch.as_tensor(x)).distribution.mean.numpy()  # type: ignore[union-attr]
    predicted, _ = ref_model.predict(x, deterministic=True)
    assert float(np.mean(np.abs(mean) < 1.0)) > 0.5 and float(np.std(mean)) > 0.1  # varied, mostly unclipped
    np.testing.assert_allclose(ours, np.clip(mean, -1, 1), rtol=0, atol=1e-6)
    np.testing.assert_allclose(ours, predicted, rtol=0, atol=1e-6)
    assert isinstance(policy, GAILPolicy) and policy.actor.log_std is not None
    np.testing.assert_allclose(policy.actor.log_std, ref_model.policy.log_std.detach().numpy(), atol=0)
