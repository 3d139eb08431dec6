"""``cosurgeon trial`` (one shared-control trial, headless) and ``cosurgeon teleop`` (a person in the viewer).

Thin: parse, call :func:`cosurgeon.trial.loop.run_trial` / :func:`cosurgeon.trial.teleop.teleop`, print the
metrics of :mod:`cosurgeon.study.metrics`.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import click

from cosurgeon.cli.common import DEVICES, MODES, OBSTACLES, TARGETS, emit_json
from cosurgeon.errors import ConfigError
from cosurgeon.operators.base import Operator
from cosurgeon.operators.registry import device_operator, make_operator


@click.command("trial")
@click.option("--mode", type=MODES, default="sup", show_default=True)
@click.option(
    "--operator",
    "operator_spec",
    default="simulated",
    show_default=True,
    help="'simulated' (typical novice), 'population' (a participant drawn with --seed), 'mtm' or 'mtm:<MTM>' (a "
    "dVRK MTM and the foot pedals over ROS 1: freed at the start, the console's teleoperation turned off and "
    "watched; docs/dvrk.md) or an input log.",
)
@click.option("--agent", default="expert", show_default=True, help="'expert' or a checkpoint / shipped agent.")
@click.option("--target", type=TARGETS, default="far", show_default=True)
@click.option("--obstacle", type=OBSTACLES, default="none", show_default=True)
@click.option("--seed", type=int, default=0, show_default=True)
@click.option("--time-limit", type=click.FloatRange(min=1.0), default=120.0, show_default=True, help="[s]")
@click.option(
    "--robot",
    "robot_spec",
    default="sim",
    show_default=True,
    help="'sim' (the in-process MuJoCo PSM) or 'crtk:<ARM>' (a dVRK arm over ROS 1, e.g. crtk:PSM1; docs/dvrk.md).",
)
@click.option(
    "--registration",
    type=click.Path(dir_okay=False, path_type=Path),
    default=None,
    help="The arm's registration to the peg board (`cosurgeon dvrk register --out FILE`); a real crtk: arm needs it.",
)
@click.option("--json", "as_json", is_flag=True, help="Print one JSON object (metrics and k_alpha trace summary).")
@click.option(
    "--record-demos",
    type=click.Path(file_okay=False, path_type=Path),
    default=None,
    help="Also write the trial as a demonstration set (Minari), like `cosurgeon demos record`.",
)
def trial_cmd(
    mode: str,
    operator_spec: str,
    agent: str,
    target: str,
    obstacle: str,
    seed: int,
    time_limit: float,
    robot_spec: str,
    registration: Path | None,
    as_json: bool,
    record_demos: Path | None,
) -> None:
    """Run one shared-control trial headless (on the simulator, or a dVRK over CRTK) and report its metrics."""
    from cosurgeon.agents.registry import shared_control_agent
    from cosurgeon.control.controller import SharedControlConfig
    from cosurgeon.control.modes import as_mode
    from cosurgeon.provenance import run_record
    from cosurgeon.robots.registry import make_robot
    from cosurgeon.study.metrics import trial_metrics
    from cosurgeon.trial.loop import run_trial

    cfg = SharedControlConfig(time_limit=time_limit)
    op = make_operator(operator_spec, seed)
    pol = None if mode == "fc" else shared_control_agent(agent, cfg)
    robot_kwargs = robot_registration(robot_spec, registration)
    op.connect()  # a device (an MTM: freed, the console's teleoperation off) before the robot moves
    robot = None
    try:
        if robot_spec != "sim":
            robot = make_robot(robot_spec, target, obstacle, cfg.control_dt, cfg.max_speed, **robot_kwargs)
        # A person's hand on the simulator: pace the ticks to the wall clock (a CRTK robot paces itself).
        realtime = robot is None and operator_spec.split(":")[0] == "mtm"
        r = run_trial(op, pol, as_mode(mode), target, obstacle, seed=seed, config=cfg, robot=robot, realtime=realtime)
    finally:
        if robot is not None:
            robot.close()
        op.disconnect()
    if record_demos is not None:
        from cosurgeon.trial.demos import record_trials_as_demos

        record_trials_as_demos(record_demos, [r], f"{operator_spec} ({mode})")
    metrics = trial_metrics(r).as_json()
    record = run_record(
        "trial",
        {
            "mode": mode,
            "operator": operator_spec,
            "agent": agent,
            "target": target,
            "obstacle": obstacle,
            "time_limit": time_limit,
            "robot": robot_spec,
            **({"registration": str(registration)} if registration is not None else {}),
        },
        seed,
        metrics=metrics,
    )
    if as_json:
        emit_json(record)
        return
    outcome: str = "success" if metrics["success"] else ("placed, with failures" if metrics["placed"] else r.status)
    if r.status == "aborted":
        outcome += f" ({abort_reason(r.events)})"
    click.echo(
        f"{mode} {target}/{obstacle}: {outcome} in {r.completion_time:.1f} s, human input "
        f"{metrics['human_input_m']:.3f} m, clutch {metrics['clutch_count']}x ({metrics['clutch_time_s']:.1f} s), "
        f"mean k_alpha {metrics['k_alpha_mean']:.2f}, "
        f"failures {metrics['failures']}"
    )


def robot_registration(robot_spec: str, registration: Path | None) -> dict[str, Any]:
    """The robot's keyword arguments for ``--registration FILE`` (read and checked for the arm), or none.

    Raises:
        ConfigError: a registration for the simulator.
        RegistrationFileError: the file is missing, corrupt, of another version or for another arm.
    """
    if registration is None:
        return {}
    if robot_spec == "sim":
        raise ConfigError("--registration is for a crtk: robot (the simulator is in the task frame already)")
    from cosurgeon.robots.registration import load_registration
    from cosurgeon.robots.topics import parse_robot_spec

    return {"registration": load_registration(registration, parse_robot_spec(robot_spec)).registration}


def abort_reason(events: list[dict[str, Any]]) -> str:
    """Why a trial was aborted, in one line: the abort's reason, and the last device error if any."""
    reason = next((str(e.get("reason")) for e in reversed(events) if e.get("kind") == "abort"), "aborted")
    error = next((str(e.get("error")) for e in reversed(events) if e.get("kind") == "device_error"), None)
    return f"{reason}: {error}" if error else reason


