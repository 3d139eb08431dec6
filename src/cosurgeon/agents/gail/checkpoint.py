"""The trained agent and the training checkpoint: :class:`GAILPolicy` (acts from plain weights), the checkpoint
format (:data:`CHECKPOINT_FORMAT`), :class:`TrainingState` and :func:`write_checkpoint`."""

from __future__ import annotations

import functools
import json
import math
import os
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from cosurgeon.agents.gail.config import GAILConfig
from cosurgeon.agents.gail.discriminator import Discriminator
from cosurgeon.agents.gail.lazy import torch as _torch
from cosurgeon.agents.gail.normalizer import ObsNormalizer
from cosurgeon.agents.gail.starts import StartStates
from cosurgeon.agents.weights import Actor, actor_from_sb3, file_stamp, read_actor
from cosurgeon.envs.observation import OBS_DIM, extend_observation, obstacle_descriptor
from cosurgeon.errors import CosurgeonError
from cosurgeon.provenance import run_record, write_json

if TYPE_CHECKING:
    from stable_baselines3 import PPO

__all__ = [
    "CHECKPOINT_FORMAT",
    "GAILPolicy",
    "TrainingState",
    "check_checkpoint_format",
    "read_training_state",
    "write_checkpoint",
]


class GAILPolicy:
    """A trained GAIL-family agent behind the :class:`~cosurgeon.agents.policy.Policy` protocol (deterministic).

    It acts from plain weights (:class:`~cosurgeon.agents.weights.Actor`): the PPO actor's mean path in NumPy. Build
    one from an SB3 model in memory with :meth:`from_model`, or read a checkpoint with :meth:`load`, which touches
    neither PyTorch nor SB3's pickled zip.
    """

    algo = "gail"
    stateless = True  # act() depends on the observation only: shared control may reuse it for rollouts

    def __init__(
        self, actor: Actor, normalizer: ObsNormalizer, name: str = "gail", rate: dict[str, Any] | None = None
    ) -> None:
        if actor.in_dim != normalizer.dim:
            raise CosurgeonError(f"the actor takes {actor.in_dim} inputs but the normalizer gives {normalizer.dim}")
        self.actor, self.normalizer, self.name = actor, normalizer, name
        #: The rate the agent was trained at, as ``PegTransferEnv`` arguments: ``{}`` for the paper's env (one
        #: 10 Hz step per action), or ``{"control_dt": 0.02, "decision_ticks": 5}`` for the loop's rate
        #: (:data:`cosurgeon.data.demos.RATES`). The generalisation test runs the agent at it, and the shared-control
        #: loop holds its actions for ``decision_ticks`` ticks (:func:`cosurgeon.agents.registry.shared_control_agent`).
        self.rate: dict[str, Any] = dict(rate or {})
        #: 2 for an obstacle-aware agent (it reads the obstacle part of version 2 observations), else 1.
        self.obs_version = normalizer.obs_version
        self._scene: NDArray[np.float32] | None = None

    def set_scene(self, obstacle: str, pose: tuple[ArrayLike, float] | None) -> None:
        """Tell an obstacle-aware agent (``obs_version == 2``) where the obstacle stands, for the version 1 (19,)
        observations of the shared-control loop and its planner; it appends them to each one. No effect otherwise.

        Args:
            obstacle: ``"none"``, ``"visual"`` or ``"physical"``. pose: (base centre (3,) [m], yaw [rad]) or None.
        """
        if self.obs_version == 2:
            self._scene = obstacle_descriptor(obstacle, pose)

    @classmethod
    def from_model(cls, model: PPO, normalizer: ObsNormalizer, name: str = "gail") -> GAILPolicy:
        """The agent of an SB3 PPO model in memory (a copy of its weights; imports PyTorch)."""
        return cls(actor_from_sb3(model), normalizer, name)

    def reset(self) -> None:
        """No per-episode state."""

    def act(self, obs: NDArray[np.floating]) -> NDArray[np.float32]:
        """Deterministic action (the policy mean), clipped to [-1, 1].

        The actor network is evaluated in NumPy, in float64, from the float32 weights: for one observation that is
        tens of microseconds, against about a millisecond through PyTorch when other processes share the cores.
        """
        if self.obs_version == 2 and np.shape(obs)[-1] == OBS_DIM:
            if self._scene is None:
                raise CosurgeonError(
                    f"the obstacle-aware agent {self.name!r} got a 19-D observation and no scene: give it version 2 "
                    "observations (PegTransferEnv(obs_version=2)) or call set_scene(obstacle, pose) first"
                )
            obs = extend_observation(obs, self._scene)
        return self.actor.mean(self.normalizer(obs)).clip(-1.0, 1.0).astype(np.float32)  # = np.clip

    @classmethod
    def load(cls, directory: Path) -> GAILPolicy:
        """Load the agent from a checkpoint directory: ``actor.json``/``actor.npz`` (plain weights, see
        :mod:`cosurgeon.agents.weights`), ``normalizer.json`` and ``checkpoint.json``.

        SB3's ``policy.zip``/``model.zip`` are never read here: unpickling them could run code. The files are read
        once per process (cached on their inode, mtime and size); every call returns a new policy object.

        Raises:
            UnsafeCheckpointError: the directory has only SB3's zip, or the weights hold pickled objects.
            CosurgeonError: a file is missing or corrupt, or ``checkpoint.json`` is of another format than
                :data:`CHECKPOINT_FORMAT`.
        """
        actor = read_actor(directory)
        d = os.path.abspath(directory)
        try:
            stamps = tuple(file_stamp(os.path.join(d, f)) for f in ("normalizer.json", "checkpoint.json"))
        except FileNotFoundError as exc:
            raise CosurgeonError(f"checkpoint {d} is incomplete: {Path(str(exc.filename)).name} is missing") from None
        normalizer, name, rate = _read_gail_json(d, stamps)
        return cls(actor, normalizer, name, dict(rate))


