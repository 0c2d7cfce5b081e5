"""What PPO and SAC share: the settings every agent has (:class:`RunConfig`), the last-action inputs, the
random-number state, evaluation and its seeds, and the loop that logs, evaluates and checkpoints
(:class:`RunLoop`). A run's files, their fields, the checkpoint format and the lock are
:mod:`minirt.runs`'s."""

from __future__ import annotations

import contextlib
import dataclasses
import re
import time
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import ClassVar

import numpy as np
import torch

from ..envs import env_family, make_env
from ..plain import ABSENT, check_like, from_plain
from ..runs import RunFiles
from ..skips import SKIPS, check_skip
from ..timing import Timing
from .agent import AGENTS, agent_class

PRECISIONS = ("fp32", "bf16")
#: Where ``last_actions`` go, appended to the observation (so a pipelined actor receives them as late
#: as the observation, like the public code's SAC), or into the actor's fully connected layers undelayed
#: (the agent's own a_(t-1) ... a_(t-K), Proposition 2's augmentation; the public code's PPO does this
#: with K = 1).
LAST_ACTION_INPUTS = ("observation", "actor")
#: The policies an evaluation plays. The deterministic one is PPO's most likely action and SAC's mean
#: action; with ``eval_sampled`` also the stochastic policy the agent trains (actions drawn from its
#: distribution).
EVAL_POLICIES = ("deterministic", "sampled")
MAX_SEED = 2**16  # run seeds 0 .. MAX_SEED - 1: every env seed below stays under gymnasium's 2**32
#: The longest run a config may ask for, in agent steps. A bound, so that a typo in an exponent fails
#: at once instead of after the first checkpoint.
MAX_TOTAL_STEPS = 10**12
EVAL_SEED_OFFSET = 2**31  # evaluation envs never share a seed with the training envs (all below 2**31)
EVAL_SEEDS_PER_RUN = 2**14  # evaluation episodes one run may play; run seed s owns a block of this many


