"""``cosurgeon expert`` (the scripted expert) and ``cosurgeon demos`` (its demonstration datasets).

Thin: parse, call :mod:`cosurgeon.experts.evaluate` / :mod:`cosurgeon.data.demos`, print.
"""

from __future__ import annotations

from pathlib import Path

import click

from cosurgeon.cli.common import OBSTACLES, TARGETS, emit_json
from cosurgeon.cli.person import person_on_robot_options


@click.group()
def expert() -> None:
    """The scripted expert."""


@expert.command("evaluate")
@click.option(
    "--episodes", type=click.IntRange(min=1), default=200, show_default=True, help="Seeded random starts per variant."
)
@click.option(
    "--seed", type=int, default=0, show_default=True, help="Seed of the first episode; episode i uses seed + i."
)
@click.option("--target", "targets", type=TARGETS, multiple=True, help="Target (repeatable); default both.")
@click.option("--obstacle", "obstacles", type=OBSTACLES, multiple=True, help="Obstacle (repeatable); default all.")
@click.option("--json", "as_json", is_flag=True, help="Print one JSON object.")
def expert_evaluate(
    episodes: int, seed: int, targets: tuple[str, ...], obstacles: tuple[str, ...], as_json: bool
) -> None:
    """Success rate of the scripted expert from seeded random starts, per target and obstacle variant."""
    from cosurgeon.experts.evaluate import evaluate_expert

    report = evaluate_expert(
        list(targets or TARGETS.choices), list(obstacles or OBSTACLES.choices), episodes, seed, progress=not as_json
    )
    if as_json:
        emit_json(report)
        return
    for name, v in report["variants"].items():
        click.echo(
            f"{name:16s} success {v['successes']}/{v['n']} ({100 * v['success_rate']:.1f} %), clean "
            f"{v['clean']}/{v['n']}, mean {v['mean_steps']:.1f} steps, failures {v['failures']}"
        )


@click.group()
def demos() -> None:
    """Expert demonstration datasets (Minari format)."""


@demos.command("record")
@click.option(
    "--out",
    type=click.Path(file_okay=False, path_type=Path),
    required=True,
    help="Output directory (a Minari dataset plus demos.json).",
)
@click.option("--n", "n", type=click.IntRange(min=1), default=10, show_default=True, help="Demonstrations to keep.")
@click.option(
    "--target",
    type=click.Choice(["close", "far", "random"]),
    default="far",
    show_default=True,
    help="Goal peg; random: both pegs, alternating (for a goal-conditioned agent).",
)
@click.option("--obstacle", type=OBSTACLES, default="none", show_default=True, help="Obstacle variant.")
@click.option("--seed", type=int, default=0, show_default=True, help="Master seed; episode i uses seed + i.")
@click.option("--random-starts", is_flag=True, help="Random tool starts instead of one shared start.")
@click.option(
    "--rate",
    type=click.Choice(["env", "loop"]),
    default="env",
    show_default=True,
    help="env: the paper's 10 Hz env; loop: the 50 Hz shared-control loop, each action held for 5 ticks.",
)
@click.option(
    "--obstacle-poses",
    type=click.Choice(["fixed", "random"]),
    default="fixed",
    show_default=True,
    help="random: draw the physical obstacle's pose each episode (observations then carry it, version 2).",
)
@click.option(
    "--action-noise",
    type=click.FloatRange(0.0, 1.0),
    default=0.1,
    show_default=True,
    help="Std of the noise on the expert's velocity commands (fraction of full speed).",
)
@click.option("--overwrite", is_flag=True, help="Replace an existing dataset at --out.")
@click.option(
    "--robot",
    "robot_spec",
    default="sim",
    show_default=True,
    help="'sim' (the scripted expert in the simulator), or 'crtk:<ARM>': a person's demonstrations on a dVRK (FC "
    "trials, seed + i each), with the experimenter's console in this terminal (docs/dvrk.md).",
)
@click.option(
    "--operator",
    default=None,
    help="With a crtk robot: the person's input device, or 'simulated' (the simulated surgeon, for a rehearsal).",
)
@person_on_robot_options
@click.option(
    "--time-limit", type=click.FloatRange(min=1.0), default=300.0, show_default=True, help="With a crtk robot [s]."
)
def demos_record(
    out: Path,
    n: int,
    target: str,
    obstacle: str,
    seed: int,
    random_starts: bool,
    rate: str,
    obstacle_poses: str,
    action_noise: float,
    overwrite: bool,
    robot_spec: str,
    operator: str | None,
    scene: str,
    confirm_placement: bool,
    console_keys: Path | None,
    registration: Path | None,
    time_limit: float,
) -> None:
    """Record demonstrations: the scripted expert's (by default all from the same start, as in the paper), or a
    person's on a dVRK (--robot crtk:<ARM> --operator DEVICE)."""
    from cosurgeon.data.demos import record_demos

    if robot_spec != "sim":
        if operator is None:
            raise click.UsageError("--robot crtk:<ARM> records a person: pass their device with --operator")
        if target == "random" or rate != "env":
            raise click.UsageError("--target random and --rate are for the scripted expert; drop them with --robot")
        _record_on_robot(out, n, target, obstacle, seed, overwrite, robot_spec, operator, scene, confirm_placement,
                         console_keys, time_limit, registration)  # fmt: skip
        return
    if operator is not None or console_keys is not None or registration is not None:
        raise click.UsageError(
            "--operator, --console-keys and --registration are for --robot crtk:<ARM>; the simulator records the expert"
        )

    if obstacle_poses == "random" and obstacle != "physical":
        raise click.UsageError("--obstacle-poses random moves the physical obstacle: add --obstacle physical")
    rec = record_demos(
        out,
        n,
        target,
        obstacle,
        seed,
        random_starts,
        action_noise,
        overwrite,
        progress=True,
        obstacle_poses=obstacle_poses,
        rate=rate,
    )
    steps = [e["steps"] for e in rec["episodes"]]
    click.echo(f"recorded {len(steps)} demonstrations ({sum(steps)} steps, {rec['attempts']} attempts) to {out}")