@functools.lru_cache(maxsize=64)
def _read_gail_json(
    directory: str, stamps: tuple[tuple[int, int, int], ...]
) -> tuple[ObsNormalizer, str, tuple[tuple[str, Any], ...]]:
    """(normalizer, variant name, trained rate) of a checkpoint directory; ``stamps`` keys the cache on the files'
    versions."""
    d = Path(directory)
    try:
        normalizer = ObsNormalizer.from_json(json.loads((d / "normalizer.json").read_text()))
        normalizer.mean.flags.writeable = False
        normalizer.std.flags.writeable = False
        meta = json.loads((d / "checkpoint.json").read_text())
        fmt = meta.get("format")
        name = str(meta.get("config", {}).get("variant", meta.get("algo", "gail")))
        env = meta.get("env") or {}
        rate = tuple((k, env[k]) for k in ("control_dt", "decision_ticks") if env.get(k) is not None)
    except (OSError, ValueError, KeyError, TypeError, AttributeError) as exc:
        raise CosurgeonError(f"checkpoint {d} is corrupt ({type(exc).__name__}: {exc})") from None
    check_checkpoint_format({"format": fmt}, d / "checkpoint.json")
    return normalizer, name, rate


#: Version tag of the training checkpoint that :func:`train_gail` writes (``format`` in ``checkpoint.json`` and
#: ``state.json``). Checkpoints written before the tag existed have no ``format`` and the same layout; they load.
CHECKPOINT_FORMAT = "cosurgeon.gail/1"


def check_checkpoint_format(record: dict[str, Any], path: str | Path) -> None:
    """Refuse a ``checkpoint.json`` or ``state.json`` of another format than :data:`CHECKPOINT_FORMAT`.

    Raises:
        CosurgeonError: one line naming the file, its format, the one read here and the fix.
    """
    fmt = record.get("format")
    if fmt is not None and fmt != CHECKPOINT_FORMAT:
        raise CosurgeonError(
            f"{path}: checkpoint format {fmt!r} is not {CHECKPOINT_FORMAT!r}, the one this cosurgeon reads; use the "
            "cosurgeon version that wrote it, or retrain with `cosurgeon train` into a new --out"
        )


