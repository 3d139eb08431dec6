"""Expert demonstrations, stored as Minari datasets (the Farama standard for offline datasets).

Layout of a demonstration directory ``OUT`` (what ``cosurgeon demos record --out OUT`` writes):

- ``OUT/data/``: a Minari dataset (HDF5 backend), openable with ``minari.MinariDataset("OUT/data")``. It holds
  observations (T+1, 19), actions (T, 5), rewards, terminations and truncations per episode, and the env spec of
  ``cosurgeon/PegTransfer-v0`` with its keyword arguments.
- ``OUT/demos.json``: cosurgeon's sidecar, ``{"format": "cosurgeon-demos", "format_version": 1, ...}``, with the run
  record (config, seed, package versions) and, per episode, the reset seed, the start-state options and the outcome.

Minari keeps its datasets under one root folder (``MINARI_DATASETS_PATH``). The recorder builds the dataset under a
temporary root next to ``OUT`` and moves it into place, so that a demonstration set is a plain folder that can be
copied, versioned and passed by path.
"""

from __future__ import annotations

import json
import os
import shutil
import tempfile
import warnings
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import gymnasium as gym
import numpy as np
from numpy.typing import NDArray

from cosurgeon.errors import CosurgeonError, require
from cosurgeon.provenance import run_record, write_json

if TYPE_CHECKING:
    from minari.data_collector.episode_buffer import EpisodeBuffer

__all__ = [
    "DEFAULT_START",
    "DEMOS_FORMAT",
    "DEMOS_FORMAT_VERSION",
    "RATES",
    "DemoFileError",
    "Trajectory",
    "demos_env_kwargs",
    "load_demos",
    "record_demos",
    "write_demos",
]

DEMOS_FORMAT = "cosurgeon-demos"
DEMOS_FORMAT_VERSION = 1
#: The shared start of the default demonstrations [m, rad]: in front of the board centre, jaws open.
DEFAULT_START: dict[str, Any] = {"tip_pos": [0.0, -0.03, 0.06], "tip_yaw": 0.0}


class DemoFileError(CosurgeonError):
    """A demonstration set is missing, corrupt or of an unknown format version."""


@dataclass
class Trajectory:
    """One demonstration episode."""

    observations: NDArray[np.float32]  # (T + 1, 19)
    actions: NDArray[np.float32]  # (T, 5)
    rewards: NDArray[np.float64]  # (T,)
    success: bool
    seed: int | None = None
    options: dict[str, Any] = field(default_factory=dict)

    def __len__(self) -> int:
        return int(self.actions.shape[0])


def _minari() -> Any:
    return require("minari", "learn", what="demonstration datasets")


@contextmanager
def _minari_root(path: Path) -> Iterator[None]:
    old = os.environ.get("MINARI_DATASETS_PATH")
    os.environ["MINARI_DATASETS_PATH"] = str(path)
    try:
        yield
    finally:
        if old is None:
            os.environ.pop("MINARI_DATASETS_PATH", None)
        else:
            os.environ["MINARI_DATASETS_PATH"] = old


#: The rates demonstrations are recorded (and agents trained) at: ``env``, the paper's env (one 10 Hz step per
#: action, each component clipped), and ``loop``, the shared-control loop (50 Hz ticks, the action held for five, each
#: tick bounded as the loop bounds it: ``PegTransferEnv(decision_ticks=...)``).
RATES: dict[str, dict[str, Any]] = {"env": {}, "loop": {"control_dt": 0.02, "decision_ticks": 5}}


