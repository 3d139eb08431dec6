"""The calibration itself: :func:`calibrate` fits :data:`~cosurgeon.study.calibration.KNOBS` to the paper's FC
numbers by neural posterior estimation, with resumable simulations and a posterior predictive check."""

from __future__ import annotations

import dataclasses
import json
import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from cosurgeon.errors import ConfigError, CosurgeonError
from cosurgeon.study.calibration.knobs import _KNOB_NAMES, _prior_draws
from cosurgeon.study.calibration.npe import _npe, _posterior_samples, _require_sbi
from cosurgeon.study.calibration.result import Calibration
from cosurgeon.study.calibration.simulation import _design, _sim_call
from cosurgeon.study.calibration.targets import FCTarget, _target

if TYPE_CHECKING:
    from cosurgeon.backend import Backend

__all__ = ["CalibrationConfig", "calibrate"]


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


class _Simulations:
    """A calibration's simulations by index: those found in the cache, and each new one as it lands (appended to
    the cache and reported to ``progress``)."""

    def __init__(self, config: CalibrationConfig, target: FCTarget, cache: Path | None,
                 progress: Callable[[int, int], None] | None) -> None:  # fmt: skip
        self.config, self.target, self.cache, self.progress = config, target, cache, progress
        self.total = config.simulations * config.rounds
        self.done = _read_cache(cache, config.protocol, _design(config.reading))

    def keep(self, rec: dict[str, Any]) -> None:
        """Record a finished simulation (and append it to the cache)."""
        done, cache, total = self.done, self.cache, self.total
        done[int(rec["index"])] = rec
        if cache is not None:
            cache.parent.mkdir(parents=True, exist_ok=True)
            with cache.open("a") as f:
                f.write(json.dumps({"protocol": self.config.protocol, **rec}, allow_nan=True) + "\n")
        if self.progress is not None:
            self.progress(len([i for i in done if i < total]), total)

    def training_set(self, upto: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Parameters, statistics and round of the simulations ``0..upto-1`` with finite statistics."""
        n, done, target = self.config.simulations, self.done, self.target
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

    def run_round(self, be: Backend, r: int, x_obs: np.ndarray) -> None:
        """Simulate what round ``r`` still lacks. Round 0 draws from the prior; round r > 0 from the posterior of
        rounds 0..r-1 (sequential NPE)."""
        config, done = self.config, self.done
        n = config.simulations
        fn = _sim_call(config.protocol, config.people, config.attempts, config.reading)
        seeds = [int(s) for s in np.random.SeedSequence([config.seed, 11] + ([r] if r else [])).generate_state(n)]
        have = {i for i in range(r * n, (r + 1) * n) if i in done and done[i].get("seed") == seeds[i - r * n]}
        if len(have) == n:
            return
        if r == 0:
            thetas = _prior_draws(n, config.seed)
        else:
            th, x, rounds = self.training_set(r * n)
            thetas = _npe(th, x, rounds, x_obs, config.seed + r).sample(n)
        todo = [(r * n + j, [float(v) for v in thetas[j]], seeds[j]) for j in range(n) if r * n + j not in have]
        for item in todo:
            done.pop(item[0], None)
        be.map(fn, todo, desc=f"calibrate {config.protocol}" + (f", round {r + 1}" if config.rounds > 1 else ""),
               on_result=lambda _i, rec: self.keep(rec))  # fmt: skip


def _posterior_check(be: Backend, config: CalibrationConfig, post: dict[str, list[float]]) -> list[dict[str, Any]]:
    """Posterior predictive check: FC simulated again at ``config.check_draws`` posterior draws, with fresh
    participants."""
    m = len(post[_KNOB_NAMES[0]])
    check_theta = [
        {k: post[k][i] for k in _KNOB_NAMES}
        for i in np.random.default_rng([config.seed, 13]).choice(m, config.check_draws, replace=False)
    ]
    check_seeds = [int(s) for s in np.random.SeedSequence([config.seed, 17]).generate_state(config.check_draws)]
    items = [(i, [t[k] for k in _KNOB_NAMES], s) for i, (t, s) in enumerate(zip(check_theta, check_seeds,
                                                                              strict=True))]  # fmt: skip
    check: list[dict[str, Any]] = be.map(_sim_call(config.protocol, config.check_people, config.attempts,
                                                   config.reading), items, desc=f"check {config.protocol}")  # fmt: skip
    return check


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
    from cosurgeon.study.fingerprint import git_commit, model_fingerprint

    _require_sbi()
    started = time.time()
    target = _target(config.protocol, config.reading)
    sims = _Simulations(config, target, cache, progress)
    total = sims.total
    x_obs = np.array(target.values)
    own = backend is None
    be = backend or make_backend("local")
    try:
        for r in range(config.rounds):
            sims.run_round(be, r, x_obs)
        th, x, rounds = sims.training_set(total)
        ok_count = len(th)
        if config.rounds == 1:
            samples = _posterior_samples(th, x, x_obs, config.posterior_samples, config.seed)
        else:
            samples = _npe(th, x, rounds, x_obs, config.seed).sample(config.posterior_samples)
        post = {k: [float(v) for v in samples[:, j]] for j, k in enumerate(_KNOB_NAMES)}
        check = _posterior_check(be, config, post)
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
            "commit": git_commit(),
            "model_fingerprint": model_fingerprint(config.protocol),
            "created": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
            "wall_s": round(time.time() - started, 1),
        },
    )


def _finite(v: float) -> float | None:
    return float(v) if math.isfinite(v) else None
