"""SAC with a pipelined actor (the paper's algorithm 1), in one file, top to bottom.

The actor is a minirt pipelined MLP with a tanh-Gaussian head; it acts on the delayed
observations the pipeline gives it. For training, the replay buffer returns sub-trajectories
long enough for the pipeline: the ``L = stages + 1 + history`` observations up to step t, and
the observation after it. The actor is unrolled over them from zero activations (as the
paper's SAC), computing only the ticks that reach the last output (``net.last_output``); its
output at t trains the actor, its output at t+1 gives the critic's target action. A
sub-trajectory never crosses an episode boundary: the activations are reset at the episode's
first observation, so nothing before it reaches t. With ``last_actions_input="actor"`` the
actor also reads its own last K actions undelayed; the buffer returns them for every step of a
sub-trajectory (zero before the episode's first step).

The critics are two ordinary (undelayed) Q-networks on the true current observation, as the
paper trains them, stacked into one module so that both run in the same batched products.
Baselines: ``agent="instantaneous"`` (the paper's "SAC") and ``"sequential"`` (one action per
N * delta env steps). Defaults are the paper's table 7 and CleanRL's SAC. With
``precision="bf16"`` the updates' matrix products run in bfloat16 (weights, Q-values, losses and
Adam stay float32); acting and evaluation, one observation at a time, stay float32.
"""

from __future__ import annotations

import copy
import math
import os
import time
from dataclasses import dataclass, field
from typing import ClassVar, NamedTuple

import numpy as np
import torch
import torch.nn.functional as F
from gymnasium import spaces
from torch import nn

from ..envs import env_snapshot, make_env, make_vec_env, restore_env
from ..plain import check_like
from ..nets import PipelinedMLP
from .agent import agent_class
from .common import (RunConfig, RunLoop, actor_last_actions, autocast, clear_ended, env_last_actions, probe_spaces,
                     push_action, renamed)

LOG_STD_MIN, LOG_STD_MAX = -5.0, 2.0


@dataclass
class SACConfig(RunConfig):
    """Every setting of a run (the shared ones in :class:`minirt.rl.common.RunConfig`); one flag per field."""
    ALGO: ClassVar[str] = "sac"
    env_id: str = field(default="Hopper-v4", metadata={"help": "environment id with a Box action space"})
    total_steps: int = field(default=1_000_000, metadata={"help": "agent steps"})
    num_layers: int = field(default=3, metadata={"help": "actor layers"})
    hidden: int = field(default=256, metadata={"help": "actor and critic width"})
    history: int = field(default=0, metadata={"help": "extra observations before the pipeline's own"})
    buffer_size: int = field(default=1_000_000, metadata={"help": "replay capacity"})
    batch_size: int = field(default=256, metadata={"help": "sub-trajectories per update"})
    learning_starts: int = field(default=10_000, metadata={"help": "random-action steps before learning"})
    gamma: float = field(default=0.99, metadata={"help": "discount"})
    tau: float = field(default=0.005, metadata={"help": "target smoothing"})
    policy_lr: float = field(default=3e-4, metadata={"help": "actor learning rate"})
    q_lr: float = field(default=1e-3, metadata={"help": "critic learning rate"})
    policy_frequency: int = field(default=2, metadata={"help": "critic updates per actor update"})
    target_frequency: int = field(default=1, metadata={"help": "steps between target updates"})
    autotune: bool = field(default=True, metadata={"help": "tune the entropy temperature (target -|A|)"})
    alpha: float = field(default=0.2, metadata={"help": "temperature when not tuned"})
    log_every: int = field(default=1000, metadata={"help": "steps between metric rows"})
    checkpoint_every: int = field(default=50_000, metadata={"help": "steps between checkpoints (0: only at the end)"})

    POSITIVE: ClassVar[tuple] = ("num_layers", "hidden", "buffer_size", "batch_size", "policy_frequency",
                                 "target_frequency", "log_every")
    RANGES: ClassVar[dict] = {"gamma": (0, 1), "tau": (0, 1), "policy_lr": (0, None), "q_lr": (0, None),
                              "alpha": (0, None), "checkpoint_every": (0, None), "history": (0, None),
                              "learning_starts": (0, None)}

    def check(self) -> None:
        super().check()
        if self.history < 0 or self.learning_starts < 0:
            raise ValueError("history and learning_starts must be >= 0")