def record_demos(
    out: Path,
    n: int = 10,
    target: str = "far",
    obstacle: str = "none",
    seed: int = 0,
    random_starts: bool = False,
    action_noise: float = 0.1,
    overwrite: bool = False,
    progress: bool = False,
    obstacle_poses: str = "fixed",
    rate: str = "env",
) -> dict[str, Any]:
    """Record ``n`` scripted-expert episodes into a Minari dataset at ``out``.

    Args:
        out: output directory; must not exist (or be empty) unless ``overwrite``.
        n: number of successful episodes to keep (failed attempts are skipped and counted in ``attempts``).
        target, obstacle: the environment variant.
        seed: master seed; episode ``i`` resets with seed ``seed + i`` and draws its action noise from it.
        random_starts: start each episode from a random tool-tip pose instead of :data:`DEFAULT_START`.
        action_noise: signal-dependent noise on the expert's velocity commands: Gaussian with a standard deviation of
            ``action_noise`` times the commanded speed (fraction of full speed). The expert is closed-loop and
            corrects it, so the episodes share start and goal but differ on the way, as human demonstrations do. The
            recorded action is the one executed.
        overwrite: replace an existing dataset at ``out``.
        progress: show a progress bar.
        obstacle_poses: ``"fixed"`` or ``"random"``: with ``random`` (physical obstacle only) every episode draws the
            obstacle's pose, the observations are version 2 (25,, with the obstacle's pose and kind) and the expert
            detours around the obstacle where it stands. Each episode's options then hold its ``obstacle_pose``.
        rate: ``"env"`` (the paper's env: one 10 Hz step per action) or ``"loop"`` (:data:`LOOP_RATE`: the
            shared-control loop's 50 Hz ticks with each action held for five, the rate the agents are deployed at).

    Returns:
        The sidecar record written to ``out/demos.json``.

    Raises:
        DemoFileError: ``out`` exists and ``overwrite`` is false, or the expert failed in more than 2 n attempts.
    """
    from cosurgeon.experts.scripted import ScriptedExpert

    _minari()  # fail early, with the extra named, before any work
    out = Path(out)
    if out.exists() and any(out.iterdir()) and not overwrite:
        raise DemoFileError(f"{out} already exists and is not empty; choose another --out or pass --overwrite")
    if n < 1:
        raise DemoFileError("n must be at least 1")
    out.parent.mkdir(parents=True, exist_ok=True)
    if rate not in RATES:
        raise DemoFileError(f"unknown rate {rate!r}; use one of {', '.join(RATES)}")
    env_kwargs: dict[str, Any] = {"target": target, "obstacle": obstacle}
    if obstacle_poses != "fixed":
        env_kwargs.update(obstacle_poses=obstacle_poses, obs_version=2)
    env_kwargs.update(RATES[rate])
    env = gym.make("cosurgeon/PegTransfer-v0", **env_kwargs)
    policy = _NoisyExpert(ScriptedExpert.for_env(env), action_noise)
    buffers, episodes, attempts = _record_episodes(env, policy, n, seed, random_starts, progress, target == "random")
    env.close()
    config = {
        "n": n,
        "target": target,
        "obstacle": obstacle,
        "random_starts": random_starts,
        "action_noise": action_noise,
        "obstacle_poses": obstacle_poses,
    }
    if rate != "env":  # (an "env" record stays as before this option)
        config.update(rate=rate, **RATES[rate])
    description = (
        f"Scripted-expert peg transfer, target={target}, obstacle={obstacle} ({obstacle_poses} pose), "
        f"{'random' if random_starts else 'shared'} starts, action noise {action_noise}"
    )
    return write_demos(
        out,
        buffers,
        env_kwargs,
        "cosurgeon.experts.ScriptedExpert",
        description,
        "demos record",
        config,
        seed,
        attempts=attempts,
        episodes=episodes,
    )


def _record_episodes(
    env: gym.Env[Any, Any],
    policy: _NoisyExpert,
    n: int,
    seed: int,
    random_starts: bool,
    progress: bool,
    both_targets: bool = False,
) -> tuple[list[Any], list[dict[str, Any]], int]:
    """Attempts until ``n`` succeed (at most 3 n): (buffers, episode records, attempts). ``both_targets``: the kept
    episodes alternate the close and the far peg (the ``target`` start option)."""
    from rich.progress import Progress

    episodes: list[dict[str, Any]] = []
    buffers: list[Any] = []
    attempts = 0
    with Progress(disable=not progress, transient=True) as bar:
        task = bar.add_task("recording demonstrations", total=n)
        while len(episodes) < n:
            if attempts >= 3 * n:
                raise DemoFileError(f"the expert succeeded in only {len(episodes)} of {attempts} episodes")
            ep_seed = seed + attempts
            attempts += 1
            options = None if random_starts else dict(DEFAULT_START)
            if both_targets:
                options = dict(options or {}, target=("close", "far")[len(episodes) % 2])
            recorded = _record_episode(env, policy, ep_seed, options, len(buffers))
            if recorded is None:  # keep successful demonstrations only; the count of attempts is recorded
                continue
            buffers.append(recorded[0])
            episodes.append(recorded[1])
            bar.advance(task)
    return buffers, episodes, attempts


