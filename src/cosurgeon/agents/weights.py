"""Plain-weights policy files: what a GAIL-family agent needs to act, readable without running code.

SB3's ``policy.zip`` is partly a pickle, so loading it can run code from whoever wrote it. An agent that is loaded to
act (a shipped one, or whatever :func:`~cosurgeon.agents.load_policy` opens) is therefore read from two plain files
in its checkpoint directory instead, and ``policy.zip``/``model.zip`` serve only ``cosurgeon train --resume``:

- ``actor.npz``: the actor's arrays, read with ``np.load(..., allow_pickle=False)`` (an object array is refused);
- ``actor.json``: ``{"format": "cosurgeon.policy_weights", "version": 1, ...}``, the layer list that says how the
  arrays chain into the deterministic action mean, the input and output sizes, and the SHA-256 of ``actor.npz``.

The actor is SB3's ``MlpPolicy`` mean path: ``policy_net`` (linear layers with tanh or ReLU between them) followed by
``action_net`` (linear). ``act`` clips the mean to [-1, 1], as SB3's deterministic ``predict`` does for a [-1, 1] box.
``log_std`` (the Gaussian's state-independent log standard deviation) is kept for completeness; acting does not use it.

This module imports neither PyTorch nor Stable-Baselines3, except :func:`actor_from_sb3`, which reads the weights out
of an SB3 model already in memory (your own training run, or :mod:`cosurgeon.agents.export`).
"""

from __future__ import annotations

import functools
import hashlib
import io
import json
import os
import zipfile
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from cosurgeon.errors import CosurgeonError, require

if TYPE_CHECKING:
    from stable_baselines3 import PPO

__all__ = [
    "ACTOR_JSON",
    "ACTOR_NPZ",
    "WEIGHTS_FORMAT",
    "WEIGHTS_VERSION",
    "Actor",
    "UnsafeCheckpointError",
    "actor_from_sb3",
    "file_stamp",
    "read_actor",
    "write_actor",
]

WEIGHTS_FORMAT = "cosurgeon.policy_weights"
WEIGHTS_VERSION = 1
ACTOR_NPZ, ACTOR_JSON = "actor.npz", "actor.json"
_ACTIVATIONS = ("tanh", "relu")
#: The command that converts a trusted run's SB3 zip into plain weights (named in the error messages).
EXPORT_COMMAND = "python -m cosurgeon.agents.export"


class UnsafeCheckpointError(CosurgeonError):
    """A checkpoint that could only be loaded by unpickling (running code from its author); it is not loaded."""


Layer = tuple[str, NDArray[np.float64] | None, NDArray[np.float64] | None]


@dataclass(frozen=True, eq=False)
class Actor:
    """The actor MLP as NumPy arrays: ``(kind, weight, bias)`` layers, ``kind`` one of linear, tanh, relu.

    The arrays are read-only, so one loaded :class:`Actor` can be shared by every policy object made from it.
    """

    layers: tuple[Layer, ...]
    log_std: NDArray[np.float64] | None = None

    def __post_init__(self) -> None:
        for _, w, b in self.layers:
            for a in (w, b):
                if a is not None:
                    a.flags.writeable = False
        if self.log_std is not None:
            self.log_std.flags.writeable = False

    @property
    def in_dim(self) -> int:
        """Size of the (normalised) input."""
        w = next(w for k, w, _ in self.layers if k == "linear")
        assert w is not None
        return int(w.shape[1])

    @property
    def out_dim(self) -> int:
        """Size of the action."""
        w = next(w for k, w, _ in reversed(self.layers) if k == "linear")
        assert w is not None
        return int(w.shape[0])

    def mean(self, x: NDArray[np.floating]) -> NDArray[np.float64]:
        """The Gaussian's mean (the deterministic action before clipping) for an input (in_dim,) or (N, in_dim)."""
        h: NDArray[np.float64] = np.asarray(x).astype(np.float64)
        for kind, w, b in self.layers:
            if kind == "linear":
                assert w is not None and b is not None
                h = h @ w.T + b
            elif kind == "tanh":
                h = np.tanh(h)
            else:
                h = np.maximum(h, 0.0)
        return h


