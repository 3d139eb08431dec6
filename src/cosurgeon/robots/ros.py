"""ROS 1 for the dVRK bridge, imported lazily: rospy from Debian's packages, the vendored crtk_msgs, one node.

ROS 1 is installed from Debian's packages (``bash scripts/install-ros.sh``) into the *system* Python's
``/usr/lib/python3/dist-packages``; the project's virtual environment runs another Python 3.11 build. Both are CPython
3.11, so the pure-Python ROS client (rospy, genpy, rosgraph) and its few compiled helpers import in the venv once that
directory is on ``sys.path``. :func:`import_rospy` *appends* it (never prepends), so every package the venv has, numpy
first of all, still comes from the venv; only what the venv lacks (rospy and its dependencies) comes from Debian. Only
the bridge (:mod:`cosurgeon.robots.crtk`, :mod:`cosurgeon.robots.virtual_dvrk`, :mod:`cosurgeon.operators.mtm`) calls
it; the rest of cosurgeon never touches ROS.

``crtk_msgs`` is not packaged by Debian. Its three messages that the dVRK topics use are vendored as ``.msg`` files
(``cosurgeon/robots/msg/crtk_msgs/``) and :func:`ensure_crtk_msgs` generates their Python classes with genpy's own
generator (:class:`genpy.generator.MsgGenerator`, what catkin's ``genmsg_py.py`` runs) at first use, into a cache
directory keyed by the definitions' hash: ``$COSURGEON_ROS_MSG_DIR``, else ``$XDG_CACHE_HOME/cosurgeon/ros_msgs``
(``~/.cache/cosurgeon/ros_msgs``). ``bash scripts/install-ros.sh --gen-msgs`` does it at install time.

Environment:
    ``COSURGEON_ROS_DIST_PACKAGES``: where rospy lives (default ``/usr/lib/python3/dist-packages``; ``os.pathsep``
    separated for several, e.g. a catkin workspace's ``lib/python3/dist-packages``).
    ``COSURGEON_ROS_MSG_DIR``: the generated-messages cache.
    ``ROS_MASTER_URI``, ``ROS_IP``/``ROS_HOSTNAME``: as for any ROS 1 node.
"""

from __future__ import annotations

import contextlib
import hashlib
import importlib
import os
import shutil
import sys
import tempfile
import threading
import time
import xmlrpc.client
from collections.abc import Callable, Iterable
from pathlib import Path
from types import ModuleType
from typing import Any, TypeVar

from cosurgeon.errors import CosurgeonError, MissingExtraError
from cosurgeon.robots.base import RobotTimeoutError

__all__ = [
    "CRTK_MSG_DIR",
    "DEFAULT_DIST_PACKAGES",
    "RosMasterError",
    "RosMissingError",
    "RosTimeoutError",
    "ensure_crtk_msgs",
    "ensure_crtk_srv_module",
    "ensure_node",
    "import_rospy",
    "master_online",
    "master_uri",
    "msg_cache_dir",
    "register",
    "ros_modules",
    "topic_publishers",
    "topic_types",
    "unregister",
]

DEFAULT_DIST_PACKAGES = "/usr/lib/python3/dist-packages"
#: The vendored crtk_msgs definitions (collaborative-robotics/crtk_msgs, msg/).
CRTK_MSG_DIR = Path(__file__).resolve().parent / "msg" / "crtk_msgs"
_INSTALL_HINT = "install ROS 1 with: bash scripts/install-ros.sh"
_lock = threading.Lock()
_T = TypeVar("_T")


class RosMissingError(MissingExtraError):
    """ROS 1 (rospy, genpy, the standard messages) is not installed where cosurgeon looks for it."""


class RosMasterError(CosurgeonError, ConnectionError):
    """No ROS master answers at ``ROS_MASTER_URI``."""


class RosTimeoutError(RobotTimeoutError, CosurgeonError):
    """The robot or the ROS master stopped answering (a :class:`~cosurgeon.robots.base.RobotTimeoutError` that the CLI
    reports in one line, being also a :class:`~cosurgeon.errors.CosurgeonError`)."""


