"""What PPO and SAC share: the run settings every agent has, and a run's files.

A run folder holds ``metrics.csv`` and ``episodes.csv`` (appended as training goes),
``provenance.json`` (command, config, seed, minirt commit, versions; steps and wall time
when finished) and ``checkpoint.pt`` (everything needed to resume exactly).
"""

from __future__ import annotations

import csv
import dataclasses
import json
import platform
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch

from ..envs import delta_layers_per_tick, repeats_for_delta
from ..nets import SKIPS
from ..provenance import command_line, git_commit

AGENTS = ("pipelined", "instantaneous", "sequential")
EPISODE_FIELDS = ["env_steps", "return", "length"]


@dataclass
class RunConfig:
    """Settings of every agent; PPO and SAC add their own (and their own defaults)."""
    env_id: str = field(default="", metadata={"help": "environment id (see minirt.make_env)"})
    total_steps: int = field(default=1_000_000, metadata={"help": "agent steps (summed over all envs)"})
    seed: int = field(default=0, metadata={"help": "seeds torch, numpy and the envs"})
    agent: str = field(default="pipelined", metadata={"help": f"one of {AGENTS}"})
    skip: str = field(default="none", metadata={"help": f"skip connections of the actor, one of {SKIPS}"})
    delta: str = field(default="1", metadata={"help": "neural execution time: an integer, or 1/m"})
    last_actions: int = field(default=0, metadata={"help": "last actions appended to the observation"})
    frames: int = field(default=1, metadata={"help": "stacked frames in the observation"})
    lstm: bool = field(default=False, metadata={"help": "LSTM stage in place of the second-last layer"})


def check_run_config(cfg: RunConfig, positive=()) -> None:
    """Raise ``ValueError`` for settings no agent can run; ``positive`` names fields that must be >= 1."""
    if cfg.agent not in AGENTS:
        raise ValueError(f"agent must be one of {AGENTS}; got {cfg.agent!r}")
    if cfg.skip not in SKIPS:
        raise ValueError(f"skip must be one of {', '.join(SKIPS)}; got {cfg.skip!r}")
    repeats_for_delta(cfg.delta)
    for name in ("total_steps", *positive):
        if int(getattr(cfg, name)) < 1:
            raise ValueError(f"{name} must be >= 1; got {getattr(cfg, name)}")
    if cfg.last_actions < 0 or cfg.frames < 1:
        raise ValueError("last_actions must be >= 0 and frames >= 1")
    if cfg.agent == "sequential" and delta_layers_per_tick(cfg.delta) != 1:
        raise ValueError("the sequential agent needs an integer delta")


def make_rngs(seed: int):
    """Seed torch and return the run's two other random streams: a torch generator (sampling
    actions) and a numpy generator (minibatches, replay)."""
    torch.manual_seed(seed)
    return torch.Generator().manual_seed(seed), np.random.default_rng(seed)


def rng_state(gen: torch.Generator, rng: np.random.Generator) -> dict:
    """The three random streams of a run, for a checkpoint."""
    return {"torch_rng": torch.get_rng_state(), "gen": gen.get_state(), "numpy_rng": rng.bit_generator.state}


def restore_rng(ck: dict, gen: torch.Generator, rng: np.random.Generator) -> None:
    """Put the streams saved by :func:`rng_state` back."""
    torch.set_rng_state(ck["torch_rng"])
    gen.set_state(ck["gen"])
    rng.bit_generator.state = ck["numpy_rng"]


def episode_rows(episodes):
    return [{"env_steps": e, "return": r, "length": ln} for e, r, ln in episodes]


def append_csv(path: Path, fields, rows) -> None:
    new = not path.exists()
    with path.open("a", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=fields)
        if new:
            writer.writeheader()
        writer.writerows(rows)
        f.flush()


def write_json(path: Path, data) -> None:
    """Write JSON atomically (temp file, then rename)."""
    tmp = path.with_suffix(path.suffix + ".tmp")
    tmp.write_text(json.dumps(data, indent=2, default=str))
    tmp.replace(path)


class RunFiles:
    """The files of one run in ``out`` (or nothing at all when ``out`` is None)."""

    def __init__(self, out, cfg, algo: str, metric_fields):
        self.out = Path(out) if out is not None else None
        self.cfg, self.algo, self.metric_fields = cfg, algo, metric_fields
        self.config = dataclasses.asdict(cfg)
        if self.out is not None:
            self.out.mkdir(parents=True, exist_ok=True)

    @property
    def checkpoint(self) -> Path | None:
        return self.out / "checkpoint.pt" if self.out is not None else None

    def start(self) -> None:
        """A fresh run: clear old metrics, write the provenance."""
        if self.out is None:
            return
        for name in ("metrics.csv", "episodes.csv"):
            (self.out / name).unlink(missing_ok=True)
        import gymnasium

        write_json(self.out / "provenance.json", {
            "command": command_line(), "algo": self.algo, "config": self.config, "seed": self.cfg.seed,
            "minirt_commit": git_commit(), "machine": platform.platform(), "out": str(self.out),
            "versions": {"python": platform.python_version(), "torch": torch.__version__,
                         "numpy": np.__version__, "gymnasium": gymnasium.__version__}})

    def load(self) -> dict:
        """The checkpoint to resume from; metrics written after it are dropped (they run again)."""
        if self.checkpoint is None or not self.checkpoint.exists():
            raise ValueError(f"--resume given but there is no checkpoint in {self.out}")
        ck = torch.load(self.checkpoint, weights_only=False)
        if ck["config"] != self.config:
            raise ValueError("the checkpoint was made with a different config; resume with the same flags")
        for name, fields, rows in (("metrics.csv", self.metric_fields, ck["rows"]),
                                   ("episodes.csv", EPISODE_FIELDS, episode_rows(ck["episodes"]))):
            (self.out / name).unlink(missing_ok=True)
            append_csv(self.out / name, fields, rows)
        return ck

    def save(self, rows, episodes, **state) -> None:
        """Write a checkpoint atomically."""
        if self.checkpoint is None:
            return
        tmp = self.checkpoint.with_suffix(".pt.tmp")
        torch.save(dict(config=self.config, rows=rows, episodes=episodes, **state), tmp)
        tmp.replace(self.checkpoint)

    def log(self, row, new_episodes) -> None:
        """Append one metrics row and the episodes that ended since the last one."""
        if self.out is None:
            return
        append_csv(self.out / "metrics.csv", self.metric_fields, [row])
        append_csv(self.out / "episodes.csv", EPISODE_FIELDS, episode_rows(new_episodes))

    def finish(self, wall_time_s: float, steps: int, env_steps: int) -> None:
        """Mark the run finished in its provenance, with its steps and wall time."""
        if self.out is None:
            return
        path = self.out / "provenance.json"
        prov = json.loads(path.read_text())
        prov["wall_time_s"] = prov.get("wall_time_s", 0.0) + wall_time_s
        prov.update(steps=steps, env_steps=env_steps, finished=True)
        write_json(path, prov)
