"""``cosurgeon reproduce``: the paper's pipeline from demonstrations to the study report, in one command.

Steps (each writes under ``out``; a rerun of the same command resumes: finished steps are reused, the studies
continue from their first unfinished trial):

1. ``demos/``: record the 10 scripted-expert demonstrations (far peg, no obstacle, one shared start);
2. ``agents/``: train EG MaxEnt IRL, GAIL, Random GAIL and tGAIL on them, and tGAIL once more on 10 demonstrations
   to the close peg (``--retrain``), or use the agents shipped in the package (the default);
3. ``generalization/``: the generalisation test (Fig. 4) over ``n_starts`` seeded starts, for the four agents and the
   scripted expert as a reference;
4. ``study-simulation.db``: the simulation study (II-C) with simulated participants and the EG MaxEnt IRL agent, as
   in the paper;
5. ``study-dvrk.db``: the dVRK study (III-A) with simulated participants and the tGAIL agent, as in the paper; its
   close-peg trials go to the close-peg tGAIL (:class:`~cosurgeon.agents.registry.GoalDispatchPolicy`);
6. ``predictions/``: both studies simulated again under each assumption that the paper's FC data cannot calibrate
   (:data:`PREDICT_VARIANTS`, :mod:`cosurgeon.study.predict`) with the studies' first ``predict_participants``
   people, which gives every SUP, SEG-S and SEG-A result an interval;
7. ``report/``: one report per study (:func:`~cosurgeon.study.report.write_report`) and ``report/index.html``, which
   puts our simulated results and the predictions beside the paper's published human results (:data:`PAPER`, from
   :mod:`cosurgeon.study.paper`), labelled as such.

The simulated people are, by default, calibrated on the paper's manual-control (FC) numbers only (the shipped
calibrations of :mod:`cosurgeon.study.calibration`), so the other modes' results are predictions, not fits. Every
number comes from the simulation; :data:`PAPER` is only shown next to it.
"""

from __future__ import annotations

import dataclasses
import functools
import json
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from cosurgeon.errors import ConfigError, CosurgeonError
from cosurgeon.study.model import PAPER_AGENT
from cosurgeon.study.paper import PAPER  # the paper's numbers, here since the index page was first written

if TYPE_CHECKING:
    from cosurgeon.backend import Backend

__all__ = ["PAPER", "PREDICT_VARIANTS", "ReproduceConfig", "reproduce"]

#: The prediction variants ``cosurgeon reproduce`` runs by default: two draws of the calibration's posterior (they
#: re-run every mode) and the assumptions that no FC data can calibrate (pedal use in SUP, eq. (2)'s thresholds, the
#: agent's speed). The obstacle-aware agent is left to ``--predict-variants`` and ``cosurgeon study predict``.
PREDICT_VARIANTS: tuple[str, ...] = ("posterior-1", "posterior-2", "no-pedal-in-sup", "d-half", "d-double",
                                     "agent-slow", "agent-fast")  # fmt: skip

_LEARNERS = ("maxent-irl", "gail", "random-gail", "tgail")


