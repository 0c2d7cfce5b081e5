"""Delayed environments: the paper's MuJoCo, MinAtar and MiniGrid set-ups in one call.

``make_env(env_id, repeats, num_last_actions, num_frames)`` stacks small gymnasium wrappers,
innermost first:

1. the base environment (MiniGrid: the paper's 56x56x3 RGB partial view);
2. with ``check_finite=True`` (a debug check), :class:`FiniteCheck`: a NaN or infinite observation
   or reward is refused where it appears, instead of flowing into the networks;
3. ``RecordEpisodeStatistics``: episode return and length in *true* env steps, and
   :class:`EnvStepCounter`: the running total of env steps in ``info["env_steps"]``;
4. ``repeats`` > 1: ``RepeatAction(repeats)``; the default policy repeats the agent's
   action for that many env steps, rewards summed (paper section 3.1); random tick lengths
   (:class:`minirt.timing.RandomDelta`): :class:`RandomRepeatAction`, each action repeated for a
   random number of steps;
5. ``FrameStackObservation(num_frames)``, frames merged into the channel (or feature) axis;
6. :class:`LastActionObservation` (num_last_actions): the agent's last k actions.

The env knows nothing of layers: ``repeats`` is how many env steps one tick of the net lasts,
:attr:`minirt.timing.Timing.env_repeats` of the run's timing. A pipelined net at an integer δ
repeats δ (``Timing.pipelined(2, N).env_repeats == 2``); at δ = 1/m it computes m layers per env
step and repeats 1 (build the net with ``layers_per_tick=m``); a sequential one repeats N δ. Other
values of δ (1.5, 0.4) are valid for :class:`minirt.PipelineDAG` but no env can realise them.
"""

from __future__ import annotations

import functools
import numbers
import re
import warnings

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.wrappers import (FrameStackObservation, RecordEpisodeStatistics, RepeatAction,
                                TransformObservation)

from .checks import check_positive_int, shown
from .plain import ABSENT, from_plain, settable, to_plain
from .timing import MAX_TICK_STEPS, RandomDelta, Timing, random_delta

__all__ = ["make_env", "make_vec_env", "LastActionObservation", "EnvStepCounter", "FiniteCheck", "RandomRepeatAction",
           "TabularEnv", "TOY_ENVS", "toy_model", "env_family", "env_snapshot", "restore_env"]


def env_family(env_id: str) -> str:
    """``"minatar"``, ``"minigrid"``, ``"mujoco"`` or ``"gymnasium"`` (any other registered id); an id
    that is not registered (a typo, a missing version) is refused, naming the nearest ids."""
    if not isinstance(env_id, str) or not env_id:
        raise ValueError(f"env_id must be a non-empty string; got {shown(env_id)}")
    _register_families()
    if env_id not in gym.registry:
        versions = sorted(k for k in gym.registry if k.rsplit("-v", 1)[0] == env_id)
        if versions:
            raise ValueError(f"env_id needs its version, e.g. {', '.join(versions)}; got {shown(env_id)} "
                             "(gymnasium would pick the newest version with a warning)")
        import difflib

        near = difflib.get_close_matches(env_id, list(gym.registry), n=3, cutoff=0.75)
        hint = (f"did you mean {' or '.join(map(repr, near))}?" if near else
                "use a MuJoCo id (e.g. 'Hopper-v4'), 'MinAtar/<Game>-v0' or '-v1', a 'MiniGrid-...' id, or "
                "another gymnasium id")
        raise ValueError(f"env_id {shown(env_id)} is not a registered environment; {hint}")
    if env_id.startswith("MinAtar/"):
        return "minatar"
    if env_id.startswith(("MiniGrid-", "BabyAI-")):
        return "minigrid"
    entry = str(gym.registry[env_id].entry_point)
    return "mujoco" if "mujoco" in entry else "gymnasium"


_registered = False


def _register_families() -> None:
    global _registered
    if _registered:
        return
    import minatar.gym
    import minigrid  # noqa: F401  (registers the MiniGrid ids)

    minatar.gym.register_envs()
    for env_id, kwargs in TOY_ENVS.items():
        if env_id not in gym.registry:
            gym.register(env_id, entry_point="minirt.envs:TabularEnv", kwargs=kwargs)
    _registered = True


