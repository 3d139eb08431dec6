"""A real study server (``cosurgeon web serve`` in a subprocess, on a free loopback port) and Debian's headless
Chromium driven by Selenium through Debian's chromedriver. Nothing here mocks the browser or the server.

The browser tests skip only where Chromium, chromedriver or the ``web`` extra is not installed
(``bash scripts/install-system-deps.sh --test`` installs the first two, ``make install`` the third).
"""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time
import urllib.error
import urllib.request
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pytest

CHROMIUM = shutil.which("chromium") or "/usr/bin/chromium"
CHROMEDRIVER = shutil.which("chromedriver") or "/usr/bin/chromedriver"


def cli(*args: str, timeout: float = 120) -> subprocess.CompletedProcess[str]:
    """``cosurgeon ARGS`` as the user runs it."""
    return subprocess.run(
        [sys.executable, "-m", "cosurgeon.cli.main", *args], capture_output=True, text=True, timeout=timeout
    )


@dataclass
class WebStudy:
    """A running ``cosurgeon web serve`` and its database."""

    db: Path
    proc: subprocess.Popen[str]
    base: str
    experimenter_url: str
    lines: list[str] = field(default_factory=list)

    @property
    def token(self) -> str:
        return self.experimenter_url.split("token=", 1)[1]

    def invite(self, n: int = 1) -> list[str]:
        """``cosurgeon web invite`` (a second process beside the server, as a lab runs it): the links."""
        out = cli("web", "invite", "--db", str(self.db), "--base-url", self.base, "--n", str(n), "--json")
        assert out.returncode == 0, out.stderr
        return [row["link"] for row in json.loads(out.stdout)["invited"]]

    def get(self, path: str, headers: dict[str, str] | None = None) -> tuple[int, bytes]:
        req = urllib.request.Request(self.base + path, headers=headers or {})
        try:
            with urllib.request.urlopen(req, timeout=30) as r:
                return r.status, r.read()
        except urllib.error.HTTPError as exc:
            return exc.code, exc.read()

    def get_json(self, path: str, headers: dict[str, str] | None = None) -> tuple[int, Any]:
        status, raw = self.get(path, headers)
        return status, json.loads(raw)

    def post(self, path: str, body: Any, headers: dict[str, str] | None = None) -> tuple[int, Any]:
        data = body if isinstance(body, bytes) else json.dumps(body).encode()
        req = urllib.request.Request(
            self.base + path, data=data, method="POST", headers={"Content-Type": "application/json", **(headers or {})}
        )
        try:
            with urllib.request.urlopen(req, timeout=30) as r:
                return r.status, json.loads(r.read())
        except urllib.error.HTTPError as exc:
            return exc.code, json.loads(exc.read() or b"{}")


def start_server(db: Path, *extra: str, protocol: str = "simulation", time_limit: float = 2.0) -> WebStudy:
    """Start ``cosurgeon web serve`` on a free loopback port; returns when it listens."""
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    cmd = [sys.executable, "-m", "cosurgeon.cli.main", "web", "serve", "--db", str(db), "--protocol", protocol,
           "--host", "127.0.0.1", "--port", "0", "--time-limit", str(time_limit), *extra]  # fmt: skip
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=env)
    assert proc.stdout is not None
    lines: list[str] = []
    deadline = time.monotonic() + 60
    url = None
    while time.monotonic() < deadline:
        line = proc.stdout.readline()
        if not line:
            break
        lines.append(line.rstrip())
        if line.startswith("experimenter: "):
            url = line.split(" ", 1)[1].strip()
        if line.startswith("serving "):
            break
    if url is None or proc.poll() is not None:
        proc.kill()
        raise AssertionError("the server did not start: " + "\n".join(lines))
    m = re.match(r"(http://[^/]+)/", url)
    assert m
    return WebStudy(db, proc, m.group(1), url, lines)


def stop_server(study: WebStudy) -> None:
    study.proc.terminate()
    try:
        study.proc.wait(timeout=15)
    except subprocess.TimeoutExpired:
        study.proc.kill()
        study.proc.wait(timeout=5)


@pytest.fixture
def web_study(tmp_path: Path) -> Iterator[WebStudy]:
    pytest.importorskip("starlette", reason="needs the web extra: pip install 'cosurgeon[web]'")
    study = start_server(tmp_path / "study.db")
    yield study
    stop_server(study)