def episode_buffer(
    index: int,
    seed: int | None,
    observations: list[NDArray[np.float32]],
    actions: list[NDArray[np.float32]],
    rewards: list[float],
    terminated: bool,
    options: dict[str, Any] | None = None,
) -> EpisodeBuffer:
    """One Minari ``EpisodeBuffer`` of T steps (T + 1 observations) that ends terminated or, if not, truncated."""
    from minari.data_collector.episode_buffer import EpisodeBuffer

    t = len(actions)
    return EpisodeBuffer(
        id=index,
        seed=seed,
        options=options,
        observations=observations,
        actions=actions,
        rewards=rewards,
        terminations=[False] * (t - 1) + [terminated],
        truncations=[False] * (t - 1) + [not terminated],
    )


def _record_episode(
    env: gym.Env[Any, Any], policy: _NoisyExpert, ep_seed: int, options: dict[str, Any] | None, index: int
) -> tuple[Any, dict[str, Any]] | None:
    """One expert episode from ``options`` (None: a random start) as (buffer, episode record), or None if it failed."""
    from cosurgeon.envs.rollout import rollout

    policy.rng = np.random.default_rng(ep_seed)
    res = rollout(env, policy, seed=ep_seed, options=options)
    if not res.success:
        return None
    pose = env.unwrapped.obstacle_option() if env.unwrapped.obstacle_poses != "fixed" else None  # type: ignore[attr-defined]
    if pose is not None:  # the drawn pose, so that the episode's start can be replayed with its obstacle
        options = dict(options or {}, obstacle_pose=pose)
    buffer = episode_buffer(
        index, ep_seed, list(res.observations), list(res.actions), list(res.rewards), True, options=options
    )
    return buffer, {
        "seed": ep_seed,
        "options": options or {},
        "success": True,
        "steps": res.steps,
        "failures": res.failures,
    }


def write_demos(
    out: Path,
    buffers: Sequence[Any],
    env_kwargs: dict[str, Any],
    algorithm: str,
    description: str,
    command: str,
    config: dict[str, Any],
    seed: int | None,
    **extra: Any,
) -> dict[str, Any]:
    """The one writer of demonstration sets: Minari episode buffers plus the ``demos.json`` sidecar.

    Used by the expert recorder and by shared-control runs (a person or a simulated operator at the console).

    Args:
        out: output directory (replaced if it exists; callers check for overwriting).
        buffers: ``minari`` ``EpisodeBuffer`` objects (see :func:`episode_buffer`).
        env_kwargs: ``cosurgeon/PegTransfer-v0`` keyword arguments stored in the dataset's env spec.
        algorithm: who produced the actions.
        description: one line for the dataset metadata.
        command, config, seed, extra: the run record of the sidecar (``extra`` must include ``episodes``).
    """
    minari = _minari()
    out = Path(out).absolute()  # Minari resolves its data path against its root: a relative root breaks it
    out.parent.mkdir(parents=True, exist_ok=True)
    env = gym.make("cosurgeon/PegTransfer-v0", **env_kwargs)
    with (
        tempfile.TemporaryDirectory(dir=out.parent, prefix=".demos-") as tmp,
        _minari_root(Path(tmp)),
        warnings.catch_warnings(),
    ):
        warnings.filterwarnings("ignore", message=".*(author_email|eval_env|code_permalink).*", category=UserWarning)
        dataset = minari.create_dataset_from_buffers(
            dataset_id="cosurgeon/peg-transfer/demos-v0",
            buffer=list(buffers),
            env=env,
            algorithm_name=algorithm,
            author="cosurgeon",
            description=description,
            ref_min_score=0.0,
            ref_max_score=1.0,
        )
        src = Path(dataset.storage.data_path).parent
        if out.exists():
            shutil.rmtree(out)
        shutil.move(str(src), str(out))
    env.close()
    record = run_record(command, config, seed, format=DEMOS_FORMAT, format_version=DEMOS_FORMAT_VERSION, **extra)
    write_json(out / "demos.json", record)
    return record


