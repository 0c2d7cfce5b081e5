"""Exact regret of delayed and inactive agents on small tabular MDPs (numpy only).

The paper states its propositions as bounds. Here they become numbers: small MDPs solved
exactly, under the observation models of a real-time agent.

- :class:`TabularMDP`: ``P`` of shape ``(S, A, S)`` (row-stochastic), ``R`` of shape ``(S, A)``,
  a start distribution.
- :class:`DelayedMDP`: the delayed decision process with action augmentation, on
  ``x_t = (s_{t-d}, a_{t-d}, ..., a_{t-1})``: ``S * A**d`` states (paper section 4.2), stored
  implicitly so that a million states fit.
- Solvers: :func:`solve_average` (relative value iteration on the aperiodic transform, with
  certified bounds on the gain), :func:`solve_finite` (backward induction over ``t`` steps,
  undiscounted, as the paper's ``G`` of appendix F), :func:`evaluate_average`.
- Observation models: :func:`optimal_gain` (instantaneous), :func:`delayed_gain` (on
  ``s_{t-d}``, with or without the actions since), :func:`deterministic_memoryless_best` and
  :func:`stochastic_memoryless_best` (on ``s_{t-d}`` alone, each policy class), :func:`delay_regret`,
  :func:`inaction_regret`, :func:`pipelined_delay` for an N-layer actor.
- Toys: :func:`sticky_guessing`, :func:`guessing_game` (and :func:`search_guessing_regret`, which
  looks for the largest delay regret at a given ``p_minimax``), :func:`action_chain`,
  :func:`inaction_model`.
- Learning on samples: :func:`q_learning` in the delayed process.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from fractions import Fraction

import numpy as np

from .dag import PipelineDAG
from .timing import RandomDelta, Timing, as_fraction
from .checks import check_positive_int
from .skips import check_skip

__all__ = ["TabularMDP", "DelayedMDP", "delayed_num_states", "AverageSolution", "p_minimax", "solve_average", "solve_finite",
           "evaluate_average", "optimal_gain", "delayed_gain", "memoryless_best", "deterministic_memoryless_best",
           "stochastic_memoryless_best", "MemorylessBounds", "memoryless_gain", "delay_regret",
           "delay_regret_curve", "actor_gain", "actor_regret", "age_distribution", "random_delay_gain",
           "random_delay_regret", "pipelined_delay", "action_pattern", "schedule_mdp", "inaction_regret",
           "sticky_guessing", "sticky_delay_regret", "guessing_game", "search_guessing_regret", "action_chain",
           "inaction_model",
           "transition_given_delayed_state", "q_learning"]

MAX_DELAYED_STATES = 4_000_000


# ----------------------------------------------------------------------------- models
MAX_REWARD = 1e12
MAX_Q_STEPS = 10**8


def _check_start(start, num_states: int) -> np.ndarray:
    """``start`` as a probability vector of length ``num_states``, or a ``ValueError``."""
    try:
        start = np.asarray(start, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"start must be a probability vector of length {num_states}; got {start!r}") from None
    if start.shape != (num_states,) or not np.isfinite(start).all() or (start < 0).any() \
            or not np.isclose(start.sum(), 1.0):
        raise ValueError(f"start must be a probability vector of length {num_states} (>= 0, summing to 1)")
    return start


class TabularMDP:
    """A finite MDP: ``P[s, a, s']`` transition probabilities, ``R[s, a]`` expected rewards.

    ``start`` is the distribution of the first state (default uniform). Checked on
    construction: shapes, probabilities in [0, 1], rows summing to 1.
    """

    def __init__(self, P, R, start=None, name: str = ""):
        P = np.asarray(P, dtype=float)
        R = np.asarray(R, dtype=float)
        if P.ndim != 3 or P.shape[0] != P.shape[2] or P.shape[0] < 1 or P.shape[1] < 1:
            raise ValueError(f"P must have shape (S, A, S); got {P.shape}")
        S, A = P.shape[:2]
        if R.shape != (S, A):
            raise ValueError(f"R must have shape (S, A) = {(S, A)}; got {R.shape}")
        if not np.isfinite(P).all() or (P < 0).any() or (P > 1).any():
            raise ValueError("P must hold probabilities in [0, 1]")
        if not np.allclose(P.sum(axis=2), 1.0, atol=1e-9):
            worst = np.abs(P.sum(axis=2) - 1).max()
            raise ValueError(f"every row P[s, a, :] must sum to 1; worst is off by {worst:.3g}")
        if not np.isfinite(R).all() or np.abs(R).max() > MAX_REWARD:
            raise ValueError(f"R must be finite and at most {MAX_REWARD:g} in size (gains are sums of many "
                             f"rewards); its largest is {np.abs(R).max():.3g}")
        start = np.full(S, 1.0 / S) if start is None else _check_start(start, S)
        self.P, self.R, self.start, self.name = P, R, start, name

    @property
    def num_states(self) -> int:
        return self.P.shape[0]

    @property
    def num_actions(self) -> int:
        return self.P.shape[1]

    def q_values(self, h: np.ndarray, scale: float = 1.0) -> np.ndarray:
        """``R + scale * P h`` of shape ``(S, A)``."""
        return self.R + scale * (self.P @ h)

    def with_start(self, start) -> "TabularMDP":
        return TabularMDP(self.P, self.R, start, self.name)

    def action_independent(self) -> bool:
        """True when the dynamics ignore the action (``P[s, a]`` is the same for every a)."""
        return bool(np.allclose(self.P, self.P[:, :1, :], atol=1e-12))

    def __repr__(self) -> str:
        label = f"{self.name}: " if self.name else ""
        return f"TabularMDP({label}{self.num_states} states, {self.num_actions} actions)"


def p_minimax(mdp: TabularMDP) -> float:
    """The paper's stochasticity measure: ``min_{s,a} max_{s'} p(s' | s, a)``."""
    return float(mdp.P.max(axis=2).min())


def delayed_num_states(mdp: TabularMDP, delay: int) -> int:
    """``|S| * |A|**delay``: the states of :class:`DelayedMDP` for ``delay`` (what its solvers cost)."""
    d = check_positive_int("delay", delay, minimum=0)
    return mdp.num_states * mdp.num_actions ** d


class DelayedMDP:
    """The delayed decision process with action augmentation, for delay ``d``.

    State ``x = (s_{t-d}, a_{t-d}, ..., a_{t-1})``, indexed ``s * A**d + (a_{t-d} ... a_{t-1})``
    read as a base-A number (oldest action first). Action ``a_t``. The expected reward is
    ``E[R(s_t, a_t) | x]`` with ``s_t`` predicted from ``x`` through the d recorded actions;
    the next state is ``(s_{t-d+1}, a_{t-d+1}, ..., a_t)`` with ``s_{t-d+1} ~ P(. | s_{t-d}, a_{t-d})``.
    Its average reward is that of the best agent that observes ``s_{t-d}`` and remembers its
    own actions. Refuses to build more than ``max_states`` states.

    The process starts from ``s_{-d} ~ mdp.start`` with the ``d`` actions before time 0 all equal
    to ``prehistory_action`` (the default policy while the pipeline fills).
    """

    def __init__(self, mdp: TabularMDP, delay: int, max_states: int = MAX_DELAYED_STATES,
                 prehistory_action: int = 0):
        self.mdp = mdp
        self.delay = d = check_positive_int("delay", delay, minimum=0)
        S, A = mdp.num_states, mdp.num_actions
        # beyond d = 64 (with two actions or more) |A|^d is far past any limit: not worth computing
        size = None if A > 1 and d > 64 else delayed_num_states(mdp, d)
        if size is None or size > max_states or size * S > 50_000_000:
            size = "" if size is None else f" = {size:,}"
            raise ValueError(f"the delayed MDP for delay={d} has |S|*|A|^d = {S}*{A}^{d}{size} states, more "
                             f"than max_states={max_states:,} (or beliefs of more than 50,000,000 numbers); use "
                             f"a smaller delay or pass a larger max_states")
        if not (0 <= prehistory_action < A):
            raise ValueError(f"prehistory_action must be in 0..{A - 1}; got {prehistory_action}")
        self.prehistory_action = prehistory_action
        beliefs = np.eye(S)
        for _ in range(d):  # belief over s_t after each recorded action
            beliefs = np.einsum("xs,sat->xat", beliefs, mdp.P).reshape(-1, S)
        self.beliefs = beliefs                    # (X, S): P(s_t | x)
        self.R = beliefs @ mdp.R                  # (X, A)
        self._flatP = mdp.P.reshape(S * A, S)

    @property
    def num_states(self) -> int:
        return self.R.shape[0]

    @property
    def num_actions(self) -> int:
        return self.mdp.num_actions

    def q_values(self, h: np.ndarray, scale: float = 1.0) -> np.ndarray:
        S, A = self.mdp.num_states, self.mdp.num_actions
        if self.delay == 0:
            return self.mdp.q_values(h, scale)
        # next state (s', a_{t-d+1..t-1}, a): its index is s' * A^d + rest * A + a
        cont = self._flatP @ h.reshape(S, -1)     # (S*A, A^d): rows (s, a_{t-d}), cols (rest, a)
        return self.R + scale * cont.reshape(self.num_states, A)

    def index(self, state: int, actions) -> int:
        """Index of ``(s_{t-d}, a_{t-d}, ..., a_{t-1})``."""
        actions = list(actions)
        if len(actions) != self.delay:
            raise ValueError(f"actions must hold delay={self.delay} actions; got {len(actions)}")
        idx = state
        for a in actions:
            idx = idx * self.num_actions + a
        return idx

    @property
    def start(self) -> np.ndarray:
        """Distribution of the first augmented state."""
        dist = np.zeros(self.num_states)
        for s, p in enumerate(self.mdp.start):
            dist[self.index(s, [self.prehistory_action] * self.delay)] += p
        return dist

    def first_state_distribution(self) -> np.ndarray:
        """Distribution of ``s_0`` (after the prehistory), for a fair instantaneous comparison."""
        return self.start @ self.beliefs

    def to_tabular(self) -> TabularMDP:
        """The same process as a dense :class:`TabularMDP` (small delays only)."""
        X, A, S = self.num_states, self.num_actions, self.mdp.num_states
        if X * A * X > 5e7:
            raise ValueError(f"to_tabular: {X} states are too many for a dense matrix")
        P = np.zeros((X, A, X))
        for x in range(X):
            s, rest = divmod(x, A ** self.delay)
            digits = [(rest // A ** (self.delay - 1 - i)) % A for i in range(self.delay)]
            first = digits[0] if digits else None
            for a in range(A):
                nxt_actions = digits[1:] + [a] if digits else []
                for s2 in range(S):
                    p = self.mdp.P[s, first, s2] if digits else self.mdp.P[s, a, s2]
                    if p:
                        P[x, a, self.index(s2, nxt_actions)] += p
        return TabularMDP(P, self.R, self.start, f"delayed({self.mdp.name}, d={self.delay})")


# ----------------------------------------------------------------------------- solvers
@dataclass
class AverageSolution:
    """Optimal average reward: ``lower <= gain <= upper`` (certified), a gain-optimal policy."""
    gain: float
    lower: float
    upper: float
    policy: np.ndarray
    bias: np.ndarray
    iterations: int


def _refuse_stalled(model, span: float, span_then, it: int, what: str) -> None:
    """Refuse a relative value iteration whose gap between the gain's bounds stayed within 1 % from
    iteration ``it / 2`` to ``it``: the mark of a gain that depends on the start state (or of a chain
    too slow to mix for these solvers), which would otherwise run to ``max_iter``."""
    if span_then is not None and span > 0.99 * span_then:
        raise ValueError(f"the {what} of {model!r} seems to depend on the start state (the gap between its "
                         f"bounds stays at {span:.3g} over {it // 2:,} iterations: a multichain MDP, or one too "
                         "slow to mix); minirt's average-reward solvers need one gain")


def solve_average(model, tol: float = 1e-11, max_iter: int = 1_000_000, tau: float = 0.2) -> AverageSolution:
    """Relative value iteration on the aperiodic transform ``tau I + (1 - tau) P``.

    The transform keeps every stationary policy's average reward, and makes the iteration
    converge on periodic chains too. Stops when ``max(Th - h) - min(Th - h) < tol``; these two
    numbers bound the optimal gain (for MDPs whose optimal gain does not depend on the start).
    """
    h = np.zeros(model.num_states)
    checked, span_then = 1000, None
    for it in range(1, max_iter + 1):
        q = model.q_values(h, scale=1 - tau)
        th = tau * h + q.max(axis=1)
        diff = th - h
        lo, hi = float(diff.min()), float(diff.max())
        if hi - lo < tol:
            return AverageSolution((lo + hi) / 2, lo, hi, q.argmax(axis=1), h, it)
        if it == checked:
            _refuse_stalled(model, hi - lo, span_then, it, "optimal average reward")
            checked, span_then = 2 * checked, hi - lo
        h = th - th[0]
    raise RuntimeError(f"relative value iteration did not converge in {max_iter} iterations "
                       f"(gap {hi - lo:.3g}); the MDP may have start-dependent optimal gains")


def evaluate_average(model, policy, tol: float = 1e-11, max_iter: int = 1_000_000, tau: float = 0.2) -> float:
    """Average reward of the deterministic policy ``policy[x]`` (relative value iteration)."""
    policy = np.asarray(policy)
    if policy.shape != (model.num_states,) or not np.issubdtype(policy.dtype, np.integer) \
            or (policy < 0).any() or (policy >= model.num_actions).any():
        raise ValueError(f"policy must give an action in 0..{model.num_actions - 1} for each of the "
                         f"{model.num_states} states; got {policy.tolist() if policy.size <= 20 else policy.shape}")
    rows = np.arange(model.num_states)
    h = np.zeros(model.num_states)
    checked, span_then = 1000, None
    for it in range(1, max_iter + 1):
        th = tau * h + model.q_values(h, scale=1 - tau)[rows, policy]
        diff = th - h
        if diff.max() - diff.min() < tol:
            return float((diff.max() + diff.min()) / 2)
        if it == checked:
            _refuse_stalled(model, float(diff.max() - diff.min()), span_then, it, "average reward of this policy")
            checked, span_then = 2 * checked, float(diff.max() - diff.min())
        h = th - th[0]
    raise RuntimeError("policy evaluation did not converge; is the chain multichain?")


def solve_finite(model, horizon: int, start=None) -> np.ndarray:
    """``G*(t)`` for t = 0..horizon: the best expected sum of the first t rewards from
    ``start`` (default ``model.start``), by backward induction (undiscounted)."""
    check_positive_int("horizon", horizon, minimum=0)
    start = model.start if start is None else _check_start(start, model.num_states)
    v = np.zeros(model.num_states)
    out = [0.0]
    for _ in range(horizon):
        v = model.q_values(v).max(axis=1)
        out.append(float(start @ v))
    return np.array(out)


# ----------------------------------------------------------------------------- observation models
def optimal_gain(mdp: TabularMDP) -> float:
    """Best average reward with instantaneous observations (delay 0)."""
    return solve_average(mdp).gain


def _lazy_limit(dist, step, tol=1e-13, max_iter=1_000_000, tau=0.2):
    """Cesaro limit of a chain from ``dist``: iterate the aperiodic transform to a fixed point."""
    for _ in range(max_iter):
        new = tau * dist + (1 - tau) * step(dist)
        if np.abs(new - dist).max() < tol:
            return new
        dist = new
    raise RuntimeError("the chain did not reach its limit")


def deterministic_memoryless_best(mdp: TabularMDP, delay: int, horizon: int | None = None,
                                  max_policies: int = 4096, max_chain: int = 1024, prehistory_action: int = 0):
    """The best *deterministic* memoryless policy on ``s_{t-d}``; stochastic ones can do better
    when the actions move the state (:func:`stochastic_memoryless_best`), never when they do not.

    Returns ``(value, policy)``: value is the average reward (``horizon=None``) or the array
    ``G(t)`` for t = 0..horizon (the best such policy for each t). Exact methods:

    - dynamics that ignore the action: ``a = argmax_a E[R(s_t, a) | s_{t-d}]`` state by state;
    - otherwise exhaustive search over all ``A**S`` policies, each evaluated exactly on the
      Markov chain of ``(s_{t-d}, a_{t-d:t-1})`` it induces; refused when ``A**S > max_policies``
      or that chain has more than ``max_chain`` states.
    """
    d = check_positive_int("delay", delay, minimum=0)
    S, A = mdp.num_states, mdp.num_actions
    if d == 0 and horizon is None:
        sol = solve_average(mdp)
        return sol.gain, sol.policy
    if d == 0:  # horizon given: the (non-stationary) instantaneous optimum
        return solve_finite(mdp, horizon), solve_average(mdp).policy
    if mdp.action_independent():
        Pd = np.linalg.matrix_power(mdp.P[:, 0, :], d)
        score = Pd @ mdp.R                                  # E[R(s_t, a) | s_{t-d}]
        policy = score.argmax(axis=1)
        best = score.max(axis=1)
        chain = mdp.P[:, 0, :]
        start_lag = mdp.start  # law of s_{-d}
        if horizon is None:
            mu = _lazy_limit(start_lag, lambda x: x @ chain)
            return float(mu @ best), policy
        values, dist = [0.0], start_lag.copy()
        for _ in range(horizon):
            values.append(values[-1] + float(dist @ best))
            dist = dist @ chain
        return np.array(values), policy
    if A ** S > max_policies:
        raise ValueError(f"memoryless search needs |A|^|S| = {A}^{S} = {A ** S:,} policies, more than "
                         f"max_policies={max_policies}; use a smaller MDP")
    if S * A ** d > max_chain:
        raise ValueError(f"the chain of (s_(t-d), a_(t-d:t-1)) has |S|*|A|^d = {S * A ** d:,} states, "
                         f"more than max_chain={max_chain:,}; use a smaller delay")
    policies = np.array(np.unravel_index(np.arange(A ** S), (A,) * S)).T  # (Pi, S)
    chunks = np.array_split(policies, len(policies) * (S * A ** d) ** 2 // 20_000_000 + 1)
    values = np.concatenate([_memoryless_values(mdp, d, c, horizon, prehistory_action) for c in chunks])
    if horizon is None:
        i = int(values.argmax())
        return float(values[i]), policies[i]
    return values.max(axis=0), policies[values[:, -1].argmax()]


memoryless_best = deterministic_memoryless_best
"""The old name of :func:`deterministic_memoryless_best`."""


def _cesaro_limit(T: np.ndarray, tol: float) -> np.ndarray:
    """The Cesaro limit of the chains ``T (..., X, X)``: ``(0.2 I + 0.8 T)^(2^k)`` until it settles
    (the aperiodic transform keeps the limit and makes the powers converge)."""
    M = 0.2 * np.eye(T.shape[-1]) + 0.8 * T
    for _ in range(64):
        M2 = M @ M
        M2 /= M2.sum(axis=-1, keepdims=True)  # keep rows stochastic against rounding
        if np.abs(M2 - M).max() < tol:
            return M2
        M = M2
    raise RuntimeError("the policy chains did not reach their limit")


def _memoryless_values(mdp, d, policies, horizon, prehistory_action):
    """Average reward (or G(t)) of memoryless policies on s_{t-d}, for a batch ``policies[p, s]``.

    Under such a policy the pair (s_{t-d}, a_{t-d:t-1}) is a Markov chain on the states of
    :class:`DelayedMDP`, with action ``policies[p, s_{t-d}]``. G(t) propagates its law; the
    average reward uses its Cesaro limit, the limit of ``(tau I + (1 - tau) T)^(2^k)``.
    """
    delayed = DelayedMDP(mdp, d, prehistory_action=prehistory_action)
    S, A, X = mdp.num_states, mdp.num_actions, delayed.num_states
    n = len(policies)
    xs = np.arange(X)
    lagged, oldest, rest = xs // A ** d, (xs // A ** max(d - 1, 0)) % A, xs % A ** max(d - 1, 0)
    acts = policies[:, lagged]                                        # (n, X): a_t at each x
    reward_x = delayed.R[xs[None], acts]                              # (n, X)
    T = np.zeros((n, X, X))
    for s2 in range(S):  # x = (s, a_old, rest) -> (s2, rest, a_t) with probability P[s, a_old, s2]
        T[np.arange(n)[:, None], xs[None], s2 * A ** d + rest[None] * A + acts] = mdp.P[lagged, oldest, s2][None]
    mu = np.broadcast_to(delayed.start, (n, X))
    if horizon is None:
        M2 = _cesaro_limit(T, 1e-12)
        return np.einsum("px,pxy,py->p", mu, M2, reward_x, optimize=True)
    vals = np.zeros((n, horizon + 1))
    for t in range(horizon):
        vals[:, t + 1] = vals[:, t] + (mu * reward_x).sum(axis=1)
        mu = np.einsum("px,pxy->py", mu, T, optimize=True)
    return vals


def delayed_gain(mdp: TabularMDP, delay: int, augment_actions: bool = True, **kwargs) -> float:
    """Best average reward of an agent that observes ``s_{t-d}``, with the actions
    ``a_{t-d:t-1}`` (``augment_actions=True``: the optimum over all policies of that input, exact
    on :class:`DelayedMDP`, where a deterministic policy is optimal) or without them (the best
    *deterministic* memoryless policy, :func:`deterministic_memoryless_best`; for stochastic ones
    see :func:`stochastic_memoryless_best`)."""
    d = check_positive_int("delay", delay, minimum=0)
    if augment_actions:
        return solve_average(DelayedMDP(mdp, d, **kwargs)).gain
    return deterministic_memoryless_best(mdp, d, **kwargs)[0]


@dataclass
class MemorylessBounds:
    """Result of :func:`stochastic_memoryless_best`: ``lower <= best gain <= upper``, both certified.

    ``lower`` is the exact average reward of ``policy`` (shape ``(S, A)``, rows are distributions
    over actions given ``s_{t-d}``); ``upper`` bounds every stochastic memoryless policy.
    ``boxes`` counts the policy boxes the search split.
    """
    lower: float
    upper: float
    policy: np.ndarray
    boxes: int

    @property
    def gap(self) -> float:
        return self.upper - self.lower


class _MemorylessChain:
    """The chain of ``x = (s_{t-d}, a_{t-d:t-1})`` under memoryless policies on ``s_{t-d}``."""

    def __init__(self, mdp: TabularMDP, d: int, prehistory_action: int, max_chain: int):
        S, A = mdp.num_states, mdp.num_actions
        if S * A ** d > max_chain:
            raise ValueError(f"the chain of (s_(t-d), a_(t-d:t-1)) has |S|*|A|^d = {S * A ** d:,} states, "
                             f"more than max_chain={max_chain:,}; use a smaller delay")
        self.delayed = DelayedMDP(mdp, d, prehistory_action=prehistory_action)
        self.moves = self.delayed.to_tabular().P                        # (X, A, X)
        self.flat = self.moves.reshape(-1, self.moves.shape[2])          # (X * A, X)
        self.lagged = np.arange(self.delayed.num_states) // A ** d      # s_{t-d} of each x
        self.S, self.A = S, A

    def gain(self, policy: np.ndarray) -> float:
        """Exact average reward of ``policy (S, A)`` from the start distribution (Cesaro limit)."""
        pi = policy[self.lagged]                                        # (X, A)
        M2 = _cesaro_limit(np.einsum("xa,xay->xy", pi, self.moves), 1e-13)
        return float(self.delayed.start @ M2 @ (pi * self.delayed.R).sum(axis=1))

    def upper(self, lo: np.ndarray, hi: np.ndarray, h: np.ndarray, iterations: int = 300, tau: float = 0.2):
        """A certified upper bound on the gain of every policy with ``lo <= policy <= hi``.

        Relaxation: let the action distribution depend on all of x (not only on s_{t-d}), within
        the box. That is an MDP whose Bellman operator is a greedy fill of the box; for any h,
        ``max_x (T h - h)(x)`` bounds the gain of each of its stationary policies (averaging
        ``T_pi h - h >= ...`` under pi's stationary law gives pi's gain), so the bound holds
        after any number of iterations; more iterations only tighten it. Returns (bound, h).
        """
        X, A = len(self.lagged), self.A
        low, room = lo[self.lagged], (hi - lo)[self.lagged]
        free = 1 - low.sum(axis=1)
        rows = np.arange(X)
        bound = np.inf
        for _ in range(iterations):
            Q = self.delayed.R + (1 - tau) * (self.flat @ h).reshape(X, A)
            order = np.argsort(-Q, axis=1, kind="stable")
            q, rest = low.copy(), free.copy()
            for k in range(A):
                a = order[:, k]
                add = np.minimum(room[rows, a], rest)
                q[rows, a] += add
                rest = rest - add
            th = tau * h + (q * Q).sum(axis=1)
            diff = th - h
            bound = min(bound, float(diff.max()))
            if diff.max() - diff.min() < 1e-12:
                break
            h = th - th[0]
        return bound, h


def _tighten(lo, hi):
    """Shrink a box of action distributions to the part that sums to 1 (None if empty)."""
    hi = np.minimum(hi, 1 - (lo.sum(axis=1, keepdims=True) - lo))
    lo = np.maximum(lo, 1 - (hi.sum(axis=1, keepdims=True) - hi))
    if (lo > hi + 1e-12).any():
        return None
    return lo, hi


def _ascend(chain: _MemorylessChain, policy: np.ndarray, lo, hi, rounds: int = 3, grid: int = 9):
    """Improve ``policy`` inside the box by coordinate search: move mass between two actions of one
    state along a grid of steps, keep the best. Returns (gain, policy)."""
    best, value = policy.copy(), chain.gain(policy)
    S, A = policy.shape
    for _ in range(rounds):
        improved = False
        for s in range(S):
            for a in range(A):
                for b in range(A):
                    if a == b:
                        continue
                    for frac in np.linspace(0, 1, grid)[1:]:
                        move = min(best[s, b] - lo[s, b], hi[s, a] - best[s, a]) * frac
                        if move <= 1e-12:
                            continue
                        cand = best.copy()
                        cand[s, a] += move
                        cand[s, b] -= move
                        g = chain.gain(cand)
                        if g > value + 1e-12:
                            best, value, improved = cand, g, True
        if not improved:
            break
    return value, best


def stochastic_memoryless_best(mdp: TabularMDP, delay: int, tol: float = 1e-3, max_boxes: int = 2000,
                               stop_below: float | None = None, max_chain: int = 1024,
                               prehistory_action: int = 0) -> MemorylessBounds:
    """The best *stochastic* memoryless policy on ``s_{t-d}``, by a certified branch and bound.

    The average reward is a rational function of the policy ``pi(a | s_{t-d})`` and need not be
    maximised at a deterministic policy when the actions move the state. The search splits the
    box ``[0, 1]^(S x A)`` of action probabilities; each box gets a certified upper bound
    (a relaxation in which the action distribution may depend on the whole delayed state
    ``(s_{t-d}, a_{t-d:t-1})``, solved as an MDP within the box) and candidate policies whose gains are computed exactly (the
    best deterministic policy among them). It stops when ``upper - lower <= tol``, when the upper
    bound falls below ``stop_below`` (enough to show that no such policy reaches a value), or
    after ``max_boxes`` splits; the bounds hold in every case.

    Exact without search when the dynamics ignore the action: the law of the states does not
    depend on the policy, the gain is linear in each ``pi(. | s)``, so a deterministic policy is
    optimal (:func:`deterministic_memoryless_best`).
    """
    d = check_positive_int("delay", delay, minimum=0)
    check_positive_int("max_boxes", max_boxes, minimum=0)
    if not (isinstance(tol, (int, float)) and tol >= 0):
        raise ValueError(f"tol must be a number >= 0; got {tol!r}")
    S, A = mdp.num_states, mdp.num_actions
    if mdp.action_independent() or A == 1:
        value, det = deterministic_memoryless_best(mdp, d, prehistory_action=prehistory_action)
        return MemorylessBounds(float(value), float(value), np.eye(A)[det], 0)
    chain = _MemorylessChain(mdp, d, prehistory_action, max_chain)
    lower, policy = -np.inf, None

    def offer(candidate, lo, hi, ascend=False):
        nonlocal lower, policy
        g, cand = _ascend(chain, candidate, lo, hi) if ascend else (chain.gain(candidate), candidate)
        if g > lower:
            lower, policy = g, cand

    lo, hi = np.zeros((S, A)), np.ones((S, A))
    if A ** S <= 4096:
        offer(np.eye(A)[deterministic_memoryless_best(mdp, d, max_chain=max_chain,
                                                      prehistory_action=prehistory_action)[1]], lo, hi, ascend=True)
    offer(np.full((S, A), 1.0 / A), lo, hi, ascend=True)
    bound, h = chain.upper(lo, hi, np.zeros(len(chain.lagged)), iterations=3000)
    heap, boxes, counter = [(-bound, 0, lo, hi, h)], 0, 1
    import heapq

    while heap:
        top = -heap[0][0]
        if top - lower <= tol or boxes >= max_boxes or (stop_below is not None and top < stop_below):
            break
        _, _, lo, hi, h = heapq.heappop(heap)
        boxes += 1
        if boxes % 64 == 0 and policy is not None:  # now and then, polish the best policy found so far
            offer(policy, np.zeros((S, A)), np.ones((S, A)), ascend=True)
        width = hi - lo
        s, a = np.unravel_index(int(np.argmax(width)), width.shape)
        middle = (lo[s, a] + hi[s, a]) / 2
        for part in (0, 1):
            lo2, hi2 = lo.copy(), hi.copy()
            (hi2 if part == 0 else lo2)[s, a] = middle
            box = _tighten(lo2, hi2)
            if box is None:
                continue
            lo2, hi2 = box
            centre = (lo2 + hi2) / 2
            centre = lo2 + (hi2 - lo2) * np.clip((1 - lo2.sum(1, keepdims=True))
                                                 / np.maximum((hi2 - lo2).sum(1, keepdims=True), 1e-300), 0, 1)
            offer(centre, lo2, hi2)
            bound2, h2 = chain.upper(lo2, hi2, h)
            if bound2 > lower + tol:
                heapq.heappush(heap, (-bound2, counter, lo2, hi2, h2))
                counter += 1
    upper = max(-heap[0][0], lower) if heap else lower
    return MemorylessBounds(float(lower), float(upper), policy, boxes)


def memoryless_gain(mdp: TabularMDP, delay: int, policy, max_chain: int = 1024, prehistory_action: int = 0) -> float:
    """Exact average reward of the stochastic memoryless policy ``policy[s_{t-d}, a]`` (shape ``(S, A)``)."""
    d = check_positive_int("delay", delay, minimum=0)
    policy = np.asarray(policy, dtype=float)
    S, A = mdp.num_states, mdp.num_actions
    if policy.shape != (S, A) or (policy < 0).any() or not np.allclose(policy.sum(axis=1), 1):
        raise ValueError(f"policy must be a stochastic matrix of shape (S, A) = {(S, A)}")
    return _MemorylessChain(mdp, d, prehistory_action, max_chain).gain(policy)


def two_lag_gain(mdp: TabularMDP, table) -> float:
    """The exact gain (reward per step, in the long run) of acting ``table[s_(t-1), s_(t-2)]``: a
    deterministic policy on the last two states, never on ``s_t``, as a pipelined actor whose skip reads
    ``s_(t-1)`` and whose deep path reads ``s_(t-2)`` acts. ``table`` is ``(S, S)`` of actions. Only for
    chains the actions do not move (every action's transitions the same, as in :func:`sticky_guessing`):
    the states then run from the chain's stationary law whatever is done; others are refused."""
    table = np.asarray(table)
    S = mdp.num_states
    if table.shape != (S, S) or not np.issubdtype(table.dtype, np.integer) or not (
            (table >= 0).all() and (table < mdp.num_actions).all()):
        raise ValueError(f"table must be an ({S}, {S}) array of actions in 0..{mdp.num_actions - 1}")
    if not np.allclose(mdp.P, mdp.P[:, :1, :], rtol=0, atol=1e-12):
        raise ValueError("two_lag_gain takes chains the actions do not move (every action's transitions the same)")
    chain = mdp.P[:, 0, :]
    mu = _cesaro_limit(chain[None], 1e-13)[0].mean(axis=0)  # the stationary law, from a uniform start
    # s_(t-2) = j from mu, then s_(t-1) = i, then s_t = s: the action table[i, j] is scored at s
    return float(np.einsum("j,ji,is,sij->", mu, chain, chain, mdp.R[:, table]))


def delay_regret(mdp: TabularMDP, delay: int, augment_actions: bool = True, **kwargs) -> float:
    """Per-step delay regret: instantaneous optimum minus the best delay-d agent."""
    return optimal_gain(mdp) - delayed_gain(mdp, delay, augment_actions, **kwargs)


def delay_regret_curve(mdp: TabularMDP, delay: int, horizon: int, augment_actions: bool = True) -> np.ndarray:
    """Cumulative delay regret ``Delta(t)``, t = 0..horizon, from finite-horizon optima.

    Both agents face the same law of ``s_0`` (the prehistory of :class:`DelayedMDP`)."""
    delayed = DelayedMDP(mdp, delay)
    instant = solve_finite(mdp, horizon, start=delayed.first_state_distribution())
    if augment_actions:
        late = solve_finite(delayed, horizon)
    else:
        late = memoryless_best(mdp, delay, horizon=horizon)[0]
    return instant - late


def actor_gain(mdp: TabularMDP, num_layers: int, delta=1, skip: str = "none",
               augment_actions: bool = False) -> float:
    """Best average reward of an N-layer pipelined actor (paper section 4), exactly.

    - ``skip="none"`` (or N = 1): the actor sees ``s_{t-ceil(N delta)}`` only; its actions were computed
      from observations it no longer has, so the recorded actions are not usable: the best
      memoryless policy on that state (``augment_actions`` must be False).
    - any skip variant, ``augment_actions=True``: the freshest input ``s_{t-ceil(delta)}`` and the
      actions since. That pair is a sufficient statistic (older states add nothing), so the
      value is the :class:`DelayedMDP` optimum at ``d = ceil(delta)``.
    - any skip variant without actions: exact only when the dynamics ignore the action (then
      the freshest state is sufficient, by the Markov property); refused otherwise, since the
      optimum over the whole history window is a partially observed problem.
    - ``delta`` a :class:`minirt.timing.RandomDelta` (random tick lengths): the best memoryless
      policy on the freshest input, whose age at each step is :func:`age_distribution` (the
      default policy's hold included), by :func:`random_delay_gain`; action-independent
      dynamics only.
    """
    if isinstance(delta, RandomDelta):
        if augment_actions:
            raise ValueError("with a random delta (RandomDelta) only augment_actions=False is solved exactly")
        return random_delay_gain(mdp, age_distribution(num_layers, delta, skip))
    d = pipelined_delay(num_layers, delta, skip)
    single_input = skip == "none" or num_layers == 1
    if augment_actions:
        if skip == "none" and num_layers > 1:
            raise ValueError("a vanilla pipelined actor cannot use a_(t-d:t-1): pass augment_actions=False")
        return delayed_gain(mdp, d, augment_actions=True)
    if single_input or mdp.action_independent():
        return memoryless_best(mdp, d)[0]
    raise ValueError("the skip-connected actor without actions on action-driven dynamics is a "
                     "partially observed problem with no exact solver here; use augment_actions=True")


def age_distribution(num_layers: int, delta, skip: str = "none", agent_name: str | None = None, *,
                     agent: str | None = None) -> dict[int, Fraction]:
    """Distribution of the age of the freshest input behind the action in force at a random env step,
    for an N-layer actor run at ``delta`` (an integer, 1/m, or random tick lengths: a
    :class:`minirt.timing.RandomDelta` or anything it reads, such as ``{1: 0.9, 2: 0.1}``).

    ``agent_name`` is a run's ``RunConfig.agent``: ``"pipelined"`` (the default), ``"instantaneous"``
    or ``"sequential"`` (the older keyword ``agent=`` is read with a ``DeprecationWarning``).
    Pipelined, the freshest input's path spans N pipeline stages without skips (ceil(N / m) at
    delta = 1/m), 1 with any skip variant; each stage is a tick of ``delta`` env steps (1 at delta =
    1/m), and the default policy holds the action until the next tick ends
    (:meth:`minirt.timing.RandomDelta.age`). For a fixed integer delta the age is N delta at the
    steps where the agent acts and up to delta - 1 more at the steps between. Instantaneous, the
    age is that of one tick's hold with no lag (0 at an integer delta of 1). Sequential (a fixed
    integer delta), one tick of N delta env steps: N delta where it acts, up to N delta - 1 more
    in between, with skips or without.
    """
    n = check_positive_int("num_layers", num_layers)
    check_skip(skip)
    if agent is not None:
        import warnings

        if agent_name is not None:
            raise ValueError(f"give agent_name or agent, not both; got agent_name={agent_name!r}, agent={agent!r}")
        warnings.warn("age_distribution(agent=...) is deprecated: pass agent_name=", DeprecationWarning, stacklevel=2)
        agent_name = agent
    agent_name = "pipelined" if agent_name is None else agent_name
    if agent_name not in ("pipelined", "instantaneous", "sequential"):
        raise ValueError(f"agent_name must be 'pipelined', 'instantaneous' or 'sequential'; got {agent_name!r}")
    if agent_name == "sequential":
        return Timing.sequential(delta, n).tick_lengths.age(1)
    timing = Timing.pipelined(delta, n)
    stages = 0 if agent_name == "instantaneous" else (1 if skip != "none" and n > 1 else timing.stages)
    return timing.tick_lengths.age(stages)


def _age_weights(ages) -> dict[int, float]:
    if isinstance(ages, RandomDelta) or not isinstance(ages, dict) or not ages:
        raise ValueError("ages must be a distribution of delays, {delay: probability} (e.g. from "
                         f"age_distribution); got {ages!r}")
    weights = {}
    for k, p in ages.items():
        k = check_positive_int("ages' delays", k, minimum=0)
        try:
            weights[k] = float(p)
        except (TypeError, ValueError):
            raise ValueError(f"ages' probabilities must be numbers; got {p!r} at delay {k}") from None
    total = sum(weights.values())
    if not all(np.isfinite(w) and w >= 0 for w in weights.values()) or not abs(total - 1) <= 1e-9:  # NaN fails
        raise ValueError(f"ages' probabilities must be >= 0 and sum to 1; they sum to {total:.6g}")
    if max(weights) > 100_000:
        raise ValueError(f"ages up to {max(weights)} steps: more than the 100,000 computed here")
    return weights


def random_delay_gain(mdp: TabularMDP, ages, knows_age: bool = False) -> float:
    """Best average reward when the action in force at step t was chosen from ``s_(t-k)`` alone, with
    the age k random (``ages``: {k: probability}, independent of the states; :func:`age_distribution`
    gives an actor's). Exact, for dynamics that ignore the action (refused otherwise).

    - ``knows_age=False``: the best memoryless policy on the observation, not told its age: for
      each observed state, the action with the largest expected reward under the mixture
      ``sum_k P(k) P^k`` of the chain's k-step transitions. The gain is linear in the policy, so
      no stochastic memoryless policy does better.
    - ``knows_age=True``: a policy on the pair (observation, its age): the best action for each
      age, averaged over the ages. At least the former; the two agree when the same action is
      best at every age (sticky guessing: guess the observed state).

    With a single age d both equal :func:`deterministic_memoryless_best` at delay d.
    """
    if not mdp.action_independent():
        raise ValueError("random_delay_gain is exact for dynamics that ignore the action only (mdp."
                         "action_independent()); with a random delay the actions in flight make the problem "
                         "partially observed")
    if not isinstance(knows_age, bool):
        raise ValueError(f"knows_age must be True or False; got {knows_age!r}")
    weights = _age_weights(ages)
    chain = mdp.P[:, 0, :]
    mu = _lazy_limit(mdp.start, lambda x: x @ chain)  # law of the observed state
    mixture = np.zeros((mdp.num_states, mdp.num_actions))  # sum_k P(k) E[R(s_t, a) | s_(t-k)]
    best_each = np.zeros(mdp.num_states)                  # sum_k P(k) max_a E[R(s_t, a) | s_(t-k)]
    power = np.eye(mdp.num_states)
    for k in range(max(weights) + 1):
        if k in weights:
            score = power @ mdp.R
            mixture += weights[k] * score
            best_each += weights[k] * score.max(axis=1)
        power = power @ chain
    return float(mu @ (best_each if knows_age else mixture.max(axis=1)))


def random_delay_regret(mdp: TabularMDP, ages, knows_age: bool = False) -> float:
    """Per-step regret of :func:`random_delay_gain` against the instantaneous optimum."""
    return optimal_gain(mdp) - random_delay_gain(mdp, ages, knows_age)


def actor_regret(mdp: TabularMDP, num_layers: int, delta=1, skip: str = "none",
                 augment_actions: bool = False) -> float:
    """Per-step delay regret of an N-layer pipelined actor; see :func:`actor_gain`."""
    return optimal_gain(mdp) - actor_gain(mdp, num_layers, delta, skip, augment_actions)


def pipelined_delay(num_layers: int, delta=1, skip: str = "none") -> int:
    """Observation delay of an N-layer pipelined actor's freshest input, in env steps:
    ``ceil(N delta)`` without skips, ``ceil(delta)`` with any skip variant (paper section 3.1's
    ``h_delta`` and section 4.1).

    This is the delay at the best phase. :class:`minirt.PipelineDAG` keeps observations and
    actions on the env's integer steps, and at a fractional delta a pass need not start when an
    observation arrives nor end when an action is applied: its lag is ``ceil(N delta)`` at some
    steps and one more at others (e.g. N = 5, delta = 0.4: 2 and 3 on alternate steps, since a
    2-step pass ends at a whole step only every other time). With delta = 1/m or an integer the
    two agree at every step (tested). The regret functions here use this best-phase delay.
    """
    n = check_positive_int("num_layers", num_layers)
    d = as_fraction(delta)
    check_skip(skip)
    return math.ceil(d) if skip != "none" and n > 1 else math.ceil(n * d)


# ----------------------------------------------------------------------------- inaction
def action_pattern(num_layers: int, delta=1, mode: str = "parallel") -> tuple[bool, ...]:
    """Steady-state pattern of env steps at which the agent acts (True) or the default policy
    does (False), over one period, read off :class:`minirt.PipelineDAG`."""
    n = check_positive_int("num_layers", num_layers)
    d = as_fraction(delta)
    tick = Timing(d, n, n if mode == "sequential" else 1).tick_steps
    period = tick.numerator if tick >= 1 else 1
    horizon = 3 * period + math.ceil(n * d) + 4
    rows = PipelineDAG(n, delta=d, mode=mode, horizon=horizon).timeline()
    return tuple(r.actor == "agent" for r in rows[-period:])


def schedule_mdp(mdp: TabularMDP, pattern, default="repeat") -> TabularMDP:
    """The MDP of an undelayed agent that acts only where ``pattern`` (periodic) is True.

    ``pattern`` is a sequence of bools, or an integer k for "act every k env steps". State
    ``(phase, s, last action)``; where the pattern is False every action does what the default
    policy does: repeat the last action (``"repeat"``) or a fixed action index.
    """
    if isinstance(pattern, (int, np.integer)) and not isinstance(pattern, bool):
        k = check_positive_int("pattern", pattern)
        pattern = (True,) + (False,) * (k - 1)
    pattern = tuple(bool(p) for p in pattern)
    if not pattern or not any(pattern):
        raise ValueError("pattern must be a non-empty sequence with at least one True")
    S, A, L = mdp.num_states, mdp.num_actions, len(pattern)
    if default != "repeat" and not (isinstance(default, (int, np.integer)) and 0 <= default < A):
        raise ValueError(f"default must be 'repeat' or an action index in 0..{A - 1}; got {default!r}")
    X = L * S * A
    idx = lambda ph, s, last: (ph * S + s) * A + last  # noqa: E731
    P = np.zeros((X, A, X))
    R = np.zeros((X, A))
    for ph in range(L):
        for s in range(S):
            for last in range(A):
                x = idx(ph, s, last)
                for a in range(A):
                    b = a if pattern[ph] else (last if default == "repeat" else int(default))
                    R[x, a] = mdp.R[s, b]
                    for s2 in np.nonzero(mdp.P[s, b])[0]:
                        P[x, a, idx((ph + 1) % L, s2, b)] += mdp.P[s, b, s2]
    start = np.zeros(X)
    for s in range(S):
        start[idx(0, s, 0)] = mdp.start[s]
    return TabularMDP(P, R, start, f"schedule({mdp.name}, {''.join('a' if p else 'b' for p in pattern)})")


def inaction_regret(mdp: TabularMDP, pattern, default="repeat") -> float:
    """Per-step inaction regret: instantaneous optimum minus the best undelayed agent that
    acts only at the steps where ``pattern`` is True (see :func:`action_pattern`)."""
    return optimal_gain(mdp) - optimal_gain(schedule_mdp(mdp, pattern, default))


# ----------------------------------------------------------------------------- toys
def _check_prob(name, p):
    if not (isinstance(p, (int, float, np.floating)) and 0.0 <= float(p) <= 1.0):
        raise ValueError(f"{name} must be a probability in [0, 1]; got {p!r}")
    return float(p)


def sticky_guessing(num_states: int, p: float) -> TabularMDP:
    """A guessing game for delay: K states, stay with probability p, else jump uniformly
    (``P = p I + (1-p) U``); reward 1 iff the action names the current state. Actions do
    not move the state, so remembering them cannot help. An instance of the paper's
    Proposition 1 bound, not the worst case at its ``p_minimax`` (:func:`search_guessing_regret`
    finds chains with the same ``p_minimax`` and a larger regret for d >= 2)."""
    K = check_positive_int("num_states", num_states, minimum=2)
    p = _check_prob("p", p)
    chain = p * np.eye(K) + (1 - p) / K
    P = np.repeat(chain[:, None, :], K, axis=1)
    return TabularMDP(P, np.eye(K), name=f"sticky_guessing(K={K}, p={p:g})")


def sticky_delay_regret(num_states: int, p: float, delay: int) -> float:
    """Closed form for :func:`sticky_guessing`: ``(1 - p^d)(1 - 1/K)`` per step."""
    return (1 - p ** delay) * (1 - 1 / num_states)


def guessing_game(chain) -> TabularMDP:
    """The guessing game on a Markov chain ``chain (K, K)`` that the actions do not move: K
    actions, reward 1 iff the action names the current state (:func:`sticky_guessing` is one)."""
    chain = np.asarray(chain, dtype=float)
    if chain.ndim != 2 or chain.shape[0] != chain.shape[1]:
        raise ValueError(f"chain must be a square matrix; got shape {chain.shape}")
    K = chain.shape[0]
    return TabularMDP(np.repeat(chain[:, None, :], K, axis=1), np.eye(K), name=f"guessing_game(K={K})")


def search_guessing_regret(num_states: int, p_minimax: float, delay: int, trials: int = 300,
                           steps: int = 300, seed: int = 0):
    """Search guessing games (:func:`guessing_game`) whose rows all have largest entry
    ``p_minimax`` (so the paper's stochasticity measure is exactly that) for a large delay regret.

    Random rows first (``trials`` chains), then ``steps`` random local changes that keep the
    constraint, kept when the regret grows. A search, not a proof: it returns a lower bound on
    the worst regret at that ``p_minimax``, as ``(regret, mdp)`` with the regret computed by the
    exact solver (:func:`delay_regret`).
    """
    K = check_positive_int("num_states", num_states, minimum=2)
    q = _check_prob("p_minimax", p_minimax)
    if q < 1 / K:
        raise ValueError(f"p_minimax must be >= 1/num_states = {1 / K:.4g} (a row's largest entry); got {q}")
    d = check_positive_int("delay", delay, minimum=0)
    check_positive_int("trials", trials)
    check_positive_int("steps", steps, minimum=0)
    rng = np.random.default_rng(seed)

    def row():
        while True:  # the largest entry q at a random place, the rest at most q
            rest = rng.dirichlet(np.ones(K - 1)) * (1 - q)
            if rest.max() <= q + 1e-15:
                return np.insert(rest, rng.integers(K), q)

    def value(chain):  # 1 - E_mu[max_s' P^d(s, s')]: the regret of guessing on s_{t-d}
        mu = _lazy_limit(np.full(K, 1 / K), lambda x: x @ chain)
        return 1 - float(mu @ np.linalg.matrix_power(chain, d).max(axis=1))

    best = max((np.array([row() for _ in range(K)]) for _ in range(trials)), key=value)
    best_value = value(best)
    for _ in range(steps):
        cand = best.copy()
        s = rng.integers(K)
        cand[s] = row()
        v = value(cand)
        if v > best_value:
            best, best_value = cand, v
    mdp = guessing_game(best)
    return delay_regret(mdp, d), mdp


def action_chain(num_cells: int = 3, target_stay: float = 1.0) -> TabularMDP:
    """An agent on a ring of ``num_cells`` cells chases a target.

    State ``(agent cell, target cell)``; actions 0 = stay, 1 = step forward (deterministic).
    Reward 1 when the agent's cell after the move is the target's cell. The target stays with
    probability ``target_stay``, else jumps to a uniformly random cell. With the last d actions,
    a delayed agent knows exactly where it is now.
    """
    n = check_positive_int("num_cells", num_cells, minimum=2)
    q = _check_prob("target_stay", target_stay)
    S = n * n
    P = np.zeros((S, 2, S))
    R = np.zeros((S, 2))
    for x in range(n):
        for y in range(n):
            s = x * n + y
            for a in (0, 1):
                x2 = (x + a) % n
                R[s, a] = float(x2 == y)
                for y2 in range(n):
                    P[s, a, x2 * n + y2] += (q if y2 == y else 0.0) + (1 - q) / n
    return TabularMDP(P, R, name=f"action_chain(n={n}, target_stay={q:g})")


def inaction_model(num_states: int = 3, p: float = 0.0) -> TabularMDP:
    """The worst case for inaction: :func:`sticky_guessing` plus a no-op action (the last
    index) that never earns. With the no-op as default policy, every step the agent does not
    act costs the full reward."""
    base = sticky_guessing(num_states, p)
    K = base.num_states
    P = np.concatenate([base.P, base.P[:, :1]], axis=1)
    R = np.concatenate([base.R, np.zeros((K, 1))], axis=1)
    return TabularMDP(P, R, name=f"inaction_model(K={K}, p={p:g})")


# ----------------------------------------------------------------------------- Markov property
def transition_given_delayed_state(mdp: TabularMDP, delay: int, behaviour, augment_actions: bool):
    """Stationary ``P(s_{t+1} | s_{t-d}, a_t)`` (``augment_actions=False``, shape ``(S, A, S)``) or
    ``P(s_{t+1} | s_{t-d}, a_{t-d:t})`` (True, shape ``(S * A**d, A, S)``) when the actions come
    from ``behaviour[s_{t-d}, a]``, a stochastic policy on the delayed state.

    The second does not depend on the behaviour policy (the process is Markov in the
    augmented state); the first does. Entries for never-visited conditions are NaN.
    """
    delayed = DelayedMDP(mdp, delay)
    S, A = mdp.num_states, mdp.num_actions
    behaviour = np.asarray(behaviour, dtype=float)
    if behaviour.shape != (S, A) or (behaviour < 0).any() or not np.allclose(behaviour.sum(1), 1):
        raise ValueError(f"behaviour must be a stochastic matrix of shape (S, A) = {(S, A)}")
    next_state = np.einsum("xs,sat->xat", delayed.beliefs, mdp.P)      # P(s_{t+1} | x, a_t)
    if augment_actions:
        return next_state
    X = delayed.num_states
    lagged = np.arange(X) // A ** delay                                 # s_{t-d} of each x
    pol = behaviour[lagged]                                              # (X, A)
    moves = delayed.to_tabular().P                                       # P(x' | x, a), dense (small d)

    def step(mu):  # the chain on x under the behaviour policy
        return np.einsum("xa,xay->y", mu[:, None] * pol, moves)

    mu = _lazy_limit(delayed.start, step)
    joint = np.zeros((S, A, S))
    np.add.at(joint, lagged, (mu[:, None] * pol)[..., None] * next_state)
    total = joint.sum(axis=2, keepdims=True)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(total > 0, joint / total, np.nan)


# ----------------------------------------------------------------------------- learning
def q_learning(mdp: TabularMDP, delay: int, augment_actions: bool, steps: int, seed: int = 0,
               alpha: float = 0.1, gamma: float = 0.9, epsilon: float = 0.1, eval_every: int = 1000):
    """Tabular Q-learning from samples of the delayed process.

    The agent observes ``s_{t-d}`` (plus ``a_{t-d:t-1}`` with ``augment_actions``), acts
    epsilon-greedily and learns with the usual one-step target. Every ``eval_every`` steps the
    greedy policy's exact average reward is recorded.

    Returns ``(eval_steps, gains)`` as numpy arrays.
    """
    d = check_positive_int("delay", delay, minimum=0)
    if check_positive_int("steps", steps) > MAX_Q_STEPS:
        raise ValueError(f"steps must be at most {MAX_Q_STEPS:,} (each is a step of a Python loop); got {steps:,}")
    check_positive_int("eval_every", eval_every)
    for name, value, ok, allowed in (("alpha", alpha, lambda x: 0 < x <= 1, "in (0, 1]"),
                                     ("gamma", gamma, lambda x: 0 <= x < 1, "in [0, 1)"),
                                     ("epsilon", epsilon, lambda x: 0 <= x <= 1, "in [0, 1]")):
        if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, float, np.integer, np.floating)) \
                or not ok(value):  # NaN fails
            raise ValueError(f"{name} must be a number {allowed}; got {value!r}")
    rng = np.random.default_rng(seed)
    S, A = mdp.num_states, mdp.num_actions
    delayed = DelayedMDP(mdp, d) if augment_actions else None
    n_obs = delayed.num_states if augment_actions else S
    Q = np.zeros((n_obs, A))
    cum = np.cumsum(mdp.P, axis=2)
    states = [int(rng.choice(S, p=mdp.start))]
    actions = [0] * d                    # prehistory: the default action
    for _ in range(d):
        states.append(int(np.searchsorted(cum[states[-1], 0], rng.random())))

    def observe():
        s_lag = states[-1 - d]
        if not augment_actions:
            return s_lag
        idx = s_lag
        for a in actions[len(actions) - d:]:
            idx = idx * A + a
        return idx

    eval_steps, gains = [], []
    obs = observe()
    for t in range(1, steps + 1):
        a = int(rng.integers(A)) if rng.random() < epsilon else int(Q[obs].argmax())
        s = states[-1]
        r = mdp.R[s, a]
        states.append(int(min(np.searchsorted(cum[s, a], rng.random()), S - 1)))
        actions.append(a)
        nxt = observe()
        Q[obs, a] += alpha * (r + gamma * Q[nxt].max() - Q[obs, a])
        obs = nxt
        if len(states) > 2 * (d + 2):
            del states[:-(d + 2)]
            del actions[:-(d + 1)]
        if t % eval_every == 0:
            greedy = Q.argmax(axis=1)
            gain = (evaluate_average(delayed, greedy) if augment_actions
                    else _memoryless_gain(mdp, d, greedy))
            eval_steps.append(t)
            gains.append(gain)
    return np.array(eval_steps), np.array(gains)


def _memoryless_gain(mdp, d, policy):
    if d == 0:
        return evaluate_average(mdp, policy)
    return float(_memoryless_values(mdp, d, np.asarray(policy)[None], None, 0)[0])