@dataclass
class ReproduceConfig:
    """Settings of :func:`reproduce`. The defaults are the paper's study sizes, sized to run in about 15 minutes on
    2 CPU cores with the shipped agents."""

    seed: int = 0
    """Seeds the demonstrations, the training, the start set and both studies."""
    retrain: bool = False
    """Train the four learners from the recorded demonstrations instead of using the shipped agents."""
    quick: bool = False
    """A small budget for CI (a few starts and participants; tiny training budgets with ``retrain``)."""
    n_demos: int = 10
    n_starts: int = 1000
    """Starts of the generalisation test."""
    sim_participants: int = 8
    dvrk_participants: int = 20
    sim_agent: str = PAPER_AGENT["simulation"]
    """Agent of the simulation study (the paper used EG MaxEnt IRL)."""
    dvrk_agent: str = PAPER_AGENT["dvrk"]
    """Agent of the dVRK study (the paper used tGAIL)."""
    time_limit: float | None = None
    """Per trial [s]; None: each study's protocol limit (:attr:`cosurgeon.study.protocol.Protocol.time_limit`)."""
    workers: int = 2
    """Processes for the training, the generalisation test and the studies (with ``backend="ray"``: CPUs of the
    local Ray, or tasks in flight on a cluster; the studies always run on local processes)."""
    backend: str = "local"
    """Where the training (``retrain``) and the generalisation test run: ``local`` or ``ray``
    (:func:`cosurgeon.backend.make_backend`)."""
    address: str | None = None
    """With ``backend="ray"``: a running Ray cluster to join; None starts a local Ray."""
    surgeons: str = "calibrated"
    """``calibrated`` (the default): each study's simulated people come from the shipped calibration of its protocol,
    fitted to the paper's manual-control (FC) data only (:mod:`cosurgeon.study.calibration`), so that the studies'
    SUP, SEG-S and SEG-A results are predictions; ``documented``: the uncalibrated population of
    :mod:`cosurgeon.operators.population`."""
    predict_participants: int = 2
    """Participants per variant of the predictions step (:mod:`cosurgeon.study.predict`): both studies are simulated
    again under each of ``predict_variants`` with this many calibrated participants (the studies' first ones, so every
    variant is compared with the calibrated defaults on the same people and trial seeds), which gives each prediction
    its interval; 0 skips the step. Two keeps the whole run inside 15 minutes on 2 cores; ``cosurgeon study predict``
    runs more."""
    predict_variants: tuple[str, ...] = PREDICT_VARIANTS
    """The variants of the predictions step (besides ``calibrated``, which is the study itself when the surgeons are
    calibrated); empty: all of :data:`cosurgeon.study.predict.VARIANTS`."""

    def __post_init__(self) -> None:
        for name in ("n_demos", "n_starts", "sim_participants", "dvrk_participants", "workers"):
            if getattr(self, name) < 1:
                raise ConfigError(f"{name} must be at least 1")
        if self.surgeons not in ("calibrated", "documented"):
            raise ConfigError(f"surgeons must be 'calibrated' or 'documented', not {self.surgeons!r}")
        if self.predict_participants < 0:
            raise ConfigError("predict_participants must be 0 (skip) or more")
        from cosurgeon.study.predict import VARIANTS

        bad = [v for v in self.predict_variants if v not in {x.name for x in VARIANTS}]
        if bad:
            raise ConfigError(f"unknown prediction variant(s) {bad}; use some of {', '.join(x.name for x in VARIANTS)}")
        from cosurgeon.backend import BACKENDS

        if self.backend not in BACKENDS:
            raise ConfigError(f"backend must be one of {', '.join(BACKENDS)}, not {self.backend!r}")
        for name in ("sim_agent", "dvrk_agent"):
            if getattr(self, name) not in (*_LEARNERS, "expert"):
                raise ConfigError(f"{name} must be one of {', '.join((*_LEARNERS, 'expert'))}")

    @classmethod
    def quick_budget(cls, **overrides: Any) -> ReproduceConfig:
        """The ``--quick`` settings (a CI smoke run of about 3 minutes): 40 starts, 1 simulation-study and 2
        dVRK-study participants, the protocols' own trial limits, and one prediction variant (D_min and D_max doubled,
        which re-runs SUP and SEG-S) with one participant. (A shorter limit would make quick runs slower, not faster:
        the simulation protocol repeats a block until three successful transfers, so every censored trial costs
        another attempt. The calibrated simulation-study people take minutes per block, hence one.)"""
        base: dict[str, Any] = {
            "quick": True,
            "n_starts": 40,
            "sim_participants": 1,
            "dvrk_participants": 2,
            "time_limit": None,
            "predict_participants": 1,
            "predict_variants": ("d-double",),
        }
        base.update(overrides)
        return cls(**base)


