"""Out-of-sample predictions of SUP, SEG-S and SEG-A from the surgeon calibrated on manual control only.

With the calibrated population frozen (:mod:`cosurgeon.study.calibration`, fitted to the paper's FC numbers and
nothing else), the study is simulated again under each assumption that no FC data can calibrate
(:data:`VARIANTS`): a posterior draw of the calibration instead of its median, the surgeon not using the take-over
pedal in SUP, other intervention thresholds D_min/D_max of eq. (2), a slower or faster agent. Each prediction is the
value under the calibrated defaults, with the interval spanned by the variants, shown beside the paper's value.
Nothing here is tuned to the paper's SUP or SEG numbers: they are read only to print them beside the prediction
(:mod:`cosurgeon.study.paper`), after the simulations ran.

Metrics, per mode, from each variant's study database (test trials):

- ``completion_time_s``: mean over participants of their mean completion time of the trials that placed the block
  (the paper's per-participant analysis; censored trials have no completion time);
- ``success``: the mean over participants of the fraction of their trials that were successful (placed without a
  failure event). In a block of the simulation protocol this is the paper's "success rate = 3 / (failures + 3)"
  (:func:`cosurgeon.study.metrics.success_rate`); in the dVRK protocol every participant has the same number of
  trials per mode, so it is also the fraction of all trials;
- ``human_input_ratio``: the mean over participants of the human input, ``human_input`` = ``sum(|dx_h|)`` in tool
  space (eq. (1) calls ``dx_h(t)`` "the human input"), divided by the mean under FC over the same participants (the
  paper gives no unit; only ratios compare). The hand path and the human contribution stay secondary measures;
- ``clutch_time_s``: the mean clutch time per trial;
- ``block_time_s`` (protocols with blocks repeated until three successes: the simulation study): the mean over
  participants of the time they took to complete each mode's block, every attempt included ("The participants were
  required to complete three successful peg transfers with each controller", II-C; an attempt that never placed the
  block counts the time it ran). The paper's simulation-study completion times are shown beside this metric when the
  calibration read them that way (``block-total``, :data:`cosurgeon.study.calibration.READINGS`), else beside
  ``completion_time_s``.

**Intervals, one per source of uncertainty** (:func:`interval_sources`), none of which contains the prediction by
construction except as the value of the calibrated defaults, which is one of the assumptions:

- ``posterior``: the calibration's posterior. Each posterior-draw variant's paired difference from the calibrated
  variant on the same people (the same first ``participants``, seeds and model) is added to the prediction; the
  interval spans those values and the median's (difference 0). With the default two draws it is a range, not a
  quantile;
- ``assumptions``: what FC cannot calibrate. The same, over every other variant (no pedal, D_min/D_max, the agent's
  speed, another agent). A mode that no variant changes (FC: no variant acts on it) has a difference of exactly 0 in
  each, so no width;
- ``sampling``: the participants. A bootstrap over the calibrated study's participants (:data:`BOOTSTRAP` resamples,
  seeded by the study seed) at the size of the paper's study (:data:`STUDY_SIZES`), 95 % percentile interval: how far
  a study of that size from the same simulated population lands from the prediction;
- ``combined``: below and above the prediction, the root sum of squares of the three sources' distances on that side
  (independent sources). The combined interval is the one a registered record is scored on.

The study that gives the prediction may be larger than the variants (``cosurgeon reproduce`` passes its own
calibrated study, with the paper's participant count): the participants of a smaller study with the same seed are the
first ones of the larger (:func:`cosurgeon.study.runner.run_study`), so the interval compares the variants with the
calibrated defaults over the same first ``participants`` people, and the prediction itself uses all of them.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from cosurgeon.errors import ConfigError
from cosurgeon.study.intervals import (
    BOOTSTRAP,
    INTERVAL_METHOD,
    INTERVAL_SOURCES,
    STUDY_SIZES,
    clip,
    interval_sources,
    metric_range,
    sampling_intervals,
)
from cosurgeon.study.summary import BLOCK_METRIC, METRICS, condition_code, summarise_study

if TYPE_CHECKING:
    from numpy.typing import NDArray

    from cosurgeon.agents.policy import Policy
    from cosurgeon.backend import Backend
    from cosurgeon.control.controller import SharedControlConfig
    from cosurgeon.study.calibration import Calibration
    from cosurgeon.study.protocol import Protocol

__all__ = [
    "BLOCK_METRIC",
    "BOOTSTRAP",
    "INTERVAL_SOURCES",
    "METRICS",
    "STUDY_SIZES",
    "VARIANTS",
    "SpeedScaledAgent",
    "Variant",
    "condition_code",
    "interval_sources",
    "metric_range",
    "predict",
    "predicted_cells",
    "sampling_intervals",
    "speed_scaled_agent",
    "summarise_study",
]


@dataclass(frozen=True)
class Variant:
    """One assumption changed from the calibrated defaults.

    Attributes:
        name: its name (a file name part).
        doc: what it changes.
        posterior_draw: use this posterior draw (0-based) of the calibration instead of its median; None: median.
        pedal_modes: the modes in which the surgeon uses the take-over pedal; None: the default.
        d_scale: D_min and D_max of eq. (2) times this.
        speed_scale: the agent's translation commands times this (:class:`SpeedScaledAgent`), within the robot's
            speed cap; the cap and the operator's commands stay as they are, so FC is unchanged.
        modes: the modes the change can act on; only their test blocks are simulated again, the others are the
            calibrated variant's very trials (same people, same seeds, same model). None: every mode.
        agent: another agent spec for the agent modes (``shared_control_agent``); None: the study's.
    """

    name: str
    doc: str
    posterior_draw: int | None = None
    pedal_modes: tuple[str, ...] | None = None
    d_scale: float = 1.0
    speed_scale: float = 1.0
    modes: tuple[str, ...] | None = None
    agent: str | None = None


VARIANTS: tuple[Variant, ...] = (
    Variant("calibrated", "the calibration's posterior median and the documented defaults"),
    Variant("posterior-1", "a posterior draw of the calibration", posterior_draw=0),
    Variant("posterior-2", "another posterior draw of the calibration", posterior_draw=1),
    Variant(
        "no-pedal-in-sup",
        "the surgeon never takes over with the pedal in SUP",
        pedal_modes=("seg-s", "seg-a"),
        modes=("sup",),
    ),
    # Eq. (2) arbitrates in SUP and in SEG-S's supervised approach; SEG-A's agent drives alone (Table I).
    Variant("d-half", "D_min and D_max halved (2.5 and 10 mm)", d_scale=0.5, modes=("sup", "seg-s")),
    Variant("d-double", "D_min and D_max doubled (10 and 40 mm)", d_scale=2.0, modes=("sup", "seg-s")),
    Variant(
        "agent-slow", "the agent moves at 0.7 times its own speed", speed_scale=0.7, modes=("sup", "seg-s", "seg-a")
    ),
    Variant(
        "agent-fast",
        "the agent moves at 1.4 times its own speed, within the robot's cap",
        speed_scale=1.4,
        modes=("sup", "seg-s", "seg-a"),
    ),
    # The obstacle-aware ablation (issue 12, docs/learning.md): tGAIL that knows where the obstacle stands acts in the
    # far-peg trials with the physical obstacle; every other trial keeps the study's tGAIL. For the dVRK protocol.
    Variant(
        "obstacle-aware",
        "the obstacle-aware tGAIL at the physical obstacle (tgail-obstacle), the shipped tGAIL elsewhere",
        agent="tgail-obstacle",
        modes=("sup", "seg-s", "seg-a"),
    ),
)


class SpeedScaledAgent:
    """An agent whose translation commands (the action's first three components) are ``scale`` times its own.

    A scaled command beyond the action bounds is shortened along its own direction to fit them, so a faster agent is
    still held to the robot's speed cap (``SharedControlConfig.max_speed``), which also bounds the operator's commands
    and is left unchanged. Yaw and jaw commands are the agent's own.

    Args:
        inner: the agent (a :class:`~cosurgeon.agents.policy.Policy`).
        scale: the factor (> 0).
    """

    def __init__(self, inner: Policy, scale: float) -> None:
        if not (math.isfinite(scale) and scale > 0):
            raise ConfigError(f"the agent's speed scale must be a positive number, got {scale!r}")
        self.inner, self.scale = inner, float(scale)
        self.name = f"{getattr(inner, 'name', 'agent')}*{scale:g}"

    @property
    def stateless(self) -> bool:
        """As the inner agent's."""
        return bool(self.inner.stateless)

    def reset(self) -> None:
        """Reset the inner agent."""
        self.inner.reset()

    def set_scene(self, obstacle: str, pose: tuple[Any, float] | None) -> None:
        """Pass the scene on to the inner agent (:func:`~cosurgeon.agents.policy.tell_scene`)."""
        from cosurgeon.agents.policy import tell_scene

        tell_scene(self.inner, obstacle, pose)

    def act(self, obs: NDArray[np.floating]) -> NDArray[np.float32]:
        """The inner agent's action with its translation scaled (and fitted into [-1, 1] along its direction)."""
        a = np.array(self.inner.act(obs), dtype=np.float32)
        v = a[:3] * self.scale
        peak = float(np.max(np.abs(v)))
        a[:3] = v / peak if peak > 1.0 else v
        return a


def speed_scaled_agent(spec: str, scale: float, config: SharedControlConfig) -> Policy:
    """``shared_control_agent(spec, config)``, moving at ``scale`` times its speed (:class:`SpeedScaledAgent`; as
    is for a scale of 1). Module-level, so a ``functools.partial`` of it goes to worker processes."""
    from cosurgeon.agents.registry import shared_control_agent

    agent = shared_control_agent(spec, config)
    return agent if scale == 1.0 else SpeedScaledAgent(agent, scale)


def _paper_values(protocol: str, reading: str = "transfer") -> dict[str, dict[str, float]]:
    """The paper's published means per mode and metric (:mod:`cosurgeon.study.paper`), for display beside the
    predictions only. ``reading``: how the calibration read the simulation study's completion times
    (``block-total``: as :data:`BLOCK_METRIC`)."""
    from cosurgeon.study.paper import paper_study

    p = paper_study(protocol)
    out: dict[str, dict[str, float]] = {}
    time_metric = BLOCK_METRIC if reading == "block-total" else "completion_time_s"
    for m, (mean, _sd) in p.get("completion_time_s", {}).items():
        out.setdefault(m, {})[time_metric] = float(mean)
    for m, (mean, _sd) in p.get("success_rate_percent", {}).items():
        out.setdefault(m, {})["success"] = float(mean) / 100.0
    hi = p.get("human_input", {})
    if "fc" in hi:
        for m, (mean, _sd) in hi.items():
            out.setdefault(m, {})["human_input_ratio"] = float(mean) / float(hi["fc"][0])
    return out


@dataclass(frozen=True)
class _VariantStudies:
    """How :func:`predict` runs a variant's study: the same people, seed, agent and base settings for every one."""

    out: Path
    protocol: Protocol
    participants: int
    seed: int
    calibration: Calibration
    draws: list[dict[str, float]]
    base: SharedControlConfig
    agent: str
    backend: Backend | None
    progress: bool
    calibration_spec: str | Path
    """The calibration as given (a protocol's name or a file), recorded with each variant's study."""

    def run(self, v: Variant, participants: int | None = None) -> Path:
        """Run (or resume) the study of variant ``v`` (with ``participants`` people [default: the variants']);
        returns its database ``out/predict-<protocol>-<variant>.db``."""
        from cosurgeon.study.runner import StudyRunConfig, run_study

        cal, base = self.calibration, self.base
        theta = self.draws[v.posterior_draw] if v.posterior_draw is not None else cal.median()
        factory = cal.factory(theta)
        if v.pedal_modes is not None:
            factory = dataclasses.replace(factory, pedal_modes=v.pedal_modes)
        cfg = dataclasses.replace(base, d_min=base.d_min * v.d_scale, d_max=base.d_max * v.d_scale)
        db = self.out / f"predict-{self.protocol.name}-{v.name}.db"
        spec = v.agent or self.agent
        make = functools.partial(speed_scaled_agent, spec, v.speed_scale)
        study = StudyRunConfig(self.protocol, participants or self.participants, self.seed, make, cfg, agent_name=spec,
                               progress=self.progress, surgeons=factory, agent_alone=False, backend=self.backend,
                               modes=v.modes)  # fmt: skip
        from cosurgeon.study.model import population, record_model, study_model

        people = population(self.calibration_spec, self.protocol.name, theta)
        record_model(db, self.protocol.name, self.seed, study_model(self.protocol.name, people, spec),
                     fix=f"pass another --out (or delete {db})", allow_flag="")  # fmt: skip
        run_study(db, study)
        return db


def _variant_rows(
    v: Variant, db: Path, ran: bool, rows_of: Mapping[str, list[dict[str, Any]]], participants: int
) -> list[dict[str, Any]]:
    """The trial rows of variant ``v`` from its database ``db``: with a mode subset (a study it ``ran``), the other
    modes are the calibrated variant's very test trials (its first ``participants`` people).

    Raises:
        ConfigError: a mode subset before the calibrated variant, or fewer than ``participants`` people.
    """
    from cosurgeon.study.storage import StudyDB

    with StudyDB.open(db, create=False) as sdb:
        rows = list(sdb.trials())
    if v.modes is not None and ran:
        if "calibrated" not in rows_of:
            raise ConfigError("variants with a mode subset need the 'calibrated' variant first")
        rows = rows + [r for r in rows_of["calibrated"] if r["mode"] not in v.modes and r.get("phase") == "test"
                       and int(r["participant"]) < participants]  # fmt: skip
    n = len({int(r["participant"]) for r in rows})
    if n < participants:
        raise ConfigError(f"{db} holds {n} participants, fewer than the {participants} of each variant")
    return rows


def _prediction_table(
    modes: Sequence[str],
    blocks: bool,
    results: Mapping[str, dict[str, dict[str, float | None]]],
    full: Mapping[str, dict[str, float | None]],
    paper: Mapping[str, dict[str, float]],
    sampling: Mapping[str, Mapping[str, list[float] | None]],
    posterior_names: Sequence[str],
) -> dict[str, dict[str, Any]]:
    """Per mode and metric (:data:`METRICS`, and :data:`BLOCK_METRIC` with ``blocks``): the prediction (``full``), the
    variants' values (``results``, the same first people each) and their paired differences from the calibrated
    variant, the intervals per source (:func:`interval_sources`; ``interval`` is the combined one), the paper's value
    (``paper``) and whether it lies inside the combined interval."""
    base_metrics = (*METRICS, BLOCK_METRIC) if blocks else METRICS
    table: dict[str, dict[str, Any]] = {}
    for m in modes:
        table[m] = {}
        extra = [k for k in full.get(m, {}) if k not in base_metrics]  # per condition, obstacle interaction
        for metric in (*base_metrics, *extra):
            vals = {name: res.get(m, {}).get(metric) for name, res in results.items()}
            base = vals.get("calibrated")
            diffs = {name: (None if x is None or base is None else float(x) - float(base))
                     for name, x in vals.items() if name != "calibrated"}  # fmt: skip
            pred = full.get(m, {}).get(metric)
            ivs = interval_sources(pred, {k: d for k, d in diffs.items() if k in posterior_names},
                                   {k: d for k, d in diffs.items() if k not in posterior_names},
                                   sampling.get(m, {}).get(metric))  # fmt: skip
            ivs = {k: clip(iv, metric) for k, iv in ivs.items()}
            lo, hi = ivs["combined"] or (None, None)
            pv = paper.get(m, {}).get(metric)
            inside = None if pv is None or lo is None or hi is None else bool(lo <= pv <= hi)
            table[m][metric] = {"prediction": pred, "interval": [lo, hi], "intervals": ivs, "variants": vals,
                                "differences": diffs, "paper": pv, "paper_inside_interval": inside}  # fmt: skip
    return table


def predicted_cells(
    predictions: Mapping[str, Mapping[str, dict[str, Any]]],
) -> Iterator[tuple[str, str, dict[str, Any]]]:
    """``(mode, metric, cell)`` of every cell of a prediction table (:func:`predict`'s ``predictions``) that holds a
    prediction, in table order."""
    for m, metrics in predictions.items():
        for metric, c in metrics.items():
            if c["prediction"] is not None:
                yield m, metric, c


def _disagreements(table: Mapping[str, Mapping[str, Mapping[str, Any]]]) -> list[str]:
    """One line per mode and metric whose paper value lies outside the predicted interval."""
    return [
        f"{m.upper()} {metric}: predicted {c['prediction']:.3g} [{c['interval'][0]:.3g}, {c['interval'][1]:.3g}], "
        f"paper {c['paper']:.3g}"
        for m, row in table.items()
        for metric, c in row.items()
        if c["paper_inside_interval"] is False and c["prediction"] is not None
    ]


def _check_inputs(participants: int, variants: Sequence[Variant], given: Mapping[str, Path]) -> None:
    """Refuse fewer than 1 participant, variants without ``calibrated`` and ``given`` databases that do not exist."""
    if participants < 1:
        raise ConfigError(f"participants must be at least 1, got {participants}")
    if not any(v.name == "calibrated" for v in variants):
        raise ConfigError("the variants must include 'calibrated' (the prediction itself)")
    for name, path in given.items():
        if not Path(path).is_file():
            raise ConfigError(f"the study database {path} given for variant {name!r} does not exist")


def predict(
    out: Path,
    protocol: str,
    participants: int,
    seed: int = 0,
    calibration: str | Path | None = None,
    agent: str | None = None,
    variants: Sequence[Variant] = VARIANTS,
    backend: Backend | None = None,
    progress: bool = False,
    given: Mapping[str, Path] | None = None,
    prediction_participants: int | None = None,
) -> dict[str, Any]:
    """Simulate the protocol under each variant with the calibrated surgeons, and summarise the predictions.

    Each variant is a study database ``out/predict-<protocol>-<variant>.db`` (resumable, readable by ``cosurgeon
    report``). Every variant uses the same participants (the same study seed).

    Args:
        out: where the variants' databases go.
        protocol: ``"dvrk"`` or ``"simulation"``.
        participants: simulated participants per variant.
        seed: the study seed (the same people in every variant).
        calibration: a calibration file; default the protocol's shipped one.
        agent: the agent spec; default the paper's (:func:`cosurgeon.study.model.default_agent`: tGAIL for dVRK,
            EG MaxEnt IRL for simulation).
        variants: which assumptions to vary (one must be ``calibrated``).
        backend: where the participants run.
        progress: show progress bars.
        given: ``{variant: study database}`` already run with that variant's settings and the same seed (e.g. the
            reproduction's calibrated study), used instead of running it; it may hold more than ``participants``
            people: the prediction then uses all of them and the interval its first ``participants``.
        prediction_participants: run the ``calibrated`` variant (the prediction) with this many people, at least
            ``participants`` (the same first ones) [default: ``participants``]; the sampling interval resamples them.

    Returns:
        JSON: per mode and metric the ``prediction`` (the ``calibrated`` variant, all its participants), the
        ``intervals`` per source and ``interval`` (the combined one; module docstring), each variant's value and
        its paired ``differences`` from the calibrated variant, the ``paper`` value where the paper gives one, and
        whether the paper's value lies inside the combined interval; plus the variants' descriptions, the interval
        method, the sampling interval's study size and the calibration used.

    Raises:
        ConfigError: no variant named ``calibrated``, fewer than 1 participant, or a ``given`` database that does
            not exist or holds fewer than ``participants`` people.
    """
    from cosurgeon.control.controller import SharedControlConfig
    from cosurgeon.study.calibration import load_calibration
    from cosurgeon.study.model import default_agent
    from cosurgeon.study.protocol import get_protocol

    given = dict(given or {})
    _check_inputs(participants, variants, given)
    if prediction_participants is not None and prediction_participants < participants:
        raise ConfigError(f"the prediction's participants ({prediction_participants}) must be at least the "
                          f"variants' ({participants})")  # fmt: skip
    proto = get_protocol(protocol)
    blocks = any(b.until_successes for b in proto.blocks(seed))
    cal = load_calibration(calibration or protocol)
    reading = str(cal.config.get("reading", "transfer"))
    agent = agent or default_agent(protocol)
    draws = cal.draws(max([v.posterior_draw or 0 for v in variants]) + 1, seed=seed)
    base = SharedControlConfig(time_limit=proto.time_limit)
    studies = _VariantStudies(out, proto, participants, seed, cal, draws, base, agent, backend, progress,
                              calibration or protocol)  # fmt: skip
    results: dict[str, dict[str, dict[str, float | None]]] = {}
    full: dict[str, dict[str, float | None]] = {}
    rows_of: dict[str, list[dict[str, Any]]] = {}
    n_full = participants  # the calibrated variant's participants (a given study may hold more)
    out.mkdir(parents=True, exist_ok=True)
    for v in variants:
        n = prediction_participants if v.name == "calibrated" else None
        db = Path(given[v.name]) if v.name in given else studies.run(v, n)
        rows = rows_of[v.name] = _variant_rows(v, db, v.name not in given, rows_of, participants)
        results[v.name] = summarise_study(rows, blocks, participants)
        if v.name == "calibrated":
            full, n_full = summarise_study(rows, blocks), len({int(r["participant"]) for r in rows})
    size = STUDY_SIZES.get(protocol, n_full)
    sampling = sampling_intervals(rows_of["calibrated"], size, blocks, seed)  # all the prediction's participants
    posterior_names = [v.name for v in variants if v.posterior_draw is not None]
    table = _prediction_table(proto.modes, blocks, results, full, _paper_values(protocol, reading), sampling,
                              posterior_names)  # fmt: skip
    return {
        "schema": "cosurgeon.predictions",
        "schema_version": 3,
        "protocol": protocol,
        "participants": participants,
        "prediction_participants": n_full,
        "seed": seed,
        "agent": agent,
        "calibration": {"protocol": cal.protocol, "median": cal.median(), "command": cal.command, "reading": reading},
        "variants": {v.name: v.doc for v in variants},
        "interval_method": INTERVAL_METHOD,
        "sampling_size": size,
        "predictions": table,
        "disagreements": _disagreements(table),
    }
