import numpy as np
import pytest

import minirt
from minirt.envs import LastActionObservation
from minirt.timing import env_repeats, layers_per_tick


def run_episode(env, actions, limit=2000):
    """Step with the given action function; return (agent steps, summed rewards, final info)."""
    steps, total = 0, 0.0
    while steps < limit:
        _, r, term, trunc, info = env.step(actions(steps))
        steps += 1
        total += float(r)
        if term or trunc:
            return steps, total, info
    raise AssertionError("episode did not end")


@pytest.mark.parametrize("env_id,kwargs,shape", [
    ("MinAtar/Breakout-v0", dict(num_last_actions=1), (10, 10, 4 + 6)),
    ("MiniGrid-Empty-Random-5x5-v0", dict(num_frames=4, num_last_actions=1), (56, 56, 3 * 4 + 7)),
    ("Hopper-v4", dict(num_last_actions=2, num_frames=2), (11 * 2 + 3 * 2,)),
])
def test_each_family_with_delta_two(env_id, kwargs, shape):
    env = minirt.make_env(env_id, repeats=2, seed=0, **kwargs)
    obs, _ = env.reset(seed=1)
    assert obs.shape == shape and env.observation_space.shape == shape
    assert env.observation_space.contains(obs)
    agent_steps, total, info = run_episode(env, lambda t: env.action_space.sample())
    true_steps = int(info["episode"]["l"])
    assert info["env_steps"] == true_steps  # the running total, from the first reset on
    # each agent action runs for 2 env steps, except possibly the one that ends the episode
    assert true_steps in (2 * agent_steps - 1, 2 * agent_steps)
    assert float(info["episode"]["r"]) == pytest.approx(total)


def test_delta_two_repeats_the_action_in_the_base_env():
    env = minirt.make_env("MinAtar/Breakout-v0", repeats=2, seed=0)
    base_steps = []
    inner = env.unwrapped
    original = inner.step
    inner.step = lambda a: (base_steps.append(int(a)), original(a))[1]
    env.reset(seed=0)
    env.step(3)
    env.step(1)
    assert base_steps == [3, 3, 1, 1]


def test_returns_match_an_undelayed_replay():
    """The delta=2 env with actions a0, a1, ... equals the plain env with a0, a0, a1, a1, ..."""
    slow = minirt.make_env("MinAtar/Breakout-v0", repeats=2, sticky_action_prob=0.0)
    fast = minirt.make_env("MinAtar/Breakout-v0", repeats=1, sticky_action_prob=0.0)
    slow.reset(seed=3)
    fast.reset(seed=3)
    rng = np.random.default_rng(0)
    actions = rng.integers(0, 6, size=400)
    steps, total, info = run_episode(slow, lambda t: actions[t])
    fast_total, fast_steps = 0.0, 0
    for a in np.repeat(actions, 2):
        _, r, term, trunc, finfo = fast.step(a)
        fast_total += r
        fast_steps += 1
        if term or trunc:
            break
    assert info["episode"]["l"] == finfo["episode"]["l"] == fast_steps
    assert total == fast_total == info["episode"]["r"]


def test_last_action_one_hot_vector_and_image():
    env = minirt.make_env("MinAtar/Breakout-v0", num_last_actions=2, seed=0)
    obs, _ = env.reset(seed=0)
    assert obs.dtype == np.bool_ and not obs[..., 4:].any()
    obs, *_ = env.step(5)
    obs, *_ = env.step(2)
    extra = obs[..., 4:]
    assert extra.shape == (10, 10, 12)
    assert np.array_equal(extra[0, 0], np.eye(6, dtype=bool)[[5, 2]].reshape(-1))
    assert (extra == extra[:1, :1]).all()  # tiled over H x W
    env.reset()
    obs, *_ = env.step(0)
    assert np.array_equal(obs[0, 0, 4:], np.r_[np.zeros(6, bool), np.eye(6, dtype=bool)[0]])  # reset cleared
    hop = minirt.make_env("Hopper-v5", num_last_actions=1, seed=0)
    hop.reset(seed=0)
    obs, *_ = hop.step(np.array([0.5, -0.25, 1.0], np.float32))
    assert obs.dtype == np.float32 and np.allclose(obs[-3:], [0.5, -0.25, 1.0])


def test_uint8_images_get_255_for_the_last_action():
    env = minirt.make_env("MiniGrid-DoorKey-5x5-v0", num_last_actions=1, seed=0)
    env.reset(seed=0)
    obs, *_ = env.step(2)
    assert obs.dtype == np.uint8 and list(obs[3, 3, 3:]) == [0, 0, 255, 0, 0, 0, 0]


def test_frames_are_stacked_in_channels_newest_last():
    env = minirt.make_env("MinAtar/Breakout-v0", num_frames=3, seed=0)
    first, _ = env.reset(seed=0)
    assert first.shape == (10, 10, 12)
    assert not first[..., :8].any() and first[..., 8:].any()  # zero padding before the first frame
    second, *_ = env.step(0)
    assert np.array_equal(second[..., 4:8], first[..., 8:])


def test_vector_env_and_seeding_reproduce():
    a = minirt.make_vec_env("MinAtar/Breakout-v0", 3, repeats=2, num_last_actions=1, seed=5)
    b = minirt.make_vec_env("MinAtar/Breakout-v0", 3, repeats=2, num_last_actions=1, seed=5)
    assert a.observation_space.shape == (3, 10, 10, 10)
    for _ in range(20):
        acts = np.array([1, 2, 3])
        oa, ra, *_ = a.step(acts)
        ob, rb, *_ = b.step(acts)
        assert np.array_equal(oa, ob) and np.array_equal(ra, rb)


