"""``load_policy``: any trained agent from its checkpoint directory, or a shipped agent by name."""

from __future__ import annotations

import importlib
import json
from collections.abc import Callable
from pathlib import Path
from typing import Any

from cosurgeon.agents.policy import Policy
from cosurgeon.errors import CosurgeonError

__all__ = ["PRETRAINED_DIR", "SHIPPED", "load_policy", "resolve_agent", "shared_control_agent"]

#: Names of the agents shipped inside the package (``cosurgeon/agents/pretrained/NAME``).
SHIPPED: tuple[str, ...] = ("maxent-irl", "gail", "random-gail", "tgail")
PRETRAINED_DIR = Path(__file__).parent / "pretrained"


def _load_gail(path: Path) -> Policy:
    from cosurgeon.agents.gail import GAILPolicy

    return GAILPolicy.load(path)


def _load_maxent(path: Path) -> Policy:
    module = importlib.import_module("cosurgeon.agents.maxent_irl")
    policy: Policy = module.MaxEntIRLPolicy.load(path)
    return policy


_LOADERS: dict[str, Callable[[Path], Policy]] = {
    "gail": _load_gail,
    "random-gail": _load_gail,
    "tgail": _load_gail,
    "maxent-irl": _load_maxent,
}


def resolve_agent(path_or_name: str | Path) -> Path:
    """The checkpoint directory for a shipped agent's name or a path."""
    p = Path(path_or_name)
    if str(path_or_name) in SHIPPED and not p.exists():
        p = PRETRAINED_DIR / str(path_or_name)
        if not (p / "checkpoint.json").is_file():
            raise CosurgeonError(
                f"the shipped agent {path_or_name!r} is not in this build; train it with "
                f"`cosurgeon train {path_or_name} --demos DEMOS --out DIR` and pass DIR"
            )
    return p


def load_policy(path_or_name: str | Path) -> Policy:
    """Load a trained agent.

    Args:
        path_or_name: a checkpoint directory (it holds ``checkpoint.json``), one of :data:`SHIPPED`, or ``"expert"``
            for the scripted expert (default scene).

    Raises:
        CosurgeonError: the checkpoint is missing, corrupt or of an unknown algorithm.
    """
    if str(path_or_name) == "expert":
        from cosurgeon.experts.scripted import ScriptedExpert

        return ScriptedExpert()
    p = resolve_agent(path_or_name)
    meta_file = p / "checkpoint.json"
    if not meta_file.is_file():
        raise CosurgeonError(
            f"no checkpoint at {p} (missing checkpoint.json); pass a directory written by "
            "`cosurgeon train` or a shipped agent name: " + ", ".join(SHIPPED)
        )
    try:
        meta: dict[str, Any] = json.loads(meta_file.read_text())
        algo = str(meta["algo"])
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise CosurgeonError(f"{meta_file} is corrupt ({exc}); train the agent again") from None
    loader = _LOADERS.get(algo)
    if loader is None:
        raise CosurgeonError(f"{meta_file}: unknown algorithm {algo!r}; known: {', '.join(_LOADERS)}")
    return loader(p)


def shared_control_agent(spec: str, config: Any) -> Policy:
    """A fresh agent for shared-control trials with ``config`` (a ``SharedControlConfig``).

    ``"expert"`` is the obstacle-unaware scripted expert with its step sizes matched to the shared-control period: it
    stands in for an agent trained without obstacles. Anything else goes to :func:`load_policy` (a checkpoint
    directory or a shipped agent's name). Module-level, so ``functools.partial(shared_control_agent, spec)`` can be
    sent to worker processes.
    """
    if spec == "expert":
        import math

        from cosurgeon.experts.scripted import ScriptedExpert

        return ScriptedExpert(
            obstacle="none",
            max_step=config.max_speed * config.control_dt,
            max_yaw_step=math.pi / 2 * config.control_dt,
        )
    return load_policy(spec)
