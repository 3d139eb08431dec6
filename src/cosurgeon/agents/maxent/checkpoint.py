"""The EG MaxEnt IRL checkpoint: plain JSON and a NumPy archive, read without running code.

A checkpoint directory holds:

- ``checkpoint.json``: the run record (:func:`cosurgeon.provenance.run_record`) with ``format`` =
  :data:`CHECKPOINT_FORMAT`, the config, the training curve, the key poses and the action names;
- ``policy.npz``: the q-table, the reward weights, the grid and the grasp and place cells, read with
  ``allow_pickle=False`` (an object array, which would be a pickle, is refused).
"""

from __future__ import annotations

import dataclasses
import json
import zipfile
from collections.abc import Callable
from pathlib import Path
from typing import Protocol, TypeVar

import numpy as np
from numpy.typing import NDArray

from cosurgeon.agents.maxent.config import MaxEntIRLConfig
from cosurgeon.agents.maxent.poses import KeyPoses
from cosurgeon.envs.grid import ACTIONS, GridSpec, PegTransferMDP
from cosurgeon.errors import ConfigError
from cosurgeon.provenance import run_record, write_json

__all__ = ["CHECKPOINT_FORMAT", "QTableAgent", "read_checkpoint", "save_checkpoint"]

#: Version tag of the checkpoint written by :func:`save_checkpoint` (``format`` in ``checkpoint.json``).
CHECKPOINT_FORMAT = "cosurgeon.maxent-irl/1"
_JSON, _NPZ = "checkpoint.json", "policy.npz"
_FIX = "retrain with `cosurgeon train maxent-irl` or point to a directory that holds a MaxEnt IRL checkpoint"


class QTableAgent(Protocol):
    """What a checkpoint holds: the fields of :class:`~cosurgeon.agents.maxent.policy.MaxEntIRLPolicy` that
    :func:`save_checkpoint` writes and :func:`read_checkpoint` builds an agent from (this module does not import the
    policy, which imports it)."""

    mdp: PegTransferMDP
    q_table: NDArray[np.float64]
    """(S, A) q-table."""
    theta: NDArray[np.float64]
    """(K,) reward weights."""
    key_poses: KeyPoses
    config: MaxEntIRLConfig
    seed: int | None
    curve: list[dict[str, float]]
    train_time_s: float | None
    """Training time [s]."""
    horizon: int | None
    n_demos: int | None


AgentT = TypeVar("AgentT", bound=QTableAgent)


def save_checkpoint(policy: QTableAgent, directory: str | Path) -> Path:
    """Write ``checkpoint.json`` (provenance, config, training curve) and ``policy.npz`` (q-table, reward, grid).

    Returns:
        The directory.
    """
    out = Path(directory)
    out.mkdir(parents=True, exist_ok=True)
    kp, grid = policy.key_poses, policy.mdp.grid
    np.savez(
        out / _NPZ,
        q_table=policy.q_table,
        theta=policy.theta,
        grid_low=np.array(grid.low),
        grid_high=np.array(grid.high),
        grid_shape=np.array(grid.shape),
        grasp_cell=np.array(policy.mdp.grasp_cell),
        place_cell=np.array(policy.mdp.place_cell),
        grasp_tip=np.array(kp.grasp_tip),
        release_tip=np.array(kp.release_tip),
        grasp_offset=np.array(kp.grasp_offset),
        release_height=np.array(kp.release_height),
    )
    record = run_record(
        "train maxent-irl",
        dataclasses.asdict(policy.config),
        policy.seed,
        algo="maxent-irl",
        format=CHECKPOINT_FORMAT,
        curve=policy.curve,
        train_time_s=policy.train_time_s,
        horizon=policy.horizon,
        n_demos=policy.n_demos,
        n_states=policy.mdp.n_states,
        key_poses=dataclasses.asdict(policy.key_poses),
        actions=list(ACTIONS),
        files={"policy": _NPZ},
    )
    write_json(out / _JSON, record)
    return out


def read_checkpoint(directory: str | Path, agent: Callable[..., AgentT]) -> AgentT:
    """Restore an agent written by :func:`save_checkpoint`: ``agent`` (the class
    :class:`~cosurgeon.agents.maxent.policy.MaxEntIRLPolicy`) is called with the fields of :class:`QTableAgent`
    (``mdp, q_table, theta, key_poses, config`` and the rest by keyword).

    Raises:
        ConfigError: ``checkpoint.json`` or ``policy.npz`` is missing, unreadable, of another format or inconsistent
            (one line that names the file and how to fix it).
    """
    d = Path(directory)
    jpath, npath = d / _JSON, d / _NPZ
    for p in (jpath, npath):
        if not p.is_file():
            raise ConfigError(f"{p}: missing; {_FIX}")
    try:
        record = json.loads(jpath.read_text())
        fmt = record.get("format")
        config = MaxEntIRLConfig.from_dict(record["config"]) if fmt == CHECKPOINT_FORMAT else None
    except (OSError, ValueError, KeyError, TypeError, AttributeError) as exc:
        raise ConfigError(f"{jpath}: corrupt checkpoint ({exc}); {_FIX}") from None
    if config is None:
        raise ConfigError(f"{jpath}: corrupt checkpoint (format {fmt!r} is not {CHECKPOINT_FORMAT}); {_FIX}")
    try:
        with np.load(npath, allow_pickle=False) as z:  # an object array (a pickle) is refused
            shape = tuple(int(v) for v in z["grid_shape"])
            grid = GridSpec(
                tuple(float(v) for v in z["grid_low"]),  # type: ignore[arg-type]
                tuple(float(v) for v in z["grid_high"]),  # type: ignore[arg-type]
                shape,  # type: ignore[arg-type]
            )
            mdp = PegTransferMDP(grid, int(z["grasp_cell"]), int(z["place_cell"]))
            kp = KeyPoses(
                tuple(float(v) for v in z["grasp_tip"]),  # type: ignore[arg-type]
                tuple(float(v) for v in z["release_tip"]),  # type: ignore[arg-type]
                tuple(float(v) for v in z["grasp_offset"]),  # type: ignore[arg-type]
                float(z["release_height"]),
            )
            q, theta = np.array(z["q_table"]), np.array(z["theta"])
        return agent(
            mdp,
            q,
            theta,
            kp,
            config,
            seed=record.get("seed"),
            curve=list(record.get("curve", [])),
            train_time_s=record.get("train_time_s"),
            horizon=record.get("horizon"),
            n_demos=record.get("n_demos"),
        )
    except (OSError, ValueError, KeyError, TypeError, EOFError, zipfile.BadZipFile) as exc:
        raise ConfigError(f"{npath}: corrupt checkpoint ({exc}); {_FIX}") from None