class TwinQNetwork(nn.Module):
    """``copies`` independent Q(s, a) networks (two hidden layers each, undelayed), evaluated together.

    Their weights are stacked, so each layer of all copies is one batched product
    (``torch.baddbmm``) rather than one product per copy; every copy is initialised as
    ``nn.Linear`` would be. Under bf16 autocast the hidden layers compute in bf16 and the output
    layer in float32. Shapes: ``obs (B, obs_dim)``, ``act (B, act_dim)`` -> ``(copies, B)``.
    """

    def __init__(self, obs_dim: int, act_dim: int, hidden: int, copies: int = 2):
        super().__init__()
        self.copies = copies
        sizes = [obs_dim + act_dim, hidden, hidden, 1]
        self.weights, self.biases = nn.ParameterList(), nn.ParameterList()
        for fan_in, fan_out in zip(sizes[:-1], sizes[1:]):
            bound = 1 / math.sqrt(fan_in)  # nn.Linear's default, for weight and bias
            self.weights.append(nn.Parameter(torch.empty(copies, fan_in, fan_out).uniform_(-bound, bound)))
            self.biases.append(nn.Parameter(torch.empty(copies, 1, fan_out).uniform_(-bound, bound)))

    def forward(self, obs, act):
        x = torch.cat([obs, act], dim=-1).expand(self.copies, -1, -1)
        *hidden, (w, b) = zip(self.weights, self.biases)
        for w_hidden, b_hidden in hidden:
            x = F.relu(torch.baddbmm(b_hidden, x, w_hidden))
        with torch.autocast(x.device.type, enabled=False):  # Q in float32: bf16's steps are 2 at Q = 300
            return torch.baddbmm(b, x.float(), w).squeeze(-1)


class Batch(NamedTuple):
    """A replay sample (:meth:`ReplayBuffer.sample`), B sub-trajectories ending at a drawn step t."""
    seq: torch.Tensor  # (length+1, B, D): the observations up to t, then the one after t
    resets: torch.Tensor  # (length+1, B) bool: true at an episode's first step
    obs: torch.Tensor  # (B, D): the transition at t
    actions: torch.Tensor  # (B, A)
    rewards: torch.Tensor  # (B,)
    next_obs: torch.Tensor  # (B, D)
    terminated: torch.Tensor  # (B,)
    last_actions: torch.Tensor  # (length+1, B, K * A): the last actions each position read


