"""``cosurgeon bench``: benchmarks that measure real work (env step, shared-control tick, backends).

Thin: parse, call :mod:`cosurgeon.bench`, print.
"""

from __future__ import annotations

from pathlib import Path

import click

from cosurgeon.cli.common import emit_json
from cosurgeon.errors import ConfigError
from cosurgeon.operators.registry import make_operator


@click.group()
def bench() -> None:
    """Benchmarks that measure real work."""


@bench.command("env")
@click.option("--json", "as_json", is_flag=True, help="Print one JSON object.")
@click.option("--quick", is_flag=True, help="A small budget (CI smoke run); numbers are noisier.")
@click.option(
    "--episodes", type=click.IntRange(min=1), default=20, show_default=True, help="Expert episodes replayed per round."
)
@click.option(
    "--rounds",
    type=click.IntRange(min=1),
    default=7,
    show_default=True,
    help="Measurement rounds; the median is reported.",
)
@click.option("--seed", type=int, default=0, show_default=True, help="Seed of the first episode.")
def bench_env_cmd(as_json: bool, quick: bool, episodes: int, rounds: int, seed: int) -> None:
    """Env step cost against raw mj_step in the same model (default scene, no rendering, one core)."""
    from cosurgeon.bench.env import bench_env
    from cosurgeon.provenance import package_versions

    if quick:
        episodes, rounds = 2, 2
    result = bench_env(episodes=episodes, rounds=rounds, seed=seed)
    result["versions"] = package_versions()
    result["seed"] = seed
    if as_json:
        emit_json(result)
        return
    click.echo(
        f"env: {result['env_steps_per_s']:.0f} steps/s, real-time factor {result['real_time_factor']:.0f}\n"
        f"raw mj_step: {result['mj_step_per_s']:.0f} steps/s ({result['mj_step_us']:.1f} us)\n"
        f"overhead ratio (env step / {result['substeps']} x mj_step): {result['overhead_ratio']:.3f}\n"
        f"reset: {result['reset_ms']:.2f} ms"
    )


@bench.command("control")
@click.option("--json", "as_json", is_flag=True, help="Print one JSON object.")
@click.option("--agent", default="expert", show_default=True, help="'expert' or a checkpoint / shipped agent.")
@click.option("--seed", type=int, default=0, show_default=True)
@click.option("--quick", is_flag=True, help="One replay instead of three.")
@click.option(
    "--robot",
    "robot_spec",
    default="sim",
    show_default=True,
    help="Also measure a CRTK arm over ROS (e.g. crtk:PSM1, a running `cosurgeon dvrk serve-sim`): round trip and "
    "tick jitter at 100 and 200 Hz.",
)
@click.option(
    "--registration",
    type=click.Path(dir_okay=False, path_type=Path),
    default=None,
    help="The arm's registration (`cosurgeon dvrk register`); a real crtk: arm needs it, and its tool must be in the "
    "task's workspace before the benchmark moves it.",
)
def bench_control_cmd(
    as_json: bool, agent: str, seed: int, quick: bool, robot_spec: str, registration: Path | None
) -> None:
    """Per-tick cost of shared control (operator, agent, D, SharedController.step, safety), physics excluded."""
    from cosurgeon.agents.registry import shared_control_agent
    from cosurgeon.bench.control import bench_control
    from cosurgeon.provenance import package_versions

    arm = None
    if robot_spec != "sim":
        from cosurgeon.robots.crtk import parse_robot_spec

        arm = parse_robot_spec(robot_spec)
        _check_arm(arm, registration)
    elif registration is not None:
        raise ConfigError("--registration is for a crtk: robot (the simulator is in the task frame already)")
    result = bench_control(
        lambda: make_operator("simulated", seed),
        lambda cfg: shared_control_agent(agent, cfg),
        seed=seed,
        repeats=1 if quick else 3,
    )
    if arm is not None:
        from cosurgeon.bench.ros import bench_ros_loopback

        result["ros"] = bench_ros_loopback(arm, seconds=1.0 if quick else 3.0)
    result["agent"] = agent
    result["versions"] = package_versions()
    if as_json:
        emit_json(result)
        return
    click.echo(
        f"tick p50 {result['tick_p50_ms']:.3f} ms, p99 {result['tick_p99_ms']:.3f} ms over {result['ticks']} "
        f"ticks; SharedController.step p50 {result['controller_step_p50_ms']:.4f} ms, "
        f"p99 {result['controller_step_p99_ms']:.4f} ms; path regeneration {result['path_regeneration_ms']:.1f} ms"
    )
    for name, st in result["stages"].items():
        click.echo(f"  {name:12s} p50 {st['p50_ms']:.4f} ms  p99 {st['p99_ms']:.4f} ms")
    for rate, r in result.get("ros", {}).get("rates", {}).items():
        click.echo(
            f"  ROS {rate} Hz: round trip p50 {r['rtt_p50_ms']:.2f} ms, p99 {r['rtt_p99_ms']:.2f} ms; "
            f"tick lateness p99 {r['jitter_p99_ms']:.2f} ms; missed ticks {r['missed_ticks']} of {r['ticks']}"
        )


