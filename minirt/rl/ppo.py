"""PPO with a pipelined actor (the paper's appendix A, algorithm 2), in one file, top to bottom.

The actor is a minirt pipelined network: it acts on the delayed observations the pipeline
gives it, and is trained by re-unrolling it over each rollout from the state it had when the
rollout began (``net.unroll``: one batched call per layer, not a loop over time). The first
``burn_in`` ticks of each re-unroll read activations that the old weights computed, so they
are left out of the loss. The critic is a separate network of the same shape, *undelayed*: it
sees the current observation, as the paper trains it. Activations reset at episode ends.
With ``last_actions_input="actor"`` the actor also reads each env's own last K actions (one-hot,
cleared at episode starts) undelayed; the rollout stores them and the update re-reads them.

Agents (``agent=``):

- ``"pipelined"``: the parallel computation framework (the paper's CNN / CNN w/ skip rows);
- ``"instantaneous"``: the same network without delay (the paper's "PPO" rows);
- ``"sequential"``: layer after layer, one action per ``N * delta`` env steps with the default
  policy (repeat the last action) in between, each action from the observation at the start of
  its forward pass (the paper's "sequential" rows). Run as a one-stage pipeline
  (``layers_per_tick=N``) on an env that repeats each action ``N * delta`` times.

Hyperparameter defaults are the paper's (its table 7, and CleanRL's PPO, which its code follows).
"""

from __future__ import annotations

import os
import time
from dataclasses import dataclass, field
from typing import ClassVar

import numpy as np
import torch
from gymnasium import spaces
from torch import nn

from ..envs import env_snapshot, make_vec_env, restore_env
from ..nets import PipelinedCNN, PipelinedMLP
from ..timing import Timing
from ..checks import check_positive_int
from .agent import agent_class
from .common import (RunConfig, RunLoop, actor_last_actions, autocast, clear_ended, env_last_actions, evaluate,
                     probe_spaces, push_action, renamed, train_env_seed)

NETS = ("auto", "cnn", "mlp")


@dataclass
class PPOConfig(RunConfig):
    """Every setting of a run (the shared ones in :class:`minirt.rl.common.RunConfig`); one flag per field."""
    ALGO: ClassVar[str] = "ppo"
    env_id: str = field(default="MinAtar/Breakout-v0", metadata={"help": "environment id (see minirt.make_env)"})
    total_steps: int = field(default=2_000_000, metadata={
        "help": "agent steps summed over all envs, a budget: the run takes the whole iterations of num_envs x "
                "num_steps that fit in it"})
    net: str = field(default="auto", metadata={"help": f"{NETS}: CNN for images, MLP for vectors"})
    channels: tuple = field(default=(32, 64, 64), metadata={"help": "CNN channels"})
    strides: tuple = field(default=(), metadata={"help": "CNN strides; default (4,2,1) for MiniGrid, else 1s"})
    hidden: int = field(default=512, metadata={"help": "width of the fully connected layers"})
    mlp_layers: int = field(default=3, metadata={"help": "layers of an MLP actor"})
    num_envs: int = field(default=32, metadata={"help": "parallel environments"})
    num_steps: int = field(default=32, metadata={"help": "rollout length per env"})
    num_minibatches: int = field(default=4, metadata={"help": "minibatches per epoch, split over envs"})
    update_epochs: int = field(default=4, metadata={"help": "epochs per rollout"})
    burn_in: int = field(default=-1, metadata={"help": "ticks left out of the actor loss; -1: stages - 1"})
    learning_rate: float = field(default=2.5e-4, metadata={"help": "Adam learning rate"})
    anneal_lr: bool = field(default=True, metadata={"help": "anneal the learning rate linearly to 0"})
    adam_eps: float = field(default=1e-5, metadata={"help": "Adam epsilon"})
    gamma: float = field(default=0.99, metadata={"help": "discount"})
    gae_lambda: float = field(default=0.95, metadata={"help": "GAE lambda"})
    clip_coef: float = field(default=0.1, metadata={"help": "PPO clip"})
    ent_coef: float = field(default=0.01, metadata={"help": "entropy coefficient"})
    vf_coef: float = field(default=0.5, metadata={"help": "value loss coefficient"})
    norm_adv: bool = field(default=True, metadata={"help": "normalise advantages per minibatch"})
    max_grad_norm: float = field(default=0.5, metadata={"help": "gradient clipping"})
    checkpoint_every: int = field(default=50, metadata={"help": "iterations between checkpoints (0: only at the end)"})

    POSITIVE: ClassVar[tuple] = ("num_envs", "num_steps", "num_minibatches", "update_epochs", "hidden", "mlp_layers")
    RANGES: ClassVar[dict] = {"gamma": (0, 1), "gae_lambda": (0, 1), "learning_rate": (0, None), "adam_eps": (0, None),
                              "clip_coef": (0, None), "ent_coef": (0, None), "vf_coef": (0, None),
                              "max_grad_norm": (0, None), "checkpoint_every": (0, None), "burn_in": (-1, None)}

    def check(self) -> None:
        super().check()
        if self.net not in NETS:
            raise ValueError(f"net must be one of {NETS}; got {self.net!r}")
        if self.num_envs % self.num_minibatches:
            raise ValueError(f"num_envs ({self.num_envs}) must be divisible by num_minibatches ({self.num_minibatches})")
        if self.total_steps < self.num_envs * self.num_steps:
            raise ValueError(f"total_steps must be at least one iteration, num_envs x num_steps = {self.num_envs} x "
                             f"{self.num_steps} = {self.num_envs * self.num_steps}; got {self.total_steps}")