class ReplayBuffer:
    """Transitions of one env, with what a sub-trajectory needs: the step's absolute index and
    the absolute index of its episode's first step."""

    def __init__(self, capacity: int, obs_dim: int, act_dim: int):
        self.capacity = capacity
        self.obs = np.zeros((capacity, obs_dim), np.float32)
        self.next_obs = np.zeros((capacity, obs_dim), np.float32)
        self.actions = np.zeros((capacity, act_dim), np.float32)
        self.rewards = np.zeros(capacity, np.float32)
        self.terminated = np.zeros(capacity, np.float32)
        self.episode_start = np.zeros(capacity, np.int64)
        self.size = 0  # absolute number of steps stored so far

    _ARRAYS = ("obs", "next_obs", "actions", "rewards", "terminated", "episode_start")

    def state(self) -> dict:
        """The buffer as plain data for a checkpoint: its arrays as tensors, and ``stored`` (its ``size``)."""
        return {"stored": self.size, **{name: torch.from_numpy(getattr(self, name).copy()) for name in self._ARRAYS}}

    def load_state(self, state, where: str = "the replay buffer") -> None:
        """Put back what :meth:`state` returned, into a buffer built for the same run (same capacity and
        widths); a state of another shape is refused with a ``ValueError`` naming ``where``."""
        check_like(state, {"stored": 0, **{name: torch.from_numpy(getattr(self, name)) for name in self._ARRAYS}}, where)
        if state["stored"] < 0:
            raise ValueError(f"{where}: stored {state['stored']} is not a count of steps")
        for name in self._ARRAYS:
            getattr(self, name)[:] = state[name].numpy()
        self.size = state["stored"]

    def add(self, obs, next_obs, action, reward, terminated, episode_start):
        i = self.size % self.capacity
        self.obs[i], self.next_obs[i], self.actions[i] = obs, next_obs, action
        self.rewards[i], self.terminated[i], self.episode_start[i] = reward, terminated, episode_start
        self.size += 1

    def sample(self, batch: int, length: int, rng: np.random.Generator, num_last_actions: int = 0):
        """``length`` observations ending at a uniformly drawn step t, plus the one after t.

        Returns a :class:`Batch`: ``seq (length+1, B, D)``, ``resets (length+1, B)`` (true at the episode's
        first step, if it lies in the window), the transition at t, and ``last_actions (length+1, B, K * A)``
        with K = ``num_last_actions``: at the position of step s, the actions of steps s-1 ... s-K
        (zero where they lie before the episode's first step).
        """
        oldest = max(0, self.size - self.capacity)
        t = rng.integers(oldest + length - 1, self.size, size=batch) if self.size - oldest >= length \
            else rng.integers(oldest, self.size, size=batch)
        offsets = np.arange(-length + 1, 1)
        absolute = t[None, :] + offsets[:, None]                          # (length, B)
        start = self.episode_start[t % self.capacity]
        valid = absolute >= np.maximum(start, oldest)[None, :]            # inside t's episode
        idx = np.where(valid, absolute, t[None, :]) % self.capacity       # outside: any stored row
        obs = np.concatenate([self.obs[idx], self.next_obs[t % self.capacity][None]], axis=0)
        resets = np.zeros((length + 1, batch), bool)
        first = np.argmax(valid, axis=0)                                  # first position in the episode
        resets[first, np.arange(batch)] = True
        j = t % self.capacity
        steps = np.concatenate([absolute, t[None, :] + 1], axis=0)                  # (length+1, B)
        first_valid = np.maximum(start, oldest)[None, :]
        slots = []
        for p in range(num_last_actions):  # slot p: the action of step s-1-p
            before = steps - 1 - p
            ok = before >= first_valid
            slots.append(np.where(ok[..., None], self.actions[np.where(ok, before, t[None, :]) % self.capacity], 0.0))
        last_actions = (np.concatenate(slots, axis=-1) if slots
                        else np.zeros((length + 1, batch, 0), np.float32)).astype(np.float32)
        return Batch(torch.as_tensor(obs), torch.as_tensor(resets), torch.as_tensor(self.obs[j]),
                     torch.as_tensor(self.actions[j]), torch.as_tensor(self.rewards[j]),
                     torch.as_tensor(self.next_obs[j]), torch.as_tensor(self.terminated[j]),
                     torch.as_tensor(last_actions))


def squash(out: torch.Tensor, scale, bias, generator=None, deterministic=False):
    """tanh-Gaussian from the actor's output ``(..., 2 * A)``: action, log-probability."""
    mean, log_std = out.chunk(2, dim=-1)
    log_std = LOG_STD_MIN + 0.5 * (LOG_STD_MAX - LOG_STD_MIN) * (torch.tanh(log_std) + 1)
    std = log_std.exp()
    if deterministic:
        x = mean
    else:
        noise = torch.randn(mean.shape, generator=generator) if generator is not None else torch.randn_like(mean)
        x = mean + std * noise
    y = torch.tanh(x)
    log_prob = (-0.5 * ((x - mean) / std) ** 2 - log_std - 0.5 * math.log(2 * math.pi)).sum(-1)
    log_prob = log_prob - torch.log(scale * (1 - y.pow(2)) + 1e-6).sum(-1)
    return y * scale + bias, log_prob


