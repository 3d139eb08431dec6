"""Epsilon-greedy tabular Q-learning on a finite MDP (the "EG" of EG MaxEnt IRL).

The q-table is trained on a state reward ``r(s)`` (as recovered by :func:`~cosurgeon.agents.maxent.mdp.maxent_irl`)
with transitions sampled from the same transition model as the maths in :mod:`cosurgeon.agents.maxent.mdp`.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy import sparse

from cosurgeon.agents.maxent.mdp import Transitions, as_transition_matrix, check_distribution
from cosurgeon.errors import ConfigError

__all__ = ["epsilon_greedy_q_learning"]


def epsilon_greedy_q_learning(
    P: Transitions,
    reward: ArrayLike,
    *,
    rng: np.random.Generator,
    episodes: int,
    max_steps: int,
    epsilon: float = 0.1,
    alpha: float = 0.5,
    gamma: float = 0.95,
    initial: ArrayLike | None = None,
    q_init: float = 0.0,
) -> NDArray[np.float64]:
    """Tabular Q-learning with an epsilon-greedy behaviour policy, on transitions sampled from ``P``.

    The update is ``Q[s, a] += alpha * (r(s) + gamma * max_a' Q[s', a'] - Q[s, a])`` with the state reward collected
    on leaving ``s``, matching the MaxEnt convention. Absorbing states (every action stays with probability 1) hold
    their closed-form value ``r(s) / (1 - gamma)`` and end the episode. Ties in the greedy choice are broken by a
    tiny random initialisation of the table (``1e-9``), so that exploration does not favour the first action.

    Args:
        P: transition model, dense ``(S, A, S)`` or sparse ``(S * A, S)``.
        reward: state reward (S,).
        rng: source of all randomness (start states, exploration, sampled transitions).
        episodes: number of episodes.
        max_steps: steps per episode, unless an absorbing state ends it first.
        epsilon: probability of a uniformly random action.
        alpha: learning rate in (0, 1].
        gamma: discount factor in [0, 1).
        initial: start distribution (S,); default uniform over the non-absorbing states.
        q_init: initial value of the non-absorbing entries. An optimistic one, such as ``max(r) / (1 - gamma)``, makes
            every untried action look best until tried, which explores systematically where a zero start gets stuck
            repeating the first positive reward it finds.

    Returns:
        The q-table (S, A).
    """
    if not (0.0 <= epsilon <= 1.0 and 0.0 < alpha <= 1.0 and 0.0 <= gamma < 1.0) or episodes < 0 or max_steps < 0:
        raise ConfigError("Q-learning needs 0 <= epsilon <= 1, 0 < alpha <= 1, 0 <= gamma < 1 and non-negative budgets")
    M, S, A = as_transition_matrix(P)
    r = np.asarray(reward, dtype=np.float64)
    if r.shape != (S,):
        raise ConfigError(f"reward must have shape ({S},), got {r.shape}")
    indptr, indices, cum = _cumulative_rows(M, S * A)
    stay = np.asarray(M[np.arange(S * A), np.repeat(np.arange(S), A)], dtype=np.float64).reshape(S, A)
    absorbing = np.all(stay >= 1.0 - 1e-12, axis=1)
    if initial is None:
        if absorbing.all():
            raise ConfigError("every state is absorbing; there is nothing to learn")
        d0 = (~absorbing) / float((~absorbing).sum())
    else:
        d0 = check_distribution(initial, S)

    q = (q_init + rng.random((S, A)) * 1e-9).tolist()
    for s in np.flatnonzero(absorbing).tolist():
        q[s] = [float(r[s]) / (1.0 - gamma)] * A
    rew = r.tolist()
    absorb = absorbing.tolist()
    starts = rng.choice(S, size=episodes, p=d0).tolist()
    actions = range(A)
    for ep in range(episodes):
        s = starts[ep]
        explore = (rng.random(max_steps) < epsilon).tolist()
        random_a = rng.integers(0, A, size=max_steps).tolist()
        u = rng.random(max_steps).tolist()
        for k in range(max_steps):
            if absorb[s]:
                break
            qs = q[s]
            a = random_a[k] if explore[k] else max(actions, key=qs.__getitem__)
            row = s * A + a
            lo, hi = indptr[row], indptr[row + 1]
            j = lo
            if hi - lo > 1:
                while j < hi - 1 and cum[j] < u[k]:
                    j += 1
            nxt = indices[j]
            qs[a] += alpha * (rew[s] + gamma * max(q[nxt]) - qs[a])
            s = nxt
    return np.asarray(q, dtype=np.float64)


def _cumulative_rows(M: Transitions, n_rows: int) -> tuple[list[int], list[int], list[float]]:
    """The transition matrix ``M`` (S * A, S) as CSR lists (``indptr``, successor ``indices``) with the probabilities
    made cumulative within each row, so that a successor is sampled with one uniform draw."""
    C = sparse.csr_array(M)
    C.eliminate_zeros()
    C.sort_indices()
    indptr, indices = C.indptr.tolist(), C.indices.tolist()
    cum = C.data.tolist()
    for row in range(n_rows):  # cumulative probabilities within each row, for sampling with one uniform draw
        acc = 0.0
        for j in range(indptr[row], indptr[row + 1]):
            acc += cum[j]
            cum[j] = acc
    return indptr, indices, cum
