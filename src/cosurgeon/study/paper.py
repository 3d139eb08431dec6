"""The paper's published numbers, in one place, each with where the paper prints it.

The paper is "Shared control in surgery" (``shared/paper/shared-control-in-surgery.txt``). Its numbers are results of
human participants: ``cosurgeon reproduce`` (:mod:`cosurgeon.reproduce`) and the predictions
(:mod:`cosurgeon.study.predict`) show them beside the simulated results, and nothing is computed from them. (The
calibration, :mod:`cosurgeon.study.calibration`, quotes its FC numbers itself, with the sentences they come from.)

A pair is ``(mean, SD)``. The paper prints the pairs as ``(sigma, mu)`` but the first number is the larger one of the
two in every pair and fits a mean; they are read here as mean, SD. Completion times are in seconds [s], success
rates in percent [%]; the paper gives human input no unit (only ratios to FC compare, see
:func:`cosurgeon.study.metrics.ratios_to_control`).

:data:`PAPER` is the same numbers as one JSON-ready dict, as ``cosurgeon reproduce`` records them in its
``reproduce.json`` (``paper``) and reads them for its index page.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

__all__ = [
    "DVRK_COMPLETION_TIME_S",
    "DVRK_HUMAN_INPUT",
    "DVRK_PARTICIPANTS",
    "GENERALIZATION_STARTS",
    "GENERALIZATION_SUCCESSES",
    "PAPER",
    "REDUCTION_VS_FC_PERCENT",
    "SIMULATION_COMPLETION_TIME_S",
    "SIMULATION_PARTICIPANTS",
    "SIMULATION_SUCCESS_RATE_PERCENT",
    "VERDICTS",
    "Verdict",
    "paper_study",
    "paper_verdicts",
]

# ------------------------------------------------------------------------------------ generalisation test (IV-A)
#: Successful starts of each learner in the generalisation test. Section IV-A: "EG MaxEnt IRL succeeded in 117
#: states, GAIL achieved success in 452 states, and tGAIL succeeded in 508 states" (the starts of Fig. 4).
GENERALIZATION_SUCCESSES: dict[str, int] = {"maxent-irl": 117, "gail": 452, "tgail": 508}

#: The number of starts the successes are out of. Not printed in the paper (Fig. 4 shows the starts, uncounted):
#: 1000 is the size of this package's generalisation test (``cosurgeon evaluate generalization --n-starts``).
GENERALIZATION_STARTS = 1000

# ------------------------------------------------------------------------------ simulation study (II-C, II-D)
#: Section II-C: "Eight participants (4 females and 4 males, 22-27 years old, ...)".
SIMULATION_PARTICIPANTS = 8

#: Completion time [s] per mode, section II-D (Fig. 3(a)): "SEG-S and FC resulted in a similar average and standard
#: deviation, i.e. (sigma, mu) = (289.2, 93.6) and (305.9, 92.7), respectively". SUP's is not printed (only "SUP is
#: faster than FC (p = 0.055) and similar to SEG-S (p = 0.118)").
SIMULATION_COMPLETION_TIME_S: dict[str, tuple[float, float]] = {"seg-s": (289.2, 93.6), "fc": (305.9, 92.7)}

#: Success rate [%] per mode, section II-D (Fig. 3(b)): "SEG-S (74.1, 20.3) showing moderately better performance
#: than SUP (69.4, 15.5) and FC (59.7, 28.3)".
SIMULATION_SUCCESS_RATE_PERCENT: dict[str, tuple[float, float]] = {
    "sup": (69.4, 15.5),
    "seg-s": (74.1, 20.3),
    "fc": (59.7, 28.3),
}

# ------------------------------------------------------------------------------------ dVRK study (III-A, IV-B)
#: Section III-A: "A user study was conducted on the real dVRK with 20 participants".
DVRK_PARTICIPANTS = 20

#: Completion time [s] per mode, section IV-B (Fig. 6(a)): "The average and standard deviation (sigma, mu) for FC,
#: SEG-A, and SUP are (92.1, 26.0), (78.9, 19.3), and (62.9, 13.8), respectively".
DVRK_COMPLETION_TIME_S: dict[str, tuple[float, float]] = {
    "sup": (62.9, 13.8),
    "seg-a": (78.9, 19.3),
    "fc": (92.1, 26.0),
}

#: Human input (no unit given) per mode, section IV-B (Fig. 6(b)): SUP "requires the least operator's input (0.047,
#: 0.029)"; "FC exhibits the largest average and standard deviation (0.105, 0.033), and SEG-A falls in the middle with
#: (0.084, 0.037)".
DVRK_HUMAN_INPUT: dict[str, tuple[float, float]] = {
    "sup": (0.047, 0.029),
    "seg-a": (0.084, 0.037),
    "fc": (0.105, 0.033),
}

#: Reductions against FC [%], the abstract: "the intelligent agent can help to reduce operation time by 31.7% and the
#: human input by 60.5% compared to direct teleoperation".
REDUCTION_VS_FC_PERCENT: dict[str, float] = {"completion_time": 31.7, "human_input": 60.5}

#: Section IV-B: "despite the presence of a far obstacle, SEG-A exhibited an 85% success rate, a notable decrease
#: compared to other tasks, which all achieved near 100%" (a note only: no table of it).
_DVRK_NOTE = "SEG-A succeeded in 85% of far-with-obstacle trials, the other conditions near 100%"
#: The same sentence as per-condition success targets (conditions of Fig. 6: co, cw, fo, fw). SEG-A's far-with-obstacle
#: success is 0.85; "near 100%" is read, before any comparison, as 19 or 20 of the 20 participants' trials: [0.95, 1].
DVRK_CONDITION_SUCCESS: dict[str, dict[str, float | tuple[float, float]]] = {
    m: {c: (0.85 if (m, c) == ("seg-a", "fo") else (0.95, 1.0)) for c in ("co", "cw", "fo", "fw")}
    for m in ("sup", "seg-a", "fc")
}

_SIMULATION_NOTE = (
    "completion time: SUP faster than FC (p = 0.055), similar to SEG-S (p = 0.118); the paper gives "
    "SEG-S 289.2 +/- 93.6 s and FC 305.9 +/- 92.7 s (printed as (sigma, mu), read here as mean +/- SD)"
)


# ------------------------------------------------------------------------------------- the paper's verdicts
@dataclass(frozen=True)
class Verdict:
    """One pairwise comparison as the paper reports it.

    Attributes:
        protocol: ``"dvrk"`` or ``"simulation"``.
        measure: ``"completion_time"``, ``"human_input"``, ``"success"``, ``"clutch_time"`` or
            ``"obstacle_interaction"``.
        a, b: the modes compared.
        verdict: ``"less"`` (a's measure is lower than b's), ``"greater"`` or ``"similar"``, as the paper words it.
        p: the p-value as the paper prints it (``""`` where it prints none).
        quote: the paper's sentence.
    """

    protocol: str
    measure: str
    a: str
    b: str
    verdict: str
    p: str
    quote: str


_DVRK_TIME = "Section IV-B"
#: The paper's pairwise verdicts, quoted as it gives them. The paper tests completion time with one-way ANOVA and
#: Fisher's LSD, and the dVRK study's human input with Friedman and post-hoc tests (it was not normal). Where the
#: paper calls a difference with p above 0.05 a difference (SUP vs FC in the simulation study, p = 0.055), the verdict
#: is its word, not a recomputed one.
VERDICTS: tuple[Verdict, ...] = (
    Verdict("dvrk", "completion_time", "sup", "seg-a", "less", "p < 0.001",
            f'{_DVRK_TIME}: "SUP demonstrates to be faster compared to SEG-A (p < 0.001) and FC (p = 0.001)"'),
    Verdict("dvrk", "completion_time", "sup", "fc", "less", "p = 0.001",
            f'{_DVRK_TIME}: "SUP demonstrates to be faster compared to SEG-A (p < 0.001) and FC (p = 0.001)"'),
    Verdict("dvrk", "completion_time", "seg-a", "fc", "similar", "p = 0.075",
            f'{_DVRK_TIME}: "SEG-A and FC showed similar time performance (p = 0.075)"'),
    Verdict("dvrk", "human_input", "sup", "fc", "less", "p < 0.001",
            f'{_DVRK_TIME}: "SUP [...] requires the least operator\'s input (0.047, 0.029) compared to FC (p < 0.001) '
            'and SEG-A (p = 0.005)"'),
    Verdict("dvrk", "human_input", "sup", "seg-a", "less", "p = 0.005",
            f'{_DVRK_TIME}: "SUP [...] requires the least operator\'s input (0.047, 0.029) compared to FC (p < 0.001) '
            'and SEG-A (p = 0.005)"'),
    Verdict("dvrk", "clutch_time", "sup", "fc", "less", "",
            'Section V: "the use of clutch significantly decreased in SEG-A and SUP compared to FC"'),
    Verdict("dvrk", "clutch_time", "seg-a", "fc", "less", "",
            'Section V: "the use of clutch significantly decreased in SEG-A and SUP compared to FC"'),
    Verdict("dvrk", "obstacle_interaction", "fc", "seg-a", "greater", "",
            'Section IV-B: "The likelihood of obstacle interaction varied across modes: it was highest in FC, reduced '
            'in SEG-A, and minimum in SUP"'),
    Verdict("dvrk", "obstacle_interaction", "seg-a", "sup", "greater", "",
            'Section IV-B: "The likelihood of obstacle interaction varied across modes: it was highest in FC, reduced '
            'in SEG-A, and minimum in SUP"'),
    Verdict("simulation", "completion_time", "sup", "fc", "less", "p = 0.055",
            'Section II-D: "We found that SUP is faster than FC (p = 0.055) and similar to SEG-S (p = 0.118)"'),
    Verdict("simulation", "completion_time", "sup", "seg-s", "similar", "p = 0.118",
            'Section II-D: "We found that SUP is faster than FC (p = 0.055) and similar to SEG-S (p = 0.118)"'),
    Verdict("simulation", "completion_time", "seg-s", "fc", "similar", "",
            'Section II-D: "SEG-S and FC resulted in a similar average and standard deviation"'),
    Verdict("simulation", "success", "sup", "fc", "similar", "",
            'Section II-D: "All three controllers exhibited similar success rates"'),
    Verdict("simulation", "success", "seg-s", "fc", "similar", "",
            'Section II-D: "All three controllers exhibited similar success rates"'),
    Verdict("simulation", "success", "sup", "seg-s", "similar", "",
            'Section II-D: "All three controllers exhibited similar success rates"'),
)  # fmt: skip


def paper_verdicts(protocol: str) -> tuple[Verdict, ...]:
    """The paper's verdicts (:data:`VERDICTS`) of one protocol's study."""
    return tuple(v for v in VERDICTS if v.protocol == protocol)


def _pairs(table: dict[str, tuple[float, float]]) -> dict[str, list[float]]:
    """A table of (mean, SD) pairs as JSON lists."""
    return {mode: list(pair) for mode, pair in table.items()}


#: The published results (human participants) as one JSON-ready dict, shown beside ours and never used to compute
#: anything: ``generalization``, ``simulation_study`` and ``dvrk_study``, each pair ``[mean, SD]``.
PAPER: dict[str, Any] = {
    # As recorded in every reproduce.json so far (its sections are loose: the numbers' own sources are above).
    "source": "Shared control in surgery (the paper in shared/paper): section II-B, III-B and the abstract",
    "generalization": {"n": GENERALIZATION_STARTS, "successes": dict(GENERALIZATION_SUCCESSES)},
    "simulation_study": {
        "participants": SIMULATION_PARTICIPANTS,
        "note": _SIMULATION_NOTE,
        "completion_time_s": _pairs(SIMULATION_COMPLETION_TIME_S),
        "success_rate_percent": _pairs(SIMULATION_SUCCESS_RATE_PERCENT),
    },
    "dvrk_study": {
        "participants": DVRK_PARTICIPANTS,
        "completion_time_s": _pairs(DVRK_COMPLETION_TIME_S),
        "human_input": _pairs(DVRK_HUMAN_INPUT),
        "reduction_vs_fc_percent": dict(REDUCTION_VS_FC_PERCENT),
        "note": _DVRK_NOTE,
    },
}


def paper_study(protocol: str) -> dict[str, Any]:
    """The entry of :data:`PAPER` for a protocol's study: ``dvrk_study`` for ``"dvrk"``, else ``simulation_study``."""
    return dict(PAPER["dvrk_study" if protocol == "dvrk" else "simulation_study"])
