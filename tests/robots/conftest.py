"""Fixtures for the ROS 1 bridge: a real roscore, and the virtual dVRK in a subprocess.

``ros_master`` (session) uses the master at ``ROS_MASTER_URI`` if one answers, else starts ``roscore -p <free port>`` on
127.0.0.1 with a temporary ``ROS_HOME``, and stops it at the end. Each pytest process (xdist worker) has one rospy node
(rospy allows one per process), on that master; servers run as ``python -m cosurgeon.cli.main dvrk serve-sim`` in
subprocesses, under unique namespaces so that workers sharing one master never cross.

Tests marked ``ros`` are skipped only when ROS 1 is not installed (``bash scripts/install-ros.sh`` installs it).
"""

from __future__ import annotations

import contextlib
import os
import signal
import socket
import subprocess
import sys
import time
import uuid
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pytest

from cosurgeon.robots import ros

REPO = Path(__file__).resolve().parents[2]


def _load_prctl() -> Callable[..., int] | None:
    if not sys.platform.startswith("linux"):
        return None
    import ctypes

    try:
        return ctypes.CDLL(None, use_errno=True).prctl  # type: ignore[no-any-return]
    except (OSError, AttributeError):
        return None


_PRCTL = _load_prctl()  # looked up here, in the parent: the child between fork and exec must not import or load


def _die_with_parent() -> None:
    """In a child before ``exec``: on Linux, ask for SIGTERM when the test process dies (a killed pytest leaves no
    roscore or serve-sim behind; they run in their own session, so a signal to pytest's group does not reach them)."""
    if _PRCTL is not None:
        _PRCTL(1, int(signal.SIGTERM))  # PR_SET_PDEATHSIG


def _start_as_the_arm() -> None:
    """In a virtual dVRK's child before ``exec``: :func:`_die_with_parent`, and a higher scheduling priority where the
    system allows it (nice -5; root in CI). A real dVRK's controller runs on a machine of its own at a real-time
    priority; here the virtual arm shares two cores with the test workers, and without it its 100 Hz ``measured_cp``
    fell to 85 Hz in a full run (the rate tests failed on load, not on the arm)."""
    _die_with_parent()
    with contextlib.suppress(OSError):  # not permitted: the arm runs at the default priority
        os.nice(-5)


def ros_installed() -> bool:
    """Whether rospy is where cosurgeon looks for it and roscore is on PATH (checked without importing rospy, so that
    collecting these tests leaves ``sys.path`` alone)."""
    dirs = os.environ.get("COSURGEON_ROS_DIST_PACKAGES", ros.DEFAULT_DIST_PACKAGES).split(os.pathsep)
    has_rospy = "rospy" in sys.modules or any((Path(d) / "rospy" / "__init__.py").is_file() for d in dirs if d)
    return has_rospy and any((Path(d) / "roscore").is_file() for d in os.environ.get("PATH", "").split(os.pathsep))


ROS = ros_installed()
needs_ros = pytest.mark.skipif(not ROS, reason="ROS 1 is not installed (bash scripts/install-ros.sh)")


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def master_pid(uri: str) -> int | None:
    """The rosmaster's own pid (roslaunch runs it in a session of its own, outside roscore's process group)."""
    import xmlrpc.client

    if not ros.master_online(uri, 0.3):
        return None
    try:
        code, _, pid = xmlrpc.client.ServerProxy(uri).getPid("/test")
    except OSError:
        return None
    return int(pid) if code == 1 else None


