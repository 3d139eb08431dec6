"""NASA Task Load Index (NASA-TLX): the six rating scales, the 15 pairwise comparisons and the scores.

The instrument follows Hart & Staveland (1988) and the NASA TLX manual (NASA Ames Research Center, 1986):

- Six scales, each rated on a 21-tick line: 0..100 in steps of 5. Every scale runs from very low (0) to very high
  (100), except performance, which runs from perfect (0) to failure (100), so a higher rating is always more workload.
- 15 pairwise comparisons: for each unordered pair of scales the person picks the one that contributed more to the
  workload of the task. A scale's weight is the number of times it was picked (0..5; the weights sum to 15). The
  manual presents the pairs in a random order, with a random left/right order within each pair; see
  :func:`pair_order`.
- The weighted score is ``sum(rating * weight) / 15``; the Raw TLX (Hart, 2006) skips the comparisons and is the mean
  of the six ratings.

Every answer is typed by a person. Nothing here generates subjective data, and simulated participants never get a
questionnaire (:meth:`cosurgeon.study.storage.StudyDB.add_questionnaire` refuses them).
"""

from __future__ import annotations

import hashlib
import itertools
import math
import random
from collections.abc import Mapping
from numbers import Integral, Real
from typing import Any

from cosurgeon.errors import ConfigError

__all__ = [
    "TLX_ANCHORS",
    "TLX_INSTRUMENT",
    "TLX_PAIRS",
    "TLX_QUESTIONS",
    "TLX_SCALES",
    "check_rating",
    "default_pair_seed",
    "pair_order",
    "raw_tlx",
    "score_tlx",
    "tlx_weights",
    "validate_ratings",
    "weighted_tlx",
]

TLX_INSTRUMENT = "nasa-tlx"

TLX_SCALES: tuple[str, ...] = ("mental", "physical", "temporal", "performance", "effort", "frustration")

TLX_QUESTIONS: dict[str, str] = {
    "mental": "Mental demand: how mentally demanding was the task?",
    "physical": "Physical demand: how physically demanding was the task?",
    "temporal": "Temporal demand: how hurried or rushed was the pace of the task?",
    "performance": "Performance: how successful were you in accomplishing what you were asked to do?",
    "effort": "Effort: how hard did you have to work to accomplish your level of performance?",
    "frustration": "Frustration: how insecure, discouraged, irritated, stressed and annoyed were you?",
}

# The words at the two ends of each scale (0, 100).
TLX_ANCHORS: dict[str, tuple[str, str]] = {
    s: (("perfect", "failure") if s == "performance" else ("very low", "very high")) for s in TLX_SCALES
}

TLX_PAIRS: tuple[tuple[str, str], ...] = tuple(itertools.combinations(TLX_SCALES, 2))

_STEP = 5
_N_PAIRS = len(TLX_PAIRS)  # 15


def check_rating(scale: str, value: Any) -> float:
    """One rating as a float, or :class:`ConfigError` if it is not a number in 0..100 that is a multiple of 5."""
    if isinstance(value, bool) or not isinstance(value, Real):
        raise ConfigError(f"TLX rating {scale!r} is {value!r}, not a number; give 0..100 in steps of 5")
    v = float(value)
    if math.isnan(v):
        raise ConfigError(f"TLX rating {scale!r} is NaN; give a number 0..100 in steps of 5")
    if not 0.0 <= v <= 100.0:
        raise ConfigError(f"TLX rating {scale!r} is {v:g}, outside 0..100; give 0..100 in steps of 5")
    if v % _STEP != 0:
        raise ConfigError(
            f"TLX rating {scale!r} is {v:g}, not a multiple of {_STEP}; give one of the 21 ticks 0, 5, ..., 100"
        )
    return v


def validate_ratings(ratings: Mapping[str, Any]) -> dict[str, float]:
    """The six ratings as floats in :data:`TLX_SCALES` order; :class:`ConfigError` names the first problem found.

    Refuses a missing or unknown scale, a value that is not a number, NaN, a value outside 0..100 and one that is not
    a multiple of 5.
    """
    if not isinstance(ratings, Mapping):
        raise ConfigError(f"TLX ratings must map scale to rating, got {type(ratings).__name__}")
    unknown = sorted(str(k) for k in ratings if k not in TLX_SCALES)
    if unknown:
        raise ConfigError(f"unknown TLX scale(s) {', '.join(unknown)}; the scales are {', '.join(TLX_SCALES)}")
    missing = [s for s in TLX_SCALES if s not in ratings]
    if missing:
        raise ConfigError(f"TLX rating(s) missing for {', '.join(missing)}; rate all six scales 0..100")
    return {s: check_rating(s, ratings[s]) for s in TLX_SCALES}


def raw_tlx(ratings: Mapping[str, Any]) -> float:
    """Raw TLX (Hart, 2006): the mean of the six ratings, 0..100."""
    r = validate_ratings(ratings)
    return sum(r.values()) / len(TLX_SCALES)


def _canonical(pair: Any) -> tuple[str, str]:
    """The pair as it appears in :data:`TLX_PAIRS` (either order accepted), or :class:`ConfigError`."""
    if not isinstance(pair, tuple) or len(pair) != 2:
        raise ConfigError(f"TLX comparison key {pair!r} is not a pair of scales; use e.g. ('mental', 'physical')")
    a, b = pair
    for s in (a, b):
        if s not in TLX_SCALES:
            raise ConfigError(f"unknown TLX scale {s!r} in comparison {pair!r}; the scales are {', '.join(TLX_SCALES)}")
    if a == b:
        raise ConfigError(f"TLX comparison {pair!r} compares a scale with itself; pair two different scales")
    return (a, b) if TLX_SCALES.index(a) < TLX_SCALES.index(b) else (b, a)