@dataclass
class TrainingState:
    """Where a :func:`train_gail` run stands; ``state.json`` holds it between runs (``--resume``)."""

    iteration: int = 0
    """Iterations done (one rollout, PPO update and discriminator update each)."""
    curve: list[dict[str, Any]] = field(default_factory=list)
    """One row per evaluation."""
    best_score: float = -math.inf
    """Random-start success of the kept policy."""
    bc_loss: float = math.nan
    """Final behaviour-cloning loss of the initialisation (NaN when resumed)."""
    elapsed_before: float = 0.0
    """Training seconds of earlier runs of the same checkpoint."""

    def to_json(self, selector: StartStates, elapsed: float) -> dict[str, Any]:
        """The content of ``state.json``."""
        return {
            "format": CHECKPOINT_FORMAT,
            "iteration": self.iteration,
            "curve": self.curve,
            "selector": selector.state_dict(),
            "elapsed_s": elapsed,
            "best_score": self.best_score,
        }

    @classmethod
    def from_json(cls, state: dict[str, Any]) -> TrainingState:
        """Inverse of :meth:`to_json` (the selector's part is restored by its ``load_state_dict``)."""
        return cls(
            iteration=int(state["iteration"]),
            curve=state["curve"],
            best_score=float(state.get("best_score", -math.inf)),
            elapsed_before=float(state.get("elapsed_s", 0.0)),
        )


def _read_record(path: Path) -> dict[str, Any]:
    try:
        record = json.loads(path.read_text())
    except (OSError, ValueError) as exc:
        raise CosurgeonError(f"{path} is corrupt ({exc}); retrain with `cosurgeon train` into a new --out") from None
    if not isinstance(record, dict):
        raise CosurgeonError(f"{path} is corrupt (not a JSON object); retrain with `cosurgeon train` into a new --out")
    return record


def read_training_state(out: Path) -> dict[str, Any] | None:
    """``state.json`` of a checkpoint that ``--resume`` can continue (it and ``model.zip`` exist), else None.

    Raises:
        CosurgeonError: ``state.json`` or ``checkpoint.json`` is unreadable or of another format.
    """
    state_file, meta_file = out / "state.json", out / "checkpoint.json"
    if not (state_file.is_file() and (out / "model.zip").is_file()):
        return None
    state = _read_record(state_file)
    check_checkpoint_format(state, state_file)
    if meta_file.is_file():
        check_checkpoint_format(_read_record(meta_file), meta_file)
    return state


def write_checkpoint(
    out: Path,
    *,
    model: PPO,
    disc: Discriminator,
    normalizer: ObsNormalizer,
    selector: StartStates,
    state: TrainingState,
    config: GAILConfig,
    seed: int,
    env_kwargs: dict[str, Any],
    n_demos: int,
    elapsed: float,
    final: bool,
) -> None:
    """Write the training checkpoint: ``model.zip`` and ``discriminator.pt`` (for ``--resume``), ``normalizer.json``,
    ``state.json`` and ``checkpoint.json`` (the run record, tagged :data:`CHECKPOINT_FORMAT`). ``model`` is the SB3
    PPO model (Any: SB3 is imported lazily)."""
    torch = _torch()
    rollout_size = config.n_envs * config.n_steps
    model.save(out / "model.zip")
    torch.save(disc.net.state_dict(), out / "discriminator.pt")
    write_json(out / "normalizer.json", normalizer.to_json())
    write_json(out / "state.json", state.to_json(selector, elapsed))
    write_json(
        out / "checkpoint.json",
        run_record(
            f"train {config.variant}",
            asdict(config),
            seed,
            format=CHECKPOINT_FORMAT,
            algo=config.variant,
            env=env_kwargs,
            curve=state.curve,
            iterations=state.iteration,
            timesteps=state.iteration * rollout_size,
            train_seconds=elapsed,
            final=final,
            bc_loss=state.bc_loss,
            best_score=state.best_score,
            agent="actor.npz: " + ("best evaluated policy" if config.select_best else "final policy"),
            demos=n_demos,
        ),
    )
