"""``cosurgeon dvrk``: the dVRK over ROS 1 (CRTK). ``serve-sim`` runs the virtual dVRK; ``start`` brings an arm up
(enable, home) and times it; ``register`` registers it to the peg board; ``bench`` measures the loop.

Thin, like the rest of the CLI: parse, call :mod:`cosurgeon.robots.virtual_dvrk` / :mod:`cosurgeon.bench.ros`, print.
See ``docs/dvrk.md``.
"""

from __future__ import annotations

import json
import signal
import sys
import threading
from pathlib import Path
from typing import Any

import click

from cosurgeon.cli.common import emit_json

TARGETS = click.Choice(["close", "far"])
OBSTACLES = click.Choice(["none", "visual", "physical"])


@click.group("dvrk")
def dvrk() -> None:
    """The dVRK over ROS 1 and CRTK: a virtual dVRK to develop and test against (see docs/dvrk.md)."""


@dvrk.command("serve-sim")
@click.option("--arm", default="PSM1", show_default=True, help="The PSM's ROS namespace.")
@click.option(
    "--rate",
    type=click.FloatRange(1.0, 1000.0),
    default=100.0,
    show_default=True,
    help="Publishing rate of the motion topics [Hz] (the dVRK's default is 100; physics runs at 250).",
)
@click.option("--target", type=TARGETS, default="far", show_default=True, help="Goal peg of the first trial.")
@click.option("--obstacle", type=OBSTACLES, default="none", show_default=True, help="Obstacle of the first trial.")
@click.option("--seed", type=int, default=0, show_default=True, help="Seed of the first trial's random start.")
@click.option("--mtm", is_flag=True, help="Also simulate an MTM and the foot pedals (scripted hand motion).")
@click.option("--mtm-arm", default="MTMR", show_default=True, help="The simulated MTM's namespace.")
@click.option("--pedals", default="/footpedals", show_default=True, help="The simulated foot pedals' namespace.")
@click.option("--enabled", is_flag=True, help="Start powered and homed (as --start-state HOMED).")
@click.option(
    "--start-state",
    type=click.Choice(["DISABLED", "ENABLED", "HOMED"], case_sensitive=False),
    default=None,
    help="The arms' first state: DISABLED (as a dVRK starts; default), ENABLED (powered, not homed) or HOMED.",
)
@click.option(
    "--dvrk-version",
    type=click.Choice(["2.0", "2.1", "2.2", "2.3"]),
    default="2.2",
    show_default=True,
    help="Message types: 2.0/2.1 TransformStamped on _cp and crtk_msgs/operating_state; 2.2+ PoseStamped and "
    "crtk_msgs/OperatingState.",
)
@click.option("--console", default=None, help="The console's namespace (default: beside the arm, e.g. /console).")
@click.option(
    "--console-teleop", is_flag=True, help="Start with the console's own MTM-PSM teleoperation on (needs --mtm)."
)
@click.option(
    "--homing-time", type=click.FloatRange(0.0, 60.0), default=1.0, show_default=True, help="Homing takes [s]."
)
@click.option(
    "--control-dt",
    type=click.FloatRange(0.004, 1.0),
    default=0.02,
    show_default=True,
    help="The client's control period [s]; sets the simulator's tracking lead as SimRobot does.",
)
@click.option(
    "--base-frame",
    default=None,
    help="The arm's base frame, 'TX,TY,TZ,RX,RY,RZ': measured_cp = T @ local/measured_cp (local: the RCM frame), T "
    "from a translation [m] and xyz Euler angles [deg], as a real PSM's is offset and rotated (default: the RCM "
    "frame). `cosurgeon dvrk register` finds it.",
)
@click.option(
    "--unmarked",
    is_flag=True,
    help="Publish no /<arm>/cosurgeon/virtual mark: clients take the arm for a real one and need --registration "
    "(rehearse the registration as on the lab's dVRK).",
)
@click.option("--duration", type=click.FloatRange(min=0.0, min_open=True), default=None, help="Stop after [s].")
def serve_sim(
    arm: str,
    rate: float,
    target: str,
    obstacle: str,
    seed: int,
    mtm: bool,
    mtm_arm: str,
    pedals: str,
    enabled: bool,
    start_state: str | None,
    dvrk_version: str,
    console: str | None,
    console_teleop: bool,
    homing_time: float,
    control_dt: float,
    base_frame: str | None,
    unmarked: bool,
    duration: float | None,
) -> None:
    """Serve the MuJoCo PSM on the dVRK CRTK topics (/PSM1/measured_cp, servo_cp, ...) until Ctrl-C."""
    from cosurgeon.robots import ros
    from cosurgeon.robots.virtual_arm import VirtualArmConfig
    from cosurgeon.robots.virtual_dvrk import VirtualDVRK

    state = (start_state or ("HOMED" if enabled else "DISABLED")).upper()
    server = VirtualDVRK(
        arm=arm,
        rate=rate,
        target=target,
        obstacle=obstacle,
        seed=seed,
        control_dt=control_dt,
        mtm=mtm_arm if mtm else None,
        pedals=pedals,
        start_state=state,
        dvrk_version=dvrk_version,
        console=console,
        console_teleop=console_teleop,
        arm_config=VirtualArmConfig(homing_time=homing_time),
        base_frame=None if base_frame is None else _base_frame(base_frame),
        marked=not unmarked,
    )
    stop = threading.Event()

    def _stop(signum: int, frame: Any) -> None:
        stop.set()

    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, _stop)

    def _ready(s: VirtualDVRK) -> None:
        extra = f" and /{mtm_arm.strip('/')} + {pedals}" if mtm else ""
        teleop = f", console teleop {'on' if s.teleop.enabled else 'off'} at {s.console}" if mtm else ""
        teleop += "" if s.marked else ", unmarked: clients take it for a real arm"
        click.echo(
            f"virtual dVRK {dvrk_version}: /{s.arm}{extra} at {rate:g} Hz on ROS_MASTER_URI={ros.master_uri()} "
            f"({state}; _cp {s.cp_type}{teleop}; Ctrl-C to stop)"
        )
        sys.stdout.flush()

    stats = server.run(duration=duration, stop=stop, on_ready=_ready)
    d = stats.as_dict()
    click.echo(
        f"served {d['cycles']:.0f} cycles in {d['wall_time']:.1f} s ({d['rate_hz']:.1f} Hz), "
        f"{d['physics_steps']:.0f} physics steps ({d['dropped_steps']:.0f} dropped), {d['resets']:.0f} resets, "
        f"servo_cp: {d['servo_received']:.0f} received, {d['ignored_not_ready']:.0f} refused (not ready), "
        f"{d['teleop_writes']:.0f} written by the console's teleoperation"
    )


