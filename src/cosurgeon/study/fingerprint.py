"""The model's fingerprint: which simulated people, agents, controller and protocol made a prediction.

A pre-registered prediction (:mod:`cosurgeon.study.registration`) is only a prediction of the model it was made
with. :func:`model_fingerprint` names that model by the sha256 hashes of its parts (:data:`COMPONENTS`):

- ``calibrations``: the shipped calibration files (``cosurgeon/study/calibrations/*.json``, the fitted posteriors;
  their simulation caches are how they were made, not what they are, and are left out);
- ``agents``: the shipped agents' files (``cosurgeon/agents/pretrained/*/``: weights, normalisers, checkpoints; their
  READMEs are left out);
- ``surgeon``: the defaults of :class:`~cosurgeon.operators.simulated.SurgeonParams` and of
  :class:`~cosurgeon.operators.simulated.SurgeonFactory` (the pedal modes), serialised;
- ``controller``: the defaults of :class:`~cosurgeon.control.controller.SharedControlConfig`, serialised;
- ``protocol``: the protocol's definition (:class:`~cosurgeon.study.protocol.Protocol`) and the block orders it
  gives the first :data:`PROTOCOL_SEEDS` participant seeds;
- ``code``: the source of the packages that simulate a trial (:data:`MODEL_SOURCES`), as Python syntax trees without
  docstrings, so that a re-planning rule changed in the surgeon's code changes the fingerprint while an edited
  comment or docstring does not.

Beside the hashes it records the package version and the git commit of the checkout (``"unknown"`` outside one).
Two fingerprints name the same model when their component hashes agree (:func:`differences`): the version and the
commit are recorded but not compared, since committing the record itself moves the commit.

Every hash is of data the function is given or reads from the installed package; nothing is cached, so a changed file
or a monkeypatched default shows at the next call.
"""

from __future__ import annotations

import ast
import dataclasses
import hashlib
import json
import subprocess
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

__all__ = [
    "COMPONENTS",
    "FINGERPRINT_SCHEMA",
    "FINGERPRINT_VERSION",
    "MODEL_SOURCES",
    "PROTOCOL_SEEDS",
    "differences",
    "file_hashes",
    "git_commit",
    "hash_data",
    "hash_files",
    "hash_source",
    "model_fingerprint",
]

FINGERPRINT_SCHEMA = "cosurgeon.model-fingerprint"
FINGERPRINT_VERSION = 1
COMPONENTS = ("calibrations", "agents", "surgeon", "controller", "protocol", "code")
#: Participant seeds whose block orders stand for the protocol's randomisation in its hash (the dVRK study's size).
PROTOCOL_SEEDS = 20

_PKG = Path(__file__).resolve().parent.parent  # src/cosurgeon
#: The sources (relative to the package) that decide what a simulated trial does: the simulated person, the devices'
#: model, the shared controller, the agents' code, the task and its simulation, the trial loop and the study's runner.
MODEL_SOURCES: tuple[str, ...] = (
    "operators/surgeon",
    "operators/population.py",
    "operators/motor.py",
    "operators/base.py",
    "control",
    "agents/policy.py",
    "agents/registry.py",
    "agents/features.py",
    "agents/weights.py",
    "agents/gail",
    "agents/maxent",
    "agents/maxent_irl.py",
    "experts",
    "task",
    "sim",
    "envs",
    "trial",
    "geometry.py",
    "study/protocol.py",
    "study/runner.py",
    "study/execution.py",
    "study/participants.py",
    "study/metrics.py",
)


def hash_data(obj: Any) -> str:
    """sha256 of ``obj`` as canonical JSON (sorted keys, no spaces; tuples as lists, other types as text)."""
    text = json.dumps(obj, sort_keys=True, separators=(",", ":"), default=str, allow_nan=True)
    return hashlib.sha256(text.encode()).hexdigest()


def file_hashes(paths: Iterable[Path], root: Path) -> dict[str, str]:
    """``{path relative to root: sha256 of its bytes}``, sorted by name."""
    out = {p.relative_to(root).as_posix(): hashlib.sha256(p.read_bytes()).hexdigest() for p in paths}
    return dict(sorted(out.items()))


def hash_files(hashes: Mapping[str, str]) -> str:
    """One sha256 of a set of named files' hashes (:func:`file_hashes`)."""
    return hash_data(dict(sorted(hashes.items())))


def hash_source(text: str) -> str:
    """sha256 of Python source as its syntax tree without docstrings: comments, layout and docstrings do not count.

    >>> hash_source("x = 1  # one") == hash_source("'Doc.'\\nx = (1)")
    True
    >>> hash_source("x = 1") == hash_source("x = 2")
    False
    """
    tree = ast.parse(text)
    for node in ast.walk(tree):
        body = getattr(node, "body", None)
        if isinstance(body, list):  # a string statement anywhere (docstrings, attribute docstrings) does nothing
            kept = [s for s in body if not (isinstance(s, ast.Expr) and isinstance(s.value, ast.Constant)
                                            and isinstance(s.value.value, str))]  # fmt: skip
            setattr(node, "body", kept or [ast.Pass()])  # noqa: B010 - ast.AST declares no body
    return hashlib.sha256(ast.dump(tree, include_attributes=False).encode()).hexdigest()


