"""The FC simulator: a small manual-control study of simulated surgeons at given knob values (:func:`simulate_fc`),
and the picklable work item the calibration's backend runs for one parameter draw."""

from __future__ import annotations

import functools
from collections.abc import Callable, Mapping
from typing import TYPE_CHECKING, Any

import numpy as np

from cosurgeon.errors import ConfigError
from cosurgeon.study.calibration.knobs import _KNOB_NAMES, factory_for
from cosurgeon.study.calibration.targets import _target, fc_summary

if TYPE_CHECKING:
    from cosurgeon.operators.simulated import SurgeonParams

__all__ = ["BLOCK_TIME_BUDGET_S", "fc_conditions", "simulate_fc"]

#: A ``block-total`` simulation stops a participant's block once its attempts have used this much trial time [s]
#: (six times the paper's mean block time): a compute budget for the slow corner of the prior, whose blocks are far
#: from the paper's either way. Such a block's time is the time reached, a lower bound.
BLOCK_TIME_BUDGET_S = 1800.0


def fc_conditions(protocol: str, seed: int) -> list[tuple[str, str]]:
    """The ``(target, obstacle)`` of a participant's FC test trials in ``protocol`` (their block order's seed).

    dVRK: the four FC trials (close and far, with and without the obstacle). Simulation: the FC test block's condition
    (far, no obstacle), once; :func:`simulate_fc` repeats it ``attempts`` times.
    """
    from cosurgeon.study.protocol import get_protocol

    _target(protocol)
    blocks = get_protocol(protocol).blocks(int(seed))
    conds = [(b.target, b.obstacle) for b in blocks if b.mode == "fc" and b.phase == "test"]
    return conds


def simulate_fc(
    protocol: str,
    theta: Mapping[str, float],
    seed: int,
    people: int = 4,
    attempts: int = 3,
    time_limit: float | None = None,
    until_successes: int = 0,
    block_time_budget: float = BLOCK_TIME_BUDGET_S,
) -> list[dict[str, Any]]:
    """Simulate a small FC-only study: ``people`` participants at the calibrated factors ``theta``.

    The participants' own parameters come from :class:`~cosurgeon.operators.population.SurgeonPopulation` seeded by
    ``seed``, so two values of ``theta`` with the same seed differ only by the factors. Only FC trials run (mode
    ``"fc"``, no agent).

    Args:
        protocol: ``"dvrk"`` or ``"simulation"`` (its FC conditions and trial time limit).
        theta: the knobs (:data:`KNOBS`).
        seed: seeds the participants and the trials.
        people: simulated participants.
        attempts: FC trials per participant in the simulation protocol (dVRK: its four FC trials, once each); with
            ``until_successes``, the most attempts of a block.
        time_limit: the trial time limit [s]; default the protocol's.
        until_successes: simulation protocol: 0 runs ``attempts`` trials per participant; more runs the FC block as
            the protocol does, attempts until this many succeed (at most ``attempts``, and stopping once the block's
            trials have used ``block_time_budget`` seconds).
        block_time_budget: see ``until_successes`` [s].

    Returns:
        One record per trial: ``participant``, ``attempt`` (0-based, per participant), ``target``, ``obstacle``,
        ``placed``, ``success``, ``completion_time`` [s] (the end time when not placed).
    """
    from cosurgeon.control.controller import SharedControlConfig
    from cosurgeon.operators.population import SurgeonPopulation
    from cosurgeon.study import metrics
    from cosurgeon.study.protocol import get_protocol
    from cosurgeon.trial.loop import run_trial

    if people < 1 or attempts < 1:
        raise ConfigError(f"people and attempts must be at least 1, got {people} and {attempts}")
    if until_successes < 0 or (until_successes and protocol != "simulation"):
        raise ConfigError("until_successes must be 0, or positive in the simulation protocol (its blocks)")
    factory = factory_for(theta)
    proto = get_protocol(protocol)
    cfg = SharedControlConfig(time_limit=float(time_limit or proto.time_limit))
    ss = np.random.SeedSequence([int(seed), 50_417])
    pop_seed, block_seeds, trial_seeds = (int(s.generate_state(1)[0]) for s in ss.spawn(3))
    params: list[SurgeonParams] = SurgeonPopulation(pop_seed).sample(people)
    rng = np.random.default_rng(block_seeds)
    out: list[dict[str, Any]] = []
    trial_rng = np.random.SeedSequence(trial_seeds)
    for p, person in enumerate(params):
        conds = fc_conditions(protocol, int(rng.integers(2**31)))
        if protocol == "simulation":
            conds = conds * attempts
        successes, used = 0, 0.0
        for i, ((target, obstacle), tseed) in enumerate(zip(conds, trial_rng.spawn(len(conds)), strict=True)):
            if until_successes and (successes >= until_successes or used >= block_time_budget):
                break  # this participant's block is done (the unused seeds keep the others' seeds unchanged)
            result = run_trial(factory(person), None, "fc", target, obstacle, seed=int(tseed.generate_state(1)[0]),
                               config=cfg)  # fmt: skip
            m = metrics.trial_metrics(result)
            successes += bool(m.success)
            used += float(m.completion_time)
            out.append(
                {
                    "participant": p,
                    "attempt": i,
                    "target": target,
                    "obstacle": obstacle,
                    "placed": bool(m.placed),
                    "success": bool(m.success),
                    "completion_time": float(m.completion_time),
                }
            )
    return out


def _design(reading: str) -> str:
    """What a calibration's simulations are: ``attempts`` (a fixed number of FC trials per participant; the readings
    ``transfer`` and ``block`` share them) or ``blocks`` (FC blocks until three successes, ``block-total``)."""
    return "blocks" if reading == "block-total" else "attempts"


def _sim_item(protocol: str, people: int, attempts: int, item: tuple[int, list[float], int],
              reading: str = "transfer") -> dict[str, Any]:  # fmt: skip
    """Backend work item: one parameter draw -> its trials' summary."""
    index, values, seed = item
    theta = dict(zip(_KNOB_NAMES, values, strict=True))
    until = 3 if _design(reading) == "blocks" else 0
    trials = simulate_fc(protocol, theta, seed, people=people, attempts=attempts, until_successes=until)
    rec = {"index": index, "theta": theta, "seed": seed, "stats": fc_summary(protocol, trials, reading),
           "trials": len(trials)}  # fmt: skip
    if until:
        rec["design"] = "blocks"
    return rec


def _sim_call(protocol: str, people: int, attempts: int, reading: str = "transfer"
              ) -> Callable[[tuple[int, list[float], int]], dict[str, Any]]:  # fmt: skip
    """The picklable work function of one simulation (a partial of a module-level function)."""
    return functools.partial(_sim_item, protocol, people, attempts, reading=reading)
