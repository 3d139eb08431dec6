"""The result of a calibration (:class:`Calibration`), its versioned JSON file format, and the shipped calibrations
(``cosurgeon/study/calibrations/``, package data)."""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from cosurgeon.errors import CosurgeonError
from cosurgeon.study.calibration.knobs import _KNOB_NAMES, factory_for
from cosurgeon.study.calibration.targets import FC_TARGETS, _target

if TYPE_CHECKING:
    from cosurgeon.operators.simulated import SurgeonFactory

__all__ = [
    "DEFAULT_CALIBRATIONS",
    "SCHEMA",
    "SCHEMA_VERSION",
    "Calibration",
    "CalibrationError",
    "load_calibration",
    "shipped_calibration_path",
]

SCHEMA = "cosurgeon.calibration"
SCHEMA_VERSION = 1
_SHIPPED = Path(__file__).resolve().parent.parent / "calibrations"  # cosurgeon/study/calibrations/


class CalibrationError(CosurgeonError):
    """A calibration file is missing, corrupt, of another schema version, or holds non-finite numbers."""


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