def test_minatar_v1_has_the_minimal_action_set():
    v0, v1 = minirt.make_env("MinAtar/Breakout-v0"), minirt.make_env("MinAtar/Breakout-v1")
    assert v0.action_space.n == 6 and v1.action_space.n < 6


def test_delta_helpers():
    assert env_repeats(2) == 2 and env_repeats(0.5) == 1 and env_repeats("1/3") == 1
    assert layers_per_tick(0.25) == 4 and layers_per_tick(3) == 1


@pytest.mark.parametrize("kwargs,word", [
    (dict(env_id="NoSuchEnv-v0"), "env_id"),
    (dict(env_id=""), "env_id"),
    (dict(env_id="MinAtar/NoSuchGame-v0"), "env_id"),
    (dict(env_id="Hopper-v4", delta=0), "delta"),
    (dict(env_id="Hopper-v4", delta=-2), "delta"),
    (dict(env_id="Hopper-v4", delta=1.5), "delta"),
    (dict(env_id="Hopper-v4", delta=0.4), "delta"),
    (dict(env_id="Hopper-v4", repeats=0), "repeats"),
    (dict(env_id="Hopper-v4", repeats=1.5), "repeats"),
    (dict(env_id="Hopper-v4", repeats="2"), "repeats"),
    (dict(env_id="Hopper-v4", repeats=True), "repeats"),
    (dict(env_id="Hopper-v4", repeats=10**6), "at most 1000"),
    (dict(env_id="Hopper-v4", repeats={1: 0.5}), "sum to 1"),
    (dict(env_id="Hopper-v4", repeats=2, delta=2), "repeats or delta"),
    (dict(env_id="Hopper-v4", repeats=1, delta=2), "repeats or delta"),
    (dict(env_id="Hopper-v4", num_last_actions=-1), "num_last_actions"),
    (dict(env_id="Hopper-v4", num_frames=0), "num_frames"),
    (dict(env_id="Hopper-v4", seed=-1), "seed"),
])
def test_bad_input(kwargs, word):
    with pytest.raises(ValueError, match=word):
        minirt.make_env(**kwargs)


def test_the_older_keyword_delta_still_makes_the_env_with_a_warning():
    with pytest.warns(DeprecationWarning, match="repeats=2"):
        env = minirt.make_env("CartPole-v1", delta=2)
    assert env.get_wrapper_attr("num_repeats") == 2
    with pytest.warns(DeprecationWarning, match="repeats=1"):
        venv = minirt.make_vec_env("CartPole-v1", 2, delta="1/2")  # two layers a one-step tick: no repeat
    from gymnasium.wrappers import RepeatAction

    assert not any(isinstance(w, RepeatAction) for w in _wrappers(venv.envs[0]))


def _wrappers(env):
    while hasattr(env, "env"):
        yield env
        env = env.env


def test_bad_vector_input():
    with pytest.raises(ValueError, match="num_envs"):
        minirt.make_vec_env("Hopper-v4", 0)


def test_last_action_wrapper_refuses_continuous_actions_on_images():
    import gymnasium as gym
    from gymnasium import spaces

    class ImageBox(gym.Env):
        observation_space = spaces.Box(0, 255, (4, 4, 3), np.uint8)
        action_space = spaces.Box(-1, 1, (2,), np.float32)

    with pytest.raises(ValueError, match="discrete"):
        LastActionObservation(ImageBox(), 1)


def test_the_toy_models_as_envs():
    import numpy as np

    import minirt
    from minirt import regret
    from minirt.envs import TabularEnv

    env = minirt.make_env("minirt/StickyGuessing-v0", seed=0)
    obs, info = env.reset(seed=0)
    assert obs.shape == (3,) and obs.dtype == np.float32 and obs.sum() == 1 and env.action_space.n == 3
    stays, total, steps = 0, 0.0, 0
    while True:  # naming the state just seen earns 1 at every step, without delay
        state = int(obs.argmax())
        obs, reward, terminated, truncated, info = env.step(state)
        total, steps, stays = total + reward, steps + 1, stays + (int(obs.argmax()) == state)
        if terminated or truncated:
            break
    assert (total, steps, terminated, truncated) == (2000.0, 2000, False, True)
    # the chain stays with probability 0.8 + 0.2 / 3 (within 4 standard errors over 2000 steps)
    p = 0.8 + 0.2 / 3
    assert abs(stays / steps - p) < 4 * np.sqrt(p * (1 - p) / steps)
    chain = minirt.make_env("minirt/ActionChain-v0")
    assert chain.observation_space.shape == (9,) and chain.action_space.n == 2
    mdp = regret.inaction_model(3, 0.5)
    direct = TabularEnv(mdp, episode_steps=7)
    direct.reset(seed=1)
    assert [direct.step(3)[1] for _ in range(7)] == [0.0] * 7  # the no-op never earns
    for bad, word in [(dict(model="bogus"), "model must be"), (dict(model=mdp, p=0.5), "model_kwargs"),
                      (dict(model="sticky_guessing", num_states=3, p=0.5, episode_steps=0), "episode_steps")]:
        with pytest.raises(ValueError, match=word):
            TabularEnv(**bad)