def make_envs(cfg: PPOConfig, timing: Timing, num_envs: int | None = None, seed: int | None = None,
              check_finite: bool = False):
    """The vector env the agent acts in, each action held for ``timing.env_repeats`` env steps (the
    run's :class:`minirt.timing.Timing`); ``check_finite`` as in :func:`minirt.envs.make_env`."""
    if not isinstance(timing, Timing):
        raise ValueError(f"timing must be the run's minirt.timing.Timing (make_agent(cfg)[1]); got {timing!r}")
    num_envs = cfg.num_envs if num_envs is None else num_envs
    return make_vec_env(cfg.env_id, num_envs, repeats=timing.env_repeats, num_last_actions=env_last_actions(cfg),
                        num_frames=cfg.frames, seed=train_env_seed(cfg, num_envs) if seed is None else seed,
                        check_finite=check_finite)


def net_type(cfg: PPOConfig, obs_space) -> str:
    """``"cnn"`` or ``"mlp"``: ``cfg.net``, or for ``"auto"`` a CNN for image observations ``(H, W, C)``
    and an MLP for vectors; a ``ValueError`` for a net the observations do not fit."""
    image = len(obs_space.shape) == 3
    chosen = ("cnn" if image else "mlp") if cfg.net == "auto" else cfg.net
    if chosen == "cnn" and not image:
        raise ValueError(f"net='cnn' needs (H, W, C) image observations; {cfg.env_id} gives shape {obs_space.shape}")
    if chosen == "mlp" and len(obs_space.shape) != 1:
        raise ValueError(f"net='mlp' needs vector observations; {cfg.env_id} gives shape {obs_space.shape}")
    return chosen


def net_depth(cfg: PPOConfig, obs_space) -> int:
    """N, the layers of the net :func:`make_net` builds: the CNN's (:meth:`minirt.PipelinedCNN.depth`) or
    ``cfg.mlp_layers``."""
    return PipelinedCNN.depth(cfg.channels) if net_type(cfg, obs_space) == "cnn" else cfg.mlp_layers