def _dist_packages() -> list[str]:
    raw = os.environ.get("COSURGEON_ROS_DIST_PACKAGES", DEFAULT_DIST_PACKAGES)
    return [p for p in raw.split(os.pathsep) if p]


def import_rospy() -> ModuleType:
    """Import rospy (and make genpy, rosgraph and the standard messages importable), appending ROS's path if needed.

    The ROS directories are appended to ``sys.path``, never prepended, so the venv's packages keep precedence.

    Raises:
        RosMissingError: rospy cannot be imported; the message says to run ``bash scripts/install-ros.sh``.
    """
    with _lock:
        if "rospy" in sys.modules:
            return sys.modules["rospy"]
        for path in _dist_packages():
            if path not in sys.path and os.path.isdir(path):
                sys.path.append(path)
        try:
            return importlib.import_module("rospy")
        except ImportError as exc:
            where = os.pathsep.join(_dist_packages())
            raise RosMissingError(
                f"the dVRK bridge needs ROS 1 (rospy) but it does not import from {where} ({exc}); {_INSTALL_HINT}"
            ) from None


def ros_modules() -> dict[str, Any]:
    """rospy and the message modules the bridge uses, importing them on first call.

    Returns:
        ``{"rospy", "geometry_msgs", "sensor_msgs", "std_msgs", "crtk_msgs"}`` mapped to their ``.msg`` modules
        (``rospy`` to rospy itself), and ``"crtk_srv"`` to ``crtk_msgs.srv``.

    Raises:
        RosMissingError: ROS 1 or one of the standard message packages is not installed.
    """
    rospy = import_rospy()
    mods: dict[str, Any] = {"rospy": rospy}
    for pkg in ("geometry_msgs", "sensor_msgs", "std_msgs"):
        try:
            mods[pkg] = importlib.import_module(f"{pkg}.msg")
        except ImportError:
            raise RosMissingError(f"the ROS message package {pkg} is missing; {_INSTALL_HINT}") from None
    mods["crtk_msgs"] = ensure_crtk_msgs_module()
    mods["crtk_srv"] = ensure_crtk_srv_module()
    return mods


# ------------------------------------------------------------------------------------------------------ messages
def msg_cache_dir() -> Path:
    """Where generated message classes are cached: ``$COSURGEON_ROS_MSG_DIR`` or ``~/.cache/cosurgeon/ros_msgs``."""
    explicit = os.environ.get("COSURGEON_ROS_MSG_DIR")
    if explicit:
        return Path(explicit).expanduser()
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "cosurgeon" / "ros_msgs"


def _definitions_key(msg_files: list[Path], genpy_version: str) -> str:
    h = hashlib.sha256(genpy_version.encode())
    for f in msg_files:
        h.update(f.name.encode())
        h.update(f.read_bytes())
    return h.hexdigest()[:16]


