"""``cosurgeon web``: a study in the browser (serve it, invite participants), and ``cosurgeon bench web``.

Thin: parse, call :mod:`cosurgeon.web`, print. docs/web-study.md takes a lab from ``web serve`` to a link it can send.
"""

from __future__ import annotations

from pathlib import Path

import click

from cosurgeon.cli.common import emit_json
from cosurgeon.errors import require


@click.group()
def web() -> None:
    """A study in the browser: remote participants on the server's controller and study database."""


@web.command("serve")
@click.option(
    "--db",
    "db_path",
    type=click.Path(dir_okay=False, path_type=Path),
    required=True,
    help="Study database (created if missing; a restart resumes it).",
)
@click.option("--protocol", type=click.Choice(["simulation", "dvrk"]), required=True, help="Study design.")
@click.option("--host", default="127.0.0.1", show_default=True, help="Address to listen on (0.0.0.0: every one).")
@click.option("--port", type=click.IntRange(0, 65535), default=8080, show_default=True, help="TCP port.")
@click.option("--seed", type=int, default=0, show_default=True, help="Study seed (block orders, trial seeds).")
@click.option(
    "--agent",
    default=None,
    help="'expert' or a checkpoint / shipped agent [default: the paper's agent of --protocol: dvrk tgail, simulation "
    "maxent-irl, as `study run`].",
)
@click.option(
    "--time-limit",
    type=click.FloatRange(min=1.0),
    default=None,
    help="Per trial [s]; default: the protocol's (simulation 600, dvrk 300).",
)
@click.option("--tlx/--no-tlx", default=False, show_default=True, help="Also ask the weighted NASA-TLX per test block.")
@click.option(
    "--stale-ms",
    type=click.FloatRange(min=20.0, max=1000.0),
    default=100.0,
    show_default=True,
    help="Input older than this is late: the tool holds (docs/web-study.md, the late-input rule) [ms].",
)
@click.option(
    "--max-sessions", type=click.IntRange(min=1), default=8, show_default=True, help="Trials running at once."
)
def web_serve(
    db_path: Path,
    protocol: str,
    host: str,
    port: int,
    seed: int,
    agent: str | None,
    time_limit: float | None,
    tlx: bool,
    stale_ms: float,
    max_sessions: int,
) -> None:
    """Serve the study: prints the experimenter's link, then runs until Ctrl-C."""
    require("starlette", "web", what="the study server")
    require("uvicorn", "web", what="the study server")
    from cosurgeon.study.model import default_agent
    from cosurgeon.web.app import Limits
    from cosurgeon.web.server import ServeConfig, serve

    agent = agent or default_agent(protocol)

    cfg = ServeConfig(
        db_path,
        protocol,
        host,
        port,
        seed,
        agent,
        time_limit,
        tlx,
        stale_ms / 1000.0,
        Limits(max_sessions=max_sessions),
    )
    serve(cfg, say=lambda text: click.echo(text))


@web.command("invite")
@click.option(
    "--db",
    "db_path",
    type=click.Path(dir_okay=False, path_type=Path),
    required=True,
    help="Study database (started by `cosurgeon web serve`).",
)
@click.option("--base-url", required=True, help="The server's address as participants reach it, e.g. http://lab:8080")
@click.option("--n", "n", type=click.IntRange(1, 1000), default=1, show_default=True, help="Participants to add.")
@click.option("--json", "as_json", is_flag=True, help="Print one JSON object.")
def web_invite(db_path: Path, base_url: str, n: int, as_json: bool) -> None:
    """Add participants and print one unguessable link each (shown once: the database keeps only a hash)."""
    from cosurgeon.study.storage import StudyDB
    from cosurgeon.web.access import invite

    if not base_url.startswith(("http://", "https://")):
        raise click.BadParameter(f"{base_url!r} is not an http:// or https:// address", param_hint="--base-url")
    with StudyDB.open(db_path, create=False) as db:
        invites = invite(db, n)
    links = [{"participant": i.participant, "link": i.link(base_url)} for i in invites]
    if as_json:
        emit_json({"db": str(db_path), "invited": links})
        return
    for row in links:
        click.echo(f"participant {row['participant']}: {row['link']}")


@click.command("web")
@click.option("--n", "ns", default="1,2,4,8", show_default=True, help="Comma-separated numbers of simulated pages.")
@click.option(
    "--seconds", type=click.FloatRange(min=1.0), default=8.0, show_default=True, help="Length of each trial [s]."
)
@click.option("--json", "as_json", is_flag=True, help="Print one JSON object.")
def bench_web_cmd(ns: str, seconds: float, as_json: bool) -> None:
    """N simulated browser pages against a real study server: tick p99 vs the 20 ms budget, frames/s, round trip."""
    require("starlette", "web", what="the web benchmark")
    from cosurgeon.provenance import run_record
    from cosurgeon.web.bench import bench_web

    try:
        counts = tuple(int(v) for v in ns.split(",") if v.strip())
    except ValueError:
        raise click.BadParameter(f"{ns!r} is not a comma-separated list of whole numbers", param_hint="--n") from None
    if not counts or min(counts) < 1:
        raise click.BadParameter("give numbers of pages of at least 1", param_hint="--n")
    result = bench_web(counts, seconds)
    record = run_record("bench web", {"n": list(counts), "seconds": seconds}, None, **result)
    if as_json:
        emit_json(record)
        return
    click.echo(f"{'N':>3} {'tick p50':>9} {'tick p99':>9} {'period p99':>11} {'frames/s min':>13} {'rtt p50':>8} "
               f"{'rtt p99':>8} fits")  # fmt: skip
    for r in result["rounds"]:

        def ms(v: float | None) -> str:
            return "-" if v is None else f"{v:.2f}"

        click.echo(
            f"{r['n']:>3} {ms(r['tick_p50_ms_median']):>9} {ms(r['tick_p99_ms_worst']):>9} "
            f"{ms(r['period_p99_ms_worst']):>11} {r['frames_per_s_min']:>13.1f} {ms(r['rtt_p50_ms_median']):>8} "
            f"{ms(r['rtt_p99_ms_worst']):>8} {'yes' if r['fits'] else 'no'}"
        )
    click.echo(
        f"largest N within the {result['budget_ms']:.0f} ms budget: {result['largest_fitting_n']} "
        f"({result['cpus']} CPUs, load average before {result['load_before']})"
    )