def make_net(cfg: PPOConfig, obs_space, out_dim: int, timing: Timing | None = None, actor: bool = True):
    """A pipelined CNN (image observations) or MLP (vectors) for the actor or the critic, run at
    ``timing`` (a :class:`minirt.timing.Timing` of :func:`net_depth` layers; default one layer a tick).

    With ``last_actions_input="actor"`` the actor also reads its last K actions, one-hot over the
    ``out_dim`` actions, undelayed in its fully connected layers."""
    skip = cfg.skip if actor else "none"
    lstm = cfg.lstm and actor
    k = actor_last_actions(cfg) if actor else 0
    common = dict(skip=skip, hidden=cfg.hidden, lstm=lstm, timing=timing, last_action_dim=k * out_dim,
                  num_last_actions=max(k, 1))
    if net_type(cfg, obs_space) == "cnn":
        strides = tuple(cfg.strides) or ((4, 2, 1) if obs_space.shape[0] >= 40 else (1,) * len(cfg.channels))
        return PipelinedCNN(obs_space.shape, out_dim, channels=tuple(cfg.channels), strides=strides, **common)
    return PipelinedMLP(obs_space.shape[0], out_dim, num_layers=cfg.mlp_layers, **common)


def make_agent(cfg: PPOConfig):
    """The agent of a run (its actor freshly initialised) and its timing: ``(agent, timing, n_actions,
    obs_space)``. The timing (a :class:`minirt.timing.Timing`) is built once, from ``cfg.delta`` by the
    agent's class (:meth:`minirt.rl.common.RunConfig.timing`); the actor is built for it and the
    envs (:func:`make_envs`) take its env repeats. The actor's weights are drawn from torch's global
    generator, which :func:`train` seeds with ``cfg.seed`` first."""
    obs_space, act_space = probe_spaces(cfg)
    if not isinstance(act_space, spaces.Discrete):
        raise ValueError(f"PPO here needs discrete actions; {cfg.env_id} has {act_space}")
    n_actions = int(act_space.n)
    timing = cfg.timing(net_depth(cfg, obs_space))
    agent = agent_class(cfg.agent)(make_net(cfg, obs_space, n_actions, timing=timing))
    return agent, timing, n_actions, obs_space


def last_actions_after(actor, n_actions: int, last_actions, action, done):
    """The next tick's last actions ``(B, K * n_actions)``: ``action (B,)`` pushed in front (one-hot),
    all cleared where an episode ended (``done (B,)``); unchanged for an actor without them."""
    if not actor.last_action_dim:
        return last_actions
    return clear_ended(push_action(last_actions, nn.functional.one_hot(action, n_actions).float()), done)


def acting_policy(cfg: PPOConfig, agent, n_actions: int, generator=None):
    """The actor stepped one tick, as :func:`minirt.rl.common.evaluate` calls it: the most likely
    action, or with a ``generator`` an action drawn from the actor's distribution (the policy it trains).
    Its state is ``(actor state, last actions)``; :func:`evaluation_start` gives the first."""
    def policy(obs, policy_state, reset):
        actor_state, last_actions = policy_state
        last_actions = clear_ended(last_actions, reset)
        with autocast(cfg):
            logits, actor_state = agent.unroll(obs[None], actor_state, reset[None], last_actions[None])
        logits = logits.float()
        if generator is None:
            action = logits[0].argmax(-1)
        else:
            action = torch.multinomial(torch.softmax(logits[0], -1), 1, generator=generator).squeeze(1)
        done = np.zeros(len(action), bool)
        return action.numpy(), (actor_state, last_actions_after(agent.actor, n_actions, last_actions, action, done))

    return policy


def evaluation_start(agent):
    """The policy state at the start of an evaluation, from its first observations ``(B, ...)``."""
    return lambda obs: (agent.initial_state(obs.shape[0], obs=obs),
                        torch.zeros(obs.shape[0], agent.actor.last_action_dim))