TOY_ENVS = {
    "minirt/StickyGuessing-v0": dict(model="sticky_guessing", num_states=3, p=0.8, episode_steps=2000),
    "minirt/ActionChain-v0": dict(model="action_chain", num_cells=3, target_stay=0.8, episode_steps=2000),
}
"""The gymnasium ids of minirt's toy models (:mod:`minirt.regret`), for learning where the exact
delay regrets are known: keyword arguments of :class:`TabularEnv`. Episodes are long (2000 steps)
so that the first steps of each, where a pipeline still holds its reset, weigh little against
the steady state the exact values describe."""


def toy_model(env_id: str):
    """The :class:`minirt.regret.TabularMDP` behind a toy env id of :data:`TOY_ENVS`."""
    if env_id not in TOY_ENVS:
        raise ValueError(f"env_id must be one of the toy ids {sorted(TOY_ENVS)}; got {shown(env_id)}")
    return TabularEnv(**TOY_ENVS[env_id]).mdp


class TabularEnv(gym.Env):
    """A :class:`minirt.regret.TabularMDP` as a gymnasium env: the state one-hot (``(S,)`` float32),
    actions ``Discrete(A)``, reward ``R[s, a]``, the next state drawn from ``P[s, a]``; episodes
    start from the model's start distribution and are truncated after ``episode_steps`` steps.

    Args:
        model: the MDP, or the name of a toy of :mod:`minirt.regret` (``"sticky_guessing"``,
            ``"action_chain"``), built with ``**model_kwargs``.
        episode_steps: env steps per episode (the average reward per step is the return over it).
    """

    metadata = {"render_modes": []}

    def __init__(self, model="sticky_guessing", episode_steps: int = 500, **model_kwargs):
        from . import regret

        toys = {"sticky_guessing": regret.sticky_guessing, "action_chain": regret.action_chain}
        if isinstance(model, str):
            if model not in toys:
                raise ValueError(f"model must be a TabularMDP or one of {sorted(toys)}; got {model!r}")
            model = toys[model](**model_kwargs)
        elif model_kwargs:
            raise ValueError(f"model_kwargs apply to a toy's name only; got {sorted(model_kwargs)}")
        if not isinstance(model, regret.TabularMDP):
            raise ValueError(f"model must be a TabularMDP or a toy's name; got {type(model).__name__}")
        self.mdp = model
        self.episode_steps = check_positive_int("episode_steps", episode_steps)
        S, A = model.num_states, model.num_actions
        self.observation_space = spaces.Box(0.0, 1.0, (S,), np.float32)
        self.action_space = spaces.Discrete(A)
        self.state, self.t = 0, 0

    def _obs(self):
        obs = np.zeros(self.mdp.num_states, np.float32)
        obs[self.state] = 1.0
        return obs

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.state = int(self.np_random.choice(self.mdp.num_states, p=self.mdp.start))
        self.t = 0
        return self._obs(), {"state": self.state}

    def step(self, action):
        a = int(action)
        reward = float(self.mdp.R[self.state, a])
        self.state = int(self.np_random.choice(self.mdp.num_states, p=self.mdp.P[self.state, a]))
        self.t += 1
        return self._obs(), reward, False, self.t >= self.episode_steps, {"state": self.state}


