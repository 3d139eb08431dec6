"""The learners: ``cosurgeon train``, ``compare`` (Fig. 2), ``sweep`` and ``evaluate`` (Fig. 4, deployed).

Thin: parse, call :mod:`cosurgeon.agents`, print. ``--set`` is read by
:meth:`~cosurgeon.agents.gail.GAILConfig.with_overrides`, MaxEnt IRL trains with
:func:`~cosurgeon.agents.maxent.train_and_evaluate_maxent_irl`, and ``compare`` trains through
:func:`~cosurgeon.agents.training.train_many`.
"""

from __future__ import annotations

import json
from collections.abc import Iterable
from pathlib import Path
from typing import TYPE_CHECKING

import click

from cosurgeon.cli.backend_options import backend_from_options, backend_options
from cosurgeon.cli.common import emit_json
from cosurgeon.errors import ConfigError, CosurgeonError

if TYPE_CHECKING:
    from cosurgeon.agents.gail import GAILConfig


@click.command()
@click.argument("algo", type=click.Choice(["maxent-irl", "gail", "random-gail", "tgail"]))
@click.option("--demos", "demos_path", type=click.Path(path_type=Path), required=True, help="Demonstration set.")
@click.option("--out", type=click.Path(file_okay=False, path_type=Path), required=True, help="Checkpoint directory.")
@click.option("--seed", type=int, default=0, show_default=True)
@click.option("--timesteps", type=click.IntRange(min=1), default=None, help="Override the GAIL training budget.")
@click.option("--quick", is_flag=True, help="A tiny budget for CI smoke runs (the agent will not be good).")
@click.option("--resume", is_flag=True, help="Continue from the checkpoint in --out (GAIL family).")
@click.option(
    "--set",
    "overrides",
    multiple=True,
    metavar="KEY=VALUE",
    help="Override a GAILConfig field (GAIL family), e.g. --set tgail_rule=prioritised; repeatable.",
)
def train(
    algo: str,
    demos_path: Path,
    out: Path,
    seed: int,
    timesteps: int | None,
    quick: bool,
    resume: bool,
    overrides: tuple[str, ...],
) -> None:
    """Train a learner from demonstrations, with periodic evaluation and checkpoints."""
    from cosurgeon.data.demos import demos_env_kwargs, load_demos

    if algo == "maxent-irl" and overrides:
        raise click.BadParameter("--set applies to the GAIL family only", param_hint="--set")
    cfg_g = None if algo == "maxent-irl" else _gail_cfg(algo, quick, timesteps, overrides)  # checked first
    trajs = load_demos(demos_path)
    env_kwargs = demos_env_kwargs(demos_path)
    if cfg_g is None:
        from cosurgeon.agents.maxent import train_and_evaluate_maxent_irl

        run = train_and_evaluate_maxent_irl(trajs, out, seed, env_kwargs=env_kwargs)
        click.echo(f"trained maxent-irl: demo-start success {run.demo_start_success}; checkpoint in {out}")
        return
    from cosurgeon.agents.gail import train_gail

    train_gail(trajs, cfg_g, seed, out, env_kwargs=env_kwargs, resume=resume, progress=True)
    meta = json.loads((out / "checkpoint.json").read_text())
    last = meta["curve"][-1]
    click.echo(
        f"trained {algo}: random-start success {last['success_random']:.2f} at the end, best "
        f"{meta['best_score']:.2f} (kept); demo-start success {last['success_demo_start']:.2f}; checkpoint in {out}"
    )


def _gail_cfg(
    algo: str, quick: bool, timesteps: int | None, overrides: Iterable[str | tuple[str, str]] = ()
) -> GAILConfig:
    """``algo``'s config (``--quick``'s tiny budget, ``--timesteps``) with ``--set`` applied; a bad ``--set`` is a
    usage error (exit code 2)."""
    import dataclasses

    from cosurgeon.agents.gail import GAILConfig

    cfg = GAILConfig.quick(algo) if quick else GAILConfig(variant=algo)
    if timesteps is not None:
        cfg = dataclasses.replace(cfg, total_timesteps=timesteps)
    try:
        return cfg.with_overrides(overrides)
    except ConfigError as e:
        raise click.BadParameter(str(e), param_hint="--set") from None