def actor_from_sb3(model: PPO) -> Actor:
    """The mean path of an SB3 PPO ``MlpPolicy`` already in memory (imports PyTorch; SB3 itself is not imported here).

    Raises:
        CosurgeonError: the policy has parts other than a flatten extractor, linear layers, tanh and ReLU.
    """
    torch = require("torch", "learn", what="reading an SB3 model's weights")

    pol = model.policy
    extractor = getattr(pol, "pi_features_extractor", pol.features_extractor)
    if type(extractor).__name__ != "FlattenExtractor" or getattr(pol, "squash_output", False):
        raise CosurgeonError(f"the policy's {type(extractor).__name__} cannot be exported as plain weights")
    layers: list[Layer] = []
    for m in [*pol.mlp_extractor.policy_net, pol.action_net]:
        if isinstance(m, torch.nn.Linear):
            w, b = (p.detach().double().numpy().copy() for p in (m.weight, m.bias))
            layers.append(("linear", w, b))
        elif isinstance(m, torch.nn.Tanh):
            layers.append(("tanh", None, None))
        elif isinstance(m, torch.nn.ReLU):
            layers.append(("relu", None, None))
        else:
            raise CosurgeonError(f"the policy's {type(m).__name__} layer cannot be exported as plain weights")
    log_std = getattr(pol, "log_std", None)
    return Actor(tuple(layers), None if log_std is None else log_std.detach().double().numpy().copy())


def _sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def write_actor(directory: Path, actor: Actor, **extra: Any) -> Path:
    """Write ``actor.npz`` and ``actor.json`` into ``directory`` (each atomically; the JSON last).

    The arrays are stored as float32: the SB3 parameters are float32, so this is an exact copy of them.

    Args:
        directory: the checkpoint directory.
        actor: the weights.
        extra: more JSON-ready fields for ``actor.json`` (e.g. ``algo``, ``source``).

    Returns:
        The path of ``actor.json``.
    """
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    arrays: dict[str, NDArray[np.float32]] = {}
    spec: list[dict[str, str]] = []
    for i, (kind, w, b) in enumerate(actor.layers):
        if kind == "linear":
            assert w is not None and b is not None
            arrays[f"layer{i}.weight"], arrays[f"layer{i}.bias"] = w.astype(np.float32), b.astype(np.float32)
            spec.append({"kind": "linear", "weight": f"layer{i}.weight", "bias": f"layer{i}.bias"})
        else:
            spec.append({"kind": kind})
    if actor.log_std is not None:
        arrays["log_std"] = actor.log_std.astype(np.float32)
    npz, tmp = directory / ACTOR_NPZ, directory / (ACTOR_NPZ + ".tmp")
    with open(tmp, "wb") as f:
        np.savez(f, allow_pickle=False, **arrays)
    os.replace(tmp, npz)
    record = {
        "format": WEIGHTS_FORMAT,
        "version": WEIGHTS_VERSION,
        **extra,
        "weights": ACTOR_NPZ,
        "sha256": _sha256(npz),
        "layers": spec,
        "log_std": "log_std" if actor.log_std is not None else None,
        "in_dim": actor.in_dim,
        "out_dim": actor.out_dim,
        "action_clip": [-1.0, 1.0],
    }
    js, tmp = directory / ACTOR_JSON, directory / (ACTOR_JSON + ".tmp")
    tmp.write_text(json.dumps(record, indent=2) + "\n")
    os.replace(tmp, js)
    return js


def _one_line(exc: BaseException) -> str:
    return " ".join(str(exc).split())


def _fix(directory: Path) -> str:
    return f"if it comes from a training run you trust, convert it with `{EXPORT_COMMAND} {directory}`, or retrain"


def file_stamp(path: str | Path) -> tuple[int, int, int]:
    """``(inode, mtime_ns, size)`` of a file: the version key of the per-process load caches. The inode changes
    when a file is replaced atomically, even within the file system's timestamp resolution."""
    st = os.stat(path)
    return st.st_ino, st.st_mtime_ns, st.st_size


def read_actor(directory: str | Path) -> Actor:
    """The actor of a checkpoint directory (``actor.json`` + ``actor.npz``).

    Cached per process on the directory and the files' versions (:func:`file_stamp`): a second call costs a few
    microseconds and returns the same read-only :class:`Actor`; a rewritten file is read again.

    Raises:
        UnsafeCheckpointError: only an SB3 zip is there, or ``actor.npz`` holds pickled (object) arrays.
        CosurgeonError: the files are missing, of another format or version, or inconsistent.
    """
    d = os.path.abspath(directory)
    try:
        stamps = (file_stamp(os.path.join(d, ACTOR_JSON)), file_stamp(os.path.join(d, ACTOR_NPZ)))
    except (FileNotFoundError, NotADirectoryError) as exc:
        missing = Path(str(exc.filename)).name
        zips = [z for z in ("policy.zip", "model.zip") if os.path.isfile(os.path.join(d, z))]
        if zips:
            raise UnsafeCheckpointError(
                f"{d}: {missing} is missing and {zips[0]} (SB3, pickled: loading it can run code) is not loaded to "
                f"act; {_fix(Path(d))}"
            ) from None
        raise CosurgeonError(f"checkpoint {d} is incomplete: {missing} is missing; {_fix(Path(d))}") from None
    return _read_actor_cached(d, stamps)