def tlx_weights(choices: Mapping[tuple[str, str], str]) -> dict[str, int]:
    """The weight of each scale: how often it was picked in the 15 pairwise comparisons (each 0..5, sum 15).

    ``choices`` maps each pair, in either left/right order, to the scale picked from it. Every one of the 15 pairs
    must be there exactly once, and each choice must be one of the two scales of its pair.
    """
    if not isinstance(choices, Mapping):
        raise ConfigError(f"TLX choices must map pair to the scale picked, got {type(choices).__name__}")
    weights = dict.fromkeys(TLX_SCALES, 0)
    seen: set[tuple[str, str]] = set()
    for pair, chosen in choices.items():
        key = _canonical(pair)
        if key in seen:
            raise ConfigError(f"TLX comparison {key[0]} vs {key[1]} is given twice; give each of the 15 pairs once")
        seen.add(key)
        if chosen not in key:
            raise ConfigError(
                f"TLX choice {chosen!r} is not in its pair {key[0]} vs {key[1]}; pick {key[0]!r} or {key[1]!r}"
            )
        weights[chosen] += 1
    missing = [f"{a} vs {b}" for a, b in TLX_PAIRS if (a, b) not in seen]
    if missing:
        raise ConfigError(
            f"TLX comparisons incomplete: {len(missing)} of {_N_PAIRS} pairs missing ({', '.join(missing)}); answer "
            "all 15 pairs, or score the Raw TLX without weights"
        )
    return weights


def _check_weights(weights: Mapping[str, Any]) -> dict[str, int]:
    if not isinstance(weights, Mapping):
        raise ConfigError(f"TLX weights must map scale to weight, got {type(weights).__name__}")
    unknown = sorted(str(k) for k in weights if k not in TLX_SCALES)
    if unknown:
        raise ConfigError(
            f"unknown TLX scale(s) {', '.join(unknown)} in weights; the scales are {', '.join(TLX_SCALES)}"
        )
    missing = [s for s in TLX_SCALES if s not in weights]
    if missing:
        raise ConfigError(f"TLX weight(s) missing for {', '.join(missing)}; tally them with tlx_weights()")
    out: dict[str, int] = {}
    for s in TLX_SCALES:
        w = weights[s]
        if isinstance(w, bool) or not isinstance(w, Integral) or not 0 <= int(w) <= len(TLX_SCALES) - 1:
            raise ConfigError(f"TLX weight {s!r} is {w!r}; a weight is a whole number 0..5 (tally with tlx_weights())")
        out[s] = int(w)
    if sum(out.values()) != _N_PAIRS:
        raise ConfigError(
            f"TLX weights sum to {sum(out.values())}, not {_N_PAIRS}; tally all 15 comparisons with tlx_weights()"
        )
    return out


def weighted_tlx(ratings: Mapping[str, Any], weights: Mapping[str, int]) -> float:
    """The weighted TLX score, ``sum(rating * weight) / 15``, 0..100."""
    r = validate_ratings(ratings)
    w = _check_weights(weights)
    return sum(r[s] * w[s] for s in TLX_SCALES) / _N_PAIRS


def pair_order(seed: int) -> list[tuple[str, str]]:
    """The 15 pairs in a random order, each with a random left/right order; the same ``seed`` gives the same list.

    Uses :class:`random.Random`, whose shuffle is stable across Python versions, so a stored seed reproduces the
    order a person saw.
    """
    if isinstance(seed, bool) or not isinstance(seed, int):
        raise ConfigError(f"TLX pair-order seed must be an integer, got {seed!r}")
    rng = random.Random(seed)
    pairs = list(TLX_PAIRS)
    rng.shuffle(pairs)
    return [(b, a) if rng.random() < 0.5 else (a, b) for a, b in pairs]


def default_pair_seed(participant: int, block: int) -> int:
    """A fixed seed for :func:`pair_order` derived from ``(participant, block)`` (SHA-256, not Python's ``hash``)."""
    digest = hashlib.sha256(f"nasa-tlx:{int(participant)}:{int(block)}".encode()).digest()
    return int.from_bytes(digest[:4], "little")


def score_tlx(ratings: Mapping[str, Any], choices: Mapping[tuple[str, str], str] | None = None) -> dict[str, Any]:
    """Score one NASA-TLX questionnaire; the result is JSON-ready and is what the study database stores.

    Returns ``{"instrument": "nasa-tlx", "ratings", "raw", "weights", "weighted", "choices"}``. Without ``choices``
    (Raw TLX only), ``weights``, ``weighted`` and ``choices`` are None. ``choices`` is stored as a list of
    ``[left, right, picked]`` in the order given, which keeps the order the pairs were presented in.
    """
    r = validate_ratings(ratings)
    out: dict[str, Any] = {
        "instrument": TLX_INSTRUMENT,
        "ratings": r,
        "raw": raw_tlx(r),
        "weights": None,
        "weighted": None,
        "choices": None,
    }
    if choices is not None:
        w = tlx_weights(choices)
        out["weights"] = w
        out["weighted"] = weighted_tlx(r, w)
        out["choices"] = [[a, b, c] for (a, b), c in choices.items()]
    return out
