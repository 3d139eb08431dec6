"""``cosurgeon sweep``: learners x training seeds x configuration overrides, each run trained and then evaluated on
the same generalisation starts, through one execution backend.

Layout of ``out``::

    sweep.json                         the table: per variant, per-seed successes, mean, SD, 95 % interval
    training_curves.png / .svg         Fig. 2 with seed bands (GAIL family)
    generalization_median.png / .svg   Fig. 4 per learner: each variant's median seed from every start
    runs/<variant>/seed-<s>/           the run's checkpoint (as ``cosurgeon train`` writes it) and result.json

A run is one work item: it trains (resuming from its own checkpoint if one is there), then runs the trained agent
from every start. Its result comes back to the calling process, which writes ``result.json``; a rerun of the same
command skips every run whose ``result.json`` exists, so an interrupted sweep resumes where it stopped, whatever the
backend. With Ray on a cluster without a shared file system, the checkpoints stay on the node that trained them;
the results and the table are still written here.

The 95 % interval of a variant's success rate is Student's t over its training seeds,
``mean +- t(0.975, n - 1) * SD / sqrt(n)``: the seeds are the sample, so it says how much the learner's result
varies from one training run to the next (the 1000 starts are the same for every run).
"""

from __future__ import annotations

import dataclasses
import json
import math
import re
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from cosurgeon.errors import ConfigError

if TYPE_CHECKING:
    from cosurgeon.agents.gail import GAILConfig
    from cosurgeon.backend import Backend
    from cosurgeon.data.demos import Trajectory

__all__ = ["SWEEP_LEARNERS", "SweepVariant", "run_sweep", "summarise_seeds", "variant_grid"]

#: Learners a sweep can train: the GAIL family, and EG MaxEnt IRL (no overrides).
SWEEP_LEARNERS = ("maxent-irl", "gail", "random-gail", "tgail")


@dataclass(frozen=True)
class SweepVariant:
    """One learner with one set of overrides, trained once per seed."""

    learner: str
    """``maxent-irl``, ``gail``, ``random-gail`` or ``tgail``."""
    config: GAILConfig | None = None
    """Its :class:`~cosurgeon.agents.gail.GAILConfig` (None for ``maxent-irl``)."""
    overrides: tuple[tuple[str, str], ...] = field(default=())
    """The ``--set KEY=VALUE`` pairs that made ``config``, in the order given (empty: the defaults)."""

    @property
    def name(self) -> str:
        """``tgail`` or ``tgail[ent_coef=0.01,disc_updates=4]``."""
        if not self.overrides:
            return self.learner
        return f"{self.learner}[{','.join(f'{k}={v}' for k, v in self.overrides)}]"

    @property
    def slug(self) -> str:
        """A directory name for :attr:`name`."""
        return re.sub(r"[^A-Za-z0-9._=+-]+", "_", self.name.replace("[", "__").replace("]", ""))

    def config_dict(self) -> dict[str, Any]:
        """The configuration as JSON data (what a resumed run must match)."""
        if self.config is None:
            return {"learner": self.learner}
        out: dict[str, Any] = json.loads(json.dumps(dataclasses.asdict(self.config), default=str))
        return out


def _plot_median_seeds(
    table: dict[str, Any],
    results: dict[tuple[str, int], dict[str, Any]],
    starts: Sequence[dict[str, Any]],
    trajs: Sequence[Trajectory],
    env_kwargs: dict[str, Any],
    out: Path,
) -> list[Path]:
    """Fig. 4 per learner: one panel per variant, its median seed's outcome from every start (as stored in its
    ``result.json``; nothing is run again), written to ``out/generalization_median.png`` / ``.svg``."""
    from cosurgeon.agents.evaluation import goal_pegs, plot_generalization
    from cosurgeon.sim.scene import SceneLayout, obstacle_pose, peg_positions

    panels = {
        f"{name} (median seed {row['median_seed']})": results[(name, row["median_seed"])] for name, row in table.items()
    }
    if any(len(r.get("success", [])) != len(starts) for r in panels.values()):
        return []  # a result written before per-start outcomes were stored
    layout = SceneLayout()
    goal = goal_pegs(layout, env_kwargs.get("target", "far"))
    paths = [t.observations[:, :3] for t in trajs]
    physical = env_kwargs.get("obstacle") == "physical"
    moved = env_kwargs.get("obstacle_poses", "fixed") == "random"
    return plot_generalization(
        panels, starts, paths, peg_positions(layout), goal, layout.start_peg, out / "generalization_median",
        obstacle=obstacle_pose(layout, "physical") if physical else None, obstacle_half=layout.obstacle_half,
        obstacle_label="obstacle (nominal pose; each start moves it)" if moved else "obstacle",
    )  # fmt: skip