METRIC_FIELDS = ["agent_steps", "env_steps", "episodes", "recent_return", "q_loss", "actor_loss", "alpha",
                 "steps_per_sec"]


Config = SACConfig  # the settings this file's train takes (minirt.rl.algorithm)


@dataclass
class LoopState:
    """What the loop carries from one agent step to the next, and a checkpoint keeps, field by field."""
    episode_start: int  # the agent step the current episode began at
    new_episode: bool  # whether obs starts an episode
    act_state: dict  # the actor's latches (batch 1)
    last_actions: torch.Tensor  # (1, k * A): the actor's own last k actions
    obs: np.ndarray  # the env's last observation
    losses: list  # (q loss, actor loss, alpha) of each update since the last metrics row
    env_steps: int


@dataclass
class Learner:
    """What SAC learns with besides the actor: the twin critics and their targets, the optimisers, the
    temperature, and the action space's affine map (tanh's (-1, 1) onto it)."""
    qs: nn.Module
    q_targets: nn.Module
    actor_params: list
    target_pairs: list  # (trained, target) parameters
    actor_opt: torch.optim.Optimizer
    q_opt: torch.optim.Optimizer
    log_alpha: torch.Tensor
    alpha_opt: torch.optim.Optimizer
    target_entropy: float
    scale: torch.Tensor
    bias: torch.Tensor


def act(cfg: SACConfig, agent, loop: LoopState, step: int, act_space, learn: Learner, rng, gen, k: int):
    """The action of agent step ``step``: the pipeline is stepped in every case (so that its state is right
    when learning starts); uniform from ``rng`` before ``learning_starts``, else drawn with ``gen``."""
    with torch.no_grad():
        x = torch.as_tensor(loop.obs, dtype=torch.float32)[None]
        if loop.new_episode:
            loop.last_actions = torch.zeros_like(loop.last_actions)
        out_now, loop.act_state = agent.step(x, loop.act_state, torch.tensor([loop.new_episode]), loop.last_actions)
        if step < cfg.learning_starts:
            action = torch.as_tensor(rng.uniform(act_space.low, act_space.high), dtype=torch.float32)
        else:
            action = squash(out_now, learn.scale, learn.bias, generator=gen)[0][0]
    if k:
        loop.last_actions = push_action(loop.last_actions, action[None])
    return action


def store(env, buffer, loop: LoopState, step: int, action, run) -> None:
    """Step the env with ``action``, keep the transition in ``buffer``, and start a new episode where one
    ended (its return in ``run.episodes``)."""
    next_obs, reward, term, trunc, info = env.step(action.numpy())
    loop.env_steps = int(info.get("env_steps", loop.env_steps))
    buffer.add(loop.obs, next_obs, action.numpy(), reward, float(term), loop.episode_start)
    loop.new_episode = bool(term or trunc)
    if loop.new_episode:
        run.episodes.append((loop.env_steps, float(info["episode"]["r"]), int(info["episode"]["l"])))
        next_obs, _ = env.reset()
        loop.episode_start = step + 1
    loop.obs = next_obs


def update_critics(cfg: SACConfig, agent, learn: Learner, batch: Batch, alpha, gen):
    """One step of both critics towards the soft Bellman target, the next action from the actor's last
    output over the sampled sub-trajectory; returns the summed mean squared errors."""
    with torch.no_grad(), autocast(cfg):
        nxt = agent.last_output(batch.seq[1:], batch.resets[1:], batch.last_actions[1:]).float()
        a2, logp2 = squash(nxt, learn.scale, learn.bias, generator=gen)
        q_next = learn.q_targets(batch.next_obs, a2).min(dim=0).values - alpha * logp2
        target = batch.rewards + cfg.gamma * (1 - batch.terminated) * q_next
    with autocast(cfg):
        q_loss = (learn.qs(batch.obs, batch.actions) - target).pow(2).mean(dim=1).sum()
    learn.q_opt.zero_grad()
    q_loss.backward()
    learn.q_opt.step()
    return q_loss