@click.command()
@click.option("--demos", "demos_path", type=click.Path(path_type=Path), required=True, help="Demonstration set.")
@click.option(
    "--out",
    type=click.Path(file_okay=False, path_type=Path),
    required=True,
    help="Directory for the three checkpoints and the figure.",
)
@click.option("--seed", type=int, default=0, show_default=True, help="The same seed for all three learners.")
@click.option("--timesteps", type=click.IntRange(min=1), default=None, help="Override the training budget.")
@click.option("--quick", is_flag=True, help="A tiny budget for CI smoke runs.")
@backend_options("Learners trained at the same time (1: one after another here, with progress bars)")
def compare(
    demos_path: Path,
    out: Path,
    seed: int,
    timesteps: int | None,
    quick: bool,
    backend: str,
    workers: int | None,
    address: str | None,
) -> None:
    """Fig. 2: train GAIL, Random GAIL and tGAIL with the same initial settings and plot their training curves.

    Rerunning resumes each learner from its checkpoint in OUT/NAME (finished ones are only plotted).
    """
    from cosurgeon.agents.evaluation import plot_training_curves
    from cosurgeon.agents.gail import VARIANTS
    from cosurgeon.agents.training import TrainJob, TrainResult, train_many
    from cosurgeon.data.demos import demos_env_kwargs, load_demos

    trajs = load_demos(demos_path)
    env_kwargs = demos_env_kwargs(demos_path)
    jobs = [TrainJob(algo, out / algo, seed, _gail_cfg(algo, quick, timesteps), name=algo) for algo in VARIANTS]

    def done(i: int, result: TrainResult) -> None:
        click.echo(f"{VARIANTS[i]}: done, kept policy's evaluation success {result.best_score:.2f}")

    with backend_from_options(backend, workers, address) as be:
        if not be.in_process:
            click.echo(f"training {', '.join(VARIANTS)} on the {be.name} backend (checkpoints in {out}/NAME)")
        train_many(
            jobs, trajs, env_kwargs=env_kwargs, backend=be, resume=True, on_result=None if be.in_process else done
        )
    curves = {algo: json.loads((out / algo / "checkpoint.json").read_text())["curve"] for algo in VARIANTS}
    paths = plot_training_curves(curves, out / "training_curves")
    for algo, curve in curves.items():
        click.echo(f"{algo:12s} final random-start success {curve[-1]['success_random']:.2f}")
    click.echo(f"wrote {', '.join(str(p) for p in paths)}")