def evaluate_actor(cfg: PPOConfig, actor_state: dict, seed: int, episodes: int | None = None, edit=None) -> dict:
    """Evaluate a trained actor with its greedy action, in the delayed setting, as a run does.

    Args:
        cfg: the run's config (its env, net and timing).
        actor_state: the actor's weights, e.g. ``read_checkpoint(path)["actor"]``.
        seed: the env seed of the first episode (the others follow it); a run's own evaluation ``k``
            used :func:`minirt.rl.common.evaluation_seed` ``(cfg.seed, k, cfg.eval_episodes)``.
        episodes: how many (default ``cfg.eval_episodes``), one env each.
        edit: ``edit(actor)`` changes the loaded actor in place before the evaluation, e.g.
            ``lambda net: net.zero_source(3, 0)`` to cut a connection (the paper's figure 5).

    Returns a row of :data:`minirt.runs.EVAL_FIELDS` (without ``agent_steps``).
    """
    cfg.check()
    episodes = check_positive_int("episodes", cfg.eval_episodes if episodes is None else episodes)
    agent, timing, n_actions, _ = make_agent(cfg)
    agent.actor.load_state_dict(actor_state)
    if edit is not None:
        edit(agent.actor)
    with autocast(cfg):
        return evaluate(make_envs(cfg, timing, episodes, seed), acting_policy(cfg, agent, n_actions),
                        evaluation_start(agent), seed)


METRIC_FIELDS = ["iteration", "agent_steps", "env_steps", "episodes", "recent_return", "policy_loss",
                 "value_loss", "entropy", "approx_kl", "learning_rate", "steps_per_sec"]


Config = PPOConfig  # the settings this file's train takes (minirt.rl.algorithm)


@dataclass
class LoopState:
    """What the loop carries from one iteration to the next, and a checkpoint keeps, field by field."""
    iteration: int
    next_obs: torch.Tensor  # (B, *obs_shape): what the next tick acts on
    next_reset: torch.Tensor  # (B,) bool: true where next_obs starts an episode
    next_last_actions: torch.Tensor  # (B, last_action_dim): a_(t-1) ... a_(t-K) one-hot; width 0 if unused
    env_steps_seen: np.ndarray  # (B,) int64: each env's env steps so far
    actor_state: dict  # the actor's latches


@dataclass
class Rollout:
    """T ticks of the pipelined actor in B envs, as the update reads them; every tensor ``(T, B, ...)``."""
    obs: torch.Tensor  # (T, B, *obs_shape)
    resets: torch.Tensor  # (T, B) bool
    last_actions: torch.Tensor  # (T, B, last_action_dim): the last actions each tick read
    actions: torch.Tensor  # (T, B) long
    logprobs: torch.Tensor  # (T, B): of the actions, when they were taken
    rewards: torch.Tensor  # (T, B)
    dones: torch.Tensor  # (T, B): 1.0 where the episode ended at that tick
    start_state: dict  # the actor's latches before the first tick (the update unrolls from them)