class LastActionObservation(gym.ObservationWrapper):
    """Append the agent's last ``num_actions`` actions to the observation (zeros after reset).

    Discrete actions are one-hot encoded. Vector observations get them concatenated (the
    result is float32); image observations ``(H, W, C)`` get them tiled over H x W as extra
    channels, in the observation's own units (True for bool, 255 for uint8, 1 for floats),
    so that a network scales both alike. Most recent action last.
    """

    def __init__(self, env: gym.Env, num_actions: int = 1):
        super().__init__(env)
        self.num_actions = check_positive_int("num_last_actions", num_actions)
        act = env.action_space
        if isinstance(act, spaces.Discrete):
            self._width = int(act.n)
            self._discrete = True
        elif isinstance(act, spaces.Box) and len(act.shape) == 1:
            self._width = int(act.shape[0])
            self._discrete = False
        else:
            raise ValueError(f"last-action augmentation needs a Discrete or 1-D Box action space; got {act}")
        obs = env.observation_space
        if not isinstance(obs, spaces.Box) or len(obs.shape) not in (1, 3):
            raise ValueError(f"last-action augmentation needs a 1-D or (H, W, C) Box observation; got {obs}")
        self._image = len(obs.shape) == 3
        extra = self.num_actions * self._width
        if self._image:
            if not self._discrete:
                raise ValueError("last-action augmentation of image observations needs discrete actions")
            h, w, c = obs.shape
            self._on = True if obs.dtype == np.bool_ else (255 if obs.dtype == np.uint8 else 1.0)
            low = np.concatenate([obs.low, np.zeros((h, w, extra), obs.dtype)], axis=-1)
            high = np.concatenate([obs.high, np.full((h, w, extra), self._on, obs.dtype)], axis=-1)
            self.observation_space = spaces.Box(low, high, dtype=obs.dtype)
        else:
            a_low = np.zeros(extra) if self._discrete else np.tile(act.low, self.num_actions)
            a_high = np.ones(extra) if self._discrete else np.tile(act.high, self.num_actions)
            self.observation_space = spaces.Box(np.concatenate([obs.low, a_low]).astype(np.float32),
                                                np.concatenate([obs.high, a_high]).astype(np.float32),
                                                dtype=np.float32)
        self._history = np.zeros((self.num_actions, self._width), np.float32)

    def reset(self, **kwargs):
        self._history[:] = 0
        return super().reset(**kwargs)

    def step(self, action):
        self._history = np.roll(self._history, -1, axis=0)
        if self._discrete:
            self._history[-1] = 0
            self._history[-1, int(action)] = 1
        else:
            self._history[-1] = np.asarray(action, np.float32)
        return super().step(action)

    def observation(self, observation):
        flat = self._history.reshape(-1)
        if not self._image:
            return np.concatenate([np.asarray(observation, np.float32).reshape(-1), flat])
        h, w, _ = observation.shape
        dtype = self.observation_space.dtype
        tiles = np.broadcast_to((flat > 0) * np.asarray(self._on, dtype), (h, w, flat.size)).astype(dtype)
        return np.concatenate([observation, tiles], axis=-1)


class EnvStepCounter(gym.Wrapper):
    """Count the base environment's steps: ``info["env_steps"]`` is the running total since the
    wrapper was made (resets do not restart it). Sits inside ``RepeatAction``, so an agent step
    of delta env steps adds delta (or fewer, when the episode ends inside the repeat)."""

    def __init__(self, env: gym.Env):
        super().__init__(env)
        self.env_steps = 0

    def reset(self, **kwargs):
        obs, info = self.env.reset(**kwargs)
        return obs, {**info, "env_steps": self.env_steps}

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        self.env_steps += 1
        return obs, reward, terminated, truncated, {**info, "env_steps": self.env_steps}


class RandomRepeatAction(gym.Wrapper):
    """Repeat each action for a random number of env steps, drawn from ``delta`` (a
    :class:`minirt.timing.RandomDelta`) for every agent step: a pipelined net whose ticks take a
    random time, the default policy repeating the last action while the next one is late. Rewards
    are summed; an episode that ends inside a repeat ends the step there (as ``RepeatAction``).

    The draws come from the wrapper's own generator, seeded by ``reset(seed=...)`` (a stream apart
    from the env's), so a seeded run repeats. ``info["tick_steps"]`` is the length drawn for the step.
    """

    def __init__(self, env: gym.Env, delta):
        super().__init__(env)
        self.delta = RandomDelta(delta)
        self.tick_rng = np.random.default_rng()

    def reset(self, *, seed=None, options=None):
        if seed is not None:
            self.tick_rng = np.random.default_rng([seed, 0x7E1A])
        return self.env.reset(seed=seed, options=options)

    def step(self, action):
        steps = int(self.delta.sample(self.tick_rng))
        total = 0.0
        for _ in range(steps):
            obs, reward, terminated, truncated, info = self.env.step(action)
            total += float(reward)
            if terminated or truncated:
                break
        return obs, total, terminated, truncated, {**info, "tick_steps": steps}


