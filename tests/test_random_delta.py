"""Random execution time (minirt.timing.RandomDelta): tick lengths drawn per tick, lags and ages as
distributions, exact regrets on action-independent toys, and the env that repeats actions a random
number of times. Checked against cases solved by hand, the fixed-delta DAG, and simulation."""

import math
from fractions import Fraction as F

import numpy as np
import pytest

import minirt
from minirt import regret
from minirt.timing import RandomDelta, convolve


def binomial(n, k, q):
    return math.comb(n, k) * q**k * (1 - q) ** (n - k)


@pytest.mark.parametrize("probs, word", [
    ({}, "non-empty"), ({1: 0.5, 2: 0.4}, "sum to 1"), ({0: 1}, "integers in 1.."), ({1.5: 1}, "integers in 1.."),
    ({1: -0.5, 2: 1.5}, "probs[1]"), ({True: 1}, "integers"), ({1: "x"}, "probs[1]"), ([1, 2], "mapping"),
])
def test_bad_distributions_are_refused_by_name(probs, word):
    with pytest.raises(ValueError, match="probs") as err:
        RandomDelta(probs)
    assert word in str(err.value)


def test_parse_reads_steps_and_probabilities():
    assert RandomDelta.parse("1:0.9, 2:0.1") == RandomDelta({1: F(9, 10), 2: F(1, 10)})
    assert RandomDelta.parse("2:1") == RandomDelta({2: 1})
    with pytest.raises(ValueError, match="'1:0.9,2:0.1'"):
        RandomDelta.parse("1-0.9")


def test_missed_ticks_by_hand():
    """A tick of 1 step, or 2 with probability q: a path of L ticks lags L + Binomial(L, q) steps; the
    action in force was applied 1 step ago with probability q / (1 + q) (a 2-step tick covers two
    steps of every 1 + q on average)."""
    q = F(1, 4)
    d = RandomDelta({1: 1 - q, 2: q})
    assert d.mean == 1 + q and d.variance == q * (1 - q)
    for L in range(1, 6):
        assert d.lag(L) == {L + k: binomial(L, k, q) for k in range(L + 1)}
    assert d.hold() == {0: 1 / (1 + q), 1: q / (1 + q)}
    assert d.age(3) == convolve(d.lag(3), d.hold())
    assert sum(d.age(3).values()) == 1
    assert RandomDelta({2: 1}).hold() == {0: F(1, 2), 1: F(1, 2)}


def test_a_fixed_delta_agrees_with_the_dag_at_every_step():
    """RandomDelta({delta: 1}) is the fixed integer delta: the lag where the action is applied, and the
    age of the action in force over a period of the DAG's timeline (the default policy holding it)."""
    for n, delta, skip in [(3, 2, "none"), (4, 3, "proj-to-action"), (2, 1, "none"), (5, 2, "proj-to-action-res")]:
        dag = minirt.PipelineDAG(n, skip=skip, delta=delta)
        fixed = RandomDelta({delta: 1})
        spans = dag.tick_spans()
        assert {next(iter(fixed.lag(k))) for k in spans} == set(dag.observation_lags())
        assert dag.random_lags(fixed) == {k: {k * delta: 1} for k in spans}
        rows = dag.timeline()
        period = rows[-delta:]  # one tick of steady state
        freshest = min(spans)
        ages = []
        for row in period:
            last = max((r for r in rows if r.actor == "agent" and r.step <= row.step), key=lambda r: r.step)
            ages.append(row.step - last.step + min(last.lags))
        assert {a: F(ages.count(a), delta) for a in set(ages)} == fixed.age(freshest)