def ensure_crtk_msgs(cache: Path | None = None) -> Path:
    """Generate the Python classes of the vendored crtk_msgs (once), and return the directory that holds the package.

    The classes go to ``<cache>/<hash>/crtk_msgs/msg/`` and the services to ``crtk_msgs/srv/`` (the hash covers the
    ``.msg`` and ``.srv`` files and genpy's version, so a changed definition regenerates).
    Generation writes to a temporary directory first and renames it into place, so concurrent processes (pytest
    workers) never see half a package.

    Args:
        cache: the cache directory; default :func:`msg_cache_dir`.

    Raises:
        RosMissingError: genpy (or std_msgs and geometry_msgs, for their definitions) is not installed.
        CosurgeonError: genpy failed on a definition.
    """
    import_rospy()
    try:
        genpy = importlib.import_module("genpy")
        generator = importlib.import_module("genpy.generator")
        initpy = importlib.import_module("genpy.generate_initpy")
        for pkg in _DEPENDENCIES:
            importlib.import_module(f"{pkg}.msg")
    except ImportError:
        raise RosMissingError(f"generating crtk_msgs needs genpy, std_msgs, geometry_msgs; {_INSTALL_HINT}") from None
    msg_files = sorted(CRTK_MSG_DIR.glob("*.msg"))
    srv_files = sorted((CRTK_MSG_DIR / "srv").glob("*.srv"))
    version = str(getattr(genpy, "__version__", "")) or _genpy_dist_version()
    root = (cache or msg_cache_dir()) / _definitions_key([*msg_files, *srv_files], version)
    if _generated(root):
        return root
    root.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=".gen-", dir=root.parent))
    try:
        # genpy resolves std_msgs/Header and geometry_msgs/* through .msg files on the search path; Debian ships only
        # the generated Python, so write the definitions that the installed classes carry.
        search: dict[str, list[str]] = {"crtk_msgs": [str(CRTK_MSG_DIR)]}
        for pkg, names in _DEPENDENCIES.items():
            d = tmp / "_search" / pkg
            d.mkdir(parents=True)
            mod = importlib.import_module(f"{pkg}.msg")
            for name in names:
                (d / f"{name}.msg").write_text(_own_definition(getattr(mod, name)._full_text))
            search[pkg] = [str(d)]
        out = tmp / "crtk_msgs" / "msg"
        rc = generator.MsgGenerator().generate_messages("crtk_msgs", [str(f) for f in msg_files], str(out), search)
        if rc != 0:
            raise CosurgeonError(f"genpy could not generate crtk_msgs from {CRTK_MSG_DIR} (see the message above)")
        initpy.write_modules(str(out))
        srv_out = tmp / "crtk_msgs" / "srv"
        rc = generator.SrvGenerator().generate_messages("crtk_msgs", [str(f) for f in srv_files], str(srv_out), search)
        if rc != 0:
            raise CosurgeonError(f"genpy could not generate the crtk_msgs services from {CRTK_MSG_DIR / 'srv'}")
        initpy.write_modules(str(srv_out))
        (tmp / "crtk_msgs" / "__init__.py").write_text("")
        shutil.rmtree(tmp / "_search")
        try:
            tmp.rename(root)
        except OSError:
            if not _generated(root):  # not another process that won the race
                raise
    finally:
        if tmp.exists():
            shutil.rmtree(tmp, ignore_errors=True)
    return root


#: The standard messages the vendored definitions use, whose ``.msg`` text genpy needs on its search path.
_DEPENDENCIES: dict[str, tuple[str, ...]] = {
    "std_msgs": ("Header",),
    "geometry_msgs": ("Point", "Pose", "Quaternion", "Vector3"),
}


def _own_definition(full_text: str) -> str:
    """A message's own definition: its class's ``_full_text`` without the dependencies genpy appends."""
    return full_text.split("\n" + "=" * 80 + "\n")[0]


def _generated(root: Path) -> bool:
    return all((root / "crtk_msgs" / sub / "__init__.py").is_file() for sub in ("msg", "srv"))


def _genpy_dist_version() -> str:
    try:
        from importlib.metadata import version

        return version("genpy")
    except Exception:  # a Debian egg-info without metadata: the hash then covers the definitions only
        return ""


def ensure_crtk_msgs_module() -> ModuleType:
    """``crtk_msgs.msg``, generated if needed (see :func:`ensure_crtk_msgs`) and imported.

    The generated package's directory goes first on ``sys.path``: it holds nothing but ``crtk_msgs``, and the vendored
    definitions are the ones cosurgeon is tested with.
    """
    with _lock:
        mod = sys.modules.get("crtk_msgs.msg")
        if mod is not None:
            return mod
    root = str(ensure_crtk_msgs())
    with _lock:
        if root not in sys.path:
            sys.path.insert(0, root)
        return importlib.import_module("crtk_msgs.msg")


def ensure_crtk_srv_module() -> ModuleType:
    """``crtk_msgs.srv`` (``QueryForwardKinematics``, ``QueryInverseKinematics``), generated if needed and imported."""
    ensure_crtk_msgs_module()
    return importlib.import_module("crtk_msgs.srv")