def collect_rollout(cfg: PPOConfig, agent, envs, loop: LoopState, run, gen, n_actions: int) -> Rollout:
    """Act for ``cfg.num_steps`` ticks in every env (actions sampled with ``gen``), moving ``loop`` on and
    adding the episodes that end to ``run.episodes``. Called without gradients, in autocast."""
    T, B = cfg.num_steps, cfg.num_envs
    next_obs, next_reset, actor_state = loop.next_obs, loop.next_reset, loop.actor_state
    next_last_actions = loop.next_last_actions
    ro = Rollout(obs=torch.zeros((T, B, *next_obs.shape[1:]), dtype=next_obs.dtype),
                 resets=torch.zeros((T, B), dtype=torch.bool), last_actions=torch.zeros((T, B, agent.actor.last_action_dim)),
                 actions=torch.zeros((T, B), dtype=torch.long), logprobs=torch.zeros((T, B)),
                 rewards=torch.zeros((T, B)), dones=torch.zeros((T, B)),
                 start_state={k: v.clone() for k, v in actor_state.items()})
    for t in range(T):
        ro.obs[t], ro.resets[t], ro.last_actions[t] = next_obs, next_reset, next_last_actions
        logits, actor_state = actor_logits(cfg, agent, next_obs[None], actor_state, next_reset[None],
                                           next_last_actions[None])
        dist = torch.distributions.Categorical(logits=logits[0])
        action = torch.multinomial(dist.probs, 1, generator=gen).squeeze(1)
        ro.actions[t], ro.logprobs[t] = action, dist.log_prob(action)
        obs_np, reward, term, trunc, info = envs.step(action.numpy())
        done = np.logical_or(term, trunc)
        next_last_actions = last_actions_after(agent.actor, n_actions, next_last_actions, action, done)
        ro.rewards[t] = torch.as_tensor(reward, dtype=torch.float32)
        ro.dones[t] = torch.as_tensor(done, dtype=torch.float32)
        next_obs, next_reset = torch.as_tensor(obs_np), torch.as_tensor(done)
        if "env_steps" in info:
            loop.env_steps_seen = np.asarray(info["env_steps"], dtype=np.int64)
        if "final_info" in info and "episode" in info["final_info"]:
            ep = info["final_info"]["episode"]
            for i in np.nonzero(info["final_info"]["_episode"])[0]:
                run.episodes.append((int(loop.env_steps_seen.sum()), float(ep["r"][i]), int(ep["l"][i])))
    loop.next_obs, loop.next_reset, loop.actor_state = next_obs, next_reset, actor_state
    loop.next_last_actions = next_last_actions
    return ro


def actor_logits(cfg: PPOConfig, agent, obs_seq, start_state, resets, last_actions):
    """The actor's outputs (float32) over a ``(T, B)`` sequence from ``start_state``, and its end state;
    ``last_actions (T, B, K * actions)``: the last actions read at each tick (unused when K = 0)."""
    with autocast(cfg):
        logits, end_state = agent.unroll(obs_seq, start_state, resets, last_actions)
        return logits.float(), end_state


def critic_value(cfg: PPOConfig, critic, obs):
    """The undelayed critic's value (float32) of a batch of observations ``(N, *obs_shape)`` -> ``(N,)``."""
    with autocast(cfg):
        return critic.instantaneous(obs).float().squeeze(-1)


def advantages_and_returns(cfg: PPOConfig, ro: Rollout, critic, next_obs):
    """GAE on the undelayed critic: ``(advantages, returns)``, each ``(T, B)``. The critic does not act: it
    values the whole rollout in one batched pass, after it."""
    T, B = ro.rewards.shape
    values = critic_value(cfg, critic, ro.obs.flatten(0, 1)).view(T, B)
    next_value = critic_value(cfg, critic, next_obs)
    advantages = torch.zeros((T, B))
    last = torch.zeros(B)
    for t in reversed(range(T)):
        nxt = next_value if t == T - 1 else values[t + 1]
        nonterminal = 1.0 - ro.dones[t]
        delta_t = ro.rewards[t] + cfg.gamma * nxt * nonterminal - values[t]
        last = delta_t + cfg.gamma * cfg.gae_lambda * nonterminal * last
        advantages[t] = last
    return advantages, advantages + values