def variant_grid(overrides: Sequence[str], one_at_a_time: bool = False) -> list[tuple[tuple[str, str], ...]]:
    """The grid of ``--set`` items: a key given more than once is an axis, crossed with the other keys.

    ``["ent_coef=0", "ent_coef=0.01", "disc_updates=4"]`` gives
    ``[(("ent_coef", "0"), ("disc_updates", "4")), (("ent_coef", "0.01"), ("disc_updates", "4"))]``; no items give
    one empty combination (the defaults). Values are kept as strings (the caller parses them).

    With ``one_at_a_time`` each item is a variant of its own, everything else at the defaults (an ablation: one
    change at a time): ``[(("ent_coef", "0"),), (("ent_coef", "0.01"),), (("disc_updates", "4"),)]``.

    Raises:
        ConfigError: an item is not ``KEY=VALUE``.
    """
    axes: dict[str, list[str]] = {}
    singles: list[tuple[tuple[str, str], ...]] = []
    for item in overrides:
        key, sep, value = item.partition("=")
        if not sep or not key:
            raise ConfigError(f"--set {item!r}: expected KEY=VALUE with KEY a GAILConfig field")
        values = axes.setdefault(key, [])
        if value not in values:
            values.append(value)
            singles.append(((key, value),))
    if one_at_a_time:
        return singles or [()]
    combos: list[tuple[tuple[str, str], ...]] = [()]
    for key, values in axes.items():
        combos = [(*c, (key, v)) for c in combos for v in values]
    return combos


def summarise_seeds(successes: Sequence[int], n: int) -> dict[str, Any]:
    """Mean, SD (ddof 1) and Student-t 95 % interval of per-seed success rates (``successes[i] / n``).

    With one seed the SD and the interval are None (one run says nothing about the spread).
    """
    from scipy import stats

    rates = np.asarray(successes, dtype=np.float64) / max(1, n)
    k = len(rates)
    mean = float(rates.mean()) if k else math.nan
    sd = float(rates.std(ddof=1)) if k > 1 else None
    ci = None
    if sd is not None:
        half = float(stats.t.ppf(0.975, k - 1)) * sd / math.sqrt(k)
        ci = [max(0.0, mean - half), min(1.0, mean + half)]
    return {
        "seeds_n": k,
        "mean": mean,
        "sd": sd,
        "ci95": ci,
        "ci_method": "t over training seeds",
        "mean_successes": float(np.mean(successes)) if k else math.nan,
        "min": float(rates.min()) if k else math.nan,
        "max": float(rates.max()) if k else math.nan,
    }


@dataclass(frozen=True)
class _Shared:
    """What every run of a sweep shares (shipped once per map)."""

    trajectories: Sequence[Trajectory]
    env_kwargs: dict[str, Any]
    starts: list[dict[str, Any]]
    deployed: int = 0
    """Starts per condition of the deployed evaluation (0: none)."""
    deployed_seed: int = 0
    deployed_fn: Callable[[str, dict[str, Any], int, int], list[dict[str, Any]]] | None = None
    """``(run_dir, env_kwargs, n, seed) -> rows``: the deployed evaluation, given by the caller (it runs the
    shared-control loop, a layer above this one): :func:`cosurgeon.trial.deployed.evaluate_checkpoint_deployed`."""