@click.command()
@click.option(
    "--learners",
    default="gail,random-gail,tgail",
    show_default=True,
    help="Comma-separated: maxent-irl, gail, random-gail, tgail.",
)
@click.option("--seeds", type=click.IntRange(min=1), default=5, show_default=True, help="Training seeds per learner.")
@click.option("--first-seed", type=int, default=0, show_default=True, help="Seeds are FIRST, FIRST+1, ...")
@click.option(
    "--set",
    "overrides",
    multiple=True,
    metavar="KEY=VALUE",
    help="Override a GAILConfig field (GAIL family), as for `cosurgeon train`; a KEY given more than once is a grid "
    "axis: one variant per value, crossed with the other keys.",
)
@click.option(
    "--one-at-a-time",
    is_flag=True,
    help="Each --set item is a variant of its own, the rest at the defaults (an ablation), instead of a grid.",
)
@click.option("--demos", "demos_path", type=click.Path(path_type=Path), required=True, help="Demonstration set.")
@click.option(
    "--out",
    type=click.Path(file_okay=False, path_type=Path),
    required=True,
    help="Directory for the runs, sweep.json and the figure; rerunning resumes.",
)
@click.option(
    "--n-starts",
    type=click.IntRange(min=1),
    default=None,
    help="Generalisation starts, the same for every run [1000; --quick: 20].",
)
@click.option("--start-seed", type=int, default=0, show_default=True, help="Seed of the start set.")
@click.option("--quick", is_flag=True, help="Tiny training budgets and 20 starts (a smoke run; agents will be poor).")
@click.option(
    "--deployed",
    type=click.IntRange(min=0),
    default=0,
    show_default=True,
    help="Also run each trained agent alone in the 50 Hz shared-control loop from this many starts per condition.",
)
@click.option("--json", "as_json", is_flag=True, help="Print the table as one JSON object.")
@backend_options("Runs (train, then evaluate) at the same time")
def sweep(
    learners: str,
    seeds: int,
    first_seed: int,
    overrides: tuple[str, ...],
    one_at_a_time: bool,
    demos_path: Path,
    out: Path,
    n_starts: int | None,
    start_seed: int,
    quick: bool,
    deployed: int,
    as_json: bool,
    backend: str,
    workers: int | None,
    address: str | None,
) -> None:
    """Learners x training seeds x --set overrides: train each, evaluate each on the same starts, and report mean,
    SD and 95 % interval per learner (OUT/sweep.json) with Fig. 2 over seeds (OUT/training_curves.png).

    The default budget is `cosurgeon train`'s. Rerunning skips every run whose OUT/runs/.../result.json exists.
    """
    from cosurgeon.agents.sweep import SWEEP_LEARNERS, SweepVariant, run_sweep, variant_grid
    from cosurgeon.trial.deployed import evaluate_checkpoint_deployed

    names = [x.strip() for x in learners.split(",") if x.strip()]
    unknown = [x for x in names if x not in SWEEP_LEARNERS]
    if not names or unknown:
        raise click.BadParameter(
            f"{', '.join(unknown) or 'nothing'}: pick from {', '.join(SWEEP_LEARNERS)}", param_hint="--learners"
        )
    try:
        grid = variant_grid(overrides, one_at_a_time)
    except ConfigError as e:
        raise click.BadParameter(str(e), param_hint="--set") from None
    variants: list[SweepVariant] = []
    for learner in dict.fromkeys(names):
        if learner == "maxent-irl":
            variants.append(SweepVariant("maxent-irl"))
            continue
        for combo in grid:
            cfg = _gail_cfg(learner, quick, None, combo)
            variants.append(SweepVariant(learner, cfg, combo))
    seed_list = list(range(first_seed, first_seed + seeds))
    n = n_starts if n_starts is not None else (20 if quick else 1000)
    with backend_from_options(backend, workers, address) as be:
        record = run_sweep(
            demos_path,
            out,
            variants,
            seed_list,
            n,
            start_seed,
            be,
            say=(lambda _: None) if as_json else click.echo,
            quick=quick,
            deployed=deployed,
            deployed_fn=evaluate_checkpoint_deployed if deployed else None,
        )
    if as_json:
        emit_json({k: record[k] for k in ("config", "learners", "core_hours", "figures")})
        return
    for name, row in record["learners"].items():
        spread = (
            "" if row["sd"] is None else f", SD {row['sd']:.3f}, 95 % CI [{row['ci95'][0]:.3f}, {row['ci95'][1]:.3f}]"
        )
        click.echo(
            f"{name:28s} success mean {row['mean']:.3f} over {row['seeds_n']} seeds{spread}; successes "
            f"{row['successes']} (placed {row['placed']})"
        )
        for cond, d in row["deployed"].items():
            dspread = "" if d["sd"] is None else f", SD {d['sd']:.3f}, 95 % CI [{d['ci95'][0]:.3f}, {d['ci95'][1]:.3f}]"
            click.echo(f"{'':28s} deployed {cond:13s} mean {d['mean']:.3f}{dspread}; successes {d['successes']}")
    click.echo(f"{record['core_hours']:.2f} core-hours; wrote {out / 'sweep.json'} {' '.join(record['figures'])}")


@click.group()
def evaluate() -> None:
    """Evaluate trained agents."""


@evaluate.command("generalization")
@click.option("--agents", required=True, help="Comma-separated shipped names, checkpoint paths, or 'expert'.")
@click.option("--n-starts", type=click.IntRange(min=1), default=1000, show_default=True)
@click.option("--seed", type=int, default=0, show_default=True, help="Seed of the start-state set.")
@click.option(
    "--demos",
    "demos_path",
    type=click.Path(path_type=Path),
    default=None,
    help="Demonstrations: sets the target/obstacle and draws their paths in the figure.",
)
@click.option(
    "--out",
    type=click.Path(file_okay=False, path_type=Path),
    default=Path("out/generalization"),
    show_default=True,
    help="Directory for the figure and the JSON.",
)
@click.option(
    "--obstacle-poses",
    type=click.Choice(["fixed", "random"]),
    default=None,
    help="With demonstrations at a physical obstacle: 'fixed' (the layout's pose) or 'random' (a pose per start, "
    "from a stream no training run uses) [default: the demonstrations'].",
)
@click.option("--json", "as_json", is_flag=True, help="Print one JSON object.")
@backend_options("Chunks of starts run at the same time")
def evaluate_generalization_cmd(
    agents: str,
    n_starts: int,
    seed: int,
    demos_path: Path | None,
    out: Path,
    obstacle_poses: str | None,
    as_json: bool,
    backend: str,
    workers: int | None,
    address: str | None,
) -> None:
    """Fig. 4: successes of each agent from a fixed, seeded set of start states."""
    names = [a.strip() for a in agents.split(",") if a.strip()]
    if not names:
        raise CosurgeonError("--agents is empty; pass e.g. --agents tgail,gail or a checkpoint path")
    from cosurgeon.agents.evaluation import write_generalization

    with backend_from_options(backend, workers, address) as be:
        record = write_generalization(
            names, n_starts, seed, demos_path, out, be.workers, progress=not as_json, backend=be,
            obstacle_poses=obstacle_poses,
        )  # fmt: skip
    if as_json:
        emit_json(record)
        return
    for n, r in record["agents"].items():
        click.echo(
            f"{n:24s} {r['clean_successes']:5d}/{r['n']} successes (placed without a failure; placed {r['successes']})"
        )
    click.echo(f"wrote {', '.join(record['figures'])} and {out / 'generalization.json'}")