def git_commit(where: Path = _PKG) -> str:
    """The commit checked out at ``where`` (with ``+dirty`` when tracked files differ from it), or ``"unknown"``
    outside a git checkout or without git."""
    try:
        head = subprocess.run(["git", "rev-parse", "HEAD"], cwd=where, capture_output=True, text=True, timeout=10)
        if head.returncode != 0:
            return "unknown"
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], cwd=where,
                               capture_output=True, text=True, timeout=10)  # fmt: skip
    except (OSError, subprocess.SubprocessError):
        return "unknown"
    return head.stdout.strip() + ("+dirty" if dirty.returncode == 0 and dirty.stdout.strip() else "")


def _package_version() -> str:
    try:
        from cosurgeon._version import __version__

        return str(__version__)
    except ImportError:  # pragma: no cover - the package always has it
        return "unknown"


def _calibration_files(root: Path) -> dict[str, str]:
    return file_hashes(sorted(root.glob("*.json")), root)


def _agent_files(root: Path) -> dict[str, str]:
    return file_hashes(sorted(p for p in root.rglob("*") if p.is_file() and p.name != "README.md"), root)


def _source_hashes(pkg: Path) -> dict[str, str]:
    files: list[Path] = []
    for rel in MODEL_SOURCES:
        p = pkg / rel
        files += sorted(p.rglob("*.py")) if p.is_dir() else [p] if p.is_file() else []
    return {f.relative_to(pkg).as_posix(): hash_source(f.read_text()) for f in files}


def _surgeon_defaults() -> dict[str, Any]:
    from cosurgeon.operators.simulated import SurgeonFactory, SurgeonParams

    return {"params": dataclasses.asdict(SurgeonParams()), "factory": dataclasses.asdict(SurgeonFactory())}


def _controller_defaults() -> dict[str, Any]:
    from cosurgeon.control.controller import SharedControlConfig

    return dataclasses.asdict(SharedControlConfig())


def _protocol_definition(name: str) -> dict[str, Any]:
    from cosurgeon.study.protocol import get_protocol

    proto = get_protocol(name)
    return {"protocol": dataclasses.asdict(proto),
            "blocks": [[dataclasses.asdict(b) for b in proto.blocks(s)] for s in range(PROTOCOL_SEEDS)]}  # fmt: skip


def model_fingerprint(
    protocol: str,
    calibrations: Path | None = None,
    agents: Path | None = None,
    package: Path | None = None,
) -> dict[str, Any]:
    """The installed model's fingerprint for ``protocol`` (JSON-ready).

    Args:
        protocol: the protocol whose definition is hashed (``"dvrk"`` or ``"simulation"``).
        calibrations: the folder of calibration files [default: the shipped ones].
        agents: the folder of agents [default: the shipped ones].
        package: the package whose model sources are hashed (:data:`MODEL_SOURCES`) [default: this one].

    Returns:
        ``schema``, ``schema_version``, ``package_version``, ``commit``, ``protocol``, ``components`` (one sha256 per
        :data:`COMPONENTS`), ``files`` (the per-file hashes of the file-made components) and ``digest`` (one sha256
        of the components).

    Raises:
        ConfigError: an unknown protocol.
    """
    pkg = package or _PKG
    files = {
        "calibrations": _calibration_files(calibrations or _PKG / "study" / "calibrations"),
        "agents": _agent_files(agents or _PKG / "agents" / "pretrained"),
        "code": _source_hashes(pkg),
    }
    components = {
        "calibrations": hash_files(files["calibrations"]),
        "agents": hash_files(files["agents"]),
        "surgeon": hash_data(_surgeon_defaults()),
        "controller": hash_data(_controller_defaults()),
        "protocol": hash_data(_protocol_definition(protocol)),
        "code": hash_files(files["code"]),
    }
    return {
        "schema": FINGERPRINT_SCHEMA,
        "schema_version": FINGERPRINT_VERSION,
        "package_version": _package_version(),
        "commit": git_commit(pkg),
        "protocol": protocol,
        "components": components,
        "files": files,
        "digest": hash_data(components),
    }


def differences(recorded: Mapping[str, Any], installed: Mapping[str, Any]) -> list[str]:
    """What differs between two fingerprints' models: one entry per component whose hash differs, naming the files
    that differ where the component is made of files. Empty: the same model (the version and commit are not
    compared)."""
    out: list[str] = []
    rc, ic = dict(recorded.get("components") or {}), dict(installed.get("components") or {})
    if recorded.get("protocol") != installed.get("protocol"):
        out.append(f"protocol name ({recorded.get('protocol')!r} vs {installed.get('protocol')!r})")
    for name in sorted(set(rc) | set(ic), key=lambda n: (COMPONENTS.index(n) if n in COMPONENTS else 99, n)):
        if rc.get(name) == ic.get(name):
            continue
        rf = (recorded.get("files") or {}).get(name) or {}
        inf = (installed.get("files") or {}).get(name) or {}
        changed = sorted(k for k in set(rf) | set(inf) if rf.get(k) != inf.get(k))
        out.append(f"{name} ({', '.join(changed[:4])}{', ...' if len(changed) > 4 else ''})" if changed else name)
    return out
