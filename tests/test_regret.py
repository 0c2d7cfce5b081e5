import itertools
import math
from fractions import Fraction

import numpy as np
import pytest

import minirt
from minirt import regret as rg

KS = range(2, 7)
PS = [0.0, 0.1, 0.25, 0.5, 0.75, 0.9, 1.0]
DS = range(0, 6)


def random_mdp(S=3, A=2, seed=0):
    rng = np.random.default_rng(seed)
    P = rng.dirichlet(np.ones(S), size=(S, A))
    R = rng.random((S, A))
    return rg.TabularMDP(P, R)


# ------------------------------------------------------------------ closed forms vs exact DP
@pytest.mark.parametrize("K", KS)
def test_sticky_closed_form_vs_dp_with_actions(K):
    for p, d in itertools.product(PS, DS):
        m = rg.sticky_guessing(K, p)
        assert rg.delay_regret(m, d) == pytest.approx(rg.sticky_delay_regret(K, p, d), abs=1e-9)


@pytest.mark.parametrize("K", KS)
def test_sticky_closed_form_vs_dp_without_actions(K):
    for p, d in itertools.product(PS, DS):
        m = rg.sticky_guessing(K, p)
        assert rg.delay_regret(m, d, augment_actions=False) == pytest.approx(
            rg.sticky_delay_regret(K, p, d), abs=1e-9)


def test_sticky_finite_horizon_regret_is_linear_in_t():
    m = rg.sticky_guessing(4, 0.5)
    curve = rg.delay_regret_curve(m, 2, 30)
    per_step = rg.sticky_delay_regret(4, 0.5, 2)
    np.testing.assert_allclose(curve, per_step * np.arange(31), atol=1e-9)


def test_omega_rates_hold_with_fixed_constants():
    """Exact regret / (1 - p_minimax^d) stays in [1 - 1/K, 1] over the grid (paper Prop. 1)."""
    ratios = []
    for K, p, d in itertools.product(KS, PS[:-1], range(1, 6)):
        m = rg.sticky_guessing(K, p)
        ratio = rg.delay_regret(m, d) / (1 - rg.p_minimax(m) ** d)
        assert 1 - 1 / K - 1e-9 <= ratio <= 1 + 1e-9
        ratios.append(ratio)
    assert 0.5 <= min(ratios) and max(ratios) <= 1 + 1e-9


def test_p_minimax():
    assert rg.p_minimax(rg.sticky_guessing(4, 0.5)) == pytest.approx(0.5 + 0.5 / 4)
    assert rg.p_minimax(rg.action_chain(3, 1.0)) == 1.0


def test_skip_connections_shrink_delay_exponentially():
    m = rg.sticky_guessing(5, 0.7)
    for n, delta in [(3, 1), (5, 1), (3, 2)]:
        vanilla = rg.delay_regret(m, rg.pipelined_delay(n, delta), augment_actions=False)
        skip = rg.delay_regret(m, rg.pipelined_delay(n, delta, skip="proj-to-action-res"))
        assert skip < vanilla
        assert vanilla == pytest.approx((1 - 0.7 ** math.ceil(n * delta)) * 0.8)


