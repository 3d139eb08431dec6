"""Registration of a dVRK arm to the peg board: the known board points, the rigid fit, and the registration file.

The experimenter touches known points of the board with the tool tip (the tops of pegs, :func:`board_points`); each
touch pairs a point in the task frame (the board's, from :class:`~cosurgeon.sim.scene.SceneLayout`) with the tip as
the arm reports it (``measured_cp``, in the arm's base frame). :func:`fit_registration` finds the rigid transform
``p_task = R p_base + t`` that best maps one set onto the other, in the least-squares sense (Kabsch: SciPy's
``Rotation.align_vectors`` on the centred points, then the centroids give ``t``), with each touch's residual.

The file (``cosurgeon dvrk register --out board.json``) is versioned JSON (:data:`REGISTRATION_FORMAT`,
:data:`REGISTRATION_VERSION`), documented in ``docs/dvrk.md``; :func:`load_registration` reads it back with one-line
errors. Pure maths and file handling: no ROS here.
"""

from __future__ import annotations

import json
import math
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from cosurgeon.errors import ConfigError, CosurgeonError
from cosurgeon.robots.frames import Registration
from cosurgeon.sim.scene import SceneLayout, peg_positions

__all__ = [
    "MIN_SPREAD",
    "PEG_ORDER",
    "REGISTRATION_FORMAT",
    "REGISTRATION_VERSION",
    "BadRegistrationError",
    "RegistrationFile",
    "RegistrationFileError",
    "RegistrationFit",
    "RegistrationRequiredError",
    "board_points",
    "check_fit",
    "fit_registration",
    "load_registration",
    "make_registration_file",
    "save_registration",
]

#: The file's format name and version (``docs/dvrk.md``, "The registration file").
REGISTRATION_FORMAT = "cosurgeon.registration"
REGISTRATION_VERSION = 1
#: The order the pegs are touched in: spread over the board first (the two groups' far ends, then across), so that
#: the first four already span it. Indices of :func:`~cosurgeon.sim.scene.peg_positions`.
PEG_ORDER: tuple[int, ...] = (3, 6, 1, 10, 5, 8, 0, 9, 2, 11, 4, 7)
#: The touched points must span at least this much in two directions [m] (the second singular value of the centred
#: points over sqrt(N)): fewer, or collinear, points leave the rotation about their line undetermined.
MIN_SPREAD = 0.005


class BadRegistrationError(CosurgeonError, ValueError):
    """The touches do not determine a registration (too few, collinear), or the fit's residual is over the threshold."""


class RegistrationFileError(CosurgeonError, ValueError):
    """A registration file is missing, corrupt, of another version, or for another arm."""


class RegistrationRequiredError(CosurgeonError, ValueError):
    """A real arm (not the virtual dVRK) was asked to work in the task frame without a registration."""


def board_points(layout: SceneLayout | None = None, n: int = 6) -> list[tuple[str, NDArray[np.float64]]]:
    """The first ``n`` points to touch, in :data:`PEG_ORDER`: ``("peg3", (x, y, z))`` with the peg's top centre in the
    task frame [m] (board top z = 0, the peg ``layout.peg_height`` tall).

    Raises:
        ConfigError: ``n`` not within 4..12.
    """
    if not 4 <= n <= len(PEG_ORDER):
        raise ConfigError(f"the registration touches 4 to {len(PEG_ORDER)} pegs, got {n}")
    lay = layout or SceneLayout()
    pegs = peg_positions(lay)
    out = []
    for i in PEG_ORDER[:n]:
        p = np.array([pegs[i][0], pegs[i][1], lay.peg_height], dtype=np.float64)
        out.append((f"peg{i}", p))
    return out


def _spread(points: NDArray[np.float64]) -> float:
    """The points' extent in their second direction [m]: the second singular value of the centred points / sqrt(N)."""
    c = points - points.mean(axis=0)
    s = np.linalg.svd(c, compute_uv=False)
    return float(s[1] / math.sqrt(len(points))) if len(s) > 1 else 0.0


@dataclass(frozen=True)
class RegistrationFit:
    """A rigid fit of touched points: ``p_task = rotation @ p_base + translation``.

    Attributes:
        registration: the transform (:class:`~cosurgeon.robots.frames.Registration`).
        residuals: each touch's distance from its known point after the fit (N,) [m].
    """

    registration: Registration
    residuals: NDArray[np.float64]

    @property
    def rms(self) -> float:
        """Root-mean-square residual [m]."""
        return float(np.sqrt(np.mean(self.residuals**2)))

    @property
    def max(self) -> float:
        """Largest residual [m]."""
        return float(np.max(self.residuals))

    @property
    def worst(self) -> int:
        """Index of the touch with the largest residual."""
        return int(np.argmax(self.residuals))