@dataclass
class RunConfig:
    """Settings of every agent; PPO and SAC add their own (and their own defaults)."""
    ALGO: ClassVar[str] = ""  # the algorithm's name, its --algo ("ppo", "sac")
    env_id: str = field(default="", metadata={"help": "environment id (see minirt.make_env)"})
    total_steps: int = field(default=1_000_000, metadata={"help": "agent steps (summed over all envs)"})
    seed: int = field(default=0, metadata={"help": "seeds torch, numpy and the envs"})
    agent: str = field(default="pipelined", metadata={"help": f"the agent's name, one of {tuple(AGENTS)}"})
    skip: str = field(default="none", metadata={"help": f"skip connections of the actor, one of {SKIPS}"})
    delta: str = field(default="1", metadata={"help": "neural execution time: an integer, 1/m, or random tick "
                                               "lengths 'steps:probability,...' such as '1:0.9,2:0.1'"})
    last_actions: int = field(default=0, metadata={"help": "K: the agent's last K actions as an input"})
    last_actions_input: str = field(default="observation", metadata={
        "help": f"{LAST_ACTION_INPUTS}: where the last actions go: appended to the observation (they reach a "
                "pipelined actor as late as the observation), or into the actor's fully connected layers, "
                "undelayed (a_(t-1) ... a_(t-K))"})
    frames: int = field(default=1, metadata={"help": "stacked frames in the observation"})
    lstm: bool = field(default=False, metadata={"help": "LSTM stage in place of the second-last layer"})
    eval_every: int = field(default=0, metadata={"help": "agent steps between evaluations (0: only at the end)"})
    eval_episodes: int = field(default=8, metadata={"help": "episodes per evaluation, mean/greedy actions (0: none)"})
    eval_sampled: bool = field(default=False, metadata={
        "help": "also evaluate the stochastic policy: the same episodes (same env seeds) with actions drawn "
                "from the actor's distribution, by a generator seeded with the evaluation's seed"})
    threads: int = field(default=1, metadata={
        "help": "torch CPU threads during the run: 1 (the default) gives the same numbers on every run of a seed "
                "on one CPU; more can be faster, and change the last digits"})
    precision: str = field(default="fp32", metadata={"help": f"{PRECISIONS}: bf16 runs the networks' matrix products "
                                                              "and convolutions in bfloat16 (torch.autocast), faster "
                                                              "on CPUs with AMX, many times slower on CPUs without "
                                                              "bf16 instructions, where a run warns (python -m minirt "
                                                              "bench-training measures both); losses, weights and "
                                                              "optimiser state stay float32"})

    #: fields that must be >= 1 (each algorithm adds its own)
    POSITIVE: ClassVar[tuple] = ()
    #: fields with a closed range ``(low, high)`` (None for unbounded), each algorithm adds its own
    RANGES: ClassVar[dict] = {}

    def __post_init__(self):
        self.check()

    def timing(self, num_layers: int) -> Timing:
        """How this run's agent runs an actor of ``num_layers`` layers at its ``delta``
        (:meth:`minirt.rl.agent.PipelinedAgent.timing`): the one value the env, the actor and the audit read."""
        return agent_class(self.agent).timing(self.delta, num_layers)

    def check(self) -> None:
        """Raise ``ValueError`` for settings no agent can run (called when the config is made, and
        again when a run starts, in case a field was changed since)."""
        env_family(self.env_id)  # a registered env id, with its version
        self.timing(1)  # an agent that exists, a delta it can run, a tick an env can repeat
        if self.precision not in PRECISIONS:
            raise ValueError(f"precision must be one of {PRECISIONS}; got {self.precision!r}")
        check_skip(self.skip)
        for name in ("total_steps", "threads", *self.POSITIVE):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise ValueError(f"{name} must be an integer >= 1; got {value!r}")
        if self.total_steps > MAX_TOTAL_STEPS:
            shown = f"{self.total_steps:,}" if self.total_steps < 10**30 else f"a number of {len(str(self.total_steps))} digits"
            raise ValueError(f"total_steps must be at most {MAX_TOTAL_STEPS:,}; got {shown}")
        defaults = {f.name: f.default for f in dataclasses.fields(self)}
        for name, (low, high) in self.RANGES.items():
            value = getattr(self, name)
            counts = isinstance(defaults[name], int)  # a count (checkpoint_every, burn_in), not a real number
            if isinstance(value, bool) or not isinstance(value, int if counts else (int, float)) or not (
                    (low is None or value >= low) and (high is None or value <= high)):  # NaN fails both
                allowed = f"in [{low}, {high}]" if high is not None else f">= {low}"
                raise ValueError(f"{name} must be {'an integer' if counts else 'a number'} {allowed}; got {value!r}")
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or not 0 <= self.seed < MAX_SEED:
            raise ValueError(f"seed must be an integer in 0 .. {MAX_SEED - 1}; got {self.seed!r}")
        if self.last_actions < 0 or self.frames < 1:
            raise ValueError("last_actions must be >= 0 and frames >= 1")
        if self.last_actions_input not in LAST_ACTION_INPUTS:
            raise ValueError(f"last_actions_input must be one of {LAST_ACTION_INPUTS}; got {self.last_actions_input!r}")
        if self.last_actions_input == "actor" and self.last_actions < 1:
            raise ValueError("last_actions_input='actor' needs last_actions >= 1 (how many actions the actor reads)")
        if self.last_actions_input == "actor" and self.agent == "instantaneous":
            raise ValueError("last_actions_input='actor' needs a delayed agent ('pipelined' or 'sequential'): the "
                             "instantaneous agent sees the current observation and has no delay to make up for")
        if self.eval_every < 0 or self.eval_episodes < 0:
            raise ValueError(f"eval_every and eval_episodes must be >= 0; got {self.eval_every}, {self.eval_episodes}")
        evaluations = (self.total_steps // self.eval_every + 1) if self.eval_every else 1
        if evaluations * self.eval_episodes > EVAL_SEEDS_PER_RUN:
            raise ValueError(f"eval_episodes x evaluations ({self.eval_episodes} x {evaluations}) must be <= "
                             f"{EVAL_SEEDS_PER_RUN}, the evaluation seeds a run owns; raise eval_every or lower "
                             "eval_episodes")


#: The ``python -m minirt train`` flags whose names are not the field's, dashed (``--env`` for ``env_id``).
FLAG_ALIASES = {"env_id": "env", "total_steps": "steps"}


def config_flag(name: str) -> str:
    """The ``python -m minirt train`` flag of the config field ``name``."""
    return "--" + FLAG_ALIASES.get(name, name.replace("_", "-"))


def train_command(cfg: RunConfig, out=None) -> str:
    """The ``python -m minirt train`` command that runs ``cfg`` (a ``PPOConfig`` or ``SACConfig``): every
    setting that differs from the default, as its flag, so that a shell and a notebook run the same thing
    and a run's provenance says how to run it again (a test parses each stored one back to its config)."""
    parts = ["python -m minirt train", "--algo", cfg.ALGO]
    for f in dataclasses.fields(cfg):
        value = getattr(cfg, f.name)
        if value == f.default:
            continue
        flag = config_flag(f.name)
        if isinstance(value, bool):
            parts.append(flag if value else "--no-" + flag[2:])
        elif isinstance(value, tuple):
            parts += [flag, *map(str, value)]
        else:
            parts += [flag, str(value)]
    if out is not None:
        parts += ["--out", str(out)]
    return " ".join(parts)


def env_last_actions(cfg: RunConfig) -> int:
    """How many last actions the environment appends to the observation."""
    return cfg.last_actions if cfg.last_actions_input == "observation" else 0


def actor_last_actions(cfg: RunConfig) -> int:
    """K, how many last actions the actor reads undelayed (``num_last_actions`` of its net)."""
    return cfg.last_actions if cfg.last_actions_input == "actor" else 0


def push_action(last_actions: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
    """The last-action input of the next tick: ``action (B, W)`` in front of ``last_actions (B, K * W)``,
    the oldest dropped (most recent first, as the nets read it)."""
    width = action.shape[1]
    return torch.cat([action.to(last_actions.dtype), last_actions[:, :last_actions.shape[1] - width]], dim=1)


def clear_ended(last_actions: torch.Tensor, ended) -> torch.Tensor:
    """``last_actions (B, K * W)`` with the rows of the envs whose episode ended (``ended (B,)`` bool, a
    tensor or an array) set to zero: a new episode starts with no last actions."""
    ended = torch.as_tensor(ended, dtype=torch.bool)
    return last_actions * (~ended).to(last_actions.dtype)[:, None]


def renamed(saved: dict, **old_to_new: str) -> dict:
    """A checkpoint's loop state with the fields an older minirt named otherwise under their names now
    (``renamed(saved, next_history="next_last_actions")``), so that its checkpoints still resume."""
    return {old_to_new.get(key, key): value for key, value in saved.items()}


def train_env_seed(cfg: RunConfig, num_envs: int) -> int:
    """The seed of a run's first training env; env i gets this + i. Runs of different seeds with
    the same number of envs never share an env seed (seed s owns ``s * num_envs`` ... + num_envs - 1)."""
    return cfg.seed * num_envs


def native_bf16() -> bool | None:
    """Whether this CPU has bfloat16 matrix instructions (AVX512-BF16 or AMX), read from
    ``/proc/cpuinfo``; ``None`` where that file cannot be read (not Linux)."""
    try:
        flags = Path("/proc/cpuinfo").read_text()
    except OSError:
        return None
    return re.search(r"\b(avx512_bf16|amx_bf16)\b", flags) is not None


def autocast(cfg: RunConfig):
    """The autocast region for ``cfg.precision`` (bf16 on CPU; a no-op for fp32).

    Autocast casts a weight once per region, so a region must not span an optimiser step.
    """
    return torch.autocast("cpu", dtype=torch.bfloat16, enabled=cfg.precision == "bf16")


def make_rngs(seed: int):
    """Seed torch and return the run's two other random streams: a torch generator (sampling
    actions) and a numpy generator (minibatches, replay)."""
    torch.manual_seed(seed)
    return torch.Generator().manual_seed(seed), np.random.default_rng(seed)


def rng_snapshot(gen: torch.Generator, rng: np.random.Generator) -> dict:
    """The three random streams of a run, for a checkpoint."""
    return {"torch_rng": torch.get_rng_state(), "gen": gen.get_state(), "numpy_rng": rng.bit_generator.state}


def restore_rng(ck: dict, gen: torch.Generator, rng: np.random.Generator) -> None:
    """Put the streams saved by :func:`rng_snapshot` back (a ``ValueError`` if they are not such streams)."""
    for key in ("torch_rng", "gen"):
        if not (isinstance(ck[key], torch.Tensor) and ck[key].dtype == torch.uint8 and ck[key].dim() == 1):
            raise ValueError(f"{key}: not the state of a torch generator")
    torch.set_rng_state(ck["torch_rng"])
    gen.set_state(ck["gen"])
    rng.bit_generator.state = ck["numpy_rng"]


def due_for_eval(cfg: RunConfig, before: int, after: int, total: int) -> bool:
    """Whether an evaluation falls in the agent steps ``(before, after]`` (always at the end)."""
    if cfg.eval_episodes == 0:
        return False
    if after >= total:
        return True
    return cfg.eval_every > 0 and after // cfg.eval_every > before // cfg.eval_every


@torch.no_grad()
def evaluate(envs, policy, state, seed: int, max_steps: int = 27_000) -> dict:
    """Play one episode in each env of ``envs`` with ``policy``, in the delayed setting.

    Args:
        envs: a gymnasium vector env (``minirt.make_vec_env``, same wrappers as training).
        policy: ``policy(obs (B, ...) tensor, state, reset (B,) bool tensor) -> (actions array, state)``,
            e.g. the pipelined actor stepped one tick with its greedy / mean action (or a sampled one,
            drawn from a generator of the policy's own, never from a training stream).
        state: the policy's initial state for ``B`` envs, or a function of the first observation.
        seed: the envs are reset with ``seed, seed + 1, ...``; they draw from no training stream.
        max_steps: agent steps after which an episode still running is cut off (counted in
            ``unfinished``, its return so far used).

    Returns a row of :data:`minirt.runs.EVAL_FIELDS` (without ``agent_steps``).
    """
    obs, _ = envs.reset(seed=[seed + i for i in range(envs.num_envs)])
    obs = torch.as_tensor(obs)
    if callable(state):
        state = state(obs)
    n = envs.num_envs
    returns, lengths = np.zeros(n), np.zeros(n, dtype=np.int64)
    running = np.ones(n, dtype=bool)
    reset = torch.zeros(n, dtype=torch.bool)
    for _ in range(max_steps):
        actions, state = policy(obs, state, reset)
        obs_np, reward, term, trunc, _ = envs.step(actions)
        returns += np.where(running, reward, 0.0)
        lengths += running
        running &= ~np.logical_or(term, trunc)
        if not running.any():
            break
        obs, reset = torch.as_tensor(obs_np), torch.as_tensor(np.logical_or(term, trunc))
    envs.close()
    return dict(episodes=n, return_mean=float(returns.mean()),
                return_se=float(returns.std(ddof=1) / np.sqrt(n)) if n > 1 else float("nan"),
                length_mean=float(lengths.mean()), unfinished=int(running.sum()))


def evaluation_seed(run_seed: int, evaluation: int, episodes: int) -> int:
    """The env seed of the first episode of evaluation number ``evaluation`` (0, 1, ...) of the run of
    seed ``run_seed``; its episodes use this seed and the next ``episodes - 1``."""
    return EVAL_SEED_OFFSET + run_seed * EVAL_SEEDS_PER_RUN + evaluation * episodes


def record_evaluation(cfg: RunConfig, files: "RunFiles", evals: list, agent_steps: int, make_envs, policy,
                      state, sampled=None) -> dict:
    """Run the next evaluation of a run and keep it: ``make_envs(num_envs, seed)`` builds the
    evaluation envs; each row (with ``agent_steps`` and ``policy``) is appended to ``evals`` and to
    ``eval.csv``. Returns the deterministic policy's row.

    Evaluation ``k`` of a run of seed s resets its envs with seeds from ``evaluation_seed(s, k,
    eval_episodes)`` = ``EVAL_SEED_OFFSET + s * EVAL_SEEDS_PER_RUN + k * eval_episodes`` on: no
    two evaluations, of one run or of two runs of different seeds, share an episode seed, and none
    shares a training seed. With
    ``cfg.eval_sampled``, ``sampled(generator)`` gives the stochastic policy, which plays the same
    episodes (a paired comparison) drawing its actions from ``generator``, seeded with that seed.
    """
    if cfg.eval_sampled and sampled is None:
        raise ValueError("eval_sampled=True needs the agent's sampled policy (sampled=)")
    done = sum(r.get("policy", "deterministic") == "deterministic" for r in evals)
    seed = evaluation_seed(cfg.seed, done, cfg.eval_episodes)
    row = {"agent_steps": agent_steps, "policy": "deterministic",
           **evaluate(make_envs(cfg.eval_episodes, seed), policy, state, seed)}
    evals.append(row)
    files.log_eval(row)
    if cfg.eval_sampled:
        generator = torch.Generator().manual_seed(seed)
        extra = {"agent_steps": agent_steps, "policy": "sampled",
                 **evaluate(make_envs(cfg.eval_episodes, seed), sampled(generator), state, seed)}
        evals.append(extra)
        files.log_eval(extra)
    return row


def probe_spaces(cfg: RunConfig):
    """``(observation space, action space)`` of the run's env as the agent sees it (stacked frames and
    appended last actions included)."""
    probe = make_env(cfg.env_id, num_last_actions=env_last_actions(cfg), num_frames=cfg.frames)
    obs_space, act_space = probe.observation_space, probe.action_space
    probe.close()
    return obs_space, act_space


class RunLoop:
    """What every training loop does besides its algorithm, in one place: the run's files, its
    random streams, start or resume, the metrics rows (with the episodes they cover and the
    callback), the evaluation schedule, checkpoints, the progress bar and the finish.

    The run's books, kept in every checkpoint: ``rows`` (metrics), ``episodes`` (env steps, return and
    length of every finished episode), ``evals`` (evaluation rows) and ``agent_steps``. The loop
    itself (PPO's or SAC's) keeps its own state (the envs, the latches, the replay buffer) and hands
    it to :meth:`save`; :meth:`begin` gives it back on resume.

    ``total_steps`` is the agent steps of the whole run (its last evaluation, its finish);
    ``stop_after`` stops the loop early, as an interruption would, once :meth:`stopped` is asked
    with that count (in the loop's unit: PPO iterations, SAC agent steps). The other arguments are
    those of :func:`minirt.rl.ppo.train`, which checks ``cfg`` (:meth:`RunConfig.check`) before it
    makes the loop, as SAC's does.
    """

    def __init__(self, cfg: RunConfig, algo: str, metric_fields, total_steps: int, out=None, resume=False,
                 progress=True, stop_after=None, callback=None, tensorboard=False, overwrite=False, origin=None):
        if cfg.precision == "bf16" and native_bf16() is False:
            warnings.warn("precision='bf16' on a CPU without bf16 instructions (no avx512_bf16 or amx_bf16 in "
                          "/proc/cpuinfo): torch emulates bfloat16 here, which can be many times slower than "
                          "fp32 (python -m minirt bench-training measures both)", RuntimeWarning, stacklevel=3)
        self._threads = torch.get_num_threads()
        torch.set_num_threads(cfg.threads)  # before anything computes: the numbers depend on it
        self.cfg, self.total_steps, self.resume = cfg, total_steps, resume
        self.stop_after, self.callback, self.progress = stop_after, callback, progress
        origin = dict(origin or {})
        self.files = RunFiles(out, cfg, algo, metric_fields, tensorboard=tensorboard, overwrite=overwrite,
                              resume=resume, command=train_command(cfg, origin.get("out", out)), origin=origin)
        self.gen, self.rng = make_rngs(cfg.seed)  # gen: action sampling; rng: minibatches, replay
        self.rows, self.episodes, self.evals = [], [], []
        self.agent_steps, self.episodes_written, self.wall_time_s = 0, 0, 0.0
        self.bar, self._clock = None, time.perf_counter()

    def begin(self, modules: dict) -> dict | None:
        """Start the run (provenance written, old metrics cleared), or with ``resume`` load its
        checkpoint into ``modules`` (networks and optimisers by name), the random streams and the
        books. Returns the loop state saved with :meth:`save` (None for a fresh run); starts the
        clock and the progress bar."""
        saved = None
        if self.resume:
            ck = self.files.load()
            with self.resuming():
                for name, module in modules.items():
                    module.load_state_dict(ck[name])
                restore_rng(ck, self.gen, self.rng)
                self.rows, self.episodes, self.evals = ck["rows"], ck["episodes"], ck["evals"]
                books = ck["books"]
                check_like(books, dict(agent_steps=0, episodes_written=0, wall_time_s=0.0), "books")
                if not 0 <= books["episodes_written"] <= len(self.episodes) or books["agent_steps"] < 0:
                    raise ValueError(f"books: {books} do not fit the {len(self.episodes)} episodes stored")
                self.agent_steps, self.episodes_written = books["agent_steps"], books["episodes_written"]
                self.wall_time_s = books["wall_time_s"]
                saved = ck["loop"]
                if not isinstance(saved, dict):
                    raise ValueError(f"loop: a dict of the loop's state was expected; got {type(saved).__name__}")
        else:
            self.files.start()
        if self.progress:
            from tqdm.auto import tqdm

            self.bar = tqdm(total=self.total_steps, initial=self.agent_steps, unit="step", dynamic_ncols=True)
        self._clock = time.perf_counter()
        return saved

    @contextlib.contextmanager
    def resuming(self):
        """Around the restoring of a checkpoint's contents: whatever in them does not fit this run (a
        module's shapes, a random state, the env's, the loop's) is refused in one line naming the
        checkpoint, as a ``ValueError``; nothing of it is half-used."""
        try:
            yield
        except (ValueError, KeyError, TypeError, RuntimeError, IndexError, AttributeError) as err:
            what = " ".join(str(err).split())
            what = what if isinstance(err, ValueError) else f"{type(err).__name__}: {what}"
            raise ValueError(f"the checkpoint in {self.files.out} does not fit this run ({what[:160]}); "
                             "restart the run (--overwrite)") from None

    @staticmethod
    def loop_state(cls, saved: dict, fresh):
        """The loop state ``cls`` (a dataclass) from a checkpoint's ``saved`` fields (plain data,
        :func:`minirt.plain.from_plain`), checked to have the form of ``fresh``, the state this run
        starts from (:func:`minirt.plain.check_like`): same fields, tensors of the same shapes."""
        values = from_plain(saved, ABSENT, "loop")
        check_like(values, vars(fresh), "loop")
        return cls(**values)

    def stopped(self, done: int) -> bool:
        """Whether ``stop_after`` says to stop now, ``done`` units into the run."""
        return self.stop_after is not None and done >= self.stop_after

    def log(self, row: dict) -> None:
        """Keep one metrics row: in the books, in ``metrics.csv`` (with the episodes ended since the
        last row, in ``episodes.csv``), and through the callback."""
        self.rows.append(row)
        self.files.log(row, self.episodes[self.episodes_written:])
        self.episodes_written = len(self.episodes)
        if self.callback is not None:
            self.callback(row)

    def due_for_eval(self, before: int, after: int) -> bool:
        """Whether an evaluation falls in the agent steps ``(before, after]`` (always at the end)."""
        return due_for_eval(self.cfg, before, after, self.total_steps)

    def evaluate(self, make_envs, policy, state, sampled=None, digits: int = 3) -> dict:
        """The next evaluation (:func:`record_evaluation`), kept in the books and ``eval.csv``."""
        row = record_evaluation(self.cfg, self.files, self.evals, self.agent_steps, make_envs, policy, state,
                                sampled=sampled)
        if self.bar is not None:
            self.bar.write(f"eval at {row['agent_steps']} steps: return {row['return_mean']:.{digits}f} "
                           f"+- {row['return_se']:.{digits}f}")
        return row

    def save(self, modules: dict, **loop) -> None:
        """Write a checkpoint: ``modules``' states, the random streams, the books and the loop's state."""
        if self.files.checkpoint is None:
            return
        books = dict(agent_steps=self.agent_steps, episodes_written=self.episodes_written,
                     wall_time_s=self.wall_time_s + time.perf_counter() - self._clock)
        self.files.save(self.rows, self.episodes, self.evals, **rng_snapshot(self.gen, self.rng),
                        **{name: module.state_dict() for name, module in modules.items()}, books=books, loop=loop)

    def advance(self, steps: int, **postfix) -> None:
        """Move the progress bar on by ``steps`` agent steps, showing ``postfix``."""
        if self.bar is not None:
            self.bar.update(steps)
            if postfix:
                self.bar.set_postfix(**postfix)

    def finish(self, env_steps: int) -> list:
        """Close the bar and the files; a run that reached ``total_steps`` is marked finished in its
        provenance, with its steps and wall time. Returns the metrics rows."""
        if self.bar is not None:
            self.bar.close()
        if self.agent_steps >= self.total_steps:
            self.files.finish(self.wall_time_s + time.perf_counter() - self._clock, self.agent_steps, env_steps)
        self.files.close()
        torch.set_num_threads(self._threads)
        return self.rows