def update_actor(cfg: SACConfig, agent, learn: Learner, batch: Batch, alpha, gen):
    """``policy_frequency`` actor steps (as CleanRL: catching up on the skipped ones), each followed by the
    temperature's step where it is tuned. Returns ``(actor loss, alpha)``."""
    actor_loss = torch.tensor(float("nan"))
    for _ in range(cfg.policy_frequency):
        with autocast(cfg):  # a region per update: autocast casts each weight once per region
            now = agent.last_output(batch.seq[:-1], batch.resets[:-1], batch.last_actions[:-1]).float()
            a_pi, logp = squash(now, learn.scale, learn.bias, generator=gen)
            q_pi = learn.qs(batch.obs, a_pi).min(dim=0).values
            actor_loss = (alpha * logp - q_pi).mean()
        learn.actor_opt.zero_grad()
        actor_loss.backward(inputs=learn.actor_params)  # the critics' gradients are not needed
        learn.actor_opt.step()
        if cfg.autotune:
            alpha_loss = -(learn.log_alpha.exp() * (logp.detach() + learn.target_entropy)).mean()
            learn.alpha_opt.zero_grad()
            alpha_loss.backward()
            learn.alpha_opt.step()
            alpha = learn.log_alpha.exp().detach()
    return actor_loss, alpha


def metrics_row(run, loop: LoopState, since_s: float) -> dict:
    """The metrics row at this agent step, from the updates since the last row (``since_s`` seconds)."""
    recent = [ret for _, ret, _ in run.episodes[-10:]]
    losses = np.array(loop.losses) if loop.losses else np.full((1, 3), np.nan)
    actor_losses = losses[np.isfinite(losses[:, 1]), 1]
    since = run.agent_steps - (run.rows[-1]["agent_steps"] if run.rows else 0)  # the last row may be short
    return dict(agent_steps=run.agent_steps, env_steps=loop.env_steps, episodes=len(run.episodes),
                recent_return=float(np.mean(recent)) if recent else float("nan"), q_loss=float(losses[:, 0].mean()),
                actor_loss=float(actor_losses.mean()) if actor_losses.size else float("nan"),
                alpha=float(losses[-1, 2]), steps_per_sec=since / max(since_s, 1e-9))


def check_spaces(cfg: SACConfig, obs_space, act_space) -> None:
    """A ``ValueError`` unless the env has vector observations and a 1-D Box of actions, as SAC here needs."""
    if not isinstance(act_space, spaces.Box) or len(act_space.shape) != 1:
        raise ValueError(f"SAC here needs a 1-D Box action space; {cfg.env_id} has {act_space}")
    if not isinstance(obs_space, spaces.Box) or len(obs_space.shape) != 1:
        raise ValueError(f"SAC here needs vector observations; {cfg.env_id} gives {obs_space}")


def make_agent(cfg: SACConfig, obs_space, act_space):
    """The agent (its class's wrapper around the pipelined MLP actor) and its timing, a
    :class:`minirt.timing.Timing` built once from ``cfg.delta`` (the actor is built for it, the env takes its
    env repeats): ``(agent, timing)``. The actor's weights are drawn from torch's global generator, which
    :func:`train` seeds with ``cfg.seed`` first."""
    check_spaces(cfg, obs_space, act_space)
    obs_dim, act_dim = obs_space.shape[0], act_space.shape[0]
    timing = cfg.timing(cfg.num_layers)
    k = actor_last_actions(cfg)  # the actor's own last k actions, read undelayed
    agent = agent_class(cfg.agent)(PipelinedMLP(obs_dim, 2 * act_dim, hidden=cfg.hidden, num_layers=cfg.num_layers,
                                                skip=cfg.skip, lstm=cfg.lstm, timing=timing,
                                                last_action_dim=k * act_dim, num_last_actions=max(k, 1)))
    return agent, timing