@pytest.fixture(scope="module")
def shared_web_study(tmp_path_factory: pytest.TempPathFactory) -> Iterator[WebStudy]:
    """One server for a module's tests (each test invites its own participants)."""
    pytest.importorskip("starlette", reason="needs the web extra: pip install 'cosurgeon[web]'")
    study = start_server(tmp_path_factory.mktemp("web") / "study.db")
    yield study
    stop_server(study)


@pytest.fixture
def browser() -> Iterator[Any]:
    """Debian's headless Chromium through Debian's chromedriver (Selenium), with a fresh profile."""
    if not (Path(CHROMIUM).exists() and Path(CHROMEDRIVER).exists()):
        pytest.skip("needs Debian's chromium and chromium-driver: bash scripts/install-system-deps.sh --test")
    webdriver = pytest.importorskip("selenium.webdriver", reason="needs the web extra: pip install 'cosurgeon[web]'")
    from selenium.webdriver.chrome.service import Service

    profile = tempfile.mkdtemp(prefix="cosurgeon-chromium-")
    opts = webdriver.ChromeOptions()
    opts.binary_location = CHROMIUM
    for flag in (
        "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
        "--disable-background-networking", "--disable-component-update", "--disable-sync",
        "--disable-dev-shm-usage", "--enable-unsafe-swiftshader", "--window-size=1000,900",
        f"--user-data-dir={profile}",
    ):  # fmt: skip
        opts.add_argument(flag)
    driver = webdriver.Chrome(service=Service(CHROMEDRIVER), options=opts)
    driver.set_page_load_timeout(30)
    try:
        yield driver
    finally:
        driver.quit()
        shutil.rmtree(profile, ignore_errors=True)


def wait_for(driver: Any, script: str, timeout: float = 30.0, poll: float = 0.1) -> Any:
    """Poll the page until ``script`` (a JavaScript expression) is truthy; returns its value."""
    deadline = time.monotonic() + timeout
    value = None
    while time.monotonic() < deadline:
        value = driver.execute_script(f"return {script};")
        if value:
            return value
        time.sleep(poll)
    raise AssertionError(f"timed out waiting for {script!r} (last {value!r})")


def token_of(link: str) -> str:
    return link.rsplit("/", 1)[1]


def ws_url(study: WebStudy, link: str) -> str:
    return study.base.replace("http://", "ws://") + "/ws/p/" + token_of(link)


def play_trial(study: WebStudy, link: str, keys: str = "", timeout: float = 60.0) -> dict[str, Any]:
    """One trial from a simulated page (a WebSocket client in Python, as the benchmark's): ``ready``, then the
    input state every 20 ms, answering each ping at once; returns the server's ``trial_end``."""
    import threading

    from websockets.sync.client import connect

    end: dict[str, Any] = {}
    with connect(ws_url(study, link), open_timeout=30) as ws:
        assert json.loads(ws.recv(timeout=30))["type"] == "hello"
        ws.send(json.dumps({"type": "ready"}))
        state = {"seq": 0, "echo": None, "run": True}
        lock = threading.Lock()

        def send() -> None:
            with lock:
                msg: dict[str, Any] = {"type": "input", "seq": state["seq"], "keys": keys, "jaw": 0}
                if state["echo"] is not None:
                    msg["echo"], state["echo"] = state["echo"], None
                state["seq"] += 1
                ws.send(json.dumps(msg))

        def loop() -> None:
            while state["run"]:
                try:
                    send()
                except Exception:
                    return
                time.sleep(0.02)

        sender = threading.Thread(target=loop, daemon=True)
        sender.start()
        deadline = time.monotonic() + timeout
        try:
            while time.monotonic() < deadline:
                msg = json.loads(ws.recv(timeout=timeout))
                if msg["type"] == "frame" and "ping" in msg:
                    with lock:
                        state["echo"] = msg["ping"]
                    send()
                elif msg["type"] == "trial_end":
                    end = msg
                    break
        finally:
            state["run"] = False
            sender.join(timeout=2)
    assert end, "no trial_end"
    return end


def consent(study: WebStudy, link: str) -> dict[str, Any]:
    status, state = study.post(f"/api/p/{token_of(link)}/consent", {})
    assert status == 200, state
    return state
