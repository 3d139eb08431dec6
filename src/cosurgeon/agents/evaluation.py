"""The generalisation test (the paper's Fig. 4) and training-curve figures (Fig. 2).

Generalisation test. A fixed, seeded set of ``n`` start states is drawn once. The tool tip is uniform over the
reachable part of the workspace box, ``x in [-0.10, 0.10]``, ``y in [-0.065, 0.065]``, ``z in [0.025, 0.085]`` m, with
random yaw in [-pi/2, pi/2]. The block and the goal are as in the demonstrations: the block on the start peg, the
goal the demonstrations' target. Starts the PSM cannot reach, or that put the tool in the obstacle, are redrawn. Every
agent runs from the same starts. A start counts as a success when the episode ends with the block on the goal peg.

With randomised obstacle poses (demonstrations recorded with ``--obstacle-poses random``), every start also draws the
physical obstacle's pose from :data:`~cosurgeon.sim.scene.OBSTACLE_POSE_RANGE`, from a random stream of its own
(``(seed, 1)``), so that the poses differ from any training run's; the episodes run on version 2 observations. Each
result then also counts the *clean* successes: the paper's success, "a transfer without failures", i.e. without a
collision with the obstacle on the way.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from cosurgeon.errors import ConfigError, StartStateError, optional_imports

if TYPE_CHECKING:
    from cosurgeon.agents.policy import Policy
    from cosurgeon.backend import Backend
    from cosurgeon.sim.scene import ObstaclePose, SceneLayout

__all__ = [
    "GENERALIZATION_BOX",
    "evaluate_generalization",
    "generalization_starts",
    "goal_pegs",
    "plot_generalization",
    "plot_training_bands",
    "plot_training_curves",
    "run_generalization",
    "write_generalization",
]

GENERALIZATION_BOX: tuple[tuple[float, float, float], tuple[float, float, float]] = (
    (-0.10, -0.065, 0.025),
    (0.10, 0.065, 0.085),
)


def generalization_starts(
    n: int, seed: int, target: str = "far", obstacle: str = "none", obstacle_poses: str = "fixed"
) -> list[dict[str, Any]]:
    """``n`` start-state option dicts, the same for a given ``(n, seed, target, obstacle, obstacle_poses)``.

    With ``obstacle_poses="random"`` each also holds an ``obstacle_pose`` ``[x, y, yaw]``; the tool starts are the
    same as with fixed poses except where a start falls in the moved obstacle and is redrawn. With
    ``target="random"`` (a goal-conditioned agent's test) each start also holds its ``target``, alternating close and
    far, with the same tool starts as a fixed target.
    """
    from cosurgeon.envs.peg_transfer import PegTransferEnv
    from cosurgeon.sim.scene import sample_obstacle_pose

    env = PegTransferEnv(target=target, obstacle=obstacle)
    rng = np.random.default_rng(seed)
    pose_rng = np.random.default_rng([seed, 1])
    lo, hi = (np.array(b) for b in GENERALIZATION_BOX)
    starts: list[dict[str, Any]] = []
    pose: list[float] | None = None
    while len(starts) < n:
        if obstacle_poses == "random" and pose is None:
            centre, yaw = sample_obstacle_pose(env.layout, pose_rng)
            pose = [float(centre[0]), float(centre[1]), float(yaw)]
        p = rng.uniform(lo, hi)
        opts: dict[str, Any] = {"tip_pos": p.tolist(), "tip_yaw": float(rng.uniform(-math.pi / 2, math.pi / 2))}
        if pose is not None:
            opts["obstacle_pose"] = pose
            env.sim.set_obstacle_pose(pose[:2], pose[2])
        if env.sim.obstacle_blocks(p, margin=0.012):
            continue
        try:
            env.reset(options=opts)
        except StartStateError:
            continue
        if target == "random":
            opts["target"] = ("close", "far")[len(starts) % 2]
        starts.append(opts)
        pose = None
    env.close()
    return starts


def evaluate_generalization(
    agents: dict[str, Policy],
    starts: Sequence[dict[str, Any]],
    target: str = "far",
    obstacle: str = "none",
    progress: bool = False,
) -> dict[str, dict[str, Any]]:
    """Run every agent from every start.

    Args:
        agents: name -> Policy.
        starts: start-state options from :func:`generalization_starts`.
        target, obstacle: the environment variant.
        progress: show a progress bar.

    Returns:
        name -> ``{"successes": k, "n": n, "rate": k / n, "success": [bool per start], "clean": [bool per start]
        (a success without a failure event), "clean_successes": ..., "mean_steps": ...}``. The episodes run on
        version 2 observations: obstacle-aware agents read the obstacle's part, the others ignore it.
    """
    from rich.progress import Progress

    from cosurgeon.envs.peg_transfer import PegTransferEnv
    from cosurgeon.envs.rollout import rollout

    # Version 2 observations: an obstacle-aware agent reads the obstacle's part, every other agent the first 19 values.
    # Each agent runs at the rate it was trained at (its ``rate``: the paper's 10 Hz env, or the loop's 50 Hz ticks
    # with its action held for ``decision_ticks``), so the test and the deployed loop see the same agent.
    envs: dict[tuple[tuple[str, Any], ...], Any] = {}
    out: dict[str, dict[str, Any]] = {}
    with Progress(disable=not progress, transient=True) as bar:
        for name, policy in agents.items():
            rate = tuple(sorted((getattr(policy, "rate", None) or {}).items()))
            if rate not in envs:
                envs[rate] = PegTransferEnv(target=target, obstacle=obstacle, obs_version=2, **dict(rate))
            env = envs[rate]
            task = bar.add_task(f"generalisation: {name}", total=len(starts))
            flags, clean, steps = [], [], []
            for opts in starts:
                res = rollout(env, policy, options=dict(opts))
                flags.append(bool(res.success))
                clean.append(bool(res.success) and not res.failures)
                steps.append(res.steps)
                bar.advance(task)
            k = int(sum(flags))
            out[name] = {
                "successes": k,
                "clean_successes": int(sum(clean)),
                "n": len(starts),
                "rate": k / max(1, len(starts)),
                "success": flags,
                "clean": clean,
                "steps": steps,
                "mean_steps": float(np.mean(steps)) if steps else math.nan,
            }
    for env in envs.values():
        env.close()
    return out


def _evaluate_chunk(target: str, obstacle: str, item: tuple[str, list[dict[str, Any]]]) -> list[tuple[bool, int, bool]]:
    """Worker: load the agent ``item[0]`` and run it from the starts ``item[1]``; (success, steps, clean) per
    start."""
    from cosurgeon.agents.registry import load_policy

    spec, starts = item
    res = evaluate_generalization({spec: load_policy(spec)}, starts, target, obstacle)[spec]
    return list(zip(res["success"], res["steps"], res["clean"], strict=True))


def _worker_spec(spec: str) -> str:
    """An agent spec a worker can load wherever its working directory is: a checkpoint path made absolute."""
    p = Path(spec)
    return str(p.resolve()) if spec != "expert" and p.exists() else spec


def run_generalization(
    agents: Sequence[str],
    n_starts: int,
    seed: int,
    target: str = "far",
    obstacle: str = "none",
    workers: int = 1,
    progress: bool = False,
    backend: Backend | None = None,
    obstacle_poses: str = "fixed",
    obs_version: int = 1,
) -> tuple[list[dict[str, Any]], dict[str, dict[str, Any]]]:
    """The generalisation test for agents given by name or path (``expert``, shipped names, checkpoints).

    The starts are cut into chunks (at most 100 starts each, about four per worker and agent), and every chunk is
    one work item of the backend. The counts depend neither on the backend nor on the number of workers.

    Args:
        agents: agent specs for :func:`~cosurgeon.agents.registry.load_policy`.
        n_starts, seed: the start set (:func:`generalization_starts`).
        target, obstacle: the environment variant.
        workers: local processes when no ``backend`` is given (1: in this process).
        progress: show a progress bar.
        backend: where the chunks run (:mod:`cosurgeon.backend`); it is left open for the caller to close.
        obstacle_poses: ``fixed``, or ``random`` to draw an obstacle pose per start (see the module docstring).
        obs_version: accepted for the demonstrations' env arguments; the starts decide the observations.

    Returns:
        ``(starts, results)`` with ``results`` as from :func:`evaluate_generalization`.
    """
    import functools

    from rich.progress import Progress

    from cosurgeon.agents.registry import load_policy
    from cosurgeon.backend import LocalBackend

    starts = generalization_starts(n_starts, seed, target, obstacle, obstacle_poses)
    for a in agents:
        load_policy(a)  # fail early, with the loader's message, on a missing or corrupt agent
    own = backend is None
    be = LocalBackend(workers) if backend is None else backend
    try:
        chunk = max(1, min(100, math.ceil(len(starts) / (4 * be.workers))))
        bounds = [(i, min(i + chunk, len(starts))) for i in range(0, len(starts), chunk)]
        items = [(a, lo, hi) for a in agents for lo, hi in bounds]
        with Progress(disable=not progress, transient=True) as bar:
            tasks = {a: bar.add_task(f"generalisation: {a}", total=len(starts)) for a in agents}
            pairs = be.map(
                functools.partial(_evaluate_chunk, target, obstacle),
                [(_worker_spec(a), starts[lo:hi]) for a, lo, hi in items],
                on_result=lambda i, _: bar.advance(tasks[items[i][0]], items[i][2] - items[i][1]),
                desc="generalisation test",
                label=lambda i, _: f"{items[i][0]}, starts {items[i][1]}-{items[i][2] - 1}",
            )
    finally:
        if own:
            be.close()
    results: dict[str, dict[str, Any]] = {}
    for a in agents:
        mine = [
            pair for (name, _, _), chunk_pairs in zip(items, pairs, strict=True) if name == a for pair in chunk_pairs
        ]
        flags = [bool(ok) for ok, _, _ in mine]
        clean = [bool(c) for _, _, c in mine]
        results[a] = {
            "successes": int(sum(flags)),
            "clean_successes": int(sum(clean)),
            "n": len(starts),
            "rate": sum(flags) / max(1, len(starts)),
            "success": flags,
            "clean": clean,
            "steps": [int(k) for _, k, _ in mine],
            "mean_steps": float(np.mean([k for _, k, _ in mine])) if mine else math.nan,
        }
    return starts, results


def write_generalization(
    names: list[str],
    n_starts: int,
    seed: int,
    demos_path: Path | None,
    out: Path,
    workers: int,
    progress: bool,
    backend: Backend | None = None,
    obstacle_poses: str | None = None,
) -> dict[str, Any]:
    """Run the generalisation test; write its figure and ``generalization.json`` into ``out``; return the run record.

    ``demos_path`` (optional) sets the target and obstacle and draws the demonstrations' paths in the figure.
    ``backend`` (optional, left open) runs the work; otherwise ``workers`` local processes do. ``obstacle_poses``
    (``fixed`` or ``random``) overrides the demonstrations' rule for the physical obstacle.

    Raises:
        ConfigError: ``obstacle_poses="random"`` without a physical obstacle.
    """
    from cosurgeon.data.demos import demos_env_kwargs, load_demos
    from cosurgeon.provenance import run_record, write_json
    from cosurgeon.sim.scene import SceneLayout, obstacle_pose, peg_positions

    env_kwargs = demos_env_kwargs(demos_path) if demos_path else {"target": "far", "obstacle": "none"}
    if obstacle_poses is not None:
        if obstacle_poses == "random" and env_kwargs["obstacle"] != "physical":
            raise ConfigError("--obstacle-poses random needs demonstrations at the physical obstacle (--demos)")
        env_kwargs["obstacle_poses"] = obstacle_poses
    starts, results = run_generalization(
        names, n_starts, seed, workers=workers, progress=progress, backend=backend, **env_kwargs
    )
    paths = [t.observations[:, :3] for t in load_demos(demos_path)] if demos_path else []
    layout = SceneLayout()
    goal = goal_pegs(layout, env_kwargs["target"])
    pose = obstacle_pose(layout, env_kwargs["obstacle"]) if env_kwargs["obstacle"] == "physical" else None
    moved = env_kwargs.get("obstacle_poses", "fixed") == "random"
    figs = plot_generalization(
        results, starts, paths, peg_positions(layout), goal, layout.start_peg, out / "generalization",
        obstacle=pose, obstacle_half=layout.obstacle_half,
        obstacle_label="obstacle (nominal pose; each start moves it)" if moved else "obstacle",
    )  # fmt: skip
    record = run_record(
        "evaluate generalization",
        {"agents": names, "n_starts": n_starts, **env_kwargs},
        seed,
        backend=(backend.describe() if backend is not None else {"name": "local", "workers": workers}),
        agents={n: {k: v for k, v in r.items() if k not in ("success", "steps", "clean")} for n, r in results.items()},
        figures=[str(f) for f in figs],
    )
    write_json(
        out / "generalization.json",
        {
            **record,
            "starts": starts,
            "success": {n: r["success"] for n, r in results.items()},
            "clean": {n: r["clean"] for n, r in results.items()},
        },
    )
    return record


def _pyplot() -> Any:
    with optional_imports("learn", what="the training and generalisation figures"):
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

    return plt


def _save(plt: Any, fig: Any, out: Path) -> list[Path]:
    """Write ``fig`` as ``out.png`` and ``out.svg``; returns the paths."""
    fig.tight_layout()
    written = []
    for suffix in (".png", ".svg"):
        p = out.with_suffix(suffix)
        p.parent.mkdir(parents=True, exist_ok=True)
        fig.savefig(p, dpi=160)
        written.append(p)
    plt.close(fig)
    return written


def goal_pegs(layout: SceneLayout, target: str) -> int | list[int]:
    """The goal peg's index of ``target`` in the layout, or both pegs' for ``"random"`` (a goal-conditioned test)."""
    if target == "random":
        return [layout.close_peg, layout.far_peg]
    return layout.far_peg if target == "far" else layout.close_peg


def plot_generalization(
    results: dict[str, dict[str, Any]],
    starts: Sequence[dict[str, Any]],
    demo_paths: Sequence[NDArray[np.floating]],
    pegs: NDArray[np.floating],
    goal_peg: int | Sequence[int],
    start_peg: int,
    out: Path,
    obstacle: ObstaclePose | None = None,
    obstacle_half: tuple[float, float] = (0.004, 0.015),
    obstacle_label: str = "obstacle",
) -> list[Path]:
    """Fig. 4 style: one panel per agent, start points coloured by success, the demonstrations as lines.

    ``goal_peg`` is the goal peg's index into ``pegs``, or several (a goal-conditioned test's targets).

    Where the results hold ``clean`` flags, a start placed with a failure on the way is drawn apart from a success
    (the paper's: a transfer without failures). ``obstacle`` ((centre (3,) [m], yaw [rad])) draws the obstacle's
    footprint of half extents ``obstacle_half`` [m], labelled ``obstacle_label``.

    Writes ``out`` with the suffixes ``.png`` and ``.svg``; returns the written paths.
    """
    plt = _pyplot()
    names = list(results)
    fig, axes = plt.subplots(1, len(names), figsize=(4.2 * len(names), 3.9), squeeze=False, sharey=True)
    xy = np.array([s["tip_pos"][:2] for s in starts]) * 1000.0
    for ax, name in zip(axes[0], names, strict=True):
        r = results[name]
        ok = np.asarray(r["success"], dtype=bool)
        clean = np.asarray(r.get("clean", r["success"]), dtype=bool)
        dirty = ok & ~clean  # placed, but with a failure on the way (a collision with the obstacle)
        fail = "not placed" if dirty.any() else "failure"
        ax.scatter(xy[~ok, 0], xy[~ok, 1], s=9, c="#d62728", alpha=0.55, linewidths=0, label=fail)
        if dirty.any():
            ax.scatter(xy[dirty, 0], xy[dirty, 1], s=9, c="#e6ab02", alpha=0.8, linewidths=0, label="placed, failure")
        ax.scatter(xy[clean, 0], xy[clean, 1], s=9, c="#1f77b4", alpha=0.8, linewidths=0, label="success")
        for path in demo_paths:
            ax.plot(path[:, 0] * 1000.0, path[:, 1] * 1000.0, color="#ff7f0e", lw=1.0, alpha=0.9)
        ax.scatter(
            pegs[:, 0] * 1000.0,
            pegs[:, 1] * 1000.0,
            marker="o",
            s=14,
            facecolors="none",
            edgecolors="0.3",
            linewidths=0.8,
        )
        ax.scatter(*(pegs[start_peg, :2] * 1000.0), marker="s", s=40, c="k", label="start peg")
        goals = [goal_peg] if isinstance(goal_peg, int) else list(goal_peg)
        ax.scatter(*(pegs[goals, :2] * 1000.0).T, marker="*", s=90, c="#2ca02c",
                   label="goal peg" if len(goals) == 1 else "goal pegs (half the starts each)")  # fmt: skip
        if obstacle is not None:
            (cx, cy, _), yaw = obstacle
            ht, hw = obstacle_half
            corners = np.array([[ht, hw], [-ht, hw], [-ht, -hw], [ht, -hw], [ht, hw]])
            rot = np.array([[np.cos(yaw), -np.sin(yaw)], [np.sin(yaw), np.cos(yaw)]])
            box = (corners @ rot.T + (cx, cy)) * 1000.0
            ax.plot(box[:, 0], box[:, 1], color="0.2", lw=1.2, ls="--", label=obstacle_label)
        if dirty.any():
            ax.set_title(f"{name}\n{int(clean.sum())}/{r['n']} successes, {r['successes']} placed", fontsize=9)
        else:
            ax.set_title(f"{name}: {r['successes']}/{r['n']} successes", fontsize=10 if len(name) < 28 else 8)
        ax.set_xlabel("x [mm]")
        ax.set_aspect("equal")
        ax.grid(alpha=0.25)
    axes[0][0].set_ylabel("y [mm]")
    axes[0][-1].legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.02, 1.0), framealpha=0.9)
    return _save(plt, fig, out)


def plot_training_curves(curves: dict[str, list[dict[str, Any]]], out: Path, key: str = "success_random") -> list[Path]:
    """Fig. 2 style: success rate against environment steps, one line per learner, a star at the kept (best) policy;
    writes ``.png`` and ``.svg``."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(5.5, 3.6))
    for name, curve in curves.items():
        if not curve:
            continue
        x = [row["timesteps"] for row in curve]
        y = [row[key] for row in curve]
        (line,) = ax.plot(x, y, marker="o", ms=3, lw=1.5, label=name)
        best = max(range(len(y)), key=lambda i: (y[i], i))  # the kept policy: best, ties to the later one
        ax.scatter([x[best]], [y[best]], marker="*", s=120, color=line.get_color(), edgecolors="k", zorder=3)
    ax.set_xlabel("environment steps")
    ax.set_ylabel("success rate (random starts)" if key == "success_random" else key)
    ax.set_ylim(-0.03, 1.03)
    ax.grid(alpha=0.3)
    ax.scatter([], [], marker="*", s=80, color="0.5", edgecolors="k", label="kept policy")
    ax.legend()
    return _save(plt, fig, out)


def plot_training_bands(
    curves: dict[str, list[list[dict[str, Any]]]], out: Path, key: str = "success_random"
) -> list[Path]:
    """Fig. 2 over training seeds: per learner, the mean success against environment steps, a band from the lowest
    to the highest seed, and each seed as a thin line; writes ``.png`` and ``.svg``.

    Args:
        curves: learner -> one training curve per seed (the ``curve`` rows of ``checkpoint.json``).
        out: the figure's path without suffix.
        key: the curve column to draw.
    """
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(6.0, 3.8))
    for name, runs in curves.items():
        runs = [r for r in runs if r]
        if not runs:
            continue
        steps = sorted(set.intersection(*({row["timesteps"] for row in r} for r in runs)))
        if not steps:
            continue
        y = np.array([[next(row[key] for row in r if row["timesteps"] == t) for t in steps] for r in runs])
        x = np.asarray(steps, dtype=np.float64)
        (line,) = ax.plot(x, y.mean(axis=0), marker="o", ms=3, lw=1.8, label=f"{name} (mean of {len(runs)} seeds)")
        colour = line.get_color()
        ax.fill_between(x, y.min(axis=0), y.max(axis=0), color=colour, alpha=0.18, linewidth=0)
        for row in y:
            ax.plot(x, row, color=colour, lw=0.6, alpha=0.45)
    ax.set_xlabel("environment steps")
    ax.set_ylabel("success rate (random starts)" if key == "success_random" else key)
    ax.set_ylim(-0.03, 1.03)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title("training seeds: mean, range (band) and each seed", fontsize=9)
    return _save(plt, fig, out)