def _base_frame(text: str) -> Any:
    """``"TX,TY,TZ,RX,RY,RZ"`` (m, deg) -> a rigid transform (4, 4)."""
    import numpy as np
    from scipy.spatial.transform import Rotation

    from cosurgeon.errors import ConfigError

    try:
        v = [float(x) for x in text.split(",")]
    except ValueError:
        v = []
    if len(v) != 6 or not all(np.isfinite(v)):
        raise ConfigError(f"--base-frame must be 6 numbers 'TX,TY,TZ,RX,RY,RZ' (m, deg), got {text!r}")
    t = np.eye(4)
    t[:3, :3] = Rotation.from_euler("xyz", v[3:], degrees=True).as_matrix()
    t[:3, 3] = v[:3]
    return t


@dvrk.command("bench")
@click.option("--arm", default="PSM1", show_default=True, help="The arm's ROS namespace (a running serve-sim).")
@click.option("--rates", default="100,200", show_default=True, help="Client loop rates [Hz], comma separated.")
@click.option("--seconds", type=click.FloatRange(min=0.1), default=2.0, show_default=True, help="Per rate [s].")
@click.option("--json", "as_json", is_flag=True, help="Print one JSON object.")
def bench_cmd(arm: str, rates: str, seconds: float, as_json: bool) -> None:
    """servo_cp -> setpoint_cp round trip and tick jitter against a running arm (moves it by 0.2 mm)."""
    from cosurgeon.bench.ros import bench_ros_loopback
    from cosurgeon.errors import ConfigError

    try:
        rate_list = [float(r) for r in rates.split(",") if r.strip()]
    except ValueError:
        raise ConfigError(f"--rates must be numbers separated by commas, got {rates!r}") from None
    _bring_up(arm)  # the loop-back only enables; a dVRK arm accepts servo_cp once homed
    result = bench_ros_loopback(arm, rates=rate_list, seconds=seconds)
    if as_json:
        emit_json(result)
        return
    click.echo(f"/{result['arm']} measured_cp received at {result['measured_cp_hz']:.1f} Hz")
    for rate, r in result["rates"].items():
        click.echo(
            f"  {rate:>5s} Hz: round trip p50 {r['rtt_p50_ms']:.2f} ms, p99 {r['rtt_p99_ms']:.2f} ms "
            f"({r['lost']} of {r['probes']} superseded); tick lateness p50 {r['jitter_p50_ms'] * 1e3:.0f} us, "
            f"p99 {r['jitter_p99_ms'] * 1e3:.0f} us, max {r['jitter_max_ms'] * 1e3:.0f} us, {r['missed_ticks']} missed"
        )


def _bring_up(arm: str) -> None:
    from cosurgeon.robots.crtk import CRTKRobot, parse_robot_spec

    with CRTKRobot(parse_robot_spec(f"crtk:{arm}"), task_frame=False) as robot:
        robot.bring_up()