@dataclass
class Roscore:
    """A roscore this test session started (``proc`` None when an existing master is used)."""

    uri: str
    proc: subprocess.Popen[bytes] | None
    env: dict[str, str]
    master: int | None = None

    def crash(self) -> None:
        """SIGKILL the master process itself (what a crash of roscore looks like to its nodes)."""
        if self.master is not None:
            with contextlib.suppress(ProcessLookupError):
                os.kill(self.master, signal.SIGKILL)

    def stop(self) -> None:
        """End roscore cleanly (SIGINT: roslaunch stops rosmaster and rosout), then kill what is left."""
        if self.proc is None:
            return
        if self.proc.poll() is None:
            with contextlib.suppress(ProcessLookupError):
                os.killpg(self.proc.pid, signal.SIGINT)
            try:
                self.proc.wait(10)
            except subprocess.TimeoutExpired:
                with contextlib.suppress(ProcessLookupError):
                    os.killpg(self.proc.pid, signal.SIGKILL)
                self.proc.wait(5)
        if self.master is not None and master_pid(self.uri) == self.master:
            self.crash()  # rosmaster still answers: roslaunch did not get to it


def start_roscore(home: Path) -> Roscore:
    """``roscore -p <free port>`` on 127.0.0.1 in its own process group; waits until it answers (10 s)."""
    port = free_port()
    uri = f"http://127.0.0.1:{port}"
    home.mkdir(parents=True, exist_ok=True)
    env = dict(
        os.environ,
        ROS_MASTER_URI=uri,
        ROS_IP="127.0.0.1",
        ROS_HOSTNAME="localhost",
        ROS_HOME=str(home),
        ROS_LOG_DIR=str(home / "log"),
    )
    log = open(home / f"roscore-{port}.log", "wb")  # noqa: SIM115  (kept open for the process's life)
    proc = subprocess.Popen(
        ["roscore", "-p", str(port)],
        env=env,
        stdout=log,
        stderr=subprocess.STDOUT,
        start_new_session=True,
        preexec_fn=_die_with_parent,
    )
    core = Roscore(uri, proc, env)
    end = time.monotonic() + 10.0
    while not ros.master_online(uri, 0.3):
        if proc.poll() is not None or time.monotonic() > end:
            core.stop()
            pytest.fail(f"roscore did not start on {uri}; see {home}")
        time.sleep(0.1)
    core.master = master_pid(uri)
    return core


@pytest.fixture(scope="session")
def ros_master(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Roscore]:
    """The session's ROS master; this process's environment points at it (ROS_MASTER_URI, ROS_IP, ROS_HOME...)."""
    if not ROS:
        pytest.skip("ROS 1 is not installed (bash scripts/install-ros.sh)")
    home = tmp_path_factory.mktemp("ros_home")
    saved = {k: os.environ.get(k) for k in ("ROS_MASTER_URI", "ROS_IP", "ROS_HOSTNAME", "ROS_HOME", "ROS_LOG_DIR")}
    os.environ.setdefault("COSURGEON_ROS_MSG_DIR", str(tmp_path_factory.getbasetemp() / "ros_msgs"))
    uri = os.environ.get("ROS_MASTER_URI")
    if uri and ros.master_online(uri, 0.5):
        os.environ.setdefault("ROS_HOME", str(home))
        os.environ.setdefault("ROS_LOG_DIR", str(home / "log"))
        yield Roscore(uri, None, dict(os.environ))
        return
    core = start_roscore(home)
    os.environ.update({k: core.env[k] for k in saved})
    try:
        yield core
    finally:
        core.stop()
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


def unique_ns(prefix: str = "t") -> str:
    """A namespace no other test process uses (workers may share one master)."""
    return f"{prefix}{os.getpid()}_{uuid.uuid4().hex[:6]}"


@dataclass
class Server:
    """A ``cosurgeon dvrk serve-sim`` subprocess; its output goes to a log file, which never blocks it as a pipe can."""

    arm: str
    mtm: str
    pedals: str
    proc: subprocess.Popen[bytes]
    log: Path

    @property
    def console(self) -> str:
        """The console's namespace (beside the arm, as serve-sim puts it)."""
        return "/" + self.arm.rpartition("/")[0] + "/console"

    def stop(self) -> str:
        """Stop it (SIGTERM, as Ctrl-C would) and return its output."""
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
            try:
                self.proc.wait(10)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(5)
        return self.log.read_text(errors="replace") if self.log.exists() else ""