@pytest.mark.parametrize("n", range(1, 7))
@pytest.mark.parametrize("delta", [0.4, 0.5, 1, 1.5, 2, 4])
def test_pipelined_delay_agrees_with_the_dag(n, delta):
    for skip in ("none", "proj-to-action"):
        dag = minirt.PipelineDAG(n, skip=skip, delta=delta)
        steps = [r.step for r in dag.timeline()[dag.horizon // 2:] if r.actor == "agent"]
        assert rg.pipelined_delay(n, delta, skip) == min(dag.shortest_path_delay(t) for t in steps)


def test_actor_gain_models():
    sticky = rg.sticky_guessing(4, 0.6)
    assert rg.actor_regret(sticky, 3, 1) == pytest.approx(rg.sticky_delay_regret(4, 0.6, 3))
    assert rg.actor_regret(sticky, 3, 2, skip="proj-from-obs") == pytest.approx(rg.sticky_delay_regret(4, 0.6, 2))
    assert rg.actor_regret(sticky, 3, 2, skip="all", augment_actions=True) == pytest.approx(
        rg.sticky_delay_regret(4, 0.6, 2))
    chain = rg.action_chain(3, 1.0)
    assert rg.actor_regret(chain, 3, 1, skip="proj-to-action-res", augment_actions=True) == pytest.approx(0, abs=1e-9)
    assert rg.actor_regret(chain, 3, 1) > 0.3
    with pytest.raises(ValueError, match="augment_actions=False"):
        rg.actor_gain(chain, 3, 1, augment_actions=True)
    with pytest.raises(ValueError, match="partially observed"):
        rg.actor_gain(chain, 3, 1, skip="all")


# ------------------------------------------------------------------ augmentation
def test_augmentation_removes_the_regret_on_the_static_chain():
    m = rg.action_chain(3, target_stay=1.0)
    for d in range(1, 4):
        assert rg.delay_regret(m, d) == pytest.approx(0, abs=1e-9)
        assert rg.delay_regret(m, d, augment_actions=False) > 0.3
        curve = rg.delay_regret_curve(m, d, 12)
        np.testing.assert_allclose(curve, 0, atol=1e-9)  # at every horizon, not only on average
        assert rg.delay_regret_curve(m, d, 12, augment_actions=False)[-1] > 2


def test_augmentation_helps_on_the_moving_chain():
    m = rg.action_chain(3, target_stay=0.8)
    for d in range(1, 4):
        with_actions = rg.delay_regret(m, d)
        assert 0 < with_actions < rg.delay_regret(m, d, augment_actions=False)


def test_delayed_mdp_matches_its_dense_version():
    m = random_mdp(3, 2, seed=1)
    delayed = rg.DelayedMDP(m, 2)
    dense = delayed.to_tabular()
    h = np.random.default_rng(0).random(delayed.num_states)
    np.testing.assert_allclose(delayed.q_values(h), dense.q_values(h), atol=1e-12)
    assert rg.solve_average(delayed).gain == pytest.approx(rg.solve_average(dense).gain, abs=1e-9)


def simulate_average(m, d, policy_of, steps, runs, seed):
    """Average reward of the original MDP when a_t = policy_of(s_{t-d}, a_{t-d:t-1})."""
    rng = np.random.default_rng(seed)
    S, A = m.num_states, m.num_actions
    cum = np.cumsum(m.P, axis=2)
    means = []
    for _ in range(runs):
        s = int(rng.choice(S, p=m.start))
        states, actions = [s], [0] * d
        for _ in range(d):  # prehistory with action 0
            states.append(int(np.searchsorted(cum[states[-1], 0], rng.random())))
        total = 0.0
        for t in range(steps):
            a = policy_of(states[-1 - d], tuple(actions[len(actions) - d:]))
            s = states[-1]
            total += m.R[s, a]
            states.append(min(int(np.searchsorted(cum[s, a], rng.random())), S - 1))
            actions.append(a)
        means.append(total / steps)
    return np.mean(means), np.std(means, ddof=1) / np.sqrt(runs)


def test_augmented_mdp_against_monte_carlo():
    m = random_mdp(3, 2, seed=2)
    d = 2
    delayed = rg.DelayedMDP(m, d)
    policy = rg.solve_average(delayed).policy
    exact = rg.evaluate_average(delayed, policy)
    mean, se = simulate_average(m, d, lambda s, acts: int(policy[delayed.index(s, acts)]), 2000, 40, seed=0)
    assert abs(mean - exact) < 3 * se


def test_memoryless_value_against_monte_carlo():
    m = random_mdp(3, 2, seed=3)
    value, policy = rg.memoryless_best(m, 2)
    mean, se = simulate_average(m, 2, lambda s, acts: int(policy[s]), 2000, 40, seed=1)
    assert abs(mean - value) < 3 * se
    assert value <= rg.delayed_gain(m, 2) + 1e-9  # remembering the actions never hurts


def test_markov_property_of_the_augmented_state():
    m = rg.action_chain(3, 1.0)
    uniform, lazy = np.full((9, 2), 0.5), np.tile([0.9, 0.1], (9, 1))
    for d in (1, 2):
        aug = [rg.transition_given_delayed_state(m, d, b, True) for b in (uniform, lazy)]
        plain = [rg.transition_given_delayed_state(m, d, b, False) for b in (uniform, lazy)]
        np.testing.assert_array_equal(aug[0], aug[1])
        assert np.nanmax(np.abs(plain[0] - plain[1])) > 0.1  # depends on the behaviour policy
        np.testing.assert_allclose(np.nansum(plain[0], axis=2)[~np.isnan(plain[0][..., 0])], 1)


@pytest.mark.parametrize("delta", ["2/5", "1/2", "1/3", "3/4", "1", "3/2", "2", "3"])
def test_pipelined_delay_is_the_dag_lag_at_the_best_phase(delta):
    for n in range(1, 7):
        for skip, pick in (("none", max), ("proj-to-action", min)):
            dag = minirt.PipelineDAG(n, skip=skip, delta=delta)
            rows = [r for r in dag.timeline()[dag.horizon // 2:] if r.lags]
            lags = {pick(r.lags) for r in rows}   # the deepest path's lag, or the freshest input's
            d = rg.pipelined_delay(n, Fraction(delta), skip)
            assert min(lags) == d and max(lags) <= d + 1, (n, skip, lags, d)
            if Fraction(delta).denominator == 1 or Fraction(delta).numerator == 1:
                assert lags == {d}                # integer delta or 1/m: every step


# ------------------------------------------------------------------ stochastic memoryless policies
@pytest.mark.parametrize("n,d", [(2, 1), (3, 1), (3, 2), (3, 3)])
def test_a_stochastic_memoryless_policy_catches_a_static_target(n, d):
    """By hand: "stay if seen on the target, else step with probability 1/2". Once the agent has
    been seen on the target twice in a row it stays there for good, and that happens with
    probability 1, so the average reward is exactly 1 = the largest reward: no policy does better.
    Every deterministic memoryless policy loses (it can cycle forever, off the target)."""
    m = rg.action_chain(n, 1.0)
    hand = np.array([[1.0, 0.0] if x == y else [0.5, 0.5] for x in range(n) for y in range(n)])
    assert rg.memoryless_gain(m, d, hand) == pytest.approx(1.0, abs=1e-9)
    bounds = rg.stochastic_memoryless_best(m, d)
    assert bounds.lower == pytest.approx(1.0, abs=1e-9) and bounds.upper == pytest.approx(1.0, abs=1e-9)
    assert rg.memoryless_gain(m, d, bounds.policy) == pytest.approx(bounds.lower, abs=1e-12)
    assert rg.deterministic_memoryless_best(m, d)[0] < 0.7


@pytest.mark.parametrize("K,p,d", [(3, 0.7, 2), (4, 0.5, 1), (2, 0.9, 3)])
def test_stochastic_equals_deterministic_when_actions_do_not_move_the_state(K, p, d):
    m = rg.sticky_guessing(K, p)
    bounds = rg.stochastic_memoryless_best(m, d)
    closed = p ** d + (1 - p ** d) / K  # name the likeliest current state: the one seen
    assert bounds.lower == pytest.approx(closed) and bounds.upper == pytest.approx(closed) and bounds.boxes == 0


@pytest.mark.parametrize("seed", range(4))
def test_stochastic_memoryless_bounds_are_sound(seed):
    m = random_mdp(3, 2, seed=seed)
    d = 1 + seed % 2
    bounds = rg.stochastic_memoryless_best(m, d, tol=1e-6, max_boxes=400)
    rng = np.random.default_rng(seed)
    sampled = [rg.memoryless_gain(m, d, rng.dirichlet(np.ones(2), size=3)) for _ in range(200)]
    assert max(sampled) <= bounds.upper + 1e-9                  # no policy beats the upper bound
    assert rg.deterministic_memoryless_best(m, d)[0] <= bounds.lower + 1e-12
    assert bounds.lower == pytest.approx(rg.memoryless_gain(m, d, bounds.policy), abs=1e-12)
    assert bounds.upper <= rg.delayed_gain(m, d) + 1e-9         # remembering the actions never hurts


def test_even_the_best_stochastic_memoryless_policy_loses_on_a_moving_target():
    m = rg.action_chain(3, 0.8)
    for d in (1, 2, 3):
        with_actions = rg.delayed_gain(m, d)
        bounds = rg.stochastic_memoryless_best(m, d, stop_below=with_actions - 0.05)
        assert bounds.upper < with_actions - 0.05
        assert bounds.lower > rg.deterministic_memoryless_best(m, d)[0]  # stochastic helps, not enough


def test_stochastic_memoryless_validation():
    m = rg.action_chain(3, 0.5)
    with pytest.raises(ValueError, match="tol"):
        rg.stochastic_memoryless_best(m, 1, tol=-1)
    with pytest.raises(ValueError, match="max_chain"):
        rg.stochastic_memoryless_best(m, 7)
    with pytest.raises(ValueError, match="policy"):
        rg.memoryless_gain(m, 1, np.ones((9, 2)))


def test_sticky_guessing_is_not_the_worst_case_at_its_p_minimax():
    sticky = rg.sticky_delay_regret(4, 0.7, 3)                # p_minimax = 0.7 + 0.3 / 4 = 0.775
    found, mdp = rg.search_guessing_regret(4, 0.775, 3)
    assert rg.p_minimax(mdp) == pytest.approx(0.775) and mdp.action_independent()
    assert found == pytest.approx(rg.delay_regret(mdp, 3)) and found > sticky + 0.01
    # at d = 1 every such chain loses exactly 1 - p_minimax: the search cannot beat sticky guessing
    one, _ = rg.search_guessing_regret(4, 0.775, 1, trials=20, steps=20)
    assert one == pytest.approx(1 - 0.775) == pytest.approx(rg.sticky_delay_regret(4, 0.7, 1))
    with pytest.raises(ValueError, match="p_minimax"):
        rg.search_guessing_regret(4, 0.2, 2)


# ------------------------------------------------------------------ inaction
@pytest.mark.parametrize("n", [1, 2, 3, 5])
@pytest.mark.parametrize("delta", [0.5, 1, 1.5, 2, 3])
def test_inaction_regret_proposition(n, delta):
    m = rg.inaction_model(3, 0.0)
    noop = 3
    parallel = rg.inaction_regret(m, rg.action_pattern(n, delta), default=noop)
    sequential = rg.inaction_regret(m, rg.action_pattern(n, delta, "sequential"), default=noop)
    d = Fraction(str(delta))
    # worst case: (1 - fraction of steps the agent acts) * (r* - r_beta), r* = 1, r_beta = 0
    assert parallel == pytest.approx(float(1 - min(1, 1 / d)), abs=1e-9)      # 0 for delta <= 1
    assert sequential == pytest.approx(float(1 - min(1, 1 / (n * d))), abs=1e-9)
    assert parallel <= sequential + 1e-12


def test_inaction_every_k_steps_closed_form():
    m = rg.inaction_model(4, 0.3)
    for k in range(1, 5):  # (1 - 1/k)(r* - r_beta) with the no-op as default
        assert rg.inaction_regret(m, k, default=4) == pytest.approx(1 - 1 / k, abs=1e-9)


def test_inaction_with_repeat_is_milder_on_a_sticky_world():
    m = rg.inaction_model(3, 0.5)
    pattern = (True, False)
    assert 0 < rg.inaction_regret(m, pattern, "repeat") < rg.inaction_regret(m, pattern, 3)


def test_action_pattern_matches_dag_throughput():
    for n, delta, mode in [(3, 1.5, "parallel"), (2, 1.5, "sequential"), (4, 0.5, "parallel"), (3, 2, "sequential")]:
        pattern = rg.action_pattern(n, delta, mode)
        dag = minirt.PipelineDAG(n, delta=delta, mode=mode)
        assert Fraction(sum(pattern), len(pattern)) == dag.actions_per_step


# ------------------------------------------------------------------ learning
def test_q_learning_is_reproducible_and_augmentation_learns_better():
    m = rg.action_chain(3, 0.8)
    a = rg.q_learning(m, 2, True, 6000, seed=4, eval_every=2000)
    b = rg.q_learning(m, 2, True, 6000, seed=4, eval_every=2000)
    np.testing.assert_array_equal(a[1], b[1])
    _, plain = rg.q_learning(m, 2, False, 6000, seed=4, eval_every=2000)
    best_without = rg.memoryless_best(m, 2)[0]
    assert a[1][-1] > best_without >= plain.max() - 1e-9


# ------------------------------------------------------------------ validation
@pytest.mark.parametrize("P,R,start,word", [
    (np.ones((2, 2)), np.zeros((2, 2)), None, "shape"),
    (np.ones((2, 1, 3)) / 3, np.zeros((2, 1)), None, "shape"),
    (np.full((2, 1, 2), 0.5), np.zeros((2, 2)), None, "R must"),
    (np.array([[[1.5, -0.5]], [[0.5, 0.5]]]), np.zeros((2, 1)), None, "probabilities"),
    (np.array([[[0.5, 0.4]], [[0.5, 0.5]]]), np.zeros((2, 1)), None, "sum to 1"),
    (np.full((2, 1, 2), 0.5), np.array([[np.inf], [0]]), None, "finite"),
    (np.full((2, 1, 2), 0.5), np.zeros((2, 1)), [0.7, 0.7], "start"),
])
def test_tabular_mdp_validation(P, R, start, word):
    with pytest.raises(ValueError, match=word):
        rg.TabularMDP(P, R, start)


def test_other_validation():
    with pytest.raises(ValueError, match=r"1,048,576 states"):
        rg.DelayedMDP(rg.sticky_guessing(4, 0.5), 9, max_states=10 ** 6)
    with pytest.raises(ValueError, match="delay"):
        rg.DelayedMDP(rg.sticky_guessing(4, 0.5), -1)
    with pytest.raises(ValueError, match="max_policies"):
        rg.memoryless_best(rg.action_chain(4), 1)
    with pytest.raises(ValueError, match="p must"):
        rg.sticky_guessing(3, 1.5)
    with pytest.raises(ValueError, match="num_states"):
        rg.sticky_guessing(1, 0.5)
    with pytest.raises(ValueError, match="target_stay"):
        rg.action_chain(3, -0.1)
    with pytest.raises(ValueError, match="pattern"):
        rg.inaction_regret(rg.inaction_model(), ())
    with pytest.raises(ValueError, match="default"):
        rg.schedule_mdp(rg.inaction_model(), (True, False), default=9)
    with pytest.raises(ValueError, match="behaviour"):
        rg.transition_given_delayed_state(rg.action_chain(), 1, np.ones((9, 2)), False)
    with pytest.raises(ValueError, match="horizon"):
        rg.solve_finite(rg.action_chain(), -1)


def test_two_lag_gain_by_hand_and_against_the_memoryless_values():
    mdp = rg.sticky_guessing(3, 0.8)
    follow_last = np.tile(np.arange(3)[:, None], (1, 3))     # name s_(t-1)
    follow_older = np.tile(np.arange(3)[None, :], (3, 1))    # name s_(t-2)
    # naming the state k steps back scores P(s_t = s_(t-k)): 0.8 + 0.2/3 one step back, then
    # 0.8^2 + (1 - 0.8^2)/3 two steps back
    assert rg.two_lag_gain(mdp, follow_last) == pytest.approx(0.8 + 0.2 / 3)
    assert rg.two_lag_gain(mdp, follow_older) == pytest.approx(0.64 + 0.36 / 3)
    assert rg.two_lag_gain(mdp, follow_last) == pytest.approx(rg.random_delay_gain(mdp, {1: 1}))
    assert rg.two_lag_gain(mdp, np.zeros((3, 3), int)) == pytest.approx(1 / 3)
    for bad in (np.zeros((2, 3), int), np.full((3, 3), 3), np.zeros((3, 3))):
        with pytest.raises(ValueError, match="table must be"):
            rg.two_lag_gain(mdp, bad)
    with pytest.raises(ValueError, match="do not move"):
        rg.two_lag_gain(rg.action_chain(3), np.zeros((9, 9), int))
