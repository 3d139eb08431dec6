"""Neural posterior estimation with ``sbi`` (``pip install 'cosurgeon[calibrate]'``): one round from the prior, or
sequential rounds (SNPE-C), on log-parameters, reproducibly seeded."""

from __future__ import annotations

import contextlib
import io
from typing import Any

import numpy as np

from cosurgeon.errors import MissingExtraError
from cosurgeon.study.calibration.knobs import KNOBS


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