@functools.lru_cache(maxsize=64)
def _read_actor_cached(directory: str, stamps: tuple[tuple[int, int, int], ...]) -> Actor:
    d = Path(directory)
    js, npz = d / ACTOR_JSON, d / ACTOR_NPZ
    try:
        record = json.loads(js.read_text())
        if not isinstance(record, dict):
            raise ValueError("not a JSON object")
    except (OSError, ValueError) as exc:
        raise CosurgeonError(f"{js} is corrupt ({_one_line(exc)}); {_fix(d)}") from None
    if record.get("format") != WEIGHTS_FORMAT or record.get("version") != WEIGHTS_VERSION:
        raise CosurgeonError(
            f"{js}: format {record.get('format')!r} version {record.get('version')!r} is not "
            f"{WEIGHTS_FORMAT!r} version {WEIGHTS_VERSION}; {_fix(d)}"
        )
    data = npz.read_bytes()
    if record.get("sha256") != hashlib.sha256(data).hexdigest():
        raise CosurgeonError(f"{npz} does not match the SHA-256 in {js.name} (files of two runs?); {_fix(d)}")
    try:
        with np.load(io.BytesIO(data), allow_pickle=False) as z:  # the bytes that were hashed
            arrays = {k: np.array(z[k]) for k in z.files}
    except ValueError as exc:
        if "allow_pickle" in str(exc) or "Object arrays" in str(exc):
            raise UnsafeCheckpointError(
                f"{npz} holds pickled object arrays, which are not loaded (unpickling runs code); {_fix(d)}"
            ) from None
        raise CosurgeonError(f"{npz} is corrupt ({_one_line(exc)}); {_fix(d)}") from None
    except (OSError, EOFError, zipfile.BadZipFile) as exc:
        raise CosurgeonError(f"{npz} is corrupt ({type(exc).__name__}: {_one_line(exc)}); {_fix(d)}") from None
    try:
        actor = _build(record, arrays)
    except (KeyError, TypeError, ValueError) as exc:
        raise CosurgeonError(
            f"{js} does not fit {npz.name} ({type(exc).__name__}: {_one_line(exc)}); {_fix(d)}"
        ) from None
    return actor


def _float_array(arrays: dict[str, NDArray[Any]], key: str, ndim: int) -> NDArray[np.float64]:
    a = arrays[key]
    if a.dtype.kind != "f" or a.ndim != ndim or not np.all(np.isfinite(a)):
        raise ValueError(f"{key} must be a finite {ndim}-D float array, got {a.dtype} {a.shape}")
    return np.ascontiguousarray(a, dtype=np.float64)


def _build(record: dict[str, Any], arrays: dict[str, NDArray[Any]]) -> Actor:
    layers: list[Layer] = []
    width: int | None = None
    for spec in record["layers"]:
        kind = spec["kind"]
        if kind == "linear":
            w, b = _float_array(arrays, spec["weight"], 2), _float_array(arrays, spec["bias"], 1)
            if b.shape[0] != w.shape[0] or (width is not None and w.shape[1] != width):
                raise ValueError(f"layer {spec['weight']} of shape {w.shape} does not chain")
            width = int(w.shape[0])
            layers.append(("linear", w, b))
        elif kind in _ACTIVATIONS:
            layers.append((kind, None, None))
        else:
            raise ValueError(f"unknown layer kind {kind!r}")
    if not layers or layers[-1][0] != "linear":
        raise ValueError("the last layer must be linear (the action head)")
    key = record.get("log_std")
    actor = Actor(tuple(layers), _float_array(arrays, key, 1) if key else None)
    if actor.in_dim != record["in_dim"] or actor.out_dim != record["out_dim"]:
        raise ValueError(f"sizes {actor.in_dim} -> {actor.out_dim} are not {record['in_dim']} -> {record['out_dim']}")
    return actor