def make_learner(cfg: SACConfig, agent, obs_dim: int, act_space) -> Learner:
    """The critics, their targets (copies), the three optimisers and the temperature."""
    act_dim = act_space.shape[0]
    qs = TwinQNetwork(obs_dim, act_dim, cfg.hidden)
    q_targets = copy.deepcopy(qs)
    actor_params = list(agent.actor.parameters())
    log_alpha = torch.zeros(1, requires_grad=True)
    return Learner(qs=qs, q_targets=q_targets, actor_params=actor_params,
                   target_pairs=list(zip(qs.parameters(), q_targets.parameters())),  # load_state_dict keeps them
                   actor_opt=torch.optim.Adam(actor_params, lr=cfg.policy_lr, fused=True),
                   q_opt=torch.optim.Adam(qs.parameters(), lr=cfg.q_lr, fused=True), log_alpha=log_alpha,
                   alpha_opt=torch.optim.Adam([log_alpha], lr=cfg.q_lr, fused=True), target_entropy=-float(act_dim),
                   scale=torch.as_tensor((act_space.high - act_space.low) / 2, dtype=torch.float32),
                   bias=torch.as_tensor((act_space.high + act_space.low) / 2, dtype=torch.float32))


def evaluation_policy(agent, learn: Learner, k: int, generator=None):
    """The actor stepped one tick (or undelayed): the mean action, or with a ``generator`` an action drawn
    from the actor's tanh-Gaussian (the policy it trains)."""
    def policy(obs, policy_state, reset):
        act_state, recent = policy_state  # recent: the last k actions, (B, k * A)
        recent = clear_ended(recent, reset)
        out, act_state = agent.step(obs.to(torch.float32), act_state, reset, recent)
        action = squash(out, learn.scale, learn.bias, generator=generator, deterministic=generator is None)[0]
        return action.numpy(), (act_state, push_action(recent, action) if k else recent)

    return policy


