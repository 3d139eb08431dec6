"""Finite-MDP maths of maximum-entropy IRL: pure functions on a transition model and a feature matrix.

The transition tensor ``P[s, a, s']`` is dense ``(S, A, S)``, or a ``scipy.sparse`` matrix ``(S * A, S)`` whose row
``s * A + a`` is ``P[s, a, :]``; the feature matrix ``F[s, k]`` is dense or sparse ``(S, K)``. The functions here are
the soft backward pass (:func:`maxent_backward_pass`), the forward pass (:func:`state_visitation_frequencies`),
feature expectations, the log-likelihood of demonstrations and its gradient, and gradient-ascent MaxEnt IRL
(:func:`maxent_irl`). Nothing here knows the peg-transfer task.

Conventions. A trajectory of horizon ``T`` visits ``T`` states ``s_0 .. s_{T-1}`` and takes ``T - 1`` actions. The
reward is a function of the state, ``r(s) = F[s] @ theta``, collected in every visited state. The soft (MaxEnt) policy
is the finite-horizon one of Ziebart, Maas, Bagnell and Dey ("Maximum Entropy Inverse Reinforcement Learning", AAAI
2008, Algorithm 1, written in log space): ``V_{T-1}(s) = r(s)``, ``Q_t(s, a) = r(s) + sum_s' P[s, a, s'] V_{t+1}(s')``,
``V_t(s) = log sum_a exp Q_t(s, a)``, ``pi_t(a | s) = exp(Q_t(s, a) - V_t(s))``. For deterministic dynamics, the
log-likelihood of a demonstrated state sequence is ``sum_t r(s_t) - V_0(s_0)`` up to a constant, so its exact gradient
is ``f_demo - E_pi[f]``: the summed features of the demonstration minus their expectation under ``pi`` from the same
start state. With stochastic dynamics ``f_demo - E_pi[f]`` is the gradient of the causal log-likelihood
``sum_t log pi_t(a_t | s_t)`` in expectation over the demonstrations' transitions (Ziebart, Bagnell and Dey 2010,
maximum causal entropy), not exactly that of the state sequence.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any, NamedTuple, TypeAlias

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy import sparse

from cosurgeon.errors import ConfigError

__all__ = [
    "Features",
    "IRLStep",
    "SoftPolicy",
    "Transitions",
    "as_transition_matrix",
    "check_distribution",
    "demo_log_likelihood",
    "feature_expectations",
    "maxent_backward_pass",
    "maxent_gradient",
    "maxent_irl",
    "pad_states",
    "state_visitation_frequencies",
]

#: A transition model: dense ``(S, A, S)``, or sparse ``(S * A, S)`` with row ``s * A + a`` holding ``P[s, a, :]``.
Transitions: TypeAlias = "NDArray[np.float64] | sparse.sparray | sparse.spmatrix"
#: A feature matrix ``(S, K)``, dense or sparse.
Features: TypeAlias = "NDArray[np.float64] | sparse.sparray | sparse.spmatrix"


class SoftPolicy(NamedTuple):
    """Result of the MaxEnt backward pass for horizon ``T``."""

    policy: NDArray[np.float64]  # (T - 1, S, A): pi_t(a | s), rows sum to 1
    value: NDArray[np.float64]  # (T, S): soft value V_t(s)


class IRLStep(NamedTuple):
    """One gradient step of :func:`maxent_irl`, evaluated at the weights before the step."""

    iteration: int
    log_likelihood: float  # mean demonstration log-likelihood [nats]
    grad_norm: float  # Euclidean norm of f_demo - E_pi[f]


def as_transition_matrix(P: Transitions) -> tuple[Any, int, int]:
    """``P`` as a matrix ``(S * A, S)`` (dense or CSR) with the number of states ``S`` and actions ``A``.

    The matrix is Any: SciPy has no type stubs here (see pyproject.toml), and callers branch on ``sparse.issparse``.

    Raises:
        ConfigError: a malformed shape, a negative probability or a row ``P[s, a, :]`` that does not sum to 1.
    """
    if sparse.issparse(P):
        M = sparse.csr_array(P, dtype=np.float64)
        n_rows, S = M.shape
        if S == 0 or n_rows % S:
            raise ConfigError(f"sparse transitions must have shape (S * A, S), got {M.shape}")
        A = n_rows // S
        if M.nnz and float(M.data.min()) < 0.0:
            raise ConfigError("transition probabilities must be non-negative")
        sums = np.asarray(M.sum(axis=1)).ravel()
    else:
        D = np.asarray(P, dtype=np.float64)
        if D.ndim != 3 or D.shape[0] != D.shape[2] or D.shape[0] == 0:
            raise ConfigError(f"dense transitions must have shape (S, A, S), got {D.shape}")
        S, A = D.shape[0], D.shape[1]
        if np.any(D < 0.0):
            raise ConfigError("transition probabilities must be non-negative")
        M = D.reshape(S * A, S)
        sums = M.sum(axis=1)
    if A == 0 or not np.allclose(sums, 1.0, atol=1e-6):
        raise ConfigError("every row P[s, a, :] of the transition model must sum to 1")
    return M, S, A


def _feature_matrix(F: Features, S: int) -> Any:
    Fm = sparse.csr_array(F, dtype=np.float64) if sparse.issparse(F) else np.asarray(F, dtype=np.float64)
    if Fm.ndim != 2 or Fm.shape[0] != S:
        raise ConfigError(f"features must have shape (S, K) with S = {S}, got {Fm.shape}")
    return Fm


def _backward(M: Any, S: int, A: int, reward: NDArray[np.float64], horizon: int) -> SoftPolicy:
    if horizon < 1:
        raise ConfigError(f"horizon must be at least 1, got {horizon}")
    value = np.empty((horizon, S))
    policy = np.empty((horizon - 1, S, A))
    value[-1] = reward
    for t in range(horizon - 2, -1, -1):
        q = reward[:, None] + np.asarray(M @ value[t + 1]).reshape(S, A)  # (S, A)
        # log-sum-exp with the max shifted out, inline: scipy's logsumexp costs ten times more at this size
        top = q.max(axis=1)
        e = np.exp(q - top[:, None])
        z = e.sum(axis=1)
        value[t] = top + np.log(z)
        policy[t] = e / z[:, None]
    return SoftPolicy(policy, value)


def maxent_backward_pass(P: Transitions, reward: ArrayLike, horizon: int) -> SoftPolicy:
    """Soft value iteration over a finite horizon: the stochastic MaxEnt policy (Ziebart et al. 2008, Algorithm 1).

    Args:
        P: transition model, dense ``(S, A, S)`` or sparse ``(S * A, S)``.
        reward: state reward ``r(s)`` (S,).
        horizon: number of states ``T`` in a trajectory (``T - 1`` decisions).

    Returns:
        The time-varying policy ``pi_t(a | s)`` (T - 1, S, A) and the soft values ``V_t(s)`` (T, S).
    """
    M, S, A = as_transition_matrix(P)
    r = np.asarray(reward, dtype=np.float64)
    if r.shape != (S,):
        raise ConfigError(f"reward must have shape ({S},), got {r.shape}")
    return _backward(M, S, A, r, int(horizon))


def _forward(MT: Any, S: int, A: int, policy: NDArray[np.float64], d0: NDArray[np.float64], horizon: int) -> Any:
    d = d0.copy()  # (S,)
    total = d.copy()
    for t in range(horizon - 1):
        pi = policy[t] if policy.ndim == 3 else policy  # (S, A)
        d = np.asarray(MT @ (d[:, None] * pi).reshape(S * A)).ravel()
        total += d
    return total


def state_visitation_frequencies(
    P: Transitions, policy: ArrayLike, initial: ArrayLike, horizon: int | None = None
) -> NDArray[np.float64]:
    """Expected state visitation frequencies ``D(s) = sum_t Pr(s_t = s)`` over ``T`` states (the forward pass).

    Args:
        P: transition model, dense ``(S, A, S)`` or sparse ``(S * A, S)``.
        policy: time-varying ``(T - 1, S, A)`` (as from :func:`maxent_backward_pass`) or stationary ``(S, A)``.
        initial: start-state distribution (S,), summing to 1.
        horizon: ``T``; required for a stationary policy, implied by a time-varying one.

    Returns:
        ``D`` (S,): non-negative, summing to ``T``.
    """
    M, S, A = as_transition_matrix(P)
    pi = np.asarray(policy, dtype=np.float64)
    if pi.ndim == 3:
        if horizon is not None and horizon != pi.shape[0] + 1:
            raise ConfigError(f"horizon {horizon} does not match a policy for {pi.shape[0] + 1} states")
        T = pi.shape[0] + 1
    elif pi.ndim == 2:
        if horizon is None:
            raise ConfigError("a stationary policy (S, A) needs the horizon")
        T = int(horizon)
    else:
        raise ConfigError(f"policy must have shape (T - 1, S, A) or (S, A), got {pi.shape}")
    if pi.shape[-2:] != (S, A):
        raise ConfigError(f"policy must end in (S, A) = ({S}, {A}), got {pi.shape}")
    d0 = check_distribution(initial, S)
    return np.asarray(_forward(M.T, S, A, pi, d0, T), dtype=np.float64)


def check_distribution(p: ArrayLike, S: int) -> NDArray[np.float64]:
    """``p`` as a float array, checked to be a distribution over ``S`` states (raises :class:`ConfigError`)."""
    d = np.asarray(p, dtype=np.float64)
    if d.shape != (S,) or np.any(d < 0.0) or not math.isclose(float(d.sum()), 1.0, abs_tol=1e-9):
        raise ConfigError(f"the initial distribution must be ({S},), non-negative and sum to 1")
    return d


def pad_states(states: Sequence[int] | NDArray[np.integer], horizon: int) -> NDArray[np.int64]:
    """A demonstrated state sequence padded to ``horizon`` states by repeating its last state.

    The padding says the demonstrator stays where it ended (at the goal, or in an absorbing state); the transition
    model must allow that (some action keeps the final state).
    """
    s = np.asarray(states, dtype=np.int64).ravel()
    if s.size == 0:
        raise ConfigError("a demonstration must visit at least one state")
    if s.size > horizon:
        raise ConfigError(f"a demonstration of {s.size} states is longer than the horizon {horizon}; raise horizon")
    return np.concatenate([s, np.full(horizon - s.size, s[-1], dtype=np.int64)])


def _padded(demos_states: Sequence[Sequence[int] | NDArray[np.integer]], horizon: int, S: int) -> NDArray[np.int64]:
    if len(demos_states) == 0:
        raise ConfigError("need at least one demonstration")
    demos = np.stack([pad_states(d, horizon) for d in demos_states])  # (N, T)
    if demos.min() < 0 or demos.max() >= S:
        raise ConfigError(f"demonstration states must be in 0..{S - 1}")
    return demos


def feature_expectations(
    F: Features, demos_states: Sequence[Sequence[int] | NDArray[np.integer]], horizon: int
) -> NDArray[np.float64]:
    """Empirical feature expectations ``f_demo = mean_demos sum_t F[s_t]`` (K,) over ``horizon`` states each.

    Shorter demonstrations are padded with :func:`pad_states`.
    """
    Fm = F if sparse.issparse(F) else np.asarray(F, dtype=np.float64)
    S = Fm.shape[0]
    demos = _padded(demos_states, horizon, S)
    counts = np.bincount(demos.ravel(), minlength=S) / demos.shape[0]  # (S,)
    return np.asarray(Fm.T @ counts, dtype=np.float64).ravel()


def _empirical_start(demos: NDArray[np.int64], S: int) -> NDArray[np.float64]:
    return np.asarray(np.bincount(demos[:, 0], minlength=S) / demos.shape[0], dtype=np.float64)


def _move_probabilities(M: Any, A: int, demos: NDArray[np.int64]) -> NDArray[np.float64]:
    """``P[s_t, a, s_{t+1}]`` for every demonstrated step and action (N, T - 1, A)."""
    n, T = demos.shape
    rows = (demos[:, :-1, None] * A + np.arange(A)).ravel()
    cols = np.repeat(demos[:, 1:].ravel(), A)
    return np.asarray(M[rows, cols], dtype=np.float64).reshape(n, T - 1, A)


def _log_likelihood(p_move: NDArray[np.float64], demos: NDArray[np.int64], policy: NDArray[np.float64]) -> float:
    """Mean over demonstrations of ``sum_t log sum_a pi_t(a | s_t) P[s_t, a, s_{t+1}]``."""
    T = demos.shape[1]
    pi = policy[np.arange(T - 1)[None, :], demos[:, :-1]]  # (N, T - 1, A)
    with np.errstate(divide="ignore"):
        return float(np.log((pi * p_move).sum(axis=2)).sum(axis=1).mean())


def _check_feasible(p_move: NDArray[np.float64], demos: NDArray[np.int64]) -> None:
    bad = np.argwhere(p_move.sum(axis=2) <= 0.0)
    if bad.size:
        i, t = (int(v) for v in bad[0])
        raise ConfigError(
            f"demonstration {i} moves from state {demos[i, t]} to {demos[i, t + 1]} at step {t}, which no action "
            "allows; the demonstrations must follow the transition model"
        )


def demo_log_likelihood(
    P: Transitions,
    F: Features,
    theta: ArrayLike,
    demos_states: Sequence[Sequence[int] | NDArray[np.integer]],
    horizon: int,
) -> float:
    """Mean log-likelihood [nats] of the demonstrated state sequences under the soft policy for ``r = F @ theta``.

    ``log Pr(s_1 .. s_{T-1} | s_0) = sum_t log sum_a pi_t(a | s_t) P[s_t, a, s_{t+1}]``. Its gradient in ``theta`` is
    :func:`maxent_gradient` (exactly, for deterministic dynamics; see the module docstring otherwise).
    """
    M, S, A = as_transition_matrix(P)
    Fm = _feature_matrix(F, S)
    demos = _padded(demos_states, horizon, S)
    r = np.asarray(Fm @ np.asarray(theta, dtype=np.float64), dtype=np.float64).ravel()
    soft = _backward(M, S, A, r, horizon)
    return _log_likelihood(_move_probabilities(M, A, demos), demos, soft.policy)


def maxent_gradient(
    P: Transitions,
    F: Features,
    theta: ArrayLike,
    demos_states: Sequence[Sequence[int] | NDArray[np.integer]],
    horizon: int,
    initial: ArrayLike | None = None,
) -> NDArray[np.float64]:
    """The MaxEnt gradient ``f_demo - E_pi[f]`` (K,) (Ziebart et al. 2008).

    ``E_pi[f] = F.T @ D`` with the state visitation frequencies ``D`` of the soft policy from ``initial``. With the
    default ``initial``, the empirical distribution of the demonstrations' first states, and deterministic dynamics,
    it is exactly the gradient of :func:`demo_log_likelihood` in ``theta``.
    """
    M, S, A = as_transition_matrix(P)
    Fm = _feature_matrix(F, S)
    demos = _padded(demos_states, horizon, S)
    d0 = _empirical_start(demos, S) if initial is None else check_distribution(initial, S)
    r = np.asarray(Fm @ np.asarray(theta, dtype=np.float64), dtype=np.float64).ravel()
    soft = _backward(M, S, A, r, horizon)
    svf = _forward(M.T, S, A, soft.policy, d0, horizon)
    counts = np.bincount(demos.ravel(), minlength=S) / demos.shape[0]
    return np.asarray(Fm.T @ (counts - svf), dtype=np.float64).ravel()


def maxent_irl(
    P: Transitions,
    F: Features,
    demos_states: Sequence[Sequence[int] | NDArray[np.integer]],
    horizon: int,
    lr: float,
    iterations: int,
    initial: ArrayLike | None = None,
    theta0: ArrayLike | None = None,
    l2: float = 0.0,
) -> tuple[NDArray[np.float64], list[IRLStep]]:
    """Maximum-entropy IRL by gradient ascent on the demonstrations' log-likelihood (Ziebart et al. 2008).

    Each iteration runs the backward pass for ``r = F @ theta``, the forward pass from ``initial``, and the step
    ``theta += lr * (f_demo - E_pi[f] - l2 * theta)``.

    Args:
        P: transition model, dense ``(S, A, S)`` or sparse ``(S * A, S)``.
        F: features ``(S, K)``, dense or sparse.
        demos_states: demonstrated state sequences, each at most ``horizon`` long (padded with :func:`pad_states`).
        horizon: number of states ``T`` per trajectory.
        lr: step size.
        iterations: number of gradient steps.
        initial: start distribution (S,) for the forward pass; default the demonstrations' empirical one.
        theta0: initial weights (K,); default zeros.
        l2: weight of an L2 penalty ``l2 / 2 * |theta|^2`` (a Gaussian prior on the weights).

    Returns:
        The reward weights ``theta`` (K,) and the training history, one :class:`IRLStep` per iteration.

    Raises:
        ConfigError: malformed inputs, or a demonstrated step that no action allows.
    """
    if iterations < 0 or not (math.isfinite(lr) and lr > 0.0) or not (math.isfinite(l2) and l2 >= 0.0):
        raise ConfigError("maxent_irl needs iterations >= 0, lr > 0 and l2 >= 0")
    M, S, A = as_transition_matrix(P)
    MT = M.T.tocsr() if sparse.issparse(M) else M.T
    Fm = _feature_matrix(F, S)
    K = Fm.shape[1]
    demos = _padded(demos_states, horizon, S)
    p_move = _move_probabilities(M, A, demos)
    _check_feasible(p_move, demos)
    d0 = _empirical_start(demos, S) if initial is None else check_distribution(initial, S)
    counts = np.bincount(demos.ravel(), minlength=S) / demos.shape[0]
    f_demo = np.asarray(Fm.T @ counts).ravel()  # (K,)
    theta = np.zeros(K) if theta0 is None else np.array(theta0, dtype=np.float64).ravel()
    if theta.shape != (K,):
        raise ConfigError(f"theta0 must have shape ({K},), got {theta.shape}")
    history: list[IRLStep] = []
    for it in range(iterations):
        r = np.asarray(Fm @ theta).ravel()
        soft = _backward(M, S, A, r, horizon)
        svf = _forward(MT, S, A, soft.policy, d0, horizon)
        grad = f_demo - np.asarray(Fm.T @ svf).ravel()
        loglik = _log_likelihood(p_move, demos, soft.policy)
        history.append(IRLStep(it, loglik, float(np.linalg.norm(grad))))
        theta = theta + lr * (grad - l2 * theta)
    return theta, history
