"""Trial metrics as the paper defines them: the one place they are computed from a trial's result.

Every study number starts here. :func:`trial_metrics` turns one
:class:`~cosurgeon.trial.loop.TrialResult` into a :class:`TrialMetrics`. The study runner stores its
:meth:`~TrialMetrics.row`, ``cosurgeon trial`` prints its :meth:`~TrialMetrics.as_json`, and the report aggregates the
stored rows with the functions below (:func:`completion_summary`, :func:`ratios_to_control`,
:func:`obstacle_interactions`).

The definitions, each quoting the paper (section II-C unless said otherwise):

- **success**: "successful peg transfers are defined as the relocation of the block from the starting peg to the goal
  peg without failures, which are events such as peg dropping or collisions with the environment". A trial succeeds
  when the block is on the goal peg and no failure event (:data:`FAILURE_KINDS`) happened on the way. **placed** (the
  block is on the goal peg, failures or not) is kept as its own column.
- **success rate**: "the success rate was calculated as success rate = 3 / (failures + 3) * 100". With blocks that
  repeat until three successes this is the fraction of a block's attempts that succeeded (:func:`success_rate`).
- **completion time**: the time from the start of the trial until the block is placed [s]. It is observed only for
  placed trials; a timeout is a right-censored observation at the time limit. Summaries never average the cap in:
  they give the completed trials, the number of timeouts and a Kaplan-Meier median (:func:`kaplan_meier`).
- **human input**: the paper gives no unit and no formula ("SUP ... requires the least operator's input (0.047,
  0.029) compared to FC", IV-B). Three explicit measures are recorded, and each is also reported as a unit-free ratio
  to FC (:func:`ratios_to_control`), which is what can be compared with the paper's 0.047 / 0.084 / 0.105:

  - ``hand_path``: the master-side hand path while the clutch is released, unscaled [m];
  - ``human_contribution``: the tool motion the human contributed under the active law, ``sum(w_h * |dx_h|)`` [m],
    where ``w_h`` is the human's weight in the law of each tick (``1 + k_alpha`` in eq. (1), 1 under manual control,
    0 when the agent alone drives, 0 while the robot holds);
  - ``human_input``: the path length of the filtered, scaled human command in tool space, ``sum(|dx_h|)`` [m], kept
    for continuity with schema version 1.
- **obstacle interactions**: "The likelihood of obstacle interaction varied across modes: it was highest in FC,
  reduced in SEG-A, and minimum in SUP" (IV-B). One interaction is the tool or the held block starting to touch the
  physical obstacle (event ``obstacle_contact``); its likelihood is the fraction of physical-obstacle trials with at
  least one (:func:`obstacle_interactions`).
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass
from typing import TYPE_CHECKING, Any, NamedTuple

import numpy as np
from numpy.typing import ArrayLike

from cosurgeon.errors import ConfigError, optional_imports
from cosurgeon.sim.events import FAILURE_KINDS  # the failure events, defined with the event kinds
from cosurgeon.trial.log import failure_kinds, placed, success  # a trial's outcome, defined with its result

if TYPE_CHECKING:
    import pandas as pd

    from cosurgeon.trial.log import TrialResult

__all__ = [
    "FAILURE_KINDS",
    "K_ALPHA_LEVELS",
    "METRIC_UNITS",
    "KaplanMeier",
    "TrialMetrics",
    "agent_rescues",
    "clutch_count",
    "clutch_time",
    "completion_summary",
    "completion_time",
    "failure_kinds",
    "hand_path",
    "human_contribution",
    "human_input",
    "human_input_rate",
    "k_alpha_level_times",
    "kaplan_meier",
    "obstacle_contacts",
    "obstacle_interactions",
    "paper_success_rate",
    "path_length",
    "placed",
    "ratios_to_control",
    "success",
    "success_rate",
    "trial_metrics",
]

#: Unit of each metric in :class:`TrialMetrics` (the suffix of its key in :meth:`TrialMetrics.as_json`).
METRIC_UNITS: dict[str, str] = {
    "completion_time": "s",
    "human_input": "m",
    "human_input_rate": "m_per_s",
    "hand_path": "m",
    "human_contribution": "m",
    "clutch_time": "s",
    "path_length": "m",
    "k_alpha_time": "s",
}


# ------------------------------------------------------------------------------------------------------- one trial
def completion_time(result: TrialResult) -> float | None:
    """The completion time [s] of a placed trial, or None: a trial that did not place the block is censored.

    A timeout says only that the transfer would have taken longer than the limit; its time is not a completion time.
    """
    return float(result.completion_time) if placed(result) else None


def hand_path(result: TrialResult) -> float:
    """Master-side hand path while the clutch is released, unscaled [m]: the motion the person made to drive it."""
    return float(math.fsum(result.log.hand_path))


def human_contribution(result: TrialResult) -> float:
    """The tool motion the human contributed under the active law, ``sum(w_h * |dx_h|)`` over the ticks [m].

    ``w_h`` is ``1 + k_alpha`` under eq. (1) ("Δx(t) = (1 + k_α)Δx_h(t) + (1 − k_α)Δx_a(t)"), 1 under manual control,
    0 when the agent drives alone and 0 while the robot holds.
    """
    return float(math.fsum(result.log.human_contribution))


def human_input(result: TrialResult) -> float:
    """Path length of the filtered, scaled human command in tool space, ``sum(|dx_h|)`` [m] (schema 1's measure)."""
    if not result.log.time:
        return 0.0
    return float(np.linalg.norm(np.asarray(result.log.dx_h).reshape(-1, 3), axis=1).sum())


def human_input_rate(result: TrialResult) -> float:
    """:func:`human_input` per second of the trial [m/s] (0 for a trial of no ticks)."""
    duration = result.completion_time
    return human_input(result) / duration if duration > 0 else 0.0


def clutch_time(result: TrialResult) -> float:
    """Time with the clutch pressed [s]."""
    return float(np.asarray(result.log.clutch, dtype=bool).sum()) * result.dt


def clutch_count(result: TrialResult) -> int:
    """Clutch presses: ticks where the clutch went down (a trial that starts clutched counts one)."""
    clutch = np.asarray(result.log.clutch, dtype=bool)
    return int(np.sum(clutch[1:] & ~clutch[:-1]) + clutch[0]) if clutch.size else 0


def path_length(result: TrialResult) -> float:
    """Path length of the tool tip [m]."""
    tip = np.asarray(result.log.tip).reshape(-1, 3)
    return float(np.linalg.norm(np.diff(tip, axis=0), axis=1).sum()) if len(tip) > 1 else 0.0


#: k_alpha bins for "time spent at each level": agent-led, mostly agent, mostly human, human.
K_ALPHA_LEVELS: tuple[tuple[float, float], ...] = ((0.0, 0.01), (0.01, 0.5), (0.5, 0.99), (0.99, 1.01))


def k_alpha_level_times(k_alpha: ArrayLike, dt: float) -> dict[str, float]:
    """Time spent in each :data:`K_ALPHA_LEVELS` bin [s], from per-tick k_alpha values and the tick ``dt`` [s]."""
    k = np.asarray(k_alpha, dtype=float)
    return {f"{lo:.2f}-{hi:.2f}": float(((k >= lo) & (k < hi)).sum() * dt) for lo, hi in K_ALPHA_LEVELS}


def obstacle_contacts(result: TrialResult) -> int:
    """Obstacle interactions: how often the tool or the held block started touching the physical obstacle."""
    return sum(e.get("kind") == "obstacle_contact" for e in result.events)


@dataclass(frozen=True)
class TrialMetrics:
    """The metrics of one trial, as stored in the study database and printed by ``cosurgeon trial``.

    ``completion_time`` is the time the trial ended [s]: the completion time when ``placed``, else the censoring
    time (the limit). Use :attr:`observed_completion_time` for a completion time.
    """

    status: str
    """``"success"`` (placed), ``"timeout"`` or ``"aborted"``."""
    placed: bool
    """The block ended on the goal peg, failures or not."""
    success: bool
    """Placed without any failure event: the paper's successful transfer."""
    failures: tuple[str, ...]
    """The failure kinds that happened (sorted, unique)."""
    completion_time: float
    """Time until the trial ended [s]; a completion time only when ``placed``."""
    human_input: float
    """``sum(|dx_h|)`` of the filtered, scaled human command in tool space [m]."""
    human_input_rate: float
    """``human_input / completion_time`` [m/s]."""
    hand_path: float
    """Master-side hand path while coupled, unscaled [m]."""
    human_contribution: float
    """Tool motion the human contributed under the active law, ``sum(w_h |dx_h|)`` [m]."""
    clutch_time: float
    """Time with the clutch pressed [s]."""
    clutch_count: int
    """Clutch presses."""
    path_length: float
    """Path length of the tool tip [m]."""
    obstacle_contacts: int
    """Obstacle interactions (contacts begun with the physical obstacle)."""
    authority_switches: int
    """Authority switches (events of kind ``authority``)."""
    k_alpha_mean: float
    """Mean k_alpha over the ticks."""
    k_alpha_time: dict[str, float]
    """Time at each k_alpha level [s] (:data:`K_ALPHA_LEVELS`)."""

    @property
    def censored(self) -> bool:
        """The completion time is censored: the block was not placed before the trial ended."""
        return not self.placed

    @property
    def observed_completion_time(self) -> float | None:
        """The completion time [s] if the block was placed, else None (censored)."""
        return self.completion_time if self.placed else None

    def row(self) -> dict[str, Any]:
        """The metric columns of a ``trials`` row in the study database (schema 2): flags as 0/1, lists as JSON."""
        return {
            "status": self.status,
            "placed": int(self.placed),
            "success": int(self.success),
            "completion_time": self.completion_time,
            "human_input": self.human_input,
            "human_input_rate": self.human_input_rate,
            "hand_path": self.hand_path,
            "human_contribution": self.human_contribution,
            "clutch_time": self.clutch_time,
            "clutch_count": self.clutch_count,
            "path_length": self.path_length,
            "obstacle_contacts": self.obstacle_contacts,
            "k_alpha_mean": self.k_alpha_mean,
            "k_alpha_time": json.dumps(self.k_alpha_time),
            "failures": json.dumps(list(self.failures)),
        }

    def as_json(self) -> dict[str, Any]:
        """A JSON-ready dict; keys carry their unit (``completion_time_s``, ``hand_path_m``), as ``cosurgeon trial``
        prints them. ``completion_time_s`` is None for a censored trial; ``trial_time_s`` is the time it ran."""
        out: dict[str, Any] = {}
        for key, value in asdict(self).items():
            unit = METRIC_UNITS.get(key)
            out[f"{key}_{unit}" if unit else key] = list(value) if isinstance(value, tuple) else value
        out["trial_time_s"] = self.completion_time
        out["completion_time_s"] = self.observed_completion_time
        out["censored"] = self.censored
        return out


def trial_metrics(result: TrialResult) -> TrialMetrics:
    """All metrics of one trial.

    Args:
        result: the trial's result and per-tick log (:func:`cosurgeon.trial.loop.run_trial`); its ``dt`` is the
            control tick [s] the log was taken at.
    """
    dt = result.dt
    if not (isinstance(dt, int | float) and math.isfinite(dt) and dt > 0):
        raise ConfigError(f"the trial's dt must be the control tick in seconds (> 0), got {dt!r}")
    k = np.asarray(result.log.k_alpha, dtype=float)
    return TrialMetrics(
        status=result.status,
        placed=placed(result),
        success=success(result),
        failures=failure_kinds(result),
        completion_time=float(result.completion_time),
        human_input=human_input(result),
        human_input_rate=float(human_input_rate(result)),
        hand_path=hand_path(result),
        human_contribution=human_contribution(result),
        clutch_time=float(clutch_time(result)),
        clutch_count=int(clutch_count(result)),
        path_length=float(path_length(result)),
        obstacle_contacts=obstacle_contacts(result),
        authority_switches=sum(e.get("kind") == "authority" for e in result.events),
        k_alpha_mean=float(k.mean()) if k.size else 0.0,
        k_alpha_time=k_alpha_level_times(k, float(dt)),
    )


# ------------------------------------------------------------------------------------------------- success rates
def success_rate(successes: Sequence[bool | int]) -> float:
    """The fraction of attempts that succeeded (each one a :func:`success` flag), in [0, 1].

    For a block of the simulation protocol, which repeats attempts until three succeed, this is the paper's
    "success rate = 3 / (failures + 3)" (:func:`paper_success_rate`): the block holds 3 successes and ``failures``
    failed attempts. A block that stopped at its attempt cap before three successes gives successes / attempts.
    """
    flags = list(successes)
    if not flags:
        raise ConfigError("no attempts to rate: a success rate needs at least one trial")
    for f in flags:
        if isinstance(f, bool) or f in (0, 1):
            continue
        raise ConfigError(f"success flags must be True/False or 0/1, got {f!r}")
    return sum(bool(f) for f in flags) / len(flags)


def paper_success_rate(failures: int, required: int = 3) -> float:
    """The paper's block success rate, ``required / (failures + required)`` in [0, 1] (the paper prints it x 100).

    The paper (II-C): "The participants were required to complete three successful peg transfers with each controller
    and the success rate was calculated as success rate = 3 / (failures + 3) * 100". A failure is a failed attempt: one
    that did not place the block, or placed it after a failure event.
    """
    for name, v in (("failures", failures), ("required", required)):
        if isinstance(v, bool) or not isinstance(v, int):
            raise ConfigError(f"{name} must be a whole number, got {v!r}")
    if failures < 0 or required < 1:
        raise ConfigError(f"need failures >= 0 and required >= 1, got failures={failures}, required={required}")
    return required / (failures + required)


# ------------------------------------------------------------------------------------------- censored completion
class KaplanMeier(NamedTuple):
    """A Kaplan-Meier summary of completion times with timeouts censored.

    ``median`` is the smallest time at which the estimated fraction of trials not yet completed is at most 0.5, or
    None when that fraction stays above 0.5 (not reached: more than half the trials timed out). ``ci_low`` and
    ``ci_high`` are the 95 % (``1 - alpha``) confidence interval of the median from lifelines (the times at which the
    pointwise log(-log) interval of the survival curve crosses 0.5); None where not reached.
    """

    n: int
    completed: int
    censored: int
    median: float | None
    ci_low: float | None
    ci_high: float | None
    times: list[float]
    """The step times of the curve [s] (0 first)."""
    survival: list[float]
    """The fraction of trials not yet completed at each of ``times``."""


def _finite_or_none(x: Any) -> float | None:
    v = float(x)
    return v if math.isfinite(v) else None


def kaplan_meier(durations: Sequence[float], completed: Sequence[bool | int], alpha: float = 0.05) -> KaplanMeier:
    """Kaplan-Meier estimate of the completion time, with the trials that did not complete censored at their time.

    Args:
        durations: each trial's time [s]: its completion time if completed, else the time it was censored at (the
            limit).
        completed: whether each trial placed the block (the event was observed).
        alpha: 1 - the confidence level of the median's interval.

    Returns:
        The median with its confidence interval (lifelines ``KaplanMeierFitter`` and ``median_survival_times`` of its
        ``confidence_interval_``) and the curve.
    """
    with optional_imports("study", what="the censored completion-time summary"):
        from lifelines import KaplanMeierFitter
        from lifelines.utils import median_survival_times
    t = [float(d) for d in durations]
    e = [bool(c) for c in completed]
    if len(t) != len(e):
        raise ConfigError(f"durations ({len(t)}) and completed flags ({len(e)}) must have the same length")
    if not t:
        raise ConfigError("no trials: a Kaplan-Meier estimate needs at least one")
    if any(not math.isfinite(x) or x < 0 for x in t):
        raise ConfigError("durations must be finite times >= 0 [s]; check the completion_time column")
    if not 0.0 < alpha < 1.0:
        raise ConfigError(f"alpha must be between 0 and 1 (e.g. 0.05), got {alpha!r}")
    kmf = KaplanMeierFitter(alpha=alpha).fit(t, event_observed=e)
    ci = median_survival_times(kmf.confidence_interval_)
    sf = kmf.survival_function_.iloc[:, 0]
    return KaplanMeier(
        n=len(t),
        completed=sum(e),
        censored=len(e) - sum(e),
        median=_finite_or_none(kmf.median_survival_time_),
        ci_low=_finite_or_none(ci.iloc[0, 0]),
        ci_high=_finite_or_none(ci.iloc[0, 1]),
        times=[float(x) for x in sf.index],
        survival=[float(x) for x in sf.to_numpy()],
    )


def _modes(frame: pd.DataFrame, order: Sequence[str] = ("sup", "seg-s", "seg-a", "fc")) -> list[str]:
    present = [str(m) for m in frame["mode"].unique()]
    return [m for m in order if m in present] + sorted(m for m in present if m not in order)


def completion_summary(frame: pd.DataFrame, alpha: float = 0.05) -> dict[str, dict[str, Any]]:
    """Completion time per mode from stored trials (columns ``mode``, ``status``, ``placed``, ``completion_time``).

    Per mode: ``trials``; ``placed``; ``timeouts`` (status ``"timeout"``); ``censored`` (every trial not placed);
    ``completed_mean`` and ``completed_sd`` over the placed trials only [s] (None without them); and ``km_median``,
    ``km_ci_low``, ``km_ci_high`` from :func:`kaplan_meier` over all the mode's trials (trials pooled over
    participants). No summary includes a censored time as if it were a completion time.
    """
    import numpy as np

    out: dict[str, dict[str, Any]] = {}
    for m in _modes(frame):
        sub = frame[frame["mode"] == m]
        done = sub["placed"].astype(bool).to_numpy()
        times = sub["completion_time"].astype(float).to_numpy()
        km = kaplan_meier(times.tolist(), done.tolist(), alpha=alpha)
        ok = times[done]
        out[m] = {
            "trials": len(sub),
            "placed": int(done.sum()),
            "timeouts": int((sub["status"] == "timeout").sum()),
            "censored": int((~done).sum()),
            "completed_mean": float(np.mean(ok)) if ok.size else None,
            "completed_sd": float(np.std(ok, ddof=1)) if ok.size > 1 else None,
            "km_median": km.median,
            "km_ci_low": km.ci_low,
            "km_ci_high": km.ci_high,
            "km_times": km.times,
            "km_survival": km.survival,
        }
    return out


# ------------------------------------------------------------------------------------------------ ratios to FC
def ratios_to_control(values: Mapping[Any, Mapping[str, float]], control: str = "fc") -> dict[str, dict[str, Any]]:
    """Unit-free ratios of each participant's value under each mode to their own value under ``control``.

    The paper gives human input without a unit (SUP 0.047, SEG-A 0.084, FC 0.105), so only ratios can be compared
    with it: SUP / FC = 0.45 and SEG-A / FC = 0.80 from its means.

    Args:
        values: ``{participant: {mode: value}}``, e.g. each participant's mean hand path per mode.
        control: the reference mode.

    Returns:
        ``{mode: {"per_participant": {participant: ratio}, "n", "mean", "median", "ratio_of_means"}}`` for every
        mode other than ``control``. A participant without a positive, finite control value, or without the mode, is
        left out of that mode's ratios. ``ratio_of_means`` is the mean over participants of the mode divided by the
        mean of the control, over the same participants: the ratio the paper's published means give.
    """
    import numpy as np

    modes: list[str] = []
    for per in values.values():
        modes += [m for m in per if m != control and m not in modes]
    out: dict[str, dict[str, Any]] = {}
    for m in modes:
        ratios: dict[str, float] = {}
        num: list[float] = []
        den: list[float] = []
        for p, per in values.items():
            c, v = per.get(control), per.get(m)
            if c is None or v is None or not (math.isfinite(c) and math.isfinite(v)) or c <= 0:
                continue
            ratios[str(p)] = float(v) / float(c)
            num.append(float(v))
            den.append(float(c))
        r = np.array(list(ratios.values()), dtype=float)
        out[m] = {
            "per_participant": ratios,
            "n": int(r.size),
            "mean": float(r.mean()) if r.size else None,
            "median": float(np.median(r)) if r.size else None,
            "ratio_of_means": float(np.mean(num) / np.mean(den)) if r.size else None,
        }
    return out


# ----------------------------------------------------------------------------------------- obstacle interactions
def obstacle_interactions(frame: pd.DataFrame) -> dict[str, dict[str, Any]]:
    """Obstacle interactions per mode, over the trials with the physical obstacle (the visual one cannot be touched).

    The paper (IV-B): "The likelihood of obstacle interaction varied across modes: it was highest in FC, reduced in
    SEG-A, and minimum in SUP". Per mode: ``trials`` (with the physical obstacle), ``trials_with_contact``,
    ``likelihood`` (their fraction; None without such trials), ``contacts`` (total) and ``contacts_per_trial``.
    Columns used: ``mode``, ``obstacle``, ``obstacle_contacts``.
    """
    out: dict[str, dict[str, Any]] = {}
    for m in _modes(frame):
        sub = frame[(frame["mode"] == m) & (frame["obstacle"] == "physical")]
        n = len(sub)
        touched = int((sub["obstacle_contacts"] > 0).sum())
        total = int(sub["obstacle_contacts"].sum())
        out[m] = {
            "trials": n,
            "trials_with_contact": touched,
            "likelihood": touched / n if n else None,
            "contacts": total,
            "contacts_per_trial": total / n if n else None,
        }
    return out


def agent_rescues(frame: pd.DataFrame) -> dict[str, dict[str, Any]]:
    """How often the human rescued the agent, and how often the agent alone would have done better, per mode.

    Each trial with an agent has the agent-alone outcome from the same start stored beside it
    (``agent_alone_success``, the agent in the same loop with an idle operator). Per mode with such trials:
    ``trials``, ``agent_alone`` (successes of the agent alone), ``shared`` (successes with the human), ``rescued``
    (shared success where the agent alone failed) and ``lost`` (the agent alone succeeded, the shared trial did not).
    Columns used: ``mode``, ``success``, ``agent_alone_success``.
    """
    out: dict[str, dict[str, Any]] = {}
    if "agent_alone_success" not in frame.columns:
        return out
    for m in _modes(frame):
        sub = frame[(frame["mode"] == m) & frame["agent_alone_success"].notna()]
        if sub.empty:
            continue
        alone = sub["agent_alone_success"].astype(int).to_numpy()
        shared = sub["success"].astype(int).to_numpy()
        out[m] = {
            "trials": len(sub),
            "agent_alone": int(alone.sum()),
            "shared": int(shared.sum()),
            "rescued": int(((shared == 1) & (alone == 0)).sum()),
            "lost": int(((shared == 0) & (alone == 1)).sum()),
        }
    return out