class FiniteCheck(gym.Wrapper):
    """Refuse an observation or reward that is NaN or infinite (``ValueError``), at the reset or step
    that produced it: a debug check, since such values otherwise flow silently into the networks
    and the losses. Numbers pass through unchanged."""

    def __init__(self, env: gym.Env):
        super().__init__(env)
        self.steps = 0  # steps since the last reset, for the message

    @staticmethod
    def _bad(value) -> str:
        arr = np.asarray(value)
        if not np.issubdtype(arr.dtype, np.number) or np.isfinite(arr).all():
            return ""
        return f"{int(np.isnan(arr).sum())} NaN and {int(np.isinf(arr).sum())} infinite of {arr.size} entries"

    def _check(self, what: str, value) -> None:
        bad = self._bad(value)
        if bad:
            where = "at reset" if self.steps == 0 else f"at step {self.steps} after the reset"
            raise ValueError(f"env {self.spec.id if self.spec else self.env}: the {what} {where} is not finite "
                             f"({bad}); check_finite=True refused it")

    def reset(self, **kwargs):
        self.steps = 0
        obs, info = self.env.reset(**kwargs)
        self._check("observation", obs)
        return obs, info

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        self.steps += 1
        self._check("observation", obs)
        self._check("reward", reward)
        return obs, reward, terminated, truncated, info


def _merge_frames(frames):
    """``(k, ..., C)`` stacked frames -> ``(..., k * C)``, oldest first (a module function: picklable)."""
    frames = np.asarray(frames)
    return np.moveaxis(frames, 0, -2).reshape(*frames.shape[1:-1], -1)


def _frames_to_channels(env: gym.Env, num_frames: int) -> gym.Env:
    """Stack the last ``num_frames`` observations, merged into the last axis."""
    stacked = FrameStackObservation(env, stack_size=num_frames, padding_type="zero")
    space = stacked.observation_space  # (k, *shape)
    new_space = spaces.Box(_merge_frames(space.low), _merge_frames(space.high), dtype=space.dtype)
    return TransformObservation(stacked, _merge_frames, new_space)


def _env_repeats(repeats=None, delta=None):
    """The env steps each action is held, checked: ``repeats`` (an integer >= 1, or random tick lengths:
    a :class:`minirt.timing.RandomDelta` or what it reads, such as ``{1: 0.9, 2: 0.1}``), or, from the
    older keyword ``delta`` (with a ``DeprecationWarning``), what a pipelined net at that δ repeats."""
    if delta is not None:
        if repeats is not None:
            raise ValueError(f"give repeats or delta, not both; got repeats={repeats!r}, delta={delta!r}")
        repeats = Timing.pipelined(delta, 1).env_repeats
        warnings.warn(f"make_env(delta=...) is deprecated: the env takes repeats=, the env steps one tick lasts "
                      f"(minirt.timing.Timing.env_repeats); delta={delta!r} is repeats={repeats!r}",
                      DeprecationWarning, stacklevel=3)
    if repeats is None:
        return 1
    if not isinstance(repeats, numbers.Number):
        rd = random_delta(repeats)
        if rd is not None:
            return rd
    repeats = check_positive_int("repeats", repeats)
    if repeats > MAX_TICK_STEPS:
        raise ValueError(f"repeats must be at most {MAX_TICK_STEPS} (env steps an action is held); got {repeats}")
    return repeats