def train(cfg: SACConfig, out: str | os.PathLike | None = None, resume: bool = False, progress: bool = True,
          stop_after: int | None = None, callback=None, tensorboard: bool = False, overwrite: bool = False,
          check_finite: bool = False, origin: dict | None = None):
    """Train; write ``metrics.csv``, ``episodes.csv``, ``provenance.json`` and checkpoints to ``out``.

    ``resume=True`` continues from ``out/checkpoint.pt`` and ends with the same metrics as an
    uninterrupted run on CPU (steps/s aside). ``stop_after`` stops after that many agent steps
    without a final checkpoint, as an interruption would. ``callback(row)``, if given, is called
    with every metrics row as it is written; ``tensorboard=True`` also logs to ``out/tensorboard/``.
    A folder that already holds a run is refused unless ``resume`` or ``overwrite``.
    ``check_finite=True`` refuses a NaN or infinite observation or reward where the env returns it
    (:class:`minirt.envs.FiniteCheck`). ``origin`` as in :func:`minirt.rl.ppo.train`. Returns the metric rows.
    """
    cfg.check()
    run = RunLoop(cfg, "sac", METRIC_FIELDS, cfg.total_steps, out=out, resume=resume, progress=progress,
                  stop_after=stop_after, callback=callback, tensorboard=tensorboard, overwrite=overwrite, origin=origin)
    gen, rng = run.gen, run.rng

    # ----- environment, networks, the loop's state
    obs_space, act_space = probe_spaces(cfg)
    agent, timing = make_agent(cfg, obs_space, act_space)
    env = make_env(cfg.env_id, repeats=timing.env_repeats, num_last_actions=env_last_actions(cfg), num_frames=cfg.frames,
                   seed=cfg.seed, check_finite=check_finite)
    k, act_dim = actor_last_actions(cfg), act_space.shape[0]
    learn = make_learner(cfg, agent, obs_space.shape[0], act_space)
    modules = dict(actor=agent.actor, qs=learn.qs, q_targets=learn.q_targets, actor_opt=learn.actor_opt,
                   q_opt=learn.q_opt, alpha_opt=learn.alpha_opt)
    length = agent.replay_length(cfg.history)
    buffer = ReplayBuffer(min(cfg.buffer_size, cfg.total_steps), obs_space.shape[0], act_dim)
    obs, _ = env.reset(seed=cfg.seed)
    loop = LoopState(0, True, agent.initial_state(1), torch.zeros(1, k * act_dim), obs, [], 0)
    saved = run.begin(modules)
    if saved is not None:
        with run.resuming():  # a checkpoint that does not fit this run: one line naming it
            log_alpha = saved.pop("log_alpha")
            check_like(log_alpha, learn.log_alpha.detach(), "log_alpha")
            with torch.no_grad():
                learn.log_alpha.copy_(log_alpha)
            restore_env(env, saved.pop("env"))
            buffer.load_state(saved.pop("buffer"))
            loop = run.loop_state(LoopState, renamed(saved, action_history="last_actions"), loop)

    def make_eval_envs(n, seed):
        return make_vec_env(cfg.env_id, n, repeats=timing.env_repeats, num_last_actions=env_last_actions(cfg),
                            num_frames=cfg.frames, seed=seed, check_finite=check_finite)

    t_log = time.perf_counter()
    while run.agent_steps < cfg.total_steps and not run.stopped(run.agent_steps):
        step = run.agent_steps
        # ----- act, store
        action = act(cfg, agent, loop, step, act_space, learn, rng, gen, k)
        store(env, buffer, loop, step, action, run)
        run.agent_steps = step + 1
        # ----- update the critics, the actor, the targets
        if run.agent_steps > cfg.learning_starts:
            batch = buffer.sample(cfg.batch_size, length, rng, k)
            alpha = learn.log_alpha.exp().detach() if cfg.autotune else torch.tensor(cfg.alpha)
            q_loss = update_critics(cfg, agent, learn, batch, alpha, gen)
            actor_loss = torch.tensor(float("nan"))
            if run.agent_steps % cfg.policy_frequency == 0:
                actor_loss, alpha = update_actor(cfg, agent, learn, batch, alpha, gen)
            if run.agent_steps % cfg.target_frequency == 0:
                with torch.no_grad():
                    for p, pt in learn.target_pairs:
                        pt.lerp_(p, cfg.tau)
            loop.losses.append((q_loss.item(), actor_loss.item(), float(alpha)))
        # ----- log, evaluate, checkpoint
        at_row = run.agent_steps % cfg.log_every == 0 or run.agent_steps == cfg.total_steps
        if at_row:
            now = time.perf_counter()
            row, t_log, loop.losses = metrics_row(run, loop, now - t_log), now, []
            run.log(row)
        if run.due_for_eval(run.agent_steps - 1, run.agent_steps):
            t_eval = time.perf_counter()
            run.evaluate(make_eval_envs, evaluation_policy(agent, learn, k),
                         (agent.initial_state(cfg.eval_episodes), torch.zeros(cfg.eval_episodes, k * act_dim)),
                         sampled=lambda generator: evaluation_policy(agent, learn, k, generator), digits=1)
            t_log += time.perf_counter() - t_eval  # steps/s counts training only
        if at_row and (run.agent_steps == cfg.total_steps
                       or (cfg.checkpoint_every and run.agent_steps % cfg.checkpoint_every == 0)):
            run.save(modules, **vars(loop), log_alpha=learn.log_alpha.detach().clone(), buffer=buffer.state(),
                     env=env_snapshot(env))
        run.advance(1, **({"steps_per_s": f"{row['steps_per_sec']:.0f}", "ret": f"{row['recent_return']:.1f}"}
                          if at_row else {}))
    env.close()
    return run.finish(loop.env_steps)
