"""Grids of training runs through submitit, and their aggregation into ``results/``.

A sweep file (YAML) names a base config and a grid::

    name: minigrid_small
    algo: ppo
    base: {total_steps: 100000}
    grid:
      env_id: [MiniGrid-Empty-Random-5x5-v0]
      variant:                       # named architectures: overrides of the base config
        PPO: {agent: instantaneous}
        CNN w/ skip: {skip: proj-to-action-res}
      delta: ["1"]
      seed: [0, 1, 2]

``python -m minirt sweep configs/minigrid_small.yaml`` runs every combination through
submitit: its local executor on this machine (at most ``--max-parallel`` runs at once,
default: all cores), or SLURM with ``--executor slurm --partition NAME``. Each run writes to
``runs/<name>/<run>/`` and resumes from its checkpoint if it was cut off; finished runs are
skipped. Runs start seed by seed (seed 0 of every variant first), so a sweep that is cut off
leaves every variant with the same number of seeds. Then :func:`aggregate` writes ``results/<name>.csv`` (atomically): per env, variant
and delta, the mean and standard error over seeds of the final-10% return, with the command,
steps, seeds, minirt commit and wall time on every row.
"""

from __future__ import annotations

import csv
import dataclasses
import itertools
import json
import math
import os
import re
import sys
import time
from pathlib import Path

import numpy as np
import yaml

from .rl import ppo, sac

ALGOS = {"ppo": (ppo.PPOConfig, ppo.train, ppo.check_config), "sac": (sac.SACConfig, sac.train, sac.check_config)}
RESULT_FIELDS = ["env_id", "variant", "delta", "n_seeds", "seeds", "steps", "final_return_mean",
                 "final_return_se", "wall_time_s", "minirt_commit", "command"]


@dataclasses.dataclass
class Run:
    """One point of the grid."""
    name: str
    env_id: str
    variant: str
    delta: str
    seed: int
    config: object


def load_sweep(path) -> dict:
    """Read and check a sweep file."""
    spec = yaml.safe_load(Path(path).read_text())
    if not isinstance(spec, dict) or "name" not in spec or "grid" not in spec:
        raise ValueError(f"{path}: a sweep file needs 'name' and 'grid'")
    if not re.fullmatch(r"[A-Za-z0-9_.-]+", str(spec["name"])):
        raise ValueError(f"{path}: name must use letters, digits, '_', '.', '-' only; got {spec['name']!r}")
    algo = spec.get("algo", "ppo")
    if algo not in ALGOS:
        raise ValueError(f"{path}: algo must be one of {sorted(ALGOS)}; got {algo!r}")
    grid = spec["grid"]
    for key in ("env_id", "seed"):
        if not grid.get(key):
            raise ValueError(f"{path}: grid.{key} must list at least one value")
    return spec


def expand(spec: dict) -> list[Run]:
    """Every run of the grid, with its full config (checked before anything starts)."""
    config_cls, _, check = ALGOS[spec.get("algo", "ppo")]
    names = {f.name for f in dataclasses.fields(config_cls)}
    grid = spec["grid"]
    variants = grid.get("variant") or {"default": {}}
    deltas = [str(d) for d in grid.get("delta", ["1"])]
    runs = []
    for env_id, (variant, overrides), delta, seed in itertools.product(grid["env_id"], variants.items(),
                                                                      deltas, grid["seed"]):
        values = {**(spec.get("base") or {}), **(overrides or {}), "env_id": env_id, "delta": delta, "seed": int(seed)}
        unknown = set(values) - names
        if unknown:
            raise ValueError(f"unknown config keys {sorted(unknown)} in variant {variant!r}")
        for key in ("channels", "strides"):
            if key in values:
                values[key] = tuple(values[key])
        config = config_cls(**values)
        check(config)
        slug = re.sub(r"[^A-Za-z0-9]+", "-", f"{env_id}_{variant}_d{delta}").strip("-").lower()
        runs.append(Run(f"{slug}_s{seed}", env_id, variant, delta, int(seed), config))
    return runs


def _run_one(algo: str, config, out: str) -> str:
    """The job submitit runs: train, resuming from a checkpoint if one exists."""
    _, train, _ = ALGOS[algo]
    out_path = Path(out)
    prov = out_path / "provenance.json"
    if prov.exists() and json.loads(prov.read_text()).get("finished"):
        return out
    resume = (out_path / "checkpoint.pt").exists()
    train(config, out=out_path, resume=resume, progress=False)
    return out