def make_env(env_id: str, repeats=None, num_last_actions: int = 0, num_frames: int = 1,
             seed: int | None = None, check_finite: bool = False, *, delta=None, **kwargs) -> gym.Env:
    """Make one delayed environment.

    Args:
        env_id: ``"Hopper-v4"`` (MuJoCo -v4 as in the paper, or -v5), ``"MinAtar/Breakout-v0"``
            (v0: all 6 actions as in the paper; v1: minimal set), ``"MiniGrid-DoorKey-5x5-v0"``
            (56x56x3 RGB partial view), or any other gymnasium id.
        repeats: env steps one tick of the net lasts, each action held that long: an integer in
            1..:data:`minirt.timing.MAX_TICK_STEPS` (default 1, each action once), or random tick lengths (a :class:`minirt.timing.RandomDelta`, or a mapping such as
            ``{1: 0.9, 2: 0.1}``: each action repeated a random number of times). A run takes it
            from its timing, :attr:`minirt.timing.Timing.env_repeats`.
        delta: deprecated, read as ``repeats=Timing.pipelined(delta, 1).env_repeats`` (δ for an
            integer, 1 for δ = 1/m) with a ``DeprecationWarning``.
        num_last_actions: k >= 0 last actions appended to the observation.
        num_frames: number of stacked frames (1 = no stacking).
        seed: seeds the first reset and the action space.
        check_finite: refuse NaN or infinite observations and rewards where the base env returns
            them (:class:`FiniteCheck`), a debug check; off by default, as it costs a pass over
            every observation.
        **kwargs: passed to ``gymnasium.make`` (e.g. ``sticky_action_prob`` for MinAtar).

    Returns:
        The wrapped env. ``info["episode"]`` at episode ends holds the true return ``r`` and
        the true number of env steps ``l``; ``info["env_steps"]`` counts all env steps so far.
    """
    family = env_family(env_id)
    if not isinstance(env_id, str) or not re.search(r"-v\d+$", env_id):
        versions = sorted(k for k in gym.registry if isinstance(env_id, str) and k.rsplit("-v", 1)[0] == env_id)
        raise ValueError(f"env_id needs its version, e.g. {', '.join(versions) or 'Hopper-v4'}; got {shown(env_id)} "
                         "(gymnasium would pick the newest version with a warning)")
    repeats = _env_repeats(repeats, delta)
    num_last_actions = check_positive_int("num_last_actions", num_last_actions, minimum=0)
    num_frames = check_positive_int("num_frames", num_frames)
    if seed is not None:
        seed = check_positive_int("seed", seed, minimum=0)
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", category=DeprecationWarning)  # -v4 and MinAtar v0 warn per make
        try:
            env = gym.make(env_id, **kwargs)
        except gym.error.Error as err:
            raise ValueError(f"cannot make env_id {shown(env_id)}: {err}") from None
    if family == "minigrid":
        from minigrid.wrappers import ImgObsWrapper, RGBImgPartialObsWrapper

        env = ImgObsWrapper(RGBImgPartialObsWrapper(env))
    if not isinstance(check_finite, bool):
        raise ValueError(f"check_finite must be True or False; got {check_finite!r}")
    if check_finite:
        env = FiniteCheck(env)
    env = EnvStepCounter(RecordEpisodeStatistics(env))
    if isinstance(repeats, RandomDelta):
        env = RandomRepeatAction(env, repeats)
    elif repeats > 1:
        env = RepeatAction(env, repeats)
    if num_frames > 1:
        env = _frames_to_channels(env, num_frames)
    if num_last_actions:
        env = LastActionObservation(env, num_last_actions)
    if seed is not None:
        env.reset(seed=seed)
        env.action_space.seed(seed)
    return env


def make_vec_env(env_id: str, num_envs: int, repeats=None, num_last_actions: int = 0, num_frames: int = 1,
                 seed: int = 0, check_finite: bool = False, *, delta=None, **kwargs) -> gym.vector.SyncVectorEnv:
    """``num_envs`` copies of :func:`make_env` (env i seeded ``seed + i``) in a ``SyncVectorEnv``;
    ``repeats`` (and the deprecated ``delta``) as there.

    Autoreset happens in the same step (``AutoresetMode.SAME_STEP``): the observation returned
    with ``terminated | truncated`` is already the next episode's first one, the final one is
    in ``info["final_obs"]``.
    """
    num_envs = check_positive_int("num_envs", num_envs)
    seed = check_positive_int("seed", seed, minimum=0)
    env_family(env_id)
    repeats = _env_repeats(repeats, delta)
    fns = [functools.partial(make_env, env_id, repeats, num_last_actions, num_frames, None, check_finite, **kwargs)
           for _ in range(num_envs)]  # partials, not lambdas: the vector env can be pickled
    venv = gym.vector.SyncVectorEnv(fns, autoreset_mode=gym.vector.AutoresetMode.SAME_STEP)
    venv.reset(seed=[seed + i for i in range(num_envs)])
    venv.action_space.seed(seed)
    return venv


