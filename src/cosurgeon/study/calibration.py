"""Calibrate the simulated surgeon on manual control (FC) only, with simulation-based inference.

Manual control is the one condition of the paper's studies without an agent: it measures the person and the device
alone. This module fits a few population-level factors of :class:`~cosurgeon.operators.simulated.SurgeonParams` to
the paper's FC numbers, and nothing else, so that what the calibrated surgeons then do under SUP, SEG-S and SEG-A is a
prediction (:mod:`cosurgeon.study.predict`), not a fit.

**The free parameters** (:data:`KNOBS`, four): each multiplies a group of every participant's own parameters, so the
population keeps its spread (:class:`~cosurgeon.operators.population.SurgeonPopulation`):

- ``pause_scale``: the cognitive pauses (``planning_time``, ``hesitation``, ``relook_time``);
- ``movement_scale``: every movement's duration (``fitts_a`` and ``fitts_b`` times it, ``max_hand_speed`` divided);
- ``perception_scale``: the position and angle estimation noise (``perception_sd``, ``yaw_sd``);
- ``clutch_scale``: the time spent at each clutch press (``clutch_dwell``).

**The data** (:data:`FC_TARGETS`): the paper's FC numbers, quoted in each target. Only FC: a test checks that the
calibration runs FC trials alone and reads no other mode's number.

**The method**: neural posterior estimation (NPE) from the ``sbi`` library (``pip install 'cosurgeon[calibrate]'``).
Parameters are drawn from a log-uniform prior; each draw simulates a small FC study (``people`` participants, the
protocol's FC conditions) and is summarised by the same statistics the paper reports; NPE learns the posterior from
these pairs and is evaluated at the paper's values. The simulations go through the backend seam
(:mod:`cosurgeon.backend`: local processes by default, Ray when asked), and each one is appended to a JSON-lines
cache as it lands, so an interrupted calibration resumes. A posterior predictive check then simulates FC again at
posterior draws and puts the result beside the paper.

The result (:class:`Calibration`) is versioned JSON (:data:`SCHEMA`, :data:`SCHEMA_VERSION`); the shipped ones are in
``cosurgeon/study/calibrations/`` with the command that made them (:func:`load_calibration`).
"""

from __future__ import annotations

import contextlib
import dataclasses
import functools
import io
import json
import math
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from cosurgeon.errors import ConfigError, CosurgeonError, MissingExtraError

if TYPE_CHECKING:
    from cosurgeon.backend import Backend
    from cosurgeon.operators.simulated import SurgeonFactory, SurgeonParams

__all__ = [
    "DEFAULT_CALIBRATIONS",
    "FC_TARGETS",
    "KNOBS",
    "READINGS",
    "SCHEMA",
    "SCHEMA_VERSION",
    "Calibration",
    "CalibrationConfig",
    "CalibrationError",
    "FCTarget",
    "Knob",
    "calibrate",
    "factory_for",
    "fc_conditions",
    "fc_summary",
    "load_calibration",
    "plot_calibration",
    "shipped_calibration_path",
    "simulate_fc",
]

SCHEMA = "cosurgeon.calibration"
SCHEMA_VERSION = 1
_SHIPPED = Path(__file__).resolve().parent / "calibrations"


class CalibrationError(CosurgeonError):
    """A calibration file is missing, corrupt, of another schema version, or holds non-finite numbers."""


# ------------------------------------------------------------------------------------------------ the parameters
@dataclass(frozen=True)
class Knob:
    """One free parameter: a factor applied to a group of :class:`SurgeonParams` fields.

    Attributes:
        name: the knob's name.
        fields: ``(field, power)`` pairs: the field is multiplied by ``value ** power``.
        low, high: the log-uniform prior's support [dimensionless factor].
        doc: what it means.
    """

    name: str
    fields: tuple[tuple[str, float], ...]
    low: float
    high: float
    doc: str


