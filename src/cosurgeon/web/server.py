"""``serve``: bind the study database, hold it, print the experimenter's link and run the server (uvicorn).

The database is held with :func:`cosurgeon.study.lock.study_lock` for as long as the server runs, so a second
``web serve`` or ``study run`` on it refuses. The port is bound here, before anything else starts, so a port in use
is a one-line error. Uvicorn's access log is off: the links carry tokens.
"""

from __future__ import annotations

import functools
import socket
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from cosurgeon.errors import ConfigError, CosurgeonError
from cosurgeon.study.lock import study_lock
from cosurgeon.study.storage import StudyDB
from cosurgeon.web.access import bind_web_study, experimenter_token
from cosurgeon.web.app import Limits, StudyServer
from cosurgeon.web.session import StudySettings

__all__ = ["ServeConfig", "bind_socket", "open_study", "serve"]


@dataclass(frozen=True)
class ServeConfig:
    """What ``cosurgeon web serve`` serves."""

    db_path: Path
    """The study database (created if missing)."""
    protocol: str
    """``simulation`` or ``dvrk``."""
    host: str = "127.0.0.1"
    """The address to listen on (``0.0.0.0`` for every interface)."""
    port: int = 8080
    """The TCP port (0: a free one)."""
    seed: int = 0
    """The study seed."""
    agent: str = "expert"
    """``expert`` or a checkpoint / shipped agent."""
    time_limit: float | None = None
    """Per trial [s]; None: the protocol's."""
    tlx: bool = False
    """Also ask the weighted NASA-TLX after each test block."""
    stale_after: float = 0.1
    """The late-input rule's age limit [s]."""
    limits: Limits = field(default_factory=Limits)
    """Connections, message sizes and rates."""


def bind_socket(host: str, port: int) -> socket.socket:
    """A listening TCP socket on ``host:port``.

    Raises:
        CosurgeonError: the port is in use or the address is not this machine's; one line.
    """
    try:
        infos = socket.getaddrinfo(host, port, type=socket.SOCK_STREAM)
    except socket.gaierror:
        raise CosurgeonError(f"cannot resolve --host {host!r}; pass an address of this machine") from None
    family, _, _, _, addr = infos[0]
    sock = socket.socket(family, socket.SOCK_STREAM)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    try:
        sock.bind(addr)
        sock.listen(128)
    except OSError as exc:
        sock.close()
        raise CosurgeonError(
            f"cannot listen on {host}:{port} ({exc.strerror}); pass another --port or --host"
        ) from None
    sock.setblocking(False)
    return sock


def open_study(cfg: ServeConfig) -> tuple[StudySettings, str]:
    """Bind (or check) the database for ``cfg`` and load the agent; returns the settings and the experimenter's token.

    Raises:
        CosurgeonError: an unknown protocol, a missing agent, or a database of another study.
    """
    from cosurgeon.agents.registry import shared_control_agent
    from cosurgeon.control.controller import SharedControlConfig
    from cosurgeon.provenance import config_dict, package_versions
    from cosurgeon.study.protocol import get_protocol

    protocol = get_protocol(cfg.protocol)
    shared = SharedControlConfig(time_limit=protocol.time_limit if cfg.time_limit is None else cfg.time_limit)
    make_agent = functools.partial(shared_control_agent, cfg.agent)
    make_agent(shared)  # a missing or corrupt agent fails here, before anything is stored
    record: dict[str, Any] = {
        "operator": "person",
        "agent": cfg.agent,
        "shared_control": config_dict(shared),
        "interface": "web",
        "stale_after_s": cfg.stale_after,
    }
    with StudyDB.open(cfg.db_path) as db:
        bind_web_study(db, protocol, cfg.seed, record, package_versions())
        token = experimenter_token(db)
    settings = StudySettings(cfg.db_path, protocol, cfg.seed, make_agent, shared, cfg.tlx, cfg.stale_after)
    return settings, token


def serve(cfg: ServeConfig, say: Callable[[str], None] = print) -> None:
    """Run the study server until interrupted (see the module docstring)."""
    import uvicorn

    if not 0 <= cfg.port <= 65535:
        raise ConfigError(f"--port must be 0..65535, got {cfg.port}")
    sock = bind_socket(cfg.host, cfg.port)
    try:
        with study_lock(cfg.db_path, f"cosurgeon web serve --db {cfg.db_path} --protocol {cfg.protocol}"):
            settings, token = open_study(cfg)
            server = StudyServer(settings, cfg.limits)
            host, port = sock.getsockname()[:2]
            shown = cfg.host if cfg.host not in ("0.0.0.0", "::") else socket.gethostname()
            say(f"experimenter: http://{_url_host(shown)}:{port}/experimenter?token={token}")
            say(f"serving the {settings.protocol.name} study in {cfg.db_path} on {host}:{port} (Ctrl-C stops)")
            config = uvicorn.Config(
                server.app(),
                log_level="warning",
                access_log=False,
                ws_max_size=max(cfg.limits.max_message_bytes * 4, 65536),
                ws_ping_interval=10.0,
                ws_ping_timeout=10.0,
                lifespan="off",
            )
            uvicorn.Server(config).run(sockets=[sock])
    finally:
        sock.close()


def _url_host(host: str) -> str:
    return f"[{host}]" if ":" in host else host
