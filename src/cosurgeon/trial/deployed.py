"""An agent evaluated where it is deployed: alone in the shared-control loop (50 Hz, its speed and norm caps, the
reference path and eq. (2)), not only in the 10 Hz environment it was trained in.

"Alone" is SUP with an :class:`~cosurgeon.operators.base.IdleOperator`: the human adds nothing, so the executed
command is ``(1 - k_alpha) dx_a``. :func:`agent_alone_trial` runs one such trial from a given start (the study runner
logs it beside each shared-control trial, so a report can count how often the human rescued the agent);
:func:`evaluate_deployed` runs many.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from cosurgeon.control.controller import SharedControlConfig
from cosurgeon.control.safety import SafetyLimits
from cosurgeon.envs.policy import Policy
from cosurgeon.operators.base import IdleOperator
from cosurgeon.trial.log import TrialResult, success
from cosurgeon.trial.loop import run_trial

if TYPE_CHECKING:
    from cosurgeon.backend import Backend

__all__ = [
    "ALL_DEPLOYED_VARIANTS",
    "DEPLOYED_VARIANTS",
    "agent_alone_trial",
    "deployed_chunk",
    "deployed_conditions",
    "evaluate_checkpoint_deployed",
    "evaluate_deployed",
]

#: The dVRK study's four conditions (target, obstacle).
DEPLOYED_VARIANTS: tuple[tuple[str, str], ...] = (
    ("close", "none"),
    ("close", "visual"),
    ("far", "none"),
    ("far", "physical"),
)
#: Every (target, obstacle) pair of the peg transfer; the far peg behind the visual obstacle is in no study.
ALL_DEPLOYED_VARIANTS: tuple[tuple[str, str], ...] = (*DEPLOYED_VARIANTS[:3], ("far", "visual"), ("far", "physical"))


def agent_alone_trial(
    agent: Policy,
    target: str,
    obstacle: str,
    seed: int | None,
    config: SharedControlConfig,
    options: dict[str, Any] | None = None,
    sim_kwargs: dict[str, Any] | None = None,
    limits: SafetyLimits | None = None,
) -> TrialResult:
    """One SUP trial of ``agent`` with an idle operator, from the start ``seed`` / ``options``.

    ``sim_kwargs`` and ``limits`` (default None: none, the config's) go to
    :func:`~cosurgeon.trial.loop.run_trial`: the factors of docs/learning.md ("Why the loop breaks them").
    """
    return run_trial(
        IdleOperator(), agent, "sup", target, obstacle, seed=seed, options=options, config=config,
        sim_kwargs=sim_kwargs, limits=limits,
    )  # fmt: skip


def _wilson(k: int, n: int, z: float = 1.959964) -> tuple[float, float]:
    """Wilson score 95 % interval of a rate ``k / n``."""
    if n == 0:
        return (0.0, 1.0)
    p = k / n
    d = 1 + z * z / n
    c = (p + z * z / (2 * n)) / d
    h = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / d
    return (max(0.0, c - h), min(1.0, c + h))


def deployed_chunk(
    make_agent: Callable[[SharedControlConfig], Any],
    config: SharedControlConfig,
    item: tuple[str, str, Sequence[int]],
) -> list[tuple[bool, bool, bool, float, tuple[str, ...]]]:
    """Worker: one agent alone from the start seeds ``item = (target, obstacle, seeds)``; per start (placed,
    success, timeout, completion time [s], failure kinds)."""
    target, obstacle, seeds = item
    agent = make_agent(config)
    out = []
    for s in seeds:
        r = agent_alone_trial(agent, target, obstacle, int(s), config)
        out.append((bool(r.placed), bool(success(r)), r.status == "timeout", float(r.completion_time),
                    tuple(sorted(set(r.failures)))))  # fmt: skip
    return out


def evaluate_deployed(
    make_agent: Callable[[SharedControlConfig], Any],
    n_starts: int,
    config: SharedControlConfig,
    variants: Sequence[tuple[str, str]] = DEPLOYED_VARIANTS,
    seed: int = 0,
    backend: Backend | None = None,
    chunk: int = 25,
    on_done: Callable[[int], None] | None = None,
) -> list[dict[str, Any]]:
    """Success of an agent alone in the loop, per variant, over ``n_starts`` seeded random starts.

    Args:
        make_agent: ``(config) -> Policy`` (e.g. ``functools.partial(shared_control_agent, "tgail")``), picklable
            for a backend.
        n_starts: starts per variant (start seeds ``seed * 100003 + i``).
        config: the loop's settings (rate, caps, reference path, time limit).
        variants: (target, obstacle) pairs.
        seed: picks the start seeds.
        backend: where the trials run (:mod:`cosurgeon.backend`), in chunks of ``chunk`` starts; None: here.
        on_done: called with the number of starts of each finished chunk (a progress bar).

    Returns:
        One row per variant: ``placed`` (on the goal peg, failures or not), ``success`` (placed with no failure
        event, the paper's definition), their Wilson 95 % intervals, ``timeouts``, the median time of the placed
        trials [s] and the failure kinds. The outcome of each start does not depend on the backend or the chunks.
    """
    items: list[tuple[str, str, list[int]]] = []
    for target, obstacle in variants:
        seeds = [seed * 100003 + i for i in range(n_starts)]
        items.extend((target, obstacle, seeds[k : k + chunk]) for k in range(0, n_starts, chunk))
    fn = functools.partial(deployed_chunk, make_agent, config)
    done = (lambda i, r: on_done(len(r))) if on_done is not None else None
    if backend is None:
        results = []
        for i, it in enumerate(items):
            results.append(fn(it))
            if done is not None:
                done(i, results[-1])
    else:
        results = backend.map(fn, items, on_result=done, desc="deployed evaluation",
                              label=lambda i, it: f"{it[0]}-{it[1]} starts {it[2][0]}..{it[2][-1]}")  # fmt: skip
    rows = []
    for target, obstacle in variants:
        trials = [t for it, res in zip(items, results, strict=True) if it[:2] == (target, obstacle) for t in res]
        placed = sum(t[0] for t in trials)
        clean = sum(t[1] for t in trials)
        times = [t[3] for t in trials if t[0]]
        kinds: dict[str, int] = {}
        for t in trials:
            for k in t[4]:
                kinds[k] = kinds.get(k, 0) + 1
        rows.append(
            {
                "target": target,
                "obstacle": obstacle,
                "starts": len(trials),
                "placed": placed,
                "success": clean,
                "success_rate": clean / max(1, len(trials)),
                "success_ci95": list(_wilson(clean, len(trials))),
                "placed_ci95": list(_wilson(placed, len(trials))),
                "timeouts": sum(t[2] for t in trials),
                "median_time_s": float(np.median(times)) if times else None,
                "failure_kinds": kinds,
            }
        )
    return rows


def deployed_conditions(env_kwargs: dict[str, Any]) -> list[tuple[str, str]]:
    """The (target, obstacle) conditions an agent trained in ``env_kwargs`` is evaluated in, deployed: its own
    target (both pegs for ``target="random"``) and obstacle, and the visual obstacle beside none (it changes what the
    endoscope shows; the agent's starts differ only where one would lie inside its volume)."""
    targets = ("close", "far") if env_kwargs["target"] == "random" else (env_kwargs["target"],)
    obstacle = env_kwargs["obstacle"]
    obstacles = ("none", "visual") if obstacle in ("none", "visual") else (obstacle,)
    return [(t, o) for t in targets for o in obstacles]


def evaluate_checkpoint_deployed(run_dir: str, env_kwargs: dict[str, Any], n: int, seed: int) -> list[dict[str, Any]]:
    """A trained checkpoint alone in the 50 Hz loop (60 s limit) in its :func:`deployed_conditions`, here: what
    ``cosurgeon sweep --deployed N`` runs in each run's work item."""
    from cosurgeon.agents.registry import shared_control_agent

    make = functools.partial(shared_control_agent, str(run_dir))
    return evaluate_deployed(make, n, SharedControlConfig(time_limit=60.0), deployed_conditions(env_kwargs), seed)