def fit_registration(task_points: ArrayLike, base_points: ArrayLike) -> RegistrationFit:
    """The rigid transform from the base frame to the task frame that best maps ``base_points`` onto ``task_points``.

    Least squares over rotations and translations (Kabsch): the rotation from SciPy's
    ``Rotation.align_vectors`` on the centred points (a proper rotation, never a reflection), the translation from
    the centroids.

    Args:
        task_points: the known points in the task frame (N, 3) [m].
        base_points: the tip as the arm measured it at each (N, 3) [m], in the arm's base frame.

    Raises:
        BadRegistrationError: fewer than 4 points, shapes that differ, non-finite values, or points that do not span
            two directions (collinear, or all in one place: :data:`MIN_SPREAD`).
    """
    from scipy.spatial.transform import Rotation

    a = np.asarray(task_points, dtype=np.float64)
    b = np.asarray(base_points, dtype=np.float64)
    if a.ndim != 2 or a.shape[1] != 3 or a.shape != b.shape:
        raise BadRegistrationError(
            f"the registration needs N known points and N touches of 3 coordinates, got {a.shape} and {b.shape}"
        )
    if len(a) < 4:
        raise BadRegistrationError(f"the registration needs at least 4 touched points, got {len(a)}")
    if not (np.all(np.isfinite(a)) and np.all(np.isfinite(b))):
        raise BadRegistrationError("a touched point is not finite: touch the points again")
    for what, pts in (("known points", a), ("touched points", b)):
        spread = _spread(pts)
        if spread < MIN_SPREAD:
            raise BadRegistrationError(
                f"the {what} are (nearly) collinear ({spread * 1e3:.1f} mm across their line, at least "
                f"{MIN_SPREAD * 1e3:.0f} mm needed): they do not fix the rotation; touch points spread over the board"
            )
    ca, cb = a.mean(axis=0), b.mean(axis=0)
    rot, _ = Rotation.align_vectors(a - ca, b - cb)
    r = rot.as_matrix()
    t = ca - r @ cb
    residuals = np.linalg.norm((b @ r.T + t) - a, axis=1)
    reg = Registration(
        rotation=tuple(tuple(float(v) for v in row) for row in r),  # type: ignore[arg-type]
        translation=(float(t[0]), float(t[1]), float(t[2])),
    )
    return RegistrationFit(reg, residuals)


def check_fit(fit: RegistrationFit, max_residual: float, names: list[str] | None = None) -> None:
    """Refuse a fit whose largest residual is over ``max_residual`` [m].

    Raises:
        BadRegistrationError: one line naming the worst touch and saying to touch the points again.
    """
    if fit.max <= max_residual:
        return
    worst = names[fit.worst] if names else f"point {fit.worst + 1}"
    raise BadRegistrationError(
        f"the registration's largest residual is {fit.max * 1e3:.2f} mm (at {worst}; RMS {fit.rms * 1e3:.2f} mm), "
        f"over the {max_residual * 1e3:.2f} mm threshold: touch the points again, the tip on each peg's top centre"
    )


@dataclass(frozen=True)
class RegistrationFile:
    """What a registration file holds: the transform, the touches, the residuals and where it came from.

    Attributes:
        registration: base frame -> task frame.
        arm: the arm it was made on (``PSM1``).
        names: the touched points' names (``peg3``...).
        task_points: the known points (N, 3) [m], task frame.
        base_points: the touches (N, 3) [m], the arm's base frame.
        residuals: (N,) [m].
        max_residual: the threshold it passed [m].
        created_utc: when (ISO 8601).
        cosurgeon_version: the version that wrote it.
    """

    registration: Registration
    arm: str
    names: tuple[str, ...]
    task_points: NDArray[np.float64]
    base_points: NDArray[np.float64]
    residuals: NDArray[np.float64]
    max_residual: float
    created_utc: str = ""
    cosurgeon_version: str = ""

    @property
    def rms(self) -> float:
        """Root-mean-square residual [m]."""
        return float(np.sqrt(np.mean(self.residuals**2)))

    def as_json(self) -> dict[str, Any]:
        """The file's content (format, version, arm, points, transform, residuals [mm], stamps)."""
        reg = self.registration
        return {
            "format": REGISTRATION_FORMAT,
            "version": REGISTRATION_VERSION,
            "arm": self.arm,
            "created_utc": self.created_utc,
            "cosurgeon_version": self.cosurgeon_version,
            "frames": "p_task = rotation @ p_base + translation; metres; base: the arm's measured_cp frame",
            "rotation": [list(row) for row in reg.rotation],
            "translation": list(reg.translation),
            "points": [
                {"name": n, "task": [float(v) for v in a], "base": [float(v) for v in b], "residual_mm": float(e) * 1e3}
                for n, a, b, e in zip(self.names, self.task_points, self.base_points, self.residuals, strict=True)
            ],
            "rms_mm": self.rms * 1e3,
            "max_mm": float(np.max(self.residuals)) * 1e3,
            "max_residual_mm": self.max_residual * 1e3,
        }


