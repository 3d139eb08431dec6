"""The calibration's data: the paper's manual-control (FC) numbers (:data:`FC_TARGETS`), the readings of the
simulation study's FC time (:data:`READINGS`), and the same summary statistics of simulated or stored FC trials
(:func:`fc_summary`)."""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from cosurgeon.errors import ConfigError

__all__ = ["FC_TARGETS", "READINGS", "FCTarget", "fc_summary"]


@dataclass(frozen=True)
class FCTarget:
    """The paper's manual-control (FC) numbers for one protocol: the calibration's data.

    Attributes:
        protocol: ``"dvrk"`` or ``"simulation"``.
        stats: the summary statistics' names (:func:`fc_summary` computes the same ones from simulated trials).
        values: the paper's values, in the order of ``stats``.
        quote: the sentences of the paper the values come from.
        reading: how the quoted text was turned into numbers, where it needed reading.
    """

    protocol: str
    stats: tuple[str, ...]
    values: tuple[float, ...]
    quote: str
    reading: str


FC_TARGETS: dict[str, FCTarget] = {
    "dvrk": FCTarget(
        "dvrk",
        ("fc_time_mean_s", "fc_time_sd_s", "fc_success"),
        (92.1, 26.0, 0.95),
        'Section IV-B: "The average and standard deviation (sigma, mu) for FC, SEG-A, and SUP are (92.1, 26.0), '
        '(78.9, 19.3), and (62.9, 13.8), respectively." and "SEG-A exhibited an 85% success rate, [...] compared '
        'to other tasks, which all achieved near 100%."',
        "FC completion time 92.1 s mean, 26.0 s SD (the pair is printed as (sigma, mu); read as mean, SD) of the "
        "participants' mean FC times; FC success 'near 100%' read as 0.95. Only the FC values are used.",
    ),
    "simulation": FCTarget(
        "simulation",
        ("fc_time_mean_s", "fc_time_sd_s", "fc_success_mean", "fc_success_sd"),
        (305.9, 92.7, 0.597, 0.283),
        'Section II-D: "SEG-S and FC resulted in a similar average and standard deviation, i.e. (sigma, mu) = '
        "(289.2, 93.6) and (305.9, 92.7), respectively. All three controllers exhibited similar success rates with "
        'the SEG-S (74.1, 20.3) showing moderately better performance than SUP (69.4, 15.5) and FC (59.7, 28.3)."',
        "FC completion time 305.9 s mean, 92.7 s SD per trial (the paper does not say whether this is one transfer "
        "or the block of three; read as one transfer, as the protocol's 600 s limit does); FC success rate "
        "3/(failures+3) = 59.7 +/- 28.3 % across participants. Only the FC values are used.",
    ),
}


#: How the simulation study's FC completion time may be read:
#:
#: - ``transfer``: one transfer (the protocol's reading, as its 600 s trial limit does);
#: - ``block``: the block of three successful transfers each participant had to complete (II-C), as three times the
#:   participant's mean transfer time (so the mean and the SD over participants are divided by 3);
#: - ``block-total``: the time each participant took to complete that block, failed attempts included: "The
#:   participants were required to complete three successful peg transfers with each controller" (II-C). The
#:   simulations then run whole FC blocks (attempts until three succeed) instead of a fixed number of attempts.
READINGS = ("transfer", "block", "block-total")


def _target(protocol: str, reading: str = "transfer") -> FCTarget:
    if protocol not in FC_TARGETS:
        raise ConfigError(f"unknown protocol {protocol!r}; use one of {', '.join(FC_TARGETS)}")
    if reading not in READINGS:
        raise ConfigError(f"unknown reading {reading!r}; use one of {', '.join(READINGS)}")
    t = FC_TARGETS[protocol]
    if reading == "transfer":
        return t
    if protocol != "simulation":
        raise ConfigError(f"the {reading!r} reading applies to the simulation protocol only (the dVRK study timed "
                          "trials)")  # fmt: skip
    if reading == "block-total":
        return dataclasses.replace(
            t,
            reading=t.reading.replace(
                "read as one transfer, as the protocol's 600 s limit does",
                "read here as the time each participant took to complete the block of three successful transfers, "
                "failed attempts included",
            ),
        )
    values = tuple(v / 3.0 if s.startswith("fc_time") else v for s, v in zip(t.stats, t.values, strict=True))
    return dataclasses.replace(
        t,
        values=values,
        reading=t.reading.replace(
            "read as one transfer, as the protocol's 600 s limit does",
            "read here as the block of three successful transfers, i.e. 3x each participant's "
            "mean transfer time: 102.0 +/- 30.9 s per transfer",
        ),
    )


def fc_summary(protocol: str, trials: Sequence[Mapping[str, Any]], reading: str = "transfer") -> dict[str, float]:
    """The statistics of :data:`FC_TARGETS` from FC trial records (:func:`simulate_fc`, or a study's FC rows).

    - ``fc_time_mean_s``, ``fc_time_sd_s``: mean and SD (ddof 1) over participants of each participant's mean
      completion time of the trials that placed the block (a trial that never placed it has no completion time);
      with ``reading="block-total"``, of each participant's block time instead: the sum of all their attempts'
      times (failed ones included, a trial that never placed the block counting its end time);
    - dVRK ``fc_success``: the fraction of FC trials that were successful (placed without a failure event);
    - simulation ``fc_success_mean``, ``fc_success_sd``: each participant's success fraction (what the paper's
      3/(failures+3) estimates), its mean and SD over participants.

    A statistic that cannot be computed (no participant placed a block; one participant for an SD) is NaN.
    """
    target = _target(protocol, reading)
    by: dict[Any, list[Mapping[str, Any]]] = {}
    for t in trials:
        by.setdefault(t["participant"], []).append(t)
    if reading == "block-total":
        times = [float(np.sum([t["completion_time"] for t in ts])) for ts in by.values()]
    else:
        times = [float(np.mean([t["completion_time"] for t in ts if t["placed"]])) for ts in by.values()
                 if any(t["placed"] for t in ts)]  # fmt: skip
    rates = [float(np.mean([bool(t["success"]) for t in ts])) for ts in by.values()]
    nan = float("nan")
    out = {
        "fc_time_mean_s": float(np.mean(times)) if times else nan,
        "fc_time_sd_s": float(np.std(times, ddof=1)) if len(times) > 1 else nan,
    }
    if protocol == "dvrk":
        out["fc_success"] = float(np.mean([bool(t["success"]) for t in trials])) if trials else nan
    else:
        out["fc_success_mean"] = float(np.mean(rates)) if rates else nan
        out["fc_success_sd"] = float(np.std(rates, ddof=1)) if len(rates) > 1 else nan
    return {k: out[k] for k in target.stats}