def _run_one(shared: _Shared, item: tuple[SweepVariant, int, str]) -> dict[str, Any]:
    """Worker: train one variant with one seed into ``item[2]`` (resuming), then run it from every start."""
    from cosurgeon.agents.evaluation import evaluate_generalization
    from cosurgeon.agents.registry import load_policy

    variant, seed, run_dir = item
    out = Path(run_dir)
    t0 = time.perf_counter()
    curve: list[dict[str, Any]] = []
    best: float | None = None  # the GAIL family's evaluation during training; EG MaxEnt IRL has none
    final: float | None = None
    if variant.learner == "maxent-irl":
        from cosurgeon.agents.maxent_irl import MaxEntIRLConfig, train_maxent_irl

        if not (out / "checkpoint.json").is_file():
            train_maxent_irl(shared.trajectories, MaxEntIRLConfig(), seed).save(out)
    else:
        from cosurgeon.agents.gail import train_gail

        assert variant.config is not None, variant.name  # a GAIL-family variant always has its config
        train_gail(shared.trajectories, variant.config, seed, out, env_kwargs=shared.env_kwargs, resume=True)
        meta = json.loads((out / "checkpoint.json").read_text())
        curve = list(meta.get("curve", []))
        best = float(meta["best_score"]) if "best_score" in meta else None
        final = float(curve[-1]["success_random"]) if curve else None
    t1 = time.perf_counter()
    name = variant.name
    env = shared.env_kwargs
    res = evaluate_generalization({name: load_policy(out)}, shared.starts, env["target"], env["obstacle"])[name]
    deployed = None
    if shared.deployed:
        assert shared.deployed_fn is not None  # run_sweep checks it
        deployed = shared.deployed_fn(str(out), env, shared.deployed, shared.deployed_seed)
    t2 = time.perf_counter()
    return {
        "variant": name,
        "learner": variant.learner,
        "overrides": dict(variant.overrides),
        "config": variant.config_dict(),
        "seed": seed,
        "successes": res["successes"],
        "clean_successes": res["clean_successes"],
        "n": res["n"],
        "rate": res["rate"],
        "mean_steps": res["mean_steps"],
        "success": res["success"],
        "clean": res["clean"],
        "best_success_random": best,
        "final_success_random": final,
        "deployed": deployed,
        "deployed_n": shared.deployed,
        "curve": curve,
        "train_seconds": t1 - t0,
        "eval_seconds": t2 - t1,
    }


def run_sweep(
    demos_path: Path,
    out: Path,
    variants: Sequence[SweepVariant],
    seeds: Sequence[int],
    n_starts: int,
    start_seed: int,
    backend: Backend,
    say: Callable[[str], None] = print,
    quick: bool = False,
    deployed: int = 0,
    deployed_fn: Callable[[str, dict[str, Any], int, int], list[dict[str, Any]]] | None = None,
) -> dict[str, Any]:
    """Train every variant with every seed, evaluate each on the same starts, and write the table and Fig. 2.

    Args:
        demos_path: the demonstration set (it also sets the target and obstacle).
        out: the output directory (see the module docstring); rerunning resumes.
        variants: the learners and overrides (:class:`SweepVariant`).
        seeds: training seeds, the same for every variant.
        n_starts, start_seed: the generalisation start set
            (:func:`~cosurgeon.agents.evaluation.generalization_starts`).
        backend: where the runs go, one work item per (variant, seed).
        say: where progress lines go.
        quick: recorded (the budgets are in the variants' configs).
        deployed: also run each trained agent alone in the 50 Hz shared-control loop from this many starts per
            condition (start seed ``start_seed``), in the same work item, with ``deployed_fn``; 0: not.
        deployed_fn: ``(run_dir, env_kwargs, n, seed) -> rows``, picklable
            (:func:`cosurgeon.trial.deployed.evaluate_checkpoint_deployed`); needed with ``deployed``.

    Returns:
        The record written to ``out/sweep.json``.

    Raises:
        ConfigError: ``out`` holds a run of the same variant and seed with other settings.
    """
    import functools

    from cosurgeon.provenance import run_record, write_json

    names = _check_variants(variants, seeds)
    if deployed and deployed_fn is None:
        raise ConfigError("a sweep with a deployed evaluation needs its deployed_fn")
    out = Path(out).resolve()
    trajs, env_kwargs, starts = _inputs(demos_path, n_starts, start_seed)
    t_start = time.perf_counter()
    results, todo = _plan_runs(out, variants, seeds, n_starts, start_seed, deployed)
    say(
        f"sweep: {len(variants)} variant(s) x {len(seeds)} seed(s) = {len(variants) * len(seeds)} runs, "
        f"{len(results)} done, {len(todo)} to run on the {backend.name} backend; {n_starts} starts each"
    )

    if todo:
        backend.map(
            functools.partial(_run_one, _Shared(trajs, env_kwargs, starts, deployed, start_seed, deployed_fn)),
            todo,
            on_result=functools.partial(_keep, todo, results, start_seed, say),
            desc="sweep",
            label=lambda i, it: f"{it[0].name} seed {it[1]}",
        )
    table, curves, core_seconds = _table(variants, seeds, results, n_starts, deployed)
    figures = _figures(table, curves, results, starts, trajs, env_kwargs, out)
    record = run_record(
        "sweep",
        {
            "demos": str(demos_path),
            "variants": names,
            "seeds": list(seeds),
            "n_starts": n_starts,
            "start_seed": start_seed,
            "deployed": deployed,
            "quick": quick,
            "env": env_kwargs,
            "backend": backend.describe(),
        },
        start_seed,
        learners=table,
        core_hours=core_seconds / 3600.0,
        wall_seconds=time.perf_counter() - t_start,
        figures=figures,
    )
    write_json(out / "sweep.json", record)
    return record