# --------------------------------------------------------------------------- env state (exact resume)
# links between layers, and what MuJoCo rebuilds from its model: not state to copy
_NOT_STATE = ("env", "_env", "envs", "model", "data", "mujoco_renderer", "spec", "_cached_spec")


def env_snapshot(env) -> list:
    """Everything that changes while ``env`` runs, wrapper by wrapper, as plain data for a checkpoint
    (:func:`minirt.plain.to_plain`): the attributes of every layer (random generators, counters, the game
    itself), MuJoCo's physics (positions, velocities, warm start) and, for a vector env, the same for each
    of its envs. :func:`restore_env` puts it back into an env built the same way, which then goes on
    exactly as this one would."""
    layers, layer = [], env
    while True:
        own = {k: to_plain(v) for k, v in vars(layer).items() if k not in _NOT_STATE}
        if hasattr(layer, "data") and hasattr(layer.data, "qpos"):
            d = layer.data
            own["__mujoco__"] = to_plain(dict(qpos=d.qpos, qvel=d.qvel, act=d.act, time=float(d.time),
                                              qacc_warmstart=d.qacc_warmstart))
        if isinstance(vars(layer).get("envs"), list):  # a vector env
            own["__envs__"] = [env_snapshot(e) for e in layer.envs]
        layers.append(own)
        if not hasattr(layer, "env"):
            return layers
        layer = layer.env


def restore_env(env, layers, where: str = "the env state") -> None:
    """Restore what :func:`env_snapshot` saved into ``env``, built afresh the same way, in place. Every value
    is rebuilt by minirt's code into the objects ``env`` already holds (:func:`minirt.plain.from_plain`);
    a snapshot of another env, or one that does not fit, is refused with a ``ValueError`` naming where."""
    layer = env
    if not isinstance(layers, list):
        raise ValueError(f"{where}: a list of the env's layers was expected; got {type(layers).__name__}")
    for i, own in enumerate(layers):
        at = f"{where}, layer {i} ({type(layer).__name__})"
        if not isinstance(own, dict):
            raise ValueError(f"{at}: a dict of attributes was expected; got {type(own).__name__}")
        own = dict(own)
        physics = own.pop("__mujoco__", None)
        subs = own.pop("__envs__", ())
        if len(subs) != len(getattr(layer, "envs", ())):
            raise ValueError(f"{at}: {len(subs)} envs stored, this vector env has {len(getattr(layer, 'envs', ()))}")
        for j, (sub, snapshot) in enumerate(zip(getattr(layer, "envs", ()), subs)):
            restore_env(sub, snapshot, f"{at}, env {j}")
        for k, v in own.items():
            if k in _NOT_STATE or not settable(k):
                raise ValueError(f"{at}: {str(k)[:40]!r} is not an attribute a checkpoint sets")
            setattr(layer, k, from_plain(v, vars(layer).get(k, ABSENT), f"{at}.{k}"))
        if physics is not None:
            import mujoco

            d = layer.data
            physics = from_plain(physics, ABSENT, f"{at} (physics)")
            try:
                d.qpos[:], d.qvel[:], d.act[:] = physics["qpos"], physics["qvel"], physics["act"]
                d.qacc_warmstart[:] = physics["qacc_warmstart"]
                d.time = float(physics["time"])
            except (KeyError, TypeError, ValueError) as err:
                raise ValueError(f"{at}: its physics do not fit this env ({str(err)[:80]})") from None
            mujoco.mj_forward(layer.model, d)
        if not hasattr(layer, "env"):
            if i + 1 != len(layers):
                raise ValueError(f"{where}: {len(layers)} layers stored, this env has {i + 1}")
            return
        layer = layer.env
    raise ValueError(f"{where}: {len(layers)} layers stored, this env has more")