KNOBS: tuple[Knob, ...] = (
    Knob(
        "pause_scale",
        (("planning_time", 1.0), ("hesitation", 1.0), ("relook_time", 1.0)),
        0.5,
        20.0,
        "cognitive pauses: planning before each phase, hesitating before the jaws, looking again after a miss",
    ),
    Knob(
        "movement_scale",
        (("fitts_a", 1.0), ("fitts_b", 1.0), ("max_hand_speed", -1.0)),
        0.5,
        4.0,
        "duration of every hand movement (Fitts' a and b times it, the peak hand speed divided by it)",
    ),
    Knob(
        "perception_scale",
        (("perception_sd", 1.0), ("yaw_sd", 1.0)),
        0.3,
        3.0,
        "position and angle estimation noise on the endoscope view",
    ),
    Knob("clutch_scale", (("clutch_dwell", 1.0),), 0.5, 10.0, "time spent at each clutch press"),
)
_KNOB_NAMES = tuple(k.name for k in KNOBS)


def _check_theta(theta: Mapping[str, float]) -> dict[str, float]:
    out: dict[str, float] = {}
    for k in KNOBS:
        if k.name not in theta:
            raise ConfigError(f"calibration parameter {k.name!r} is missing; give all of {', '.join(_KNOB_NAMES)}")
        v = theta[k.name]
        if isinstance(v, bool) or not isinstance(v, int | float) or not (math.isfinite(v) and v > 0):
            raise ConfigError(f"calibration parameter {k.name} must be a positive finite factor, got {v!r}")
        out[k.name] = float(v)
    extra = sorted(set(theta) - set(_KNOB_NAMES))
    if extra:
        raise ConfigError(f"unknown calibration parameter(s) {extra}; use {', '.join(_KNOB_NAMES)}")
    return out


def factory_for(theta: Mapping[str, float], base: SurgeonFactory | None = None) -> SurgeonFactory:
    """The surgeon factory of a calibrated population: ``base`` (default the documented model) with the knobs'
    factors added to its ``scales``.

    Raises:
        ConfigError: a knob is missing, unknown, or not a positive finite number.
    """
    from cosurgeon.operators.simulated import SurgeonFactory

    th = _check_theta(theta)
    base = base or SurgeonFactory()
    scales = tuple((f, th[k.name] ** p) for k in KNOBS for f, p in k.fields)
    return dataclasses.replace(base, scales=(*base.scales, *scales))


# ---------------------------------------------------------------------------------------------------- the data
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

#: A ``block-total`` simulation stops a participant's block once its attempts have used this much trial time [s]
#: (six times the paper's mean block time): a compute budget for the slow corner of the prior, whose blocks are far
#: from the paper's either way. Such a block's time is the time reached, a lower bound.
BLOCK_TIME_BUDGET_S = 1800.0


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


