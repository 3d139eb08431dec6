"""Which model a study runs: the protocol's defaults, and the record of the model that made a stored study.

A simulated study's result is the result of its model: the simulated people (their population), the agent, and the
model's code and files (:func:`cosurgeon.study.fingerprint.model_fingerprint`). This module holds

- the defaults: :func:`default_agent` (the paper's agent of each protocol, :data:`PAPER_AGENT`) and
  :data:`DEFAULT_SURGEONS` (the protocol's shipped calibration at its posterior median), which ``cosurgeon study
  run``, :func:`cosurgeon.study.predict.predict` and :func:`cosurgeon.study.power.simulate_pool` share;
- :func:`population`: a ``--surgeons`` value resolved to its surgeon factory and its provenance (the calibration
  file, its sha256 and the posterior median);
- :func:`study_model` and :func:`record_model`: what a study database records under its ``model`` meta entry, and
  the check that a resumed study runs the same model (same population and agent; same fingerprint, unless the change
  is allowed, and then recorded).

This module is not one of the fingerprint's :data:`~cosurgeon.study.fingerprint.MODEL_SOURCES`: recording a model
does not change it.
"""

from __future__ import annotations

import datetime as _dt
import hashlib
import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

from cosurgeon.errors import ConfigError
from cosurgeon.study.storage import StudyDB, StudyDBError

if TYPE_CHECKING:
    from cosurgeon.operators.simulated import SurgeonFactory

__all__ = [
    "DEFAULT_SURGEONS",
    "MODEL_META_KEY",
    "MODEL_SCHEMA",
    "PAPER_AGENT",
    "ModelChangeError",
    "Population",
    "default_agent",
    "describe_model",
    "population",
    "record_model",
    "study_model",
]

#: The paper's agent of each protocol: tGAIL in the dVRK study (III-A), EG MaxEnt IRL in the simulation study (II-C).
PAPER_AGENT: dict[str, str] = {"dvrk": "tgail", "simulation": "maxent-irl"}
#: The simulated participants by default: the protocol's shipped calibration (FC data only), its posterior median.
DEFAULT_SURGEONS = "calibrated"
#: The meta entry of a study database that holds :func:`study_model`.
MODEL_META_KEY = "model"
MODEL_SCHEMA = "cosurgeon.study-model"


def default_agent(protocol: str) -> str:
    """The paper's agent for ``protocol`` (:data:`PAPER_AGENT`).

    Raises:
        ConfigError: an unknown protocol.
    """
    try:
        return PAPER_AGENT[protocol]
    except KeyError:
        raise ConfigError(f"unknown protocol {protocol!r}; use one of {', '.join(PAPER_AGENT)}") from None


@dataclass(frozen=True)
class Population:
    """Who the simulated participants are, and where that came from.

    Attributes:
        name: ``documented``, ``calibrated:<protocol>`` (a shipped calibration) or a calibration file's path; for a
            person, what stands in its place (e.g. ``person (keyboard)``).
        factory: the surgeon factory (None: the documented model, or no simulated participants).
        calibration_file: the calibration file read, if any.
        calibration_sha256: sha256 of its bytes.
        theta: the calibration's factors used (its posterior median).
    """

    name: str
    factory: SurgeonFactory | None = None
    calibration_file: str | None = None
    calibration_sha256: str | None = None
    theta: dict[str, float] | None = field(default=None)

    def describe(self) -> dict[str, Any]:
        """JSON-ready, as a study database records it."""
        return {
            "name": self.name,
            "calibration_file": self.calibration_file,
            "calibration_sha256": self.calibration_sha256,
            "theta": self.theta,
        }


def population(spec: str | Path, protocol: str, theta: dict[str, float] | None = None) -> Population:
    """The population of ``--surgeons spec``: ``documented``, ``calibrated`` (the shipped calibration of
    ``protocol``), a protocol's name (its shipped calibration) or a calibration file; a calibration at ``theta``
    (default: its posterior median).

    Raises:
        CalibrationError: the calibration file is missing or invalid.
    """
    if str(spec) == "documented":
        return Population("documented")
    from cosurgeon.study.calibration import FC_TARGETS, load_calibration, shipped_calibration_path

    which = protocol if str(spec) == "calibrated" else str(spec)
    cal = load_calibration(which)
    path = shipped_calibration_path(which) if which in FC_TARGETS else Path(which)
    theta = dict(theta) if theta is not None else cal.median()
    name = f"calibrated:{which}" if which in FC_TARGETS else which
    return Population(name, cal.factory(theta), str(path), hashlib.sha256(path.read_bytes()).hexdigest(), theta)


def study_model(protocol: str, people: Population, agent: str) -> dict[str, Any]:
    """What a study database records about the model that runs it: the population, the agent spec and the model's
    fingerprint (:func:`~cosurgeon.study.fingerprint.model_fingerprint`: its ``digest``, ``commit``, components and
    files)."""
    from cosurgeon.study.fingerprint import model_fingerprint

    fp = model_fingerprint(protocol)
    return {
        "schema": MODEL_SCHEMA,
        "population": people.describe(),
        "agent": agent,
        "fingerprint": {k: fp[k] for k in ("digest", "commit", "package_version", "protocol", "components", "files")},
        "recorded_utc": _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds"),
    }


class ModelChangeError(StudyDBError):
    """A resumed study would run another population, agent or model than the one that made its trials."""


def _same_population(stored: dict[str, Any], new: dict[str, Any]) -> bool:
    if stored.get("calibration_sha256") or new.get("calibration_sha256"):
        return bool(stored.get("calibration_sha256") == new.get("calibration_sha256")
                    and stored.get("theta") == new.get("theta"))  # fmt: skip
    return bool(stored.get("name") == new.get("name"))