@click.command()
@click.option("--mode", type=MODES, default="sup", show_default=True)
@click.option(
    "--device",
    type=click.Choice([*DEVICES, "mtm"]),
    default="keyboard",
    show_default=True,
    help="Input device (keyboard: D/A x, W/S y, E/Q z, J/L yaw, space jaw, C clutch, P take-over pedal; mtm: a dVRK "
    "MTMR and its foot pedals over ROS 1, the console's teleoperation turned off and watched).",
)
@click.option("--agent", default="expert", show_default=True, help="'expert' or a checkpoint / shipped agent.")
@click.option("--target", type=TARGETS, default="far", show_default=True)
@click.option("--obstacle", type=OBSTACLES, default="none", show_default=True)
@click.option("--seed", type=int, default=0, show_default=True)
@click.option("--time-limit", type=click.FloatRange(min=1.0), default=180.0, show_default=True, help="[s]")
@click.option(
    "--keys",
    "keys_path",
    type=click.Path(path_type=Path),
    default=None,
    help="Timed key script ('TIME KEY' per line) for scripted runs.",
)
@click.option(
    "--screenshot",
    type=click.Path(dir_okay=False, path_type=Path),
    default=None,
    help="Save a screenshot of the viewer at the end.",
)
@click.option(
    "--record-demos",
    type=click.Path(file_okay=False, path_type=Path),
    default=None,
    help="Also write the trial as a demonstration set (Minari), like `cosurgeon demos record`.",
)
@click.option(
    "--record-input",
    type=click.Path(dir_okay=False, path_type=Path),
    default=None,
    help="Write the person's input to this log (replayable with cosurgeon trial --operator LOG).",
)
def teleop(
    mode: str,
    device: str,
    agent: str,
    target: str,
    obstacle: str,
    seed: int,
    time_limit: float,
    keys_path: Path | None,
    screenshot: Path | None,
    record_input: Path | None,
    record_demos: Path | None,
) -> None:
    """Teleoperate the PSM in the MuJoCo viewer, alone (fc) or sharing control with the agent."""
    from cosurgeon.agents.registry import shared_control_agent
    from cosurgeon.control.controller import SharedControlConfig
    from cosurgeon.control.modes import as_mode
    from cosurgeon.trial.teleop import read_key_script
    from cosurgeon.trial.teleop import teleop as run_teleop

    op: Operator = device_operator(device)
    keys = read_key_script(keys_path) if keys_path is not None else []
    if record_input is not None:
        from cosurgeon.operators.replay import InputRecorder, RecordingOperator

        cfg0 = SharedControlConfig()
        op = RecordingOperator(op, InputRecorder(record_input, rate_hz=1.0 / cfg0.control_dt, source=device))
    cfg = SharedControlConfig(time_limit=time_limit)
    pol = None if mode == "fc" else shared_control_agent(agent, cfg)
    r = run_teleop(
        op, pol, as_mode(mode), target, obstacle, seed=seed, config=cfg, key_script=keys, screenshot=screenshot
    )
    if record_demos is not None:
        from cosurgeon.trial.demos import record_trials_as_demos

        record_trials_as_demos(record_demos, [r], f"{device} ({mode})")
    from cosurgeon.study import metrics

    click.echo(
        f"{mode} {target}/{obstacle}: {r.status} in {r.completion_time:.1f} s, human input "
        f"{metrics.human_input(r):.3f} m, clutch {metrics.clutch_count(r)}x, failures {sorted(set(r.failures))}"
    )