def make_registration_file(
    arm: str,
    names: list[str],
    task_points: ArrayLike,
    base_points: ArrayLike,
    fit: RegistrationFit,
    max_residual: float,
) -> RegistrationFile:
    """A :class:`RegistrationFile` of a fit, stamped now with this cosurgeon's version."""
    from cosurgeon import __version__

    return RegistrationFile(
        registration=fit.registration,
        arm=arm,
        names=tuple(names),
        task_points=np.asarray(task_points, dtype=np.float64),
        base_points=np.asarray(base_points, dtype=np.float64),
        residuals=fit.residuals,
        max_residual=float(max_residual),
        created_utc=time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
        cosurgeon_version=__version__,
    )


def save_registration(path: Path, data: RegistrationFile) -> None:
    """Write ``data`` to ``path`` as JSON (through a temporary file, so a crash leaves no half-written file)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(json.dumps(data.as_json(), indent=2) + "\n")
    tmp.replace(path)


def load_registration(path: Path, arm: str | None = None) -> RegistrationFile:
    """Read a registration file written by :func:`save_registration` (``cosurgeon dvrk register``).

    The stored transform is checked against the stored points: their residuals must be what the file says (a file
    edited by hand, or a transform that does not belong to its points, is refused).

    Args:
        path: the file.
        arm: the arm it is for (``PSM1``); None: any.

    Raises:
        RegistrationFileError: one line: the file is missing, not JSON, not a registration file, of another version,
            inconsistent, or for another arm; each says what to do.
    """
    path = Path(path)
    redo = f"register again (cosurgeon dvrk register --robot crtk:{arm or 'PSM1'} --out {path})"
    try:
        text = path.read_text()
    except FileNotFoundError:
        raise RegistrationFileError(f"no registration file at {path}: {redo}") from None
    except OSError as exc:
        raise RegistrationFileError(f"cannot read the registration file {path} ({exc.strerror}): {redo}") from None
    try:
        d = json.loads(text)
    except ValueError as exc:
        raise RegistrationFileError(f"{path} is not valid JSON ({exc}): {redo}") from None
    if not isinstance(d, dict) or d.get("format") != REGISTRATION_FORMAT:
        raise RegistrationFileError(f"{path} is not a cosurgeon registration file (no format {REGISTRATION_FORMAT!r})")
    if d.get("version") != REGISTRATION_VERSION:
        raise RegistrationFileError(
            f"{path} is registration format version {d.get('version')!r}; this cosurgeon reads version "
            f"{REGISTRATION_VERSION}: {redo}"
        )
    try:
        reg = Registration(
            rotation=tuple(tuple(float(v) for v in row) for row in d["rotation"]),  # type: ignore[arg-type]
            translation=tuple(float(v) for v in d["translation"]),  # type: ignore[arg-type]
        )
        pts = d["points"]
        names = tuple(str(p["name"]) for p in pts)
        a = np.array([p["task"] for p in pts], dtype=np.float64).reshape(len(pts), 3)
        b = np.array([p["base"] for p in pts], dtype=np.float64).reshape(len(pts), 3)
        stored = np.array([float(p["residual_mm"]) for p in pts]) * 1e-3
        max_residual = float(d["max_residual_mm"]) * 1e-3
        file_arm = str(d["arm"])
    except (KeyError, TypeError, ValueError, ConfigError) as exc:
        raise RegistrationFileError(
            f"{path} is a corrupt registration file ({type(exc).__name__}: {exc}): {redo}"
        ) from None
    residuals = np.linalg.norm(b @ reg.matrix.T + np.asarray(reg.translation) - a, axis=1)
    if len(a) < 4 or not np.allclose(residuals, stored, atol=1e-6):
        raise RegistrationFileError(f"{path}'s transform does not match its touched points (edited by hand?): {redo}")
    if arm is not None and file_arm.strip("/") != arm.strip("/"):
        raise RegistrationFileError(f"{path} registers /{file_arm}, not /{arm}: register /{arm} (or pass its file)")
    return RegistrationFile(
        registration=reg,
        arm=file_arm,
        names=names,
        task_points=a,
        base_points=b,
        residuals=residuals,
        max_residual=max_residual,
        created_utc=str(d.get("created_utc", "")),
        cosurgeon_version=str(d.get("cosurgeon_version", "")),
    )
