"""Write constraints.txt: the exact version, in this environment, of everything `make install` installs.

That is the project's dependencies with the extras the Makefile names, and all of theirs (not whatever else happens to
be installed beside them). `make reproduce` installs with these constraints, so that a reproduction gets the versions
the shipped numbers were measured with. After re-measuring, regenerate it with the environment's Python:

    make constraints        # .venv/bin/python scripts/freeze-constraints.py > constraints.txt

A local version label (``torch 2.13.0+cpu``) is dropped: ``==2.13.0`` matches the CPU build and the default build
alike (PEP 440), and the Makefile picks the build.
"""

from __future__ import annotations

import importlib.metadata as md
import platform
import sys

from packaging.requirements import Requirement
from packaging.utils import canonicalize_name

PROJECT = "cosurgeon"
EXTRAS = ("dev", "learn", "study", "ray", "calibrate", "web")  # as the Makefile installs them


def closure(project: str, extras: tuple[str, ...]) -> dict[str, str]:
    """Canonical name -> installed version, for every distribution ``project[extras]`` requires, transitively."""
    found: dict[str, str] = {}
    todo: list[tuple[str, tuple[str, ...]]] = [(project, extras)]
    seen: set[tuple[str, tuple[str, ...]]] = set()
    while todo:
        name, wanted = todo.pop()
        if (name, wanted) in seen:
            continue
        seen.add((name, wanted))
        try:
            dist = md.distribution(name)
        except md.PackageNotFoundError:
            continue  # required only on other platforms or Pythons: the markers below said so, or it is optional
        key = canonicalize_name(dist.metadata["Name"])
        if key != canonicalize_name(project):
            found[key] = dist.version
        for text in dist.requires or []:
            req = Requirement(text)
            envs = [{"extra": e} for e in wanted] or [{"extra": ""}]
            if req.marker is not None and not any(req.marker.evaluate(env) for env in envs):
                continue
            todo.append((req.name, tuple(sorted(req.extras))))
    return found


def main() -> None:
    pins = closure(PROJECT, EXTRAS)
    print(
        f"# The versions `make reproduce` installs (make install: {PROJECT}[{','.join(EXTRAS)}] and its dependencies)."
    )
    print(f"# Written by scripts/freeze-constraints.py on Python {platform.python_version()}, {sys.platform}.")
    for name in sorted(pins):
        print(f"{name}=={pins[name].split('+')[0]}")


if __name__ == "__main__":
    main()
