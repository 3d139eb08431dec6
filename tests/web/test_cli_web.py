"""``cosurgeon web`` as the user runs it: bad input is one line and a non-zero exit."""

from __future__ import annotations

import socket
from pathlib import Path

import pytest

from cosurgeon.study.storage import StudyDB
from tests.web.conftest import WebStudy, cli

pytest.importorskip("starlette", reason="needs the web extra: pip install 'cosurgeon[web]'")


def _one_line_error(proc: object, *needles: str) -> str:
    assert proc.returncode != 0  # type: ignore[attr-defined]
    lines = proc.stderr.strip().splitlines()  # type: ignore[attr-defined]
    assert len(lines) == 1, lines
    for n in needles:
        assert n in lines[0], lines[0]
    return str(lines[0])


def test_serve_on_a_port_in_use_is_one_line(tmp_path: Path) -> None:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen(1)
        port = s.getsockname()[1]
        proc = cli("web", "serve", "--db", str(tmp_path / "s.db"), "--protocol", "dvrk", "--port", str(port))
    _one_line_error(proc, f"cannot listen on 127.0.0.1:{port}", "pass another --port")
    assert not (tmp_path / "s.db").exists()  # nothing is created before the port is ours


def test_a_second_serve_on_the_same_database_refuses_naming_the_first(web_study: WebStudy) -> None:
    proc = cli("web", "serve", "--db", str(web_study.db), "--protocol", "simulation", "--port", "0")
    _one_line_error(proc, f"{web_study.db} is in use by pid {web_study.proc.pid}", "cosurgeon web serve")
    proc = cli("study", "run", "--db", str(web_study.db), "--protocol", "simulation", "--participants", "1")
    _one_line_error(proc, f"{web_study.db} is in use by pid {web_study.proc.pid}")


def test_invite_errors_are_one_line(tmp_path: Path) -> None:
    missing = tmp_path / "none.db"
    _one_line_error(cli("web", "invite", "--db", str(missing), "--base-url", "http://x:1"), "no study database at")
    unbound = tmp_path / "unbound.db"
    StudyDB.open(unbound).close()  # a study database no study is bound to yet
    _one_line_error(cli("web", "invite", "--db", str(unbound), "--base-url", "http://x:1"), "holds no study yet")
    _one_line_error(cli("web", "invite", "--db", str(unbound), "--base-url", "ftp://x"), "--base-url")
    _one_line_error(cli("web", "serve", "--db", str(unbound), "--protocol", "nope"), "--protocol")
    _one_line_error(cli("web", "serve", "--db", str(unbound), "--protocol", "dvrk", "--bogus"), "--bogus")


def test_serve_refuses_a_simulated_study(tmp_path: Path) -> None:
    db = tmp_path / "sim.db"
    assert cli("study", "run", "--db", str(db), "--protocol", "dvrk", "--participants", "1", "--max-trials", "1",
               "--no-agent-alone").returncode == 0  # fmt: skip
    _one_line_error(cli("web", "serve", "--db", str(db), "--protocol", "dvrk", "--port", "0"), "simulated participants")