# ---------------------------------------------------------------------------------------------------- the master
def master_uri() -> str:
    """The ROS master's URI: ``$ROS_MASTER_URI``, or ROS's default ``http://localhost:11311``."""
    return os.environ.get("ROS_MASTER_URI") or "http://localhost:11311"


class _TimeoutTransport(xmlrpc.client.Transport):
    def __init__(self, timeout: float) -> None:
        super().__init__()
        self._timeout = timeout

    def make_connection(self, host: Any) -> Any:
        conn = super().make_connection(host)
        conn.timeout = self._timeout
        return conn


def master_online(uri: str | None = None, timeout: float = 0.5) -> bool:
    """Whether a ROS master answers at ``uri`` (default :func:`master_uri`) within ``timeout`` [s].

    Plain XML-RPC (``getPid``), so it needs no ROS install and never hangs longer than ``timeout``.
    """
    proxy = xmlrpc.client.ServerProxy(uri or master_uri(), transport=_TimeoutTransport(timeout))
    try:
        reply: Any = proxy.getPid("/cosurgeon_probe")
        return int(reply[0]) == 1
    except (OSError, xmlrpc.client.Error, ValueError, TypeError, IndexError):
        return False


def topic_types(uri: str | None = None, timeout: float = 0.5) -> dict[str, str]:
    """The types of every topic the master knows (``{"/PSM1/measured_cp": "geometry_msgs/PoseStamped", ...}``).

    Plain XML-RPC (``getTopicTypes``), as :func:`master_online`: an empty dict when the master does not answer.
    """
    proxy = xmlrpc.client.ServerProxy(uri or master_uri(), transport=_TimeoutTransport(timeout))
    try:
        reply: Any = proxy.getTopicTypes("/cosurgeon_probe")
        code, _, pairs = reply
        if int(code) != 1:
            return {}
        return {str(name): str(kind) for name, kind in pairs}
    except (OSError, xmlrpc.client.Error, ValueError, TypeError):
        return {}


def topic_publishers(uri: str | None = None, timeout: float = 0.5) -> dict[str, list[str]]:
    """The nodes that publish each topic (``{"/PSM1/operating_state": ["/dvrk_system"], ...}``).

    Plain XML-RPC (``getSystemState``), as :func:`master_online`: an empty dict when the master does not answer.
    """
    proxy = xmlrpc.client.ServerProxy(uri or master_uri(), transport=_TimeoutTransport(timeout))
    try:
        reply: Any = proxy.getSystemState("/cosurgeon_probe")
        code, _, state = reply
        if int(code) != 1:
            return {}
        return {str(topic): [str(n) for n in nodes] for topic, nodes in state[0]}
    except (OSError, xmlrpc.client.Error, ValueError, TypeError, IndexError):
        return {}


def register(fn: Callable[[], _T], what: str, timeout: float = 5.0, uri: str | None = None) -> _T:
    """Run ``fn``, which creates rospy publishers or subscribers, without hanging if the master dies meanwhile.

    rospy registers each new topic with the master in the calling thread and, when the master is gone, retries forever
    (``rospy.impl.registration.RegManager.reg_added``, holding the topic manager's lock). ``fn`` therefore runs in a
    daemon thread; this call returns its result, or raises once the master stops answering or ``timeout`` passes.

    Giving up also ends this process's node (rospy allows no second one): the stuck registration holds the topic
    manager's lock until rospy reports shutdown, and rospy's own shutdown (``rospy.signal_shutdown``, run at exit) waits
    for that lock *before* it reports shutdown, so without this the process would hang at exit. Later ROS use in the
    process gets a one-line error that says to restart the program.

    Args:
        fn: the registrations, e.g. ``lambda: [rospy.Subscriber(...), ...]``.
        what: what is being registered, for the error message (``"connecting to /PSM1"``).
        timeout: the longest the registrations may take [s].
        uri: the master (default :func:`master_uri`).

    Raises:
        RosTimeoutError: the master stopped answering, or the registrations took longer than ``timeout``.
    """
    uri = uri or master_uri()
    out: dict[str, Any] = {}

    def run() -> None:
        try:
            out["value"] = fn()
        except BaseException as e:  # re-raised in the caller's thread
            out["error"] = e

    th = threading.Thread(target=run, name=f"ros-register-{what}", daemon=True)
    th.start()
    deadline = _monotonic() + timeout
    next_probe = _monotonic() + 0.25
    while th.is_alive():
        th.join(0.02)
        if not th.is_alive():
            break
        now = _monotonic()
        if now >= next_probe:
            next_probe = now + 0.25
            if not master_online(uri, 0.5):
                _abandon_node()
                raise RosTimeoutError(
                    f"the ROS master at {uri} stopped answering while {what}: restart roscore and the dVRK console "
                    "(or serve-sim), then run the same command again"
                )
        if now > deadline:
            _abandon_node()
            raise RosTimeoutError(
                f"registering with the ROS master at {uri} took over {timeout:g} s while {what}: check the master "
                "(rosnode list), then run the same command again"
            )
    if "error" in out:
        raise out["error"]
    value: _T = out["value"]
    return value