def _agents(
    out: Path, cfg: ReproduceConfig, demos: Path, say: Callable[[str], None], backend: Backend
) -> dict[str, str]:
    """shipped name -> agent spec (the shipped name, or with ``retrain`` a checkpoint directory): the paper's four
    learners (:data:`~cosurgeon.agents.registry.PAPER_AGENTS`), ``tgail-close`` and the studies' goal-conditioned
    ``tgail``."""
    from cosurgeon.agents.registry import PAPER_AGENTS, load_policy, resolve_agent

    names = (*(PAPER_AGENTS[n] for n in _LEARNERS), "tgail-close", "tgail")
    if not cfg.retrain:
        for name in names:
            resolve_agent(name)  # a build without shipped agents says so, and how to train them
            load_policy(name)
        say("using the shipped agents: " + ", ".join(names))
        return {n: n for n in names}
    from cosurgeon.agents.gail import GAILConfig, train_gail_job
    from cosurgeon.agents.maxent_irl import MaxEntIRLConfig, train_maxent_irl
    from cosurgeon.data.demos import demos_env_kwargs, load_demos, record_demos

    close_demos = out / "demos-close"
    if not (close_demos / "demos.json").is_file():
        record_demos(close_demos, cfg.n_demos, "close", "none", cfg.seed, progress=True)
    # The goal-conditioned tgail's demonstrations (scripts/train-shipped-agents.sh): both pegs, random starts, at the
    # loop's rate; 6 per paper demonstration (60 by default).
    both_demos = out / "demos-both-loop"
    if not (both_demos / "demos.json").is_file():
        record_demos(both_demos, 6 * cfg.n_demos, "random", "none", cfg.seed, random_starts=True, progress=True,
                     rate="loop")  # fmt: skip
    specs: dict[str, str] = {}
    jobs: list[tuple[str, Any, GAILConfig, Path, dict[str, Any]]] = []
    for name in names:
        ck = out / "agents" / name
        specs[name] = str(ck)
        meta = ck / "checkpoint.json"
        if meta.is_file() and json.loads(meta.read_text()).get("final", name == "maxent-irl"):
            say(f"{name}: reusing {ck}")
            continue
        source = close_demos if name.endswith("-close") else both_demos if name == "tgail" else demos
        trajs = load_demos(source)
        if name == "maxent-irl":
            say(f"training {name} on {source} -> {ck}")
            train_maxent_irl(trajs, MaxEntIRLConfig(), cfg.seed).save(ck)
            continue
        variant = name.removesuffix("-close").removesuffix("-paper")
        gcfg = GAILConfig.quick(variant) if cfg.quick else GAILConfig(variant=variant)
        jobs.append((name, trajs, gcfg, ck, demos_env_kwargs(source)))
    if jobs:
        say(f"training {', '.join(j[0] for j in jobs)} on the {backend.name} backend (checkpoints in {out / 'agents'})")
        backend.starmap(
            train_gail_job,
            [(trajs, gcfg, cfg.seed, Path(ck).resolve(), env) for _, trajs, gcfg, ck, env in jobs],
            on_result=lambda i, score: say(f"{jobs[i][0]}: trained, kept policy's evaluation success {score:.2f}"),
            desc="training",
            label=lambda i, _: jobs[i][0],
        )
    return specs


def _generalization(
    out: Path,
    cfg: ReproduceConfig,
    demos: Path,
    specs: dict[str, str],
    say: Callable[[str], None],
    backend: Backend,
) -> dict[str, Any]:
    from cosurgeon.agents.evaluation import write_generalization

    gdir = out / "generalization"
    from cosurgeon.agents.registry import PAPER_AGENTS

    names = ["expert", *(specs[PAPER_AGENTS[n]] for n in _LEARNERS)]
    done = gdir / "generalization.json"
    if done.is_file():
        rec = json.loads(done.read_text())
        same = rec.get("config", {}).get("agents") == names and rec["config"].get("n_starts") == cfg.n_starts
        if same and rec.get("seed") == cfg.seed:
            say(f"reusing {done}")
            return dict(rec)
    record = write_generalization(
        names, cfg.n_starts, cfg.seed, demos, gdir, cfg.workers, progress=True, backend=backend
    )
    for n, r in record["agents"].items():
        say(f"{n}: {r['clean_successes']}/{r['n']} successes (placed {r['successes']})")
    return record


def _study(
    db: Path, protocol: str, participants: int, agent_spec: str, cfg: ReproduceConfig, say: Callable[[str], None]
) -> dict[str, Any]:
    from cosurgeon.agents.registry import shared_control_agent
    from cosurgeon.control.controller import SharedControlConfig
    from cosurgeon.study.protocol import get_protocol
    from cosurgeon.study.runner import StudyRunConfig, run_study

    limit = get_protocol(protocol).time_limit if cfg.time_limit is None else cfg.time_limit
    sc = SharedControlConfig(time_limit=limit)
    make = functools.partial(shared_control_agent, agent_spec)
    make(sc)
    from cosurgeon.study.model import population, record_model, study_model

    people = population(cfg.surgeons, protocol)
    surgeons = people.factory
    study = StudyRunConfig(
        get_protocol(protocol),
        participants,
        cfg.seed,
        make,
        sc,
        agent_name=agent_spec,
        progress=True,
        workers=cfg.workers,
        surgeons=surgeons,
    )
    record_model(db, protocol, cfg.seed, study_model(protocol, people, agent_spec),
                 fix=f"pass another --out (or delete {db})", allow_flag="")  # fmt: skip
    status = run_study(db, study)
    say(f"{status['trials_completed']}/{status['trials_expected']} trials in {db}")
    return status