def update(cfg: PPOConfig, ro: Rollout, advantages, returns, agent, critic, optimizer, params, rng,
           burn_in: int) -> list[tuple]:
    """``update_epochs`` epochs of clipped-PPO steps on minibatches of whole envs (drawn with ``rng``), the
    actor re-unrolled over the rollout from its start state; the first ``burn_in`` ticks of each
    sequence only warm the latches up. Returns ``(policy loss, value loss, entropy, approx. KL)`` per step."""
    T, B = ro.rewards.shape
    envs_per_mb = B // cfg.num_minibatches
    stats = []
    loss_mask = torch.zeros(T, 1)
    loss_mask[burn_in:] = 1.0
    for _ in range(cfg.update_epochs):
        order = rng.permutation(B)
        for k in range(cfg.num_minibatches):
            mb = torch.as_tensor(order[k * envs_per_mb:(k + 1) * envs_per_mb])
            mb_state = {key: v[mb] for key, v in ro.start_state.items()}
            logits, _ = actor_logits(cfg, agent, ro.obs[:, mb], mb_state, ro.resets[:, mb], ro.last_actions[:, mb])
            dist = torch.distributions.Categorical(logits=logits)
            new_logprob = dist.log_prob(ro.actions[:, mb])
            ratio = (new_logprob - ro.logprobs[:, mb]).exp()
            adv = advantages[:, mb]
            used = loss_mask.expand_as(adv)
            if cfg.norm_adv:
                sel = adv[burn_in:]
                adv = (adv - sel.mean()) / (sel.std() + 1e-8)
            pg = torch.max(-adv * ratio, -adv * ratio.clamp(1 - cfg.clip_coef, 1 + cfg.clip_coef))
            pg_loss = (pg * used).sum() / used.sum()
            entropy = (dist.entropy() * used).sum() / used.sum()
            new_value = critic_value(cfg, critic, ro.obs[:, mb].flatten(0, 1)).view(T, -1)
            v_loss = 0.5 * ((new_value - returns[:, mb]) ** 2).mean()
            loss = pg_loss - cfg.ent_coef * entropy + cfg.vf_coef * v_loss
            optimizer.zero_grad()
            loss.backward()
            nn.utils.clip_grad_norm_(params, cfg.max_grad_norm)
            optimizer.step()
            with torch.no_grad():
                approx_kl = ((((ratio - 1) - (new_logprob - ro.logprobs[:, mb])) * used).sum() / used.sum())
            stats.append((pg_loss.item(), v_loss.item(), entropy.item(), approx_kl.item()))
    return stats