def unregister(handles: Iterable[Any], timeout: float = 1.0) -> None:
    """Unregister rospy publishers/subscribers, giving up after ``timeout`` [s] (a dead master must not hang a close).

    Unregistering takes the topic manager's lock, which a registration stuck on a dead master holds (see
    :func:`register`); the work therefore runs in a daemon thread. A registration left out of sync on a master that
    is gone does no harm: a new master starts empty.
    """
    items = [h for h in handles if h is not None]
    if not items:
        return

    def run() -> None:
        for h in items:
            with contextlib.suppress(Exception):  # best effort on the way out
                h.unregister()

    th = threading.Thread(target=run, name="ros-unregister", daemon=True)
    th.start()
    th.join(timeout)


def _abandon_node() -> None:
    """Mark this process's rospy node as shut down without rospy's shutdown sequence (which deadlocks while a
    registration retries against a dead master, see :func:`register`): the retry loop then ends within 0.2 s and
    releases its lock, and the ``atexit`` shutdown returns at once. rospy has no public call for this; the flag is
    what ``rospy.is_shutdown()`` reads."""
    core = sys.modules.get("rospy.core")
    if core is not None:
        core._shutdown_flag = True  # type: ignore[attr-defined]


def _monotonic() -> float:
    return time.monotonic()


def ensure_node(name: str = "cosurgeon", timeout: float = 2.0) -> Any:
    """Initialise this process's ROS node (once: rospy allows one node per process) and return rospy.

    The node is anonymous (a random suffix), does not install rospy's signal handlers (the caller keeps Ctrl-C), and is
    started only after the master answers, since ``rospy.init_node`` otherwise waits for it forever.

    Args:
        name: base name of the node (ignored when this process already has one).
        timeout: how long to wait for the master [s].

    Raises:
        RosMissingError: ROS 1 is not installed.
        RosMasterError: no master answers at ``ROS_MASTER_URI`` within ``timeout``.
    """
    rospy = import_rospy()
    with _lock:
        if rospy.core.is_initialized():
            return rospy
        uri = master_uri()
        if not master_online(uri, timeout):
            raise RosMasterError(
                f"no ROS master answers at ROS_MASTER_URI={uri}: start one with `bash scripts/roscore.sh start` "
                "(or roscore), or set ROS_MASTER_URI to the dVRK's"
            )
        rospy.init_node(name, anonymous=True, disable_signals=True, disable_rosout=False)
        _quiet_console()
        return rospy


def _quiet_console() -> None:
    """Show only rospy's errors on the console. Its warnings (e.g. one per registration while the master is gone)
    would bury cosurgeon's own one-line message; they stay in the ROS log files (``ROS_LOG_DIR``)."""
    import logging

    for handler in logging.getLogger("rosout").handlers:
        # rosgraph.roslogging.RosStreamHandler writes to the console; the root logger's file handler keeps everything.
        if type(handler).__name__ == "RosStreamHandler" or type(handler) is logging.StreamHandler:
            handler.setLevel(logging.ERROR)
