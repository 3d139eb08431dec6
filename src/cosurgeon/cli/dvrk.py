"""``cosurgeon dvrk``: the dVRK over ROS 1 (CRTK). ``serve-sim`` runs the virtual dVRK; ``start`` brings an arm up
(enable, home) and times it; ``bench`` measures the loop.

Thin, like the rest of the CLI: parse, call :mod:`cosurgeon.robots.virtual_dvrk` / :mod:`cosurgeon.bench.ros`, print.
See ``docs/dvrk.md``.
"""

from __future__ import annotations

import json
import signal
import sys
import threading
from typing import Any

import click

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
    )
    stop = threading.Event()

    def _stop(signum: int, frame: Any) -> None:
        stop.set()

    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, _stop)

    def _ready(s: VirtualDVRK) -> None:
        extra = f" and /{mtm_arm.strip('/')} + {pedals}" if mtm else ""
        teleop = f", console teleop {'on' if s.teleop.enabled else 'off'} at {s.console}" if mtm else ""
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
        click.echo(json.dumps(result, indent=2 if sys.stdout.isatty() else None))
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

    with CRTKRobot(parse_robot_spec(f"crtk:{arm}")) as robot:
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
    with CRTKRobot(name) as robot:
        t = time_to_first_servo(robot, from_disabled=from_disabled)
        status = robot.status()
    result = {"arm": name, "cp_type": robot.cp_type, "status": status.describe(), **{f"{k}_s": v for k, v in t.items()}}
    if as_json:
        click.echo(json.dumps(result, indent=2 if sys.stdout.isatty() else None))
        return
    click.echo(
        f"/{name} is {status.describe()}: enable + home {t['enable_home']:.2f} s, first accepted servo_cp "
        f"{t['first_servo'] * 1e3:.0f} ms after, {t['total']:.2f} s from enable"
    )