def train(cfg: PPOConfig, out: str | os.PathLike | None = None, resume: bool = False, progress: bool = True,
          stop_after: int | None = None, callback=None, tensorboard: bool = False, overwrite: bool = False,
          check_finite: bool = False, origin: dict | None = None):
    """Train; write ``metrics.csv``, ``episodes.csv``, ``provenance.json`` and checkpoints to ``out``.

    The run takes ``total_steps // (num_envs * num_steps)`` whole iterations (a config of less than
    one iteration is refused). With ``resume=True`` the run continues from ``out/checkpoint.pt``; on CPU with the same
    seed it ends with the same metrics as an uninterrupted run (steps/s aside).
    ``stop_after`` stops after that many iterations without a final checkpoint, as an
    interruption would. ``callback(row)``, if given, is called with every metrics row as it is
    written (e.g. to draw a live learning curve); ``tensorboard=True`` also logs to
    ``out/tensorboard/``. A folder that already holds a run is refused unless ``resume`` or
    ``overwrite``. ``check_finite=True`` refuses a NaN or infinite observation or reward where the
    env returns it (:class:`minirt.envs.FiniteCheck`, a debug check that leaves the numbers as they
    are). ``origin``: where the run comes from, added to its provenance (a sweep's run gives its folder
    as ``out``, the folder its recorded command names, and ``sweep``: the file and the grid point;
    :func:`minirt.sweep.run_origin`). Returns the list of metric rows (dicts).
    """
    cfg.check()
    T, B = cfg.num_steps, cfg.num_envs
    iterations = max(1, cfg.total_steps // (T * B))
    run = RunLoop(cfg, "ppo", METRIC_FIELDS, iterations * T * B, out=out, resume=resume, progress=progress,
                  stop_after=stop_after, callback=callback, tensorboard=tensorboard, overwrite=overwrite, origin=origin)

    # ----- environments, networks, the loop's state
    agent, timing, n_actions, obs_space = make_agent(cfg)
    actor, critic = agent.actor, make_net(cfg, obs_space, 1, actor=False)
    envs = make_envs(cfg, timing, check_finite=check_finite)
    burn_in = agent.burn_in(cfg.burn_in)
    if burn_in >= T:
        raise ValueError(f"burn_in ({burn_in}) must be smaller than num_steps ({T})")
    params = list(actor.parameters()) + list(critic.parameters())
    optimizer = torch.optim.Adam(params, lr=cfg.learning_rate, eps=cfg.adam_eps, fused=True)
    modules = dict(actor=actor, critic=critic, optimizer=optimizer)
    first_seed = train_env_seed(cfg, B)
    obs_np, info = envs.reset(seed=[first_seed + i for i in range(B)])
    next_obs = torch.as_tensor(obs_np)
    with torch.no_grad():
        start = agent.initial_state(B, obs=next_obs)  # instantaneous pass, as the paper
    loop = LoopState(0, next_obs, torch.zeros(B, dtype=torch.bool), torch.zeros(B, actor.last_action_dim),
                     np.asarray(info.get("env_steps", np.zeros(B)), dtype=np.int64), start)
    saved = run.begin(modules)
    if saved is not None:
        with run.resuming():  # a checkpoint that does not fit this run: one line naming it
            restore_env(envs, saved.pop("envs"))
            loop = run.loop_state(LoopState, renamed(saved, next_history="next_last_actions"), loop)

    while loop.iteration < iterations and not run.stopped(loop.iteration):
        it_start = time.perf_counter()
        if cfg.anneal_lr:
            optimizer.param_groups[0]["lr"] = cfg.learning_rate * (1 - loop.iteration / iterations)
        # ----- rollout, then advantages (one autocast region: the weights are cast once per rollout)
        with torch.no_grad(), autocast(cfg):
            ro = collect_rollout(cfg, agent, envs, loop, run, run.gen, n_actions)
            advantages, returns = advantages_and_returns(cfg, ro, critic, loop.next_obs)
        run.agent_steps += T * B
        # ----- update
        stats = update(cfg, ro, advantages, returns, agent, critic, optimizer, params, run.rng, burn_in)
        loop.iteration += 1
        # ----- log, evaluate, checkpoint
        recent = [r for _, r, _ in run.episodes[-20:]]
        pg_l, v_l, ent, kl = np.mean(stats, axis=0)
        row = dict(iteration=loop.iteration, agent_steps=run.agent_steps, env_steps=int(loop.env_steps_seen.sum()),
                   episodes=len(run.episodes), recent_return=float(np.mean(recent)) if recent else float("nan"),
                   policy_loss=float(pg_l), value_loss=float(v_l), entropy=float(ent), approx_kl=float(kl),
                   learning_rate=optimizer.param_groups[0]["lr"], steps_per_sec=T * B / (time.perf_counter() - it_start))
        run.log(row)
        if run.due_for_eval(run.agent_steps - T * B, run.agent_steps):
            with autocast(cfg):  # one autocast region: the weights are cast once, not at every step
                run.evaluate(lambda n, seed: make_envs(cfg, timing, n, seed, check_finite),
                             acting_policy(cfg, agent, n_actions), evaluation_start(agent),
                             sampled=lambda generator: acting_policy(cfg, agent, n_actions, generator))
        if loop.iteration == iterations or (cfg.checkpoint_every and loop.iteration % cfg.checkpoint_every == 0):
            run.save(modules, **vars(loop), envs=env_snapshot(envs))
        run.advance(T * B, steps_per_s=f"{row['steps_per_sec']:.0f}", ret=f"{row['recent_return']:.2f}")
    envs.close()
    return run.finish(int(loop.env_steps_seen.sum()))