def _predictions(
    out: Path,
    cfg: ReproduceConfig,
    agents: dict[str, str],
    studies: dict[str, Path],
    say: Callable[[str], None],
) -> dict[str, Any]:
    """The out-of-sample predictions of both studies (:func:`cosurgeon.study.predict.predict`), written to
    ``out/predictions-<protocol>.json``, and registered (:func:`_register`). With calibrated surgeons (and the
    protocols' own time limits) each study is itself the ``calibrated`` variant: its prediction uses all its
    participants, the variants' paired differences its first ``predict_participants``."""
    from cosurgeon.provenance import write_json
    from cosurgeon.study.fingerprint import model_fingerprint
    from cosurgeon.study.predict import VARIANTS, predict

    chosen = [v for v in VARIANTS if not cfg.predict_variants or v.name in ("calibrated", *cfg.predict_variants)]
    own = cfg.surgeons == "calibrated" and cfg.time_limit is None
    result: dict[str, Any] = {}
    with _study_backend(cfg) as backend:
        for protocol, participants in (("simulation", cfg.sim_participants), ("dvrk", cfg.dvrk_participants)):
            given = {"calibrated": studies[protocol]} if own else {}
            k = min(cfg.predict_participants, participants) if own else cfg.predict_participants
            fingerprint = model_fingerprint(protocol)  # the model before the predictions ran
            res = predict(out, protocol, k, cfg.seed, None, agents[protocol], chosen, backend, progress=True,
                          given=given)  # fmt: skip
            write_json(out / f"predictions-{protocol}.json", res)
            res["registered"] = _register(out.parent / "registered", protocol, res, fingerprint, cfg, say)
            result[protocol] = res
    return result


def _register(
    where: Path,
    protocol: str,
    res: dict[str, Any],
    fingerprint: dict[str, Any],
    cfg: ReproduceConfig,
    say: Callable[[str], None],
) -> dict[str, Any]:
    """Freeze ``res`` as a registered record ``where/<protocol>.json`` (:mod:`cosurgeon.study.registration`) before
    anything compares it, then score that record against the paper into ``where/<protocol>-scored.json``.

    A record from an earlier run of the same command is kept (a record is frozen); scored against a model that has
    changed since, it is scored post hoc and says so. Returns the scored record (its ``record`` path added)."""
    from cosurgeon.provenance import write_json
    from cosurgeon.study.fingerprint import model_fingerprint
    from cosurgeon.study.registration import (
        StaleRecordError,
        build_record,
        format_value,
        load_record,
        score,
        write_record,
    )

    path = where / f"{protocol}.json"
    if not path.exists():
        if fingerprint["components"] != model_fingerprint(protocol)["components"]:
            raise CosurgeonError("the installed model changed while the predictions ran; run reproduce again")
        command = f"cosurgeon reproduce (predictions step, {cfg.predict_participants} participants per variant)"
        write_record(path, build_record(res, fingerprint, command))
    record = load_record(path)
    try:
        scored = score(record, "paper")
    except StaleRecordError as exc:
        say(f"{protocol}: {exc}; scored post hoc")
        scored = score(record, "paper", post_hoc=True)
    scored["record"] = str(path)
    write_json(where / f"{protocol}-scored.json", scored)
    s = scored["summary"]
    say(f"{protocol}: registered {path}; against the paper {s['hit']} hits, {s['miss']} misses, {s['agree']} "
        f"comparisons agree, {s['disagree']} disagree")  # fmt: skip
    for q in scored["quantities"]:
        if q["outcome"] == "miss":
            say(f"{protocol}: miss: {q['mode'].upper()} {q['metric']} predicted {q['prediction']:.3g} "
                f"[{q['interval'][0]:.3g}, {q['interval'][1]:.3g}], paper {format_value(q['target'])}")  # fmt: skip
    return scored


def _study_backend(cfg: ReproduceConfig) -> Any:
    from cosurgeon.backend import make_backend

    return make_backend("local", cfg.workers)


def _hold_to_settings(out: Path, cfg: ReproduceConfig) -> None:
    """Refuse a run into ``out`` that holds a reproduce run with other settings; record the settings of a new one
    now, so that an interrupted run is also held to them when resumed.

    Raises:
        CosurgeonError: ``out/reproduce.json`` has another seed, ``retrain``, ``quick`` or ``n_demos``.
    """
    from cosurgeon.provenance import write_json

    previous = out / "reproduce.json"
    if previous.is_file():
        old = json.loads(previous.read_text()).get("config", {})
        mine = dataclasses.asdict(cfg)
        changed = sorted(k for k in ("seed", "retrain", "quick", "n_demos") if k in old and old[k] != mine[k])
        if changed:
            raise CosurgeonError(
                f"{out} holds a reproduce run with other settings ({', '.join(changed)}); pass another --out or "
                "the same settings"
            )
    else:
        write_json(previous, {"config": dataclasses.asdict(cfg), "complete": False})