def _inputs(
    demos_path: Path, n_starts: int, start_seed: int
) -> tuple[list[Trajectory], dict[str, Any], list[dict[str, Any]]]:
    """The demonstrations, their env keyword arguments (target, obstacle) and the generalisation starts."""
    from cosurgeon.agents.evaluation import generalization_starts
    from cosurgeon.data.demos import demos_env_kwargs, load_demos

    trajs = load_demos(demos_path)
    env_kwargs = demos_env_kwargs(demos_path)
    starts = generalization_starts(
        n_starts, start_seed, env_kwargs["target"], env_kwargs["obstacle"], env_kwargs.get("obstacle_poses", "fixed")
    )
    return trajs, env_kwargs, starts


def _keep(
    todo: Sequence[tuple[SweepVariant, int, str]],
    results: dict[tuple[str, int], dict[str, Any]],
    start_seed: int,
    say: Callable[[str], None],
    i: int,
    res: dict[str, Any],
) -> None:
    """A finished run ``todo[i]``: write its ``result.json``, add it to ``results``, say its line."""
    from cosurgeon.provenance import write_json

    _, s, run_dir = todo[i]
    res = {**res, "start_seed": start_seed}
    write_json(Path(run_dir) / "result.json", res)
    results[(res["variant"], s)] = res
    say(_run_line(res, s))


def _check_variants(variants: Sequence[SweepVariant], seeds: Sequence[int]) -> list[str]:
    """The variants' names; ConfigError when there is no variant or seed, or a variant twice."""
    if not variants or not seeds:
        raise ConfigError("a sweep needs at least one learner and one seed")
    names = [v.name for v in variants]
    if len(set(names)) != len(names):
        raise ConfigError(f"the sweep has the same variant twice: {', '.join(names)}")
    return names


def _plan_runs(
    out: Path, variants: Sequence[SweepVariant], seeds: Sequence[int], n_starts: int, start_seed: int, deployed: int = 0
) -> tuple[dict[tuple[str, int], dict[str, Any]], list[tuple[SweepVariant, int, str]]]:
    """The results already in ``out`` (by (variant name, seed)) and the work items of the runs still to do.

    Raises:
        ConfigError: a finished run of the same variant and seed has other settings.
    """
    results: dict[tuple[str, int], dict[str, Any]] = {}
    todo: list[tuple[SweepVariant, int, str]] = []
    for v in variants:
        for s in seeds:
            run_dir = out / "runs" / v.slug / f"seed-{s}"
            done = run_dir / "result.json"
            if done.is_file():
                old = json.loads(done.read_text())
                if (
                    old.get("config") != v.config_dict()
                    or old.get("n") != n_starts
                    or old.get("start_seed") != start_seed
                    or old.get("deployed_n", 0) != deployed
                ):
                    raise ConfigError(
                        f"{run_dir} holds a {v.name} run with other settings (config, --n-starts, --start-seed or "
                        "--deployed); "
                        "pass another --out, or the same settings to resume"
                    )
                results[(v.name, s)] = old
            else:
                todo.append((v, s, str(run_dir)))
    return results, todo