def run_sweep(path, executor: str = "local", partition: str | None = None, max_parallel: int | None = None,
              runs_dir="runs", results_dir="results", timeout_min: int = 24 * 60) -> Path:
    """Run (or finish) every run of the sweep file, then aggregate. Returns the results CSV path."""
    import submitit

    spec = load_sweep(path)
    runs = expand(spec)
    algo = spec.get("algo", "ppo")
    root = Path(runs_dir) / spec["name"]
    root.mkdir(parents=True, exist_ok=True)
    if executor == "local":
        ex = submitit.LocalExecutor(folder=root / "_submitit")
        ex.update_parameters(timeout_min=timeout_min)
    elif executor == "slurm":
        if not partition:
            raise ValueError("--executor slurm needs --partition")
        ex = submitit.AutoExecutor(folder=root / "_submitit", cluster="slurm")
        ex.update_parameters(timeout_min=timeout_min, slurm_partition=partition, cpus_per_task=2)
    else:
        raise ValueError(f"executor must be 'local' or 'slurm'; got {executor!r}")
    limit = max_parallel or os.cpu_count() or 1
    pending, running = sorted(runs, key=lambda r: r.seed), []  # seed 0 of every variant first
    os.environ.setdefault("OMP_NUM_THREADS", "1")  # one core per run
    while pending or running:
        while pending and (executor == "slurm" or len(running) < limit):
            run = pending.pop(0)
            job = ex.submit(_run_one, algo, run.config, str(root / run.name))
            running.append((run, job))
            print(f"submitted {run.name} ({job.job_id})", flush=True)
        still = []
        for run, job in running:
            if job.done():
                job.result()  # raises if the run failed
                print(f"finished {run.name}", flush=True)
            else:
                still.append((run, job))
        running = still
        if running:
            time.sleep(2)
    return aggregate(path, runs_dir=runs_dir, results_dir=results_dir)


def final_return(run_dir: Path, fraction: float = 0.1) -> float:
    """Mean return of the episodes that ended in the last ``fraction`` of the run's env steps."""
    with (run_dir / "episodes.csv").open() as f:
        rows = [(float(r["env_steps"]), float(r["return"])) for r in csv.DictReader(f)]
    if not rows:
        return float("nan")
    total = json.loads((run_dir / "provenance.json").read_text()).get("env_steps") or rows[-1][0]
    tail = [ret for steps, ret in rows if steps >= (1 - fraction) * total]
    return float(np.mean(tail)) if tail else rows[-1][1]


def aggregate(path, runs_dir="runs", results_dir="results") -> Path:
    """Write ``results/<name>.csv`` from the finished runs of the sweep (atomically)."""
    spec = load_sweep(path)
    root = Path(runs_dir) / spec["name"]
    groups: dict[tuple, list] = {}
    for run in expand(spec):
        run_dir = root / run.name
        prov_path = run_dir / "provenance.json"
        if not prov_path.exists() or not json.loads(prov_path.read_text()).get("finished"):
            continue
        prov = json.loads(prov_path.read_text())
        groups.setdefault((run.env_id, run.variant, run.delta), []).append((run, final_return(run_dir), prov))
    out_dir = Path(results_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    command = " ".join(["python -m minirt sweep", str(path)])
    rows = []
    for (env_id, variant, delta), items in groups.items():
        vals = np.array([v for _, v, _ in items])
        se = float(vals.std(ddof=1) / math.sqrt(len(vals))) if len(vals) > 1 else float("nan")
        rows.append(dict(env_id=env_id, variant=variant, delta=delta, n_seeds=len(vals),
                         seeds=" ".join(str(r.seed) for r, _, _ in items),
                         steps=items[0][2].get("steps"), final_return_mean=float(vals.mean()), final_return_se=se,
                         wall_time_s=round(sum(p.get("wall_time_s", 0.0) for _, _, p in items), 1),
                         minirt_commit=" ".join(sorted({p.get("minirt_commit", "?")[:12] for _, _, p in items})),
                         command=command))
    target = out_dir / f"{spec['name']}.csv"
    tmp = target.with_suffix(".csv.tmp")
    with tmp.open("w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=RESULT_FIELDS)
        writer.writeheader()
        writer.writerows(rows)
    tmp.replace(target)
    return target


def main_sweep(args) -> int:
    if args.aggregate_only:
        target = aggregate(args.file, runs_dir=args.runs_dir, results_dir=args.results_dir)
    else:
        target = run_sweep(args.file, executor=args.executor, partition=args.partition,
                           max_parallel=args.max_parallel, runs_dir=args.runs_dir, results_dir=args.results_dir)
    print(f"wrote {target}", file=sys.stderr)
    return 0