@demos.command("info")
@click.argument("path", type=click.Path(path_type=Path))
def demos_info(path: Path) -> None:
    """Summarise a demonstration set."""
    from cosurgeon.data.demos import load_demos

    trajs = load_demos(path)
    lengths = [len(t) for t in trajs]
    click.echo(
        f"{path}: {len(trajs)} episodes, {sum(lengths)} steps (min {min(lengths)}, max {max(lengths)}), "
        f"{sum(t.success for t in trajs)} successful"
    )


def _record_on_robot(out: Path, n: int, target: str, obstacle: str, seed: int, overwrite: bool, robot_spec: str,
                     operator: str, scene: str, confirm: bool, console_keys: Path | None,
                     time_limit: float, registration: Path | None = None) -> None:  # fmt: skip
    """A person's FC trials on a crtk robot, with the experimenter's console, written as a demonstration set."""
    import functools

    from cosurgeon.cli.person import PersonOnRobot
    from cosurgeon.control.controller import SharedControlConfig
    from cosurgeon.robots.registry import check_robot_reachable
    from cosurgeon.trial.console import ConsoleQuitError, console_trial
    from cosurgeon.trial.demos import record_person_demos

    person = PersonOnRobot(robot_spec, scene, confirm, console_keys, registration)
    person.robot_kwargs()  # a missing, corrupt or foreign registration fails here, before anything is recorded
    check_robot_reachable(robot_spec)
    cfg = SharedControlConfig(time_limit=time_limit)
    with person.console() as console:
        try:
            rec = record_person_demos(
                out,
                n,
                functools.partial(console_trial, console=console, make_robot=person.make_robot),
                lambda: person.operator(operator),
                f"{operator} on {robot_spec}",
                target,
                obstacle,
                seed,
                cfg,
                before_trial=console.before_trial,
                overwrite=overwrite,
            )
        except ConsoleQuitError as exc:
            click.echo(f"{exc} (the demonstrations so far are in {out})", err=True)
            return
    steps = [e["steps"] for e in rec["episodes"]]
    placed = sum(bool(e["success"]) for e in rec["episodes"])
    click.echo(f"recorded {len(steps)} demonstrations ({sum(steps)} steps, {placed} placed) by {operator} to {out}")