@dvrk.command("start")
@click.option("--arm", default="PSM1", show_default=True, help="The arm's ROS namespace (a dVRK console or serve-sim).")
@click.option(
    "--from-disabled/--as-is",
    default=True,
    show_default=True,
    help="Disable the arm first, so the time covers powering and homing (--as-is: bring it up from where it is).",
)
@click.option("--json", "as_json", is_flag=True, help="Print one JSON object.")
def start_cmd(arm: str, from_disabled: bool, as_json: bool) -> None:
    """Bring an arm up as a dVRK script does (enable, home); time enable -> first accepted servo_cp (moves 0.5 mm)."""
    from cosurgeon.robots.crtk import CRTKRobot, parse_robot_spec, time_to_first_servo

    name = parse_robot_spec(f"crtk:{arm}")
    with CRTKRobot(name, task_frame=False) as robot:
        t = time_to_first_servo(robot, from_disabled=from_disabled)
        status = robot.status()
    result = {"arm": name, "cp_type": robot.cp_type, "status": status.describe(), **{f"{k}_s": v for k, v in t.items()}}
    if as_json:
        emit_json(result)
        return
    click.echo(
        f"/{name} is {status.describe()}: enable + home {t['enable_home']:.2f} s, first accepted servo_cp "
        f"{t['first_servo'] * 1e3:.0f} ms after, {t['total']:.2f} s from enable"
    )


@dvrk.command("register")
@click.option("--robot", "robot_spec", required=True, help="The arm, crtk:<ARM> (e.g. crtk:PSM1).")
@click.option(
    "--out",
    type=click.Path(dir_okay=False, path_type=Path),
    required=True,
    help="The registration file to write (versioned JSON; pass it as --registration).",
)
@click.option(
    "--points",
    "n_points",
    type=click.IntRange(4, 12),
    default=6,
    show_default=True,
    help="How many peg tops to touch (4..12), in the order the command names them.",
)
@click.option(
    "--max-residual",
    type=click.FloatRange(min=0.0, min_open=True),
    default=2.0,
    show_default=True,
    help="Refuse the fit if a touch lies further than this from its peg after the fit [mm].",
)
@click.option(
    "--pedals",
    default=None,
    help="The foot pedals' namespace whose clutch and COAG confirm a touch (default: beside the arm, /footpedals).",
)
@click.option(
    "--script",
    "script_path",
    type=click.Path(exists=True, dir_okay=False, path_type=Path),
    default=None,
    help="Touch without a person: a JSON list of base-frame positions [m], one per point; the arm is moved to each "
    "with move_cp (for tests and dry runs against serve-sim).",
)
def register_cmd(
    robot_spec: str, out: Path, n_points: int, max_residual: float, pedals: str | None, script_path: Path | None
) -> None:
    """Register the arm to the peg board: touch N peg tops with the tool tip, fit the rigid transform, write the file.

    The tip is read from measured_cp (the arm's base frame); each touch is confirmed with Enter or the clutch/COAG
    pedal. The fit's RMS and largest residual are shown; over --max-residual nothing is written.
    """
    from cosurgeon.errors import ConfigError
    from cosurgeon.robots.crtk import CRTKRobot, Registration, parse_robot_spec
    from cosurgeon.robots.registration import (
        board_points,
        check_fit,
        fit_registration,
        make_registration_file,
        save_registration,
    )
    from cosurgeon.robots.topics import default_pedals
    from cosurgeon.robots.touch import Confirmation, touch_points

    arm = parse_robot_spec(robot_spec)
    script = None
    if script_path is not None:
        try:
            script = json.loads(script_path.read_text())
        except ValueError as exc:
            raise ConfigError(f"--script {script_path} is not JSON ({exc})") from None
    points = board_points(n=n_points)
    identity = Registration(translation=(0.0, 0.0, 0.0))  # read and move in the arm's base frame
    confirm = None
    with CRTKRobot(arm, registration=identity) as robot:
        if not robot.status().ready:
            click.echo(f"/{arm} is {robot.status().describe()}: enabling and homing it")
            robot.bring_up()
        robot.wait_for_measured_cp()  # the tip is read at once: its first message must have arrived
        if script is None:
            ns = pedals or default_pedals(arm)
            confirm = Confirmation([f"{ns}/clutch", f"{ns}/coag"], keys=True)
        try:
            base = touch_points(robot, points, click.echo, confirm, script)
        finally:
            if confirm is not None:
                confirm.close()
    names = [n for n, _ in points]
    task = [p for _, p in points]
    fit = fit_registration(task, base)
    click.echo(
        f"fit over {len(names)} points: RMS {fit.rms * 1e3:.2f} mm, max {fit.max * 1e3:.2f} mm "
        f"({names[fit.worst]}); " + ", ".join(f"{n} {e * 1e3:.2f}" for n, e in zip(names, fit.residuals, strict=True))
    )
    check_fit(fit, max_residual * 1e-3, names)
    save_registration(out, make_registration_file(arm, names, task, base, fit, max_residual * 1e-3))
    click.echo(f"registration of /{arm} written to {out}: pass --registration {out}")
