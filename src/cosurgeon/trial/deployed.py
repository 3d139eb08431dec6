"""An agent evaluated where it is deployed: alone in the shared-control loop (50 Hz, its speed and norm caps, the
reference path and eq. (2)), not only in the 10 Hz environment it was trained in.

"Alone" is SUP with an :class:`~cosurgeon.operators.base.IdleOperator`: the human adds nothing, so the executed
command is ``(1 - k_alpha) dx_a``. :func:`agent_alone_trial` runs one such trial from a given start (the study runner
logs it beside each shared-control trial, so a report can count how often the human rescued the agent);
:func:`evaluate_deployed` runs many.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from cosurgeon.control.controller import SharedControlConfig
from cosurgeon.control.safety import SafetyLimits
from cosurgeon.envs.policy import Policy
from cosurgeon.operators.base import IdleOperator
from cosurgeon.trial.log import TrialResult, success
from cosurgeon.trial.loop import run_trial

__all__ = ["DEPLOYED_VARIANTS", "agent_alone_trial", "evaluate_deployed"]

#: The dVRK study's four conditions (target, obstacle).
DEPLOYED_VARIANTS: tuple[tuple[str, str], ...] = (
    ("close", "none"),
    ("close", "visual"),
    ("far", "none"),
    ("far", "physical"),
)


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


def evaluate_deployed(
    make_agent: Callable[[SharedControlConfig], Any],
    n_starts: int,
    config: SharedControlConfig,
    variants: Sequence[tuple[str, str]] = DEPLOYED_VARIANTS,
    seed: int = 0,
) -> list[dict[str, Any]]:
    """Success of an agent alone in the loop, per variant, over ``n_starts`` seeded random starts.

    Args:
        make_agent: ``(config) -> Policy`` (e.g. ``functools.partial(shared_control_agent, "tgail")``).
        n_starts: starts per variant (start seeds ``seed * 100003 + i``).
        config: the loop's settings (rate, caps, reference path, time limit).
        variants: (target, obstacle) pairs.
        seed: picks the start seeds.

    Returns:
        One row per variant: ``placed`` (on the goal peg, failures or not), ``success`` (placed with no failure
        event, the paper's definition), ``timeouts``, the median time of the placed trials [s] and the failure kinds.
    """
    rows = []
    for target, obstacle in variants:
        agent = make_agent(config)
        placed = clean = timeouts = 0
        times: list[float] = []
        kinds: dict[str, int] = {}
        for i in range(n_starts):
            r = agent_alone_trial(agent, target, obstacle, seed * 100003 + i, config)
            placed += r.placed
            clean += success(r)
            timeouts += r.status == "timeout"
            if r.placed:
                times.append(r.completion_time)
            for k in set(r.failures):
                kinds[k] = kinds.get(k, 0) + 1
        rows.append(
            {
                "target": target,
                "obstacle": obstacle,
                "starts": n_starts,
                "placed": placed,
                "success": clean,
                "timeouts": timeouts,
                "median_time_s": float(np.median(times)) if times else None,
                "failure_kinds": kinds,
            }
        )
    return rows