def test_the_age_matches_a_simulated_pipeline():
    """Tick lengths drawn at random, the action of tick tau applied when it ends and held until the
    next one: the age of the input behind the action in force, over 200,000 steps, within 4 standard
    errors of :meth:`RandomDelta.age` for every value."""
    d = RandomDelta({1: 0.5, 2: 0.3, 4: 0.2})
    rng = np.random.default_rng(0)
    lengths = d.sample(rng, size=120_000)
    starts = np.concatenate([[0], np.cumsum(lengths)])  # tick tau runs over [starts[tau], starts[tau+1])
    ticks = 3
    steps = np.arange(starts[10], starts[-2])
    current = np.searchsorted(starts, steps, side="right") - 1   # the tick computing at each step
    applied = current - 1                                        # the last tick that has ended
    ages = steps - starts[applied - ticks + 1]
    exact = d.age(ticks)
    n = len(ages)
    for value, p in exact.items():
        p = float(p)
        got = np.mean(ages == value)
        assert abs(got - p) < 4 * math.sqrt(p * (1 - p) / n) + 1e-12, (value, got, p)
    assert set(np.unique(ages)) <= set(exact)


def test_random_delay_gain_by_hand():
    flip = regret.TabularMDP(P=[[[0, 1]] * 2, [[1, 0]] * 2], R=[[1, 0], [0, 1]])  # the state flips each step
    # age 1: the state is the other one; age 2: the same one. Not told the age, every action is right
    # half the time; told it, always.
    ages = {1: 0.5, 2: 0.5}
    assert regret.random_delay_gain(flip, ages) == pytest.approx(0.5)
    assert regret.random_delay_gain(flip, ages, knows_age=True) == pytest.approx(1.0)
    K, p = 3, 0.8  # sticky guessing: guess the observed state, right with probability p^k + (1 - p^k) / K
    sticky = regret.sticky_guessing(K, p)
    d = RandomDelta({1: 0.7, 3: 0.3})
    for skip, ticks in [("none", 4), ("proj-to-action", 1)]:
        age = regret.age_distribution(4, d, skip)
        assert age == d.age(ticks)
        expected = sum(float(w) * (p**k + (1 - p**k) / K) for k, w in age.items())
        assert regret.random_delay_gain(sticky, age) == pytest.approx(expected, abs=1e-10)
        assert regret.random_delay_gain(sticky, age, knows_age=True) == pytest.approx(expected, abs=1e-10)
        assert regret.actor_regret(sticky, 4, d, skip=skip) == pytest.approx(1 - expected, abs=1e-10)


def test_a_single_age_is_the_fixed_delay_optimum():
    rng = np.random.default_rng(1)
    rows = rng.dirichlet(np.ones(4), size=4)
    mdp = regret.TabularMDP(np.repeat(rows[:, None, :], 3, axis=1), rng.uniform(size=(4, 3)))
    for d in range(5):
        fixed = regret.deterministic_memoryless_best(mdp, d)[0]
        assert regret.random_delay_gain(mdp, {d: 1}) == pytest.approx(fixed, abs=1e-10)
        assert regret.random_delay_gain(mdp, {d: 1}, knows_age=True) == pytest.approx(fixed, abs=1e-10)
    sticky = regret.sticky_guessing(3, 0.7)
    for n, skip in [(3, "none"), (3, "proj-to-action")]:
        assert regret.actor_regret(sticky, n, RandomDelta({1: 1}), skip=skip) == pytest.approx(
            regret.actor_regret(sticky, n, 1, skip=skip), abs=1e-10)


def test_random_delay_refusals():
    chain = regret.action_chain(3)
    with pytest.raises(ValueError, match="action_independent"):
        regret.random_delay_gain(chain, {1: 1.0})
    sticky = regret.sticky_guessing(3, 0.5)
    with pytest.raises(ValueError, match="sum to 1"):
        regret.random_delay_gain(sticky, {1: 0.5})
    with pytest.raises(ValueError, match="ages"):
        regret.random_delay_gain(sticky, RandomDelta({1: 1}))
    with pytest.raises(ValueError, match="augment_actions=False"):
        regret.actor_gain(sticky, 3, RandomDelta({1: 1}), skip="proj-to-action", augment_actions=True)
    with pytest.raises(ValueError, match="layers_per_tick=1"):
        minirt.PipelineDAG(4, layers_per_tick=2).random_lags({1: 1})