#: Every condition (``cosurgeon.trial.deployed.ALL_DEPLOYED_VARIANTS``; here without importing it); the default is
#: the dVRK study's four (all but far-visual).
_DEPLOYED_CONDITIONS: tuple[tuple[str, str], ...] = (
    ("close", "none"),
    ("close", "visual"),
    ("far", "none"),
    ("far", "visual"),
    ("far", "physical"),
)
_STUDY_CONDITIONS = ("close-none", "close-visual", "far-none", "far-physical")


@evaluate.command("deployed")
@click.option("--agents", required=True, help="Comma-separated shipped names, checkpoint paths, or 'expert'.")
@click.option("--n-starts", type=click.IntRange(min=1), default=50, show_default=True, help="Starts per condition.")
@click.option("--seed", type=int, default=0, show_default=True, help="Seed of the start set.")
@click.option("--time-limit", type=click.FloatRange(min=1.0), default=60.0, show_default=True, help="[s]")
@click.option(
    "--condition",
    "conditions",
    type=click.Choice([f"{t}-{o}" for t, o in _DEPLOYED_CONDITIONS]),
    multiple=True,
    help="Only this condition (repeatable); default the dVRK study's four (all but far-visual).",
)
@backend_options("Chunks of 25 starts run at the same time")
@click.option("--json", "as_json", is_flag=True, help="Print one JSON object.")
def evaluate_deployed_cmd(
    agents: str,
    n_starts: int,
    seed: int,
    time_limit: float,
    conditions: tuple[str, ...],
    backend: str,
    address: str | None,
    workers: int | None,
    as_json: bool,
) -> None:
    """Each agent alone in the 50 Hz shared-control loop (SUP, idle operator), in the dVRK study's four conditions."""
    import functools

    from rich.progress import Progress

    from cosurgeon.agents.registry import shared_control_agent
    from cosurgeon.control.controller import SharedControlConfig
    from cosurgeon.provenance import config_dict, run_record
    from cosurgeon.trial.deployed import evaluate_deployed

    names = [a.strip() for a in agents.split(",") if a.strip()]
    if not names:
        raise CosurgeonError("--agents is empty; pass e.g. --agents tgail,gail or a checkpoint path")
    cfg = SharedControlConfig(time_limit=time_limit)
    wanted = conditions or _STUDY_CONDITIONS
    chosen = [c for c in _DEPLOYED_CONDITIONS if f"{c[0]}-{c[1]}" in wanted]
    for n in names:  # a bad name fails here, in one line, before any worker starts
        shared_control_agent(n, cfg)
    results = {}
    with backend_from_options(backend, workers, address) as be, Progress(disable=as_json, transient=True) as bar:
        for n in names:
            task = bar.add_task(f"deployed: {n}", total=n_starts * len(chosen))
            results[n] = evaluate_deployed(
                functools.partial(shared_control_agent, n), n_starts, cfg, chosen, seed=seed, backend=be,
                on_done=functools.partial(bar.advance, task),
            )  # fmt: skip
    record = run_record(
        "evaluate deployed",
        {
            "agents": names,
            "n_starts": n_starts,
            "time_limit": time_limit,
            "conditions": [f"{t}-{o}" for t, o in chosen],
            "backend": backend,
            "shared_control": config_dict(cfg),
        },
        seed,
        metrics=results,
    )
    if as_json:
        emit_json(record)
        return
    for n, rows in results.items():
        for r in rows:
            lo, hi = r["success_ci95"]
            click.echo(
                f"{n:16s} {r['target']:5s}/{r['obstacle']:8s} success {r['success']:3d}/{r['starts']} "
                f"[{lo:.2f}-{hi:.2f}] (placed {r['placed']}, timeouts {r['timeouts']}), failures {r['failure_kinds']}"
            )