def _demonstrations(out: Path, cfg: ReproduceConfig, say: Callable[[str], None]) -> Path:
    """The scripted expert's demonstrations in ``out/demos``: reused when there, else recorded."""
    from cosurgeon.data.demos import load_demos, record_demos

    demos = out / "demos"
    if (demos / "demos.json").is_file():
        trajs = load_demos(demos)  # a corrupt set fails here with the loader's message
        say(f"reusing {len(trajs)} demonstrations in {demos}")
    else:
        record_demos(demos, cfg.n_demos, "far", "none", cfg.seed, progress=True)
        say(f"recorded {cfg.n_demos} demonstrations to {demos}")
    return demos


def reproduce(out: Path, cfg: ReproduceConfig, say: Callable[[str], None] = print) -> dict[str, Any]:
    """Run the whole pipeline into ``out`` (see the module docstring); returns the run record.

    Args:
        out: output directory; rerunning with the same settings resumes.
        cfg: settings.
        say: where progress lines go.

    Returns:
        The record written to ``out/reproduce.json``: config, seed, versions, per-step seconds, the generalisation
        counts, the study statuses and the report paths.
    """
    from cosurgeon.backend import make_backend
    from cosurgeon.provenance import run_record, write_json
    from cosurgeon.study.report import write_report

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    _hold_to_settings(out, cfg)
    seconds: dict[str, float] = {}
    steps = 7 if cfg.predict_participants > 0 else 6

    def step(k: int, name: str) -> float:
        say(f"[{k}/{steps}] {name}")
        return time.perf_counter()

    t = step(1, "demonstrations")
    demos = _demonstrations(out, cfg, say)
    seconds["demos"] = time.perf_counter() - t

    with make_backend(cfg.backend, cfg.workers, cfg.address) as backend:  # starts only if there is work
        t = step(2, "agents")
        specs = _agents(out, cfg, demos, say, backend)
        seconds["agents"] = time.perf_counter() - t

        t = step(3, f"generalisation test ({cfg.n_starts} starts)")
        gen = _generalization(out, cfg, demos, specs, say, backend)
        seconds["generalization"] = time.perf_counter() - t

    t = step(4, f"simulation study ({cfg.sim_participants} simulated participants, agent {cfg.sim_agent})")
    sim_db = out / "study-simulation.db"
    sim = _study(sim_db, "simulation", cfg.sim_participants, specs.get(cfg.sim_agent, cfg.sim_agent), cfg, say)
    seconds["study_simulation"] = time.perf_counter() - t

    t = step(5, f"dVRK study ({cfg.dvrk_participants} simulated participants, agent {cfg.dvrk_agent})")
    dvrk_db = out / "study-dvrk.db"
    # The dVRK study has close and far targets: the goal-conditioned tgail serves both.
    dvrk_spec = specs.get(cfg.dvrk_agent, cfg.dvrk_agent)
    dvrk = _study(dvrk_db, "dvrk", cfg.dvrk_participants, dvrk_spec, cfg, say)
    seconds["study_dvrk"] = time.perf_counter() - t

    predictions: dict[str, Any] = {}
    if cfg.predict_participants > 0:
        t = step(6, f"predictions ({cfg.predict_participants} calibrated participants per variant, "
                    f"{len(cfg.predict_variants) or 'all'} variants)")  # fmt: skip
        agents_of = {"simulation": specs.get(cfg.sim_agent, cfg.sim_agent), "dvrk": dvrk_spec}
        predictions = _predictions(out / "predictions", cfg, agents_of, {"simulation": sim_db, "dvrk": dvrk_db}, say)
        seconds["predictions"] = time.perf_counter() - t

    t = step(steps, "report")
    rdir = out / "report"
    reports = {"simulation": write_report(sim_db, rdir / "simulation"), "dvrk": write_report(dvrk_db, rdir / "dvrk")}
    seconds["report"] = time.perf_counter() - t
    counts = {
        n: {"successes": r["clean_successes"], "placed": r["successes"], "n": r["n"]} for n, r in gen["agents"].items()
    }
    record = run_record("reproduce", dataclasses.asdict(cfg), cfg.seed, seconds=seconds, agents=specs,
                        generalization=counts, studies={"simulation": sim, "dvrk": dvrk}, predictions=predictions,
                        paper=PAPER, complete=True)  # fmt: skip
    index = rdir / "index.html"
    from cosurgeon.reproduce.page import index_html

    index.write_text(index_html(record, gen, reports, out))
    record["report"] = str(index)
    write_json(out / "reproduce.json", record)
    return record