def test_the_env_repeats_each_action_a_random_number_of_steps():
    d = RandomDelta({1: 0.5, 3: 0.5})

    def steps_taken(seed):
        env = minirt.make_env("CartPole-v1", repeats=d, seed=seed)
        out = []
        for _ in range(60):
            obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
            out.append((info["tick_steps"], reward, info["env_steps"]))
            if terminated or truncated:
                env.reset()
        return out

    first = steps_taken(0)
    assert first == steps_taken(0) and first != steps_taken(1)  # seeded
    lengths = [k for k, _, _ in first]
    assert set(lengths) == {1, 3}
    counts = [b - a for (_, _, a), (_, _, b) in zip([(0, 0, 0)] + first, first)]
    rewards = [r for _, r, _ in first]
    assert counts == rewards  # CartPole pays 1 per env step: the reward is summed over the repeat
    assert all(c <= k for c, (k, _, _) in zip(counts, first))  # fewer only where the episode ended
    venv = minirt.make_vec_env("CartPole-v1", 2, repeats={1: 0.5, 3: 0.5})
    assert venv.step(np.array([0, 1]))[4]["tick_steps"].shape == (2,)


def test_a_run_with_a_random_delta_resumes_exactly(tmp_path):
    import csv

    from minirt.rl import ppo

    cfg = dict(env_id="CartPole-v1", total_steps=4 * 32, num_envs=4, num_steps=8, num_minibatches=2,
               update_epochs=1, hidden=8, checkpoint_every=1, delta="1:0.6,3:0.4", mlp_layers=2)
    ppo.train(ppo.PPOConfig(**cfg), out=tmp_path / "full", progress=False)
    ppo.train(ppo.PPOConfig(**cfg), out=tmp_path / "cut", progress=False, stop_after=2)
    ppo.train(ppo.PPOConfig(**cfg), out=tmp_path / "cut", progress=False, resume=True)

    def rows(run):
        with open(tmp_path / run / "metrics.csv") as f:
            return [{k: v for k, v in r.items() if k != "steps_per_sec"} for r in csv.DictReader(f)]

    full = rows("full")
    assert rows("cut") == full
    # a tick of 1 or 3 steps, 1.8 on average: env steps per agent step well above 1
    assert 1.3 < int(full[-1]["env_steps"]) / int(full[-1]["agent_steps"]) < 2.3
    with pytest.raises(ValueError, match="sequential agent needs a fixed integer delta"):
        ppo.PPOConfig(**{**cfg, "agent": "sequential"})
    with pytest.raises(ValueError, match="probs must sum to 1"):
        ppo.PPOConfig(**{**cfg, "delta": "1:0.6,3:0.3"})


def test_tick_lengths_of_every_runnable_delta():
    from minirt.timing import tick_lengths

    assert tick_lengths("2") == RandomDelta({2: 1}) and tick_lengths(3) == RandomDelta({3: 1})
    assert tick_lengths("1/2") == RandomDelta({1: 1})  # two layers share a one-step tick
    assert tick_lengths("1:1/2,3:1/2") == RandomDelta({1: F(1, 2), 3: F(1, 2)})
    with pytest.raises(ValueError, match="delta"):
        tick_lengths("3/2")


def test_the_age_behind_each_agents_action():
    # pipelined, delta 2, 3 layers: the input is 6 steps old when it acts, 7 the step after
    assert regret.age_distribution(3, 2) == {6: F(1, 2), 7: F(1, 2)}
    # instantaneous: no lag, only the hold of a 2-step tick
    assert regret.age_distribution(3, 2, agent_name="instantaneous") == {0: F(1, 2), 1: F(1, 2)}
    # sequential: one tick of N delta = 6 steps, the action held for all of it, with skips or without
    expected = {k: F(1, 6) for k in range(6, 12)}
    for skip in ("none", "proj-to-action"):
        assert regret.age_distribution(3, 2, skip, "sequential") == expected
    with pytest.warns(DeprecationWarning, match="agent_name"):
        assert regret.age_distribution(3, 2, agent="instantaneous") == {0: F(1, 2), 1: F(1, 2)}
    with pytest.raises(ValueError, match="agent_name or agent, not both"):
        regret.age_distribution(3, 2, agent_name="pipelined", agent="instantaneous")
    with pytest.raises(ValueError, match="agent_name must be"):
        regret.age_distribution(3, 2, agent_name="fast")
    with pytest.raises(ValueError, match="integer delta"):
        regret.age_distribution(3, "1/2", agent_name="sequential")