def _check_arm(arm: str, registration: Path | None) -> None:
    """Before the loop-back moves the arm: a real arm needs its registration, and the tool in the workspace."""
    from cosurgeon.robots.crtk import CRTKRobot
    from cosurgeon.robots.registration import load_registration

    reg = load_registration(registration, arm).registration if registration is not None else None
    with CRTKRobot(arm, registration=reg) as robot:
        if robot.status().ready:
            robot.check_in_workspace("before the benchmark")


@bench.command("backend")
@click.option("--n-starts", type=click.IntRange(min=1), default=1000, show_default=True, help="Generalisation starts.")
@click.option(
    "--workers", type=click.IntRange(min=1), default=2, show_default=True, help="Local processes; CPUs of the Ray."
)
@click.option("--agent", default="expert", show_default=True, help="'expert', a shipped agent or a checkpoint.")
@click.option("--seed", type=int, default=0, show_default=True, help="Seed of the start set.")
@click.option(
    "--backends", default="local,ray", show_default=True, help="Comma-separated, run in this order, side by side."
)
@click.option("--json", "as_json", is_flag=True, help="Print one JSON object.")
def bench_backend_cmd(n_starts: int, workers: int, agent: str, seed: int, backends: str, as_json: bool) -> None:
    """The same generalisation test on the local backend and on a local Ray: wall times and their ratio."""
    from cosurgeon.bench.backend import bench_backend
    from cosurgeon.provenance import package_versions

    names = tuple(b.strip() for b in backends.split(",") if b.strip())
    result = bench_backend(n_starts=n_starts, workers=workers, agent=agent, seed=seed, backends=names)
    result["versions"] = package_versions()
    if as_json:
        emit_json(result)
        return
    for name, r in result["backends"].items():
        click.echo(
            f"{name:6s} test {r['test_s']:7.2f} s  startup {r['startup_s']:5.2f} s  shutdown {r['shutdown_s']:5.2f} s  "
            f"total {r['total_s']:7.2f} s  ({r['successes']}/{r['n']} successes)"
        )
    if "ratio_test" in result:
        click.echo(
            f"ray / local: test {result['ratio_test']:.3f}, total {result['ratio_total']:.3f}; "
            f"identical outcomes: {result['identical']}"
        )


@bench.command("train")
@click.option("--learner", type=click.Choice(["gail", "random-gail", "tgail"]), default="tgail", show_default=True)
@click.option("--runs", type=click.IntRange(min=1), default=2, show_default=True, help="Training seeds 0..RUNS-1.")
@click.option("--parallel", type=click.IntRange(min=1), default=2, show_default=True, help="Runs at a time.")
@click.option(
    "--timesteps",
    type=click.IntRange(min=1),
    default=None,
    help="A smaller budget (a quick check); default the training default, which the 10-minute budget is about.",
)
@click.option("--quick", is_flag=True, help="One run of 2 rollouts (a smoke run: the times say nothing).")
@click.option("--json", "as_json", is_flag=True, help="Print one JSON object.")
def bench_train_cmd(learner: str, runs: int, parallel: int, timesteps: int | None, quick: bool, as_json: bool) -> None:
    """Wall and core time of training runs (the shipped tgail's demonstrations), against 10 minutes per seed."""
    from cosurgeon.bench.train import bench_train
    from cosurgeon.provenance import package_versions

    if quick:
        runs, parallel, timesteps = 1, 1, 2 * 8 * 160
    result = bench_train(learner, runs=runs, parallel=parallel, timesteps=timesteps)
    result["versions"] = package_versions()
    if as_json:
        emit_json(result)
        return
    for r in result["per_run"]:
        click.echo(
            f"{learner} seed {r['seed']}: trained in {r['train_seconds']:.0f} s ({r['cpu_s']:.0f} s of CPU), "
            f"kept policy's success {r['best_score']:.2f}"
        )
    click.echo(
        f"slowest {result['slowest_train_s']:.0f} s of the {result['budget_s']:.0f} s budget (ratio "
        f"{result['budget_ratio']:.2f}), {result['parallel']} at a time; {result['core_hours']:.3f} core-hours; "
        f"load average {result['load_average_before'][0]:.1f} before, {result['load_average_after'][0]:.1f} after"
    )