class _NoisyExpert:
    """The scripted expert with signal-dependent Gaussian noise on its velocity commands."""

    stateless = False  # the expert's phase and the noise generator

    def __init__(self, expert: Any, sigma: float) -> None:
        self.expert, self.sigma = expert, float(sigma)
        self.rng = np.random.default_rng(0)

    def reset(self) -> None:
        self.expert.reset()

    def act(self, obs: NDArray[np.floating]) -> NDArray[np.float32]:
        a = np.asarray(self.expert.act(obs), dtype=np.float32).copy()
        if self.sigma > 0:
            # Signal-dependent noise (Harris & Wolpert 1998): proportional to the commanded speed, so the expert
            # stays precise where it moves slowly, near the grasp tab and the goal peg.
            speed = float(np.linalg.norm(a[:3]))
            a[:3] = np.clip(a[:3] + self.rng.normal(0.0, self.sigma * speed, 3), -1.0, 1.0)
        return a


def _read_sidecar(path: Path) -> dict[str, Any]:
    side = path / "demos.json"
    if not side.is_file():
        raise DemoFileError(
            f"no demonstrations at {path} (missing demos.json); record them with `cosurgeon demos record --out {path}`"
        )
    try:
        meta = json.loads(side.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise DemoFileError(f"{side} is corrupt ({exc}); record the demonstrations again") from None
    if not isinstance(meta, dict) or meta.get("format") != DEMOS_FORMAT:
        raise DemoFileError(f"{side} is not a cosurgeon demonstration sidecar")
    version = meta.get("format_version")
    if not isinstance(version, int) or version > DEMOS_FORMAT_VERSION:
        raise DemoFileError(
            f"{side} has format version {version!r}; this cosurgeon reads up to {DEMOS_FORMAT_VERSION}: "
            "upgrade cosurgeon"
        )
    return meta


def demos_env_kwargs(path: Path | str) -> dict[str, Any]:
    """The env keyword arguments a demonstration set was recorded with (from its sidecar): ``target`` and
    ``obstacle``, and for randomised obstacle poses ``obstacle_poses`` and ``obs_version``."""
    meta = _read_sidecar(Path(path))["config"]
    out = {"target": meta["target"], "obstacle": meta["obstacle"]}
    if meta.get("obstacle_poses", "fixed") != "fixed":
        out.update(obstacle_poses=meta["obstacle_poses"], obs_version=2)
    for key in ("control_dt", "decision_ticks"):  # demonstrations recorded at the loop's rate (rate="loop")
        if meta.get(key) is not None:
            out[key] = meta[key]
    return out


def load_demos(path: Path | str) -> list[Trajectory]:
    """Load a demonstration set written by :func:`record_demos`.

    Raises:
        DemoFileError: the directory, its sidecar or its Minari data are missing or corrupt.
    """
    path = Path(path)
    if not path.is_dir():
        raise DemoFileError(f"no demonstrations at {path}; record them with `cosurgeon demos record --out {path}`")
    meta = _read_sidecar(path)
    minari = _minari()
    try:
        dataset = minari.MinariDataset(path / "data")
        raw = list(dataset.iterate_episodes())
    except Exception as exc:  # h5py, json and Minari raise a variety of errors for damaged files
        raise DemoFileError(f"the Minari data under {path / 'data'} is missing or corrupt ({exc})") from None
    episodes = meta.get("episodes", [])
    if len(episodes) != len(raw):
        raise DemoFileError(f"{path}: demos.json lists {len(episodes)} episodes but the data holds {len(raw)}")
    out = []
    for ep, info in zip(raw, episodes, strict=True):
        obs = np.asarray(ep.observations, dtype=np.float32)
        act = np.asarray(ep.actions, dtype=np.float32)
        if obs.ndim != 2 or act.ndim != 2 or obs.shape[0] != act.shape[0] + 1 or act.shape[1] != 5:
            raise DemoFileError(f"{path}: episode {ep.id} has inconsistent shapes {obs.shape} / {act.shape}")
        out.append(
            Trajectory(
                obs,
                act,
                np.asarray(ep.rewards, dtype=np.float64),
                bool(info.get("success")),
                info.get("seed"),
                dict(info.get("options", {})),
            )
        )
    return out


def stack(trajectories: Sequence[Trajectory]) -> tuple[NDArray[np.float32], NDArray[np.float32]]:
    """All (observation, action) pairs of ``trajectories``: arrays (N, 19) (or (N, 25) for version 2) and (N, 5)."""
    obs = np.concatenate([t.observations[:-1] for t in trajectories])
    act = np.concatenate([t.actions for t in trajectories])
    return obs, act