def start_server(env: dict[str, str], *args: str, mtm: bool = True, wait: float = 30.0) -> Server:
    """Start serve-sim under a unique namespace and wait for its first ``measured_cp`` (via the master's topic list)."""
    ns = unique_ns()
    arm, mtm_arm, pedals = f"{ns}/PSM1", f"{ns}/MTMR", f"/{ns}/footpedals"
    cmd = [sys.executable, "-m", "cosurgeon.cli.main", "dvrk", "serve-sim", "--arm", arm, *args]
    if mtm:
        cmd += ["--mtm", "--mtm-arm", mtm_arm, "--pedals", pedals]
    log = Path(env.get("ROS_HOME", "/tmp")) / f"serve-sim-{ns}.log"
    with open(log, "wb") as out:
        proc = subprocess.Popen(cmd, env=env, cwd=REPO, stdout=out, stderr=subprocess.STDOUT, start_new_session=True,
                                preexec_fn=_start_as_the_arm)  # fmt: skip
    server = Server(arm, mtm_arm, pedals, proc, log)
    end = time.monotonic() + wait
    import xmlrpc.client

    master = xmlrpc.client.ServerProxy(env["ROS_MASTER_URI"])
    while True:
        if proc.poll() is not None:
            pytest.fail(f"serve-sim exited early:\n{server.stop()}")
        try:
            _, _, topics = master.getPublishedTopics("/test", "")
            if any(name == f"/{arm}/scene" or name == f"/{arm}/cosurgeon/scene" for name, _ in topics):
                break
        except OSError:
            pass
        if time.monotonic() > end:
            out = server.stop()
            pytest.fail(f"serve-sim did not come up within {wait:g} s:\n{out}")
        time.sleep(0.1)
    return server


@pytest.fixture(scope="module")
def server(ros_master: Roscore) -> Iterator[Server]:
    """A virtual dVRK (PSM + simulated MTM + console) for this test module, as a dVRK starts: DISABLED, 100 Hz."""
    s = start_server(dict(os.environ), "--homing-time", "0.3")
    yield s
    s.stop()


def bring_up(arm: str) -> None:
    """Enable and home ``arm`` (in this process's node), as a dVRK script does before using it."""
    from cosurgeon.robots.crtk import CRTKRobot

    with CRTKRobot(arm) as r:
        if r.operating_state() == "FAULT":
            r.disable()
        r.bring_up()


class Counter:
    """Counts the messages on a topic (a second subscriber in this process)."""

    def __init__(self, topic: str, cls: Any) -> None:
        self.times: list[float] = []
        self.msgs: list[Any] = []
        self.last: Any = None
        self._sub = ros.import_rospy().Subscriber(topic, cls, self._cb, queue_size=100)

    def _cb(self, msg: Any) -> None:
        self.times.append(time.perf_counter())
        self.msgs.append(msg)
        self.last = msg

    def wait_connected(self, timeout: float = 5.0) -> None:
        end = time.monotonic() + timeout
        while self._sub.get_num_connections() == 0 and time.monotonic() < end:
            time.sleep(0.01)

    def close(self) -> None:
        self._sub.unregister()


def publish_once(topic: str, cls: Any, msg: Any) -> float:
    """Publish one message once a subscriber is connected (ROS 1 drops messages sent before that); returns the time it
    was sent [s, time.perf_counter]."""
    rospy = ros.import_rospy()
    pub = rospy.Publisher(topic, cls, queue_size=5)
    end = time.monotonic() + 5.0
    while pub.get_num_connections() == 0 and time.monotonic() < end:
        time.sleep(0.01)
    sent = time.perf_counter()
    pub.publish(msg)
    time.sleep(0.05)
    pub.unregister()
    return sent