def _run_line(res: dict[str, Any], seed: int) -> str:
    """The progress line of a finished run."""
    during = ""
    if res["best_success_random"] is not None and res["final_success_random"] is not None:
        during = (
            f"; random-start success in training: kept policy {res['best_success_random']:.2f}, last "
            f"{res['final_success_random']:.2f}"
        )
    trained = f"trained in {res['train_seconds']:.0f} s"
    clean = res.get("clean_successes", res["successes"])
    line = f"{res['variant']} seed {seed}: {clean}/{res['n']} successes (placed {res['successes']}; {trained}{during})"
    for row in res.get("deployed") or []:
        line += f"; deployed {row['target']}-{row['obstacle']} {row['success']}/{row['starts']}"
    return line


def _table(
    variants: Sequence[SweepVariant],
    seeds: Sequence[int],
    results: dict[tuple[str, int], dict[str, Any]],
    n_starts: int,
    deployed: int = 0,
) -> tuple[dict[str, Any], dict[str, list[list[dict[str, Any]]]], float]:
    """Per variant its row of ``sweep.json``; the training curves of the variants that have them; the core seconds
    [s] of all runs (training plus evaluation).

    A success is the paper's (placed without a failure event): ``successes``, ``mean``, ``sd`` and ``ci95`` count
    those; ``placed`` and ``placed_summary`` the placements, failures or not, beside them. ``deployed`` holds the
    same per condition of the deployed evaluation."""
    table: dict[str, Any] = {}
    curves: dict[str, list[list[dict[str, Any]]]] = {}
    core_seconds = 0.0
    for v in variants:
        runs = [results[(v.name, s)] for s in seeds]
        placed = [int(r["successes"]) for r in runs]
        succ = [int(r.get("clean_successes", r["successes"])) for r in runs]
        order = sorted(range(len(runs)), key=lambda k: (succ[k], seeds[k]))
        rows: dict[str, Any] = {}
        for r in runs:
            for row in r.get("deployed") or []:
                rows.setdefault(f"{row['target']}-{row['obstacle']}", []).append(row)
        table[v.name] = {
            "learner": v.learner,
            "overrides": dict(v.overrides),
            "seeds": list(seeds),
            "successes": succ,
            "clean_successes": succ,
            "placed": placed,
            "placed_summary": summarise_seeds(placed, n_starts),
            "n": n_starts,
            **summarise_seeds(succ, n_starts),
            "deployed": {
                cond: {
                    "n": deployed,
                    "successes": [x["success"] for x in cond_rows],
                    "placed": [x["placed"] for x in cond_rows],
                    **summarise_seeds([x["success"] for x in cond_rows], deployed),
                    "placed_summary": summarise_seeds([x["placed"] for x in cond_rows], deployed),
                }
                for cond, cond_rows in rows.items()
                if len(cond_rows) == len(runs)
            },
            "median_seed": seeds[order[(len(order) - 1) // 2]],
            "best_success_random": [r["best_success_random"] for r in runs],
            "final_success_random": [r["final_success_random"] for r in runs],
            "train_seconds": [r["train_seconds"] for r in runs],
        }
        core_seconds += sum(r["train_seconds"] + r["eval_seconds"] for r in runs)
        if any(r["curve"] for r in runs):
            curves[v.name] = [r["curve"] for r in runs]
    return table, curves, core_seconds


def _figures(
    table: dict[str, Any],
    curves: dict[str, list[list[dict[str, Any]]]],
    results: dict[tuple[str, int], dict[str, Any]],
    starts: Sequence[dict[str, Any]],
    trajs: Sequence[Trajectory],
    env_kwargs: dict[str, Any],
    out: Path,
) -> list[str]:
    """Fig. 2 with seed bands (when some run has a training curve) and Fig. 4 of the median seeds; their paths."""
    from cosurgeon.agents.evaluation import plot_training_bands

    figures = [str(p) for p in plot_training_bands(curves, out / "training_curves")] if curves else []
    figures += [str(p) for p in _plot_median_seeds(table, results, starts, trajs, env_kwargs, out)]
    return figures