# ------------------------------------------------------------------------------------------------- the result
@dataclass(frozen=True)
class CalibrationConfig:
    """How :func:`calibrate` runs.

    Attributes:
        protocol: ``"dvrk"`` or ``"simulation"``.
        simulations: prior draws simulated to train the posterior estimator.
        people: simulated participants per draw.
        attempts: FC trials per participant in the simulation protocol (``block-total``: the most attempts of a
            block; the protocol's own cap is 8).
        check_draws: posterior draws simulated again for the posterior predictive check.
        check_people: participants per check draw.
        posterior_samples: posterior samples kept in the result (predictions draw from them).
        seed: seeds the prior draws, the simulations, the estimator's training and the sampling.
        reading: how the simulation study's FC time is read (:data:`READINGS`); ``transfer`` and ``block`` share
            their simulations, ``block-total`` simulates whole FC blocks.
        rounds: sequential NPE: round 1 simulates ``simulations`` prior draws; each further round simulates as many
            draws from the posterior of the rounds before it, which spends the simulations near the paper's values
            (sbi's SNPE-C corrects for the proposal). 1: one round from the prior.
    """

    protocol: str = "dvrk"
    simulations: int = 80
    people: int = 4
    attempts: int = 3
    check_draws: int = 6
    check_people: int = 6
    posterior_samples: int = 400
    seed: int = 0
    reading: str = "transfer"
    rounds: int = 1

    def __post_init__(self) -> None:
        _target(self.protocol, self.reading)
        for name in ("simulations", "people", "attempts", "check_draws", "check_people", "posterior_samples", "rounds"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise ConfigError(f"{name} must be a positive whole number, got {v!r}")
        if self.simulations < 8:
            raise ConfigError(f"simulations must be at least 8 to train a posterior, got {self.simulations}")

    @classmethod
    def quick(cls, protocol: str, seed: int = 0) -> CalibrationConfig:
        """A smoke-test budget (CI): a few short draws; the posterior is then close to the prior."""
        return cls(protocol, simulations=8, people=2, attempts=1, check_draws=1, check_people=2,
                   posterior_samples=100, seed=seed)  # fmt: skip


@dataclass(frozen=True)
class Calibration:
    """A calibrated surgeon population: the posterior over :data:`KNOBS` given the paper's FC numbers.

    Attributes:
        protocol: which study's people it describes.
        target: the statistics it was fitted to (:class:`FCTarget` as a dict).
        samples: posterior samples, ``{knob: [values]}``.
        config: the :class:`CalibrationConfig` that made it.
        check: the posterior predictive check: for each check draw its ``theta`` and simulated FC ``stats``.
        simulations: simulations used / dropped (non-finite statistics) for training.
        command: the command line that made it.
        provenance: package versions, date, run time.
    """

    protocol: str
    target: dict[str, Any]
    samples: dict[str, list[float]]
    config: dict[str, Any]
    check: list[dict[str, Any]] = field(default_factory=list)
    simulations: dict[str, int] = field(default_factory=dict)
    command: str = ""
    provenance: dict[str, Any] = field(default_factory=dict)

    def median(self) -> dict[str, float]:
        """The posterior median of each knob."""
        return {k: float(np.median(v)) for k, v in self.samples.items()}

    def interval(self, level: float = 0.9) -> dict[str, tuple[float, float]]:
        """Central posterior interval of each knob at ``level``."""
        lo, hi = 50.0 * (1.0 - level), 50.0 * (1.0 + level)
        return {k: (float(np.percentile(v, lo)), float(np.percentile(v, hi))) for k, v in self.samples.items()}

    def draws(self, n: int, seed: int = 0) -> list[dict[str, float]]:
        """``n`` posterior samples (without replacement while there are enough), for predictions with intervals."""
        m = len(next(iter(self.samples.values())))
        idx = np.random.default_rng(seed).choice(m, size=n, replace=n > m)
        return [{k: float(v[i]) for k, v in self.samples.items()} for i in idx]

    def factory(self, theta: Mapping[str, float] | None = None) -> SurgeonFactory:
        """The surgeon factory at ``theta`` (default the posterior median)."""
        return factory_for(theta or self.median())

    def to_json(self) -> dict[str, Any]:
        """The versioned JSON form."""
        return {"schema": SCHEMA, "schema_version": SCHEMA_VERSION, **dataclasses.asdict(self)}

    def save(self, path: Path) -> Path:
        """Write :meth:`to_json` to ``path`` (atomically: a crash leaves the old file)."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(path.name + ".tmp")
        tmp.write_text(json.dumps(self.to_json(), indent=1, allow_nan=False) + "\n")
        tmp.replace(path)
        return path

    @classmethod
    def from_json(cls, data: Any, where: str = "calibration") -> Calibration:
        """Parse and validate :meth:`to_json` output.

        Raises:
            CalibrationError: another schema or version, missing knobs, or non-finite samples.
        """
        if not isinstance(data, dict) or data.get("schema") != SCHEMA:
            raise CalibrationError(f"{where} is not a cosurgeon calibration (schema {SCHEMA!r}); make one with "
                                   "`cosurgeon calibrate`")  # fmt: skip
        if data.get("schema_version") != SCHEMA_VERSION:
            raise CalibrationError(
                f"{where} has calibration schema version {data.get('schema_version')!r}, this cosurgeon reads "
                f"{SCHEMA_VERSION}; rerun `cosurgeon calibrate` with this version"
            )
        samples = data.get("samples")
        if not isinstance(samples, dict) or set(samples) != set(_KNOB_NAMES):
            raise CalibrationError(
                f"{where} must hold samples of {', '.join(_KNOB_NAMES)}; rerun `cosurgeon calibrate`"
            )
        clean: dict[str, list[float]] = {}
        for k, v in samples.items():
            arr = np.asarray(v, dtype=float) if isinstance(v, list) and v else np.array([np.nan])
            if not np.all(np.isfinite(arr)) or np.any(arr <= 0):
                raise CalibrationError(f"{where}: the samples of {k} hold non-finite or non-positive values; rerun "
                                       "`cosurgeon calibrate`")  # fmt: skip
            clean[k] = [float(x) for x in arr]
        try:
            return cls(
                protocol=str(data["protocol"]),
                target=dict(data["target"]),
                samples=clean,
                config=dict(data["config"]),
                check=list(data.get("check", [])),
                simulations=dict(data.get("simulations", {})),
                command=str(data.get("command", "")),
                provenance=dict(data.get("provenance", {})),
            )
        except (KeyError, TypeError, ValueError) as e:
            raise CalibrationError(f"{where} lacks field {e}; rerun `cosurgeon calibrate`") from None

    @classmethod
    def load(cls, path: Path) -> Calibration:
        """Read a calibration file.

        Raises:
            CalibrationError: missing, not JSON, or not a valid calibration (one line that names the fix).
        """
        path = Path(path)
        try:
            text = path.read_text()
        except FileNotFoundError:
            raise CalibrationError(f"calibration file {path} does not exist; make one with `cosurgeon calibrate`") \
                from None  # fmt: skip
        try:
            data = json.loads(text, parse_constant=lambda c: float("nan"))
        except json.JSONDecodeError as e:
            raise CalibrationError(f"calibration file {path} is not valid JSON ({e.msg}, line {e.lineno}); rerun "
                                   "`cosurgeon calibrate`") from None  # fmt: skip
        return cls.from_json(data, str(path))


#: The shipped calibration each protocol uses by default (files in ``cosurgeon/study/calibrations/``). The
#: simulation study's is the ``block-total`` reading: of the three readings of its FC time it is the one whose
#: posterior predictive check covers every FC number of the paper (docs/study.md); ``simulation.json`` (per transfer)
#: and ``simulation-block.json`` (3x a transfer) ship beside it.
DEFAULT_CALIBRATIONS: dict[str, str] = {"dvrk": "dvrk.json", "simulation": "simulation-block-total.json"}


def shipped_calibration_path(protocol: str) -> Path:
    """Where the package's default calibration of ``protocol`` lives (:data:`DEFAULT_CALIBRATIONS`)."""
    _target(protocol)
    return _SHIPPED / DEFAULT_CALIBRATIONS[protocol]


def load_calibration(protocol_or_path: str | Path) -> Calibration:
    """The shipped calibration of a protocol (``"dvrk"``, ``"simulation"``), or a calibration file.

    Raises:
        CalibrationError: the file is missing or invalid.
    """
    s = str(protocol_or_path)
    path = shipped_calibration_path(s) if s in FC_TARGETS else Path(s)
    return Calibration.load(path)


# ----------------------------------------------------------------------------------------------- the inference
def _prior_draws(n: int, seed: int) -> np.ndarray:
    """``(n, len(KNOBS))`` draws from the log-uniform prior."""
    rng = np.random.default_rng([int(seed), 7])
    lo = np.log([k.low for k in KNOBS])
    hi = np.log([k.high for k in KNOBS])
    return np.exp(rng.uniform(lo, hi, size=(n, len(KNOBS))))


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


def _read_cache(path: Path | None, protocol: str, design: str = "attempts") -> dict[int, dict[str, Any]]:
    if path is None or not path.exists():
        return {}
    out: dict[int, dict[str, Any]] = {}
    for line in path.read_text().splitlines():
        try:
            rec = json.loads(line)
            if rec.get("protocol") == protocol and rec.get("design", "attempts") == design:
                out[int(rec["index"])] = rec
        except (ValueError, KeyError, TypeError):
            continue  # a line cut by a crash: that simulation runs again
    return out


def _require_sbi() -> Any:
    try:
        import sbi.inference
        import torch
    except ImportError:
        raise MissingExtraError("calibration needs sbi and torch: pip install 'cosurgeon[calibrate]'") from None
    return sbi.inference, torch


class _NoTracker:
    """An sbi training tracker that keeps nothing (sbi's default writes TensorBoard logs to ./sbi-logs)."""

    log_dir: str | None = None

    def log_metric(self, name: str, value: float, step: int | None = None) -> None:
        """Drop a metric."""

    def log_metrics(self, metrics: dict[str, float], step: int | None = None) -> None:
        """Drop metrics."""

    def log_params(self, params: dict[str, Any]) -> None:
        """Drop parameters."""

    def add_figure(self, name: str, figure: Any, step: int | None = None) -> None:
        """Drop a figure."""

    def flush(self) -> None:
        """Nothing to flush."""


def _posterior_samples(theta: np.ndarray, x: np.ndarray, x_obs: np.ndarray, n: int, seed: int) -> np.ndarray:
    """NPE (sbi) on log-parameters; ``n`` posterior samples at ``x_obs`` (parameter scale)."""
    return _npe(theta, x, np.zeros(len(theta), dtype=int), x_obs, seed).sample(n)


class _Posterior:
    """A trained NPE posterior at the paper's values (log-parameter space inside, parameter scale outside)."""

    def __init__(self, posterior: Any, x_obs: np.ndarray) -> None:
        self.posterior, self.x_obs = posterior, x_obs

    def sample(self, n: int) -> np.ndarray:
        """``n`` draws; they continue torch's random stream, seeded once by :func:`_npe` (so the same simulations
        and seed give the same draws)."""
        _, torch = _require_sbi()
        draws = self.posterior.sample((n,), x=torch.tensor(self.x_obs, dtype=torch.float32), show_progress_bars=False)
        out: np.ndarray = np.exp(np.asarray(draws.numpy(), dtype=float))
        return out


def _npe(theta: np.ndarray, x: np.ndarray, rounds: np.ndarray, x_obs: np.ndarray, seed: int) -> _Posterior:
    """Train NPE on the simulations ``(theta, x)`` (parameter scale), each made in round ``rounds[i]``.

    Round 0 drew its parameters from the prior. Round r > 0 drew them from the posterior trained on rounds 0..r-1
    (sequential NPE, sbi's SNPE-C: the later rounds' proposal is corrected for by its atomic loss); that posterior is
    trained again here from the same simulations and seed, so a resumed calibration gives the same proposals.
    """
    inference_mod, torch = _require_sbi()
    from sbi.utils import BoxUniform

    lo = torch.tensor(np.log([k.low for k in KNOBS]), dtype=torch.float32)
    hi = torch.tensor(np.log([k.high for k in KNOBS]), dtype=torch.float32)
    prior = BoxUniform(lo, hi)
    threads = torch.get_num_threads()
    torch.set_num_threads(1)  # a small network: one thread is faster on a shared 2-core machine, and reproducible
    try:
        torch.manual_seed(int(seed))
        npe = inference_mod.NPE(prior=prior, density_estimator="maf", show_progress_bars=False, tracker=_NoTracker())
        proposal: Any = None
        posterior: Any = None
        for r in range(int(rounds.max()) + 1 if len(rounds) else 1):
            mine = rounds == r
            if not mine.any():
                continue
            th = torch.tensor(np.log(theta[mine]), dtype=torch.float32)
            xs = torch.tensor(x[mine], dtype=torch.float32)
            npe.append_simulations(th, xs, proposal=proposal)
            with contextlib.redirect_stdout(io.StringIO()):  # sbi prints "converged after N epochs" regardless
                npe.train(show_train_summary=False, training_batch_size=min(50, int(mine.sum())))
            posterior = npe.build_posterior().set_default_x(torch.tensor(x_obs, dtype=torch.float32))
            proposal = posterior
    finally:
        torch.set_num_threads(threads)
    return _Posterior(posterior, x_obs)


def calibrate(
    config: CalibrationConfig,
    backend: Backend | None = None,
    cache: Path | None = None,
    progress: Callable[[int, int], None] | None = None,
    command: str = "",
) -> Calibration:
    """Fit :data:`KNOBS` to the protocol's FC target by neural posterior estimation.

    Args:
        config: budgets and seed.
        backend: where the simulations run (default local processes, :func:`cosurgeon.backend.make_backend`).
        cache: a JSON-lines file; each finished simulation is appended, and a rerun reuses them (resume).
        progress: called with (done, total) as simulations land.
        command: the command line, recorded in the result.

    Raises:
        MissingExtraError: sbi or torch is not installed.
        CosurgeonError: fewer than 8 simulations gave finite statistics.
    """
    from cosurgeon.backend import make_backend
    from cosurgeon.provenance import package_versions

    _require_sbi()
    started = time.time()
    target = _target(config.protocol, config.reading)
    n = config.simulations
    total = n * config.rounds
    x_obs = np.array(target.values)
    done = _read_cache(cache, config.protocol, _design(config.reading))

    def keep(rec: dict[str, Any]) -> None:
        done[int(rec["index"])] = rec
        if cache is not None:
            cache.parent.mkdir(parents=True, exist_ok=True)
            with cache.open("a") as f:
                f.write(json.dumps({"protocol": config.protocol, **rec}, allow_nan=True) + "\n")
        if progress is not None:
            progress(len([i for i in done if i < total]), total)

    def training_set(upto: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        recs = [done[i] for i in range(upto)]
        x = np.array([[r["stats"][s] for s in target.stats] for r in recs], dtype=float)
        th = np.array([[r["theta"][k] for k in _KNOB_NAMES] for r in recs], dtype=float)
        rounds = np.arange(upto) // n
        ok = np.all(np.isfinite(x), axis=1)
        if ok.sum() < 8:
            raise CosurgeonError(
                f"only {int(ok.sum())} of {upto} calibration simulations gave finite FC statistics; "
                "raise --simulations or --people"
            )
        return th[ok], x[ok], rounds[ok]

    own = backend is None
    be = backend or make_backend("local")
    try:
        fn = _sim_call(config.protocol, config.people, config.attempts, config.reading)
        for r in range(config.rounds):
            # Round 0 draws from the prior; round r > 0 from the posterior of rounds 0..r-1 (sequential NPE).
            seeds = [int(s) for s in np.random.SeedSequence([config.seed, 11] + ([r] if r else [])).generate_state(n)]
            have = {i for i in range(r * n, (r + 1) * n) if i in done and done[i].get("seed") == seeds[i - r * n]}
            if len(have) == n:
                continue
            if r == 0:
                thetas = _prior_draws(n, config.seed)
            else:
                th, x, rounds = training_set(r * n)
                thetas = _npe(th, x, rounds, x_obs, config.seed + r).sample(n)
            todo = [(r * n + j, [float(v) for v in thetas[j]], seeds[j]) for j in range(n) if r * n + j not in have]
            for item in todo:
                done.pop(item[0], None)
            be.map(fn, todo, desc=f"calibrate {config.protocol}" + (f", round {r + 1}" if config.rounds > 1 else ""),
                   on_result=lambda _i, rec: keep(rec))  # fmt: skip
        th, x, rounds = training_set(total)
        ok_count = len(th)
        if config.rounds == 1:
            samples = _posterior_samples(th, x, x_obs, config.posterior_samples, config.seed)
        else:
            samples = _npe(th, x, rounds, x_obs, config.seed).sample(config.posterior_samples)
        post = {k: [float(v) for v in samples[:, j]] for j, k in enumerate(_KNOB_NAMES)}
        # Posterior predictive check: FC simulated again at posterior draws, with fresh participants.
        check_theta = [
            {k: post[k][i] for k in _KNOB_NAMES}
            for i in np.random.default_rng([config.seed, 13]).choice(len(samples), config.check_draws, replace=False)
        ]
        check_seeds = [int(s) for s in np.random.SeedSequence([config.seed, 17]).generate_state(config.check_draws)]
        items = [(i, [t[k] for k in _KNOB_NAMES], s) for i, (t, s) in enumerate(zip(check_theta, check_seeds,
                                                                                  strict=True))]  # fmt: skip
        check = be.map(_sim_call(config.protocol, config.check_people, config.attempts, config.reading), items,
                       desc=f"check {config.protocol}")  # fmt: skip
    finally:
        if own:
            be.close()
    return Calibration(
        protocol=config.protocol,
        target=dataclasses.asdict(target),
        samples=post,
        config=dataclasses.asdict(config),
        check=[{"theta": c["theta"], "stats": {k: _finite(v) for k, v in c["stats"].items()}} for c in check],
        simulations={"run": total, "used": ok_count, "dropped_non_finite": total - ok_count},
        command=command,
        provenance={
            "versions": package_versions(),
            "created": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
            "wall_s": round(time.time() - started, 1),
        },
    )


def _finite(v: float) -> float | None:
    return float(v) if math.isfinite(v) else None


def _sim_call(protocol: str, people: int, attempts: int, reading: str = "transfer"
              ) -> Callable[[tuple[int, list[float], int]], dict[str, Any]]:  # fmt: skip
    """The picklable work function of one simulation (a partial of a module-level function)."""
    return functools.partial(_sim_item, protocol, people, attempts, reading=reading)


def plot_calibration(cal: Calibration, out: Path) -> Path:
    """The calibration's fit as a figure: each knob's posterior against its prior range, and each FC statistic of
    the posterior predictive check (one point per check draw) against the paper's value. PNG or PDF by suffix."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    stats = list(cal.target["stats"])
    fig, axes = plt.subplots(2, max(len(KNOBS), len(stats)), figsize=(2.4 * max(len(KNOBS), len(stats)), 4.6),
                             dpi=150)  # fmt: skip
    for ax, k in zip(axes[0], KNOBS, strict=False):
        ax.hist(np.log10(cal.samples[k.name]), bins=25, range=(math.log10(k.low), math.log10(k.high)), color="#0072B2")
        ax.set_xlabel(f"log10 {k.name}", fontsize=8)
        ax.set_yticks([])
        ax.tick_params(labelsize=7)
    for ax in axes[0][len(KNOBS) :]:
        ax.axis("off")
    for ax, (i, name) in zip(axes[1], enumerate(stats), strict=False):
        vals = [c["stats"].get(name) for c in cal.check]
        vals = [v for v in vals if v is not None]
        ax.plot(np.zeros(len(vals)) + np.linspace(-0.1, 0.1, len(vals)), vals, "o", color="#0072B2", label="simulated")
        ax.axhline(cal.target["values"][i], color="#D55E00", label="paper (FC)")
        ax.set_xticks([])
        ax.set_title(name, fontsize=8)
        ax.tick_params(labelsize=7)
    for ax in axes[1][len(stats) :]:
        ax.axis("off")
    axes[1][0].legend(fontsize=7, frameon=False)
    reading = cal.config.get("reading", "transfer")
    what = cal.protocol if cal.protocol == "dvrk" else f"{cal.protocol}, {reading} reading"
    fig.suptitle(f"{what}: posterior (top) and posterior predictive check (bottom)", fontsize=9)
    from cosurgeon.study.figures import save_figure

    return save_figure(fig, out)