def _check_unrecorded(db: StudyDB, record: dict[str, Any], surgeons: dict[str, Any] | None, fix: str) -> None:
    """A database from before the model was recorded: its config's agent and surgeons must match."""
    cfg = json.loads(db.meta().get("config", "{}"))
    old_agent = cfg.get("agent")
    if old_agent is not None and old_agent != record["agent"]:
        raise ModelChangeError(
            f"{db.path} holds a study run with agent {old_agent!r}, not {record['agent']!r}: resume it with "
            f"--agent {old_agent}, or {fix}"
        )
    if surgeons is not None and "surgeons" in cfg and cfg["surgeons"] != surgeons:
        raise ModelChangeError(
            f"{db.path} holds a study of other simulated people than --surgeons {record['population']['name']} "
            f"(their factors are in its config): resume it with the --surgeons it ran with, or {fix}"
        )


def record_model(
    db_path: Path,
    protocol: str,
    seed: int,
    record: dict[str, Any],
    *,
    surgeons: dict[str, Any] | None = None,
    allow_change: bool = False,
    fix: str = "pass another --db for a new study",
    allow_flag: str = "--allow-model-change",
) -> None:
    """Record ``record`` (:func:`study_model`) in the study database ``db_path``, or check it against the one stored.

    A new database (or one of another study, which the runner then refuses) gets the record as it is. A resumed one
    must have been made by the same population and agent (else :class:`ModelChangeError`), and by a model of the same
    fingerprint components; with ``allow_change`` a changed model is recorded (the old digest, commit and what
    differs, under ``changes``, with the number of trials before the change) and the study goes on; without it
    :class:`ModelChangeError`. A database from before models were recorded is checked against its config's agent and
    ``surgeons`` (the factory's settings, as the runner records them), then gets the record with the number of trials
    it already held.

    Args:
        surgeons: the simulated participants' settings as the runner records them in ``config`` (None: no simulated
            participants, not checked).
        fix: how to start a new study instead, in the error (e.g. ``pass another --db``).
        allow_flag: the flag that allows a model change, in the error (empty: none offered).
    """
    from cosurgeon.study.fingerprint import differences

    with StudyDB.open(db_path) as db:
        meta = db.meta()
        if "protocol" in meta and (meta["protocol"] != protocol or int(meta["seed"]) != seed):
            return  # another study: the runner's bind refuses it with its own message
        n = len(db.trials())
        stored = db.get_meta_json(MODEL_META_KEY)
        if stored is None:
            if "protocol" in meta:
                _check_unrecorded(db, record, surgeons, fix)
            db.set_meta_json(MODEL_META_KEY, {**record, "trials_before_record": n} if n else record)
            return
        if stored.get("agent") != record["agent"]:
            raise ModelChangeError(
                f"{db.path} holds a study run with --agent {stored.get('agent')}, not {record['agent']}: resume it "
                f"with --agent {stored.get('agent')}, or {fix}"
            )
        old_pop, new_pop = stored.get("population") or {}, record["population"]
        if not _same_population(old_pop, new_pop):
            raise ModelChangeError(
                f"{db.path} holds a study of population {old_pop.get('name')!r}, not {new_pop['name']!r}: resume it "
                f"with the --surgeons it ran with, or {fix}"
            )
        old_fp, new_fp = stored.get("fingerprint") or {}, record["fingerprint"]
        diff = differences(old_fp, new_fp)
        if not diff:
            return
        if not allow_change:
            offer = f", or {allow_flag} to continue it with the installed model (recorded)" if allow_flag else ""
            raise ModelChangeError(
                f"{db.path} was made by model {str(old_fp.get('digest'))[:12]} (commit {old_fp.get('commit')}); the "
                f"installed model {new_fp['digest'][:12]} differs in {'; '.join(diff)}: {fix}{offer}"
            )
        change = {"from_digest": old_fp.get("digest"), "from_commit": old_fp.get("commit"),
                  "to_digest": new_fp["digest"], "to_commit": new_fp["commit"], "differences": diff,
                  "trials_before": n, "utc": record["recorded_utc"]}  # fmt: skip
        kept = {k: v for k, v in stored.items() if k in ("trials_before_record",)}
        db.set_meta_json(MODEL_META_KEY, {**record, **kept, "changes": [*stored.get("changes", []), change]})


def describe_model(meta: dict[str, str]) -> dict[str, Any]:
    """The population, agent and model of a study from its meta entries (:meth:`StudyDB.meta`), for a report:
    ``population``, ``agent``, ``digest``, ``commit`` (``"not recorded"`` for a database from before they were),
    ``changes`` (the allowed model changes) and ``trials_before_record``."""
    nr = "not recorded"
    raw = meta.get(MODEL_META_KEY)
    if raw is None:
        cfg = json.loads(meta.get("config", "{}"))
        return {"population": nr, "agent": str(cfg.get("agent", nr)) if cfg.get("agent") else nr, "digest": nr,
                "commit": nr, "changes": [], "trials_before_record": 0}  # fmt: skip
    rec = json.loads(raw)
    pop = rec.get("population") or {}
    fp = rec.get("fingerprint") or {}
    name = str(pop.get("name", nr))
    if pop.get("calibration_sha256"):
        theta = ", ".join(f"{k} {v:.3g}" for k, v in sorted((pop.get("theta") or {}).items()))
        name += f" (calibration sha256 {str(pop['calibration_sha256'])[:12]}, posterior median: {theta})"
    return {
        "population": name,
        "agent": str(rec.get("agent", nr)),
        "digest": str(fp.get("digest", nr)),
        "commit": str(fp.get("commit", nr)),
        "changes": list(rec.get("changes", [])),
        "trials_before_record": int(rec.get("trials_before_record", 0)),
    }
