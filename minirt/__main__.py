"""Command line: ``python -m minirt train ...`` and ``python -m minirt sweep FILE``.

    python -m minirt train --algo ppo --env MinAtar/Breakout-v0 --skip proj-to-action-res \\
        --delta 1 --last-actions 1 --steps 2000000 --seed 0 --out runs/breakout-skip
    python -m minirt sweep configs/minigrid_small.yaml
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time
from pathlib import Path

from .rl import ppo, sac

CONFIGS = {"ppo": ppo, "sac": sac}

ALIASES = {"env_id": "env", "total_steps": "steps", "last_actions": "last-actions"}


def _add_config_flags(parser: argparse.ArgumentParser, config_cls) -> None:
    for f in dataclasses.fields(config_cls):
        flag = "--" + ALIASES.get(f.name, f.name.replace("_", "-"))
        help_text = f"{f.metadata.get('help', '')} (default: {f.default})"
        if f.type in ("bool", bool):
            parser.add_argument(flag, dest=f.name, action=argparse.BooleanOptionalAction, default=f.default,
                                help=help_text)
        elif f.type in ("tuple", tuple):
            parser.add_argument(flag, dest=f.name, type=int, nargs="*", default=f.default, help=help_text)
        else:
            kind = {"int": int, "float": float, "str": str}.get(f.type, f.type)
            parser.add_argument(flag, dest=f.name, type=kind, default=f.default, help=help_text)


def train_command(cfg, out: str | None = None) -> str:
    """The ``python -m minirt train`` command that runs ``cfg`` (a ``PPOConfig`` or ``SACConfig``): every
    setting that differs from the default, as its flag, so a shell and a notebook run the same thing."""
    algo = "sac" if isinstance(cfg, sac.SACConfig) else "ppo"
    parts = ["python -m minirt train", "--algo", algo]
    for f in dataclasses.fields(cfg):
        value = getattr(cfg, f.name)
        if value == f.default:
            continue
        flag = "--" + ALIASES.get(f.name, f.name.replace("_", "-"))
        if isinstance(value, bool):
            parts.append(flag if value else "--no-" + flag[2:])
        elif isinstance(value, tuple):
            parts += [flag, *map(str, value)]
        else:
            parts += [flag, str(value)]
    if out is not None:
        parts += ["--out", str(out)]
    return " ".join(parts)


def _cuda() -> bool:
    import torch

    return torch.cuda.is_available()


def main(argv=None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    parser = argparse.ArgumentParser(prog="python -m minirt", description="minirt: real-time RL with pipelined networks")
    sub = parser.add_subparsers(dest="command", required=True)
    algo = "ppo"
    for i, arg in enumerate(argv):  # the train flags depend on --algo
        if arg == "--algo" and i + 1 < len(argv):
            algo = argv[i + 1]
        elif arg.startswith("--algo="):
            algo = arg.split("=", 1)[1]
    module = CONFIGS.get(algo, ppo)
    train = sub.add_parser("train", help="train one agent", description="Train one agent; metrics go to --out. "
                           "The flags below are those of the chosen --algo (see --algo sac --help for SAC's).")
    train.add_argument("--algo", choices=sorted(CONFIGS), default="ppo", help="ppo (discrete actions) or sac (continuous)")
    train.add_argument("--out", default=None, help="folder for metrics.csv, episodes.csv, provenance.json, "
                       "checkpoint.pt (default: a new folder runs/<algo>-<env>-s<seed>-<time>)")
    train.add_argument("--resume", action="store_true", help="continue the run in --out from its checkpoint")
    train.add_argument("--overwrite", action="store_true", help="replace the run that --out holds")
    train.add_argument("--no-progress", dest="progress", action="store_false", help="no progress bar")
    train.add_argument("--tensorboard", action="store_true", help="also log to OUT/tensorboard (needs tensorboard)")
    _add_config_flags(train, module.PPOConfig if module is ppo else module.SACConfig)
    sweep = sub.add_parser("sweep", help="run a grid of trainings through submitit and aggregate them",
                           description="Run every run of a sweep file (see minirt.sweep), then write results/<name>.csv.")
    sweep.add_argument("file", help="the sweep's YAML file, e.g. configs/minigrid_small.yaml")
    sweep.add_argument("--executor", choices=["local", "slurm"], default="local",
                       help="submitit executor: this machine, or a SLURM cluster")
    sweep.add_argument("--partition", default=None, help="SLURM partition (with --executor slurm)")
    sweep.add_argument("--max-parallel", type=int, default=None, help="local runs at once (default: all cores)")
    sweep.add_argument("--runs-dir", default="runs", help="where the runs write (default: runs)")
    sweep.add_argument("--results-dir", default="results", help="where the summary CSV goes (default: results)")
    sweep.add_argument("--only", action="append", default=[], metavar="KEY=VALUE",
                       help="run only the grid points with this env_id, variant, delta or seed (repeatable; "
                            "aggregation still covers every finished run)")
    sweep.add_argument("--aggregate-only", action="store_true", help="only aggregate the finished runs")
    sweep.add_argument("--status", action="store_true",
                       help="list where each run stands (archived, finished, partial, not started); run nothing")
    bench = sub.add_parser("bench-inference", help="time sequential against pipelined inference",
                           description="Time one action of an N-layer MLP four ways (minirt.speedup) and write JSON.")
    bench.add_argument("--layers", type=int, nargs="+", default=[1, 2, 3, 5, 10, 20, 30, 50, 100])
    bench.add_argument("--batches", type=int, nargs="+", default=[1, 64])
    bench.add_argument("--threads", type=int, nargs="+", default=[1, 2], help="CPU threads to try")
    bench.add_argument("--hidden", type=int, default=256)
    bench.add_argument("--skip", choices=["none", "proj-to-action"], default="none")
    bench.add_argument("--device", default="cuda" if _cuda() else "cpu")
    bench.add_argument("--cuda-graph", action="store_true", help="replay CUDA graphs (both sides)")
    bench.add_argument("--repeats", type=int, default=7)
    bench.add_argument("--out", default=None, help="JSON file to write (atomically)")
    args = parser.parse_args(argv)
    if args.command == "bench-inference":
        from . import speedup

        from .provenance import git_commit
        import time

        start = time.perf_counter()
        measured = speedup.benchmark(layers=args.layers, batches=args.batches, threads=args.threads,
                                     hidden=args.hidden, skip=args.skip, device=args.device, repeats=args.repeats,
                                     cuda_graph=args.cuda_graph)
        data = {"command": "python -m minirt bench-inference " + " ".join(argv[1:]), "minirt_commit": git_commit(),
                "seed": 0, "repeats": args.repeats, "wall_time_s": round(time.perf_counter() - start, 1), **measured}
        print(speedup.summary_table(data, layers=args.layers, batch=args.batches[0], threads=args.threads[0]))
        if args.out:
            speedup.write_results(data, args.out)
        return 0
    if args.command == "sweep":
        from .sweep import main_sweep

        try:
            return main_sweep(args)
        except (ValueError, OSError) as err:
            parser.exit(2, f"error: {err}\n")
    config_cls = module.PPOConfig if module is ppo else module.SACConfig
    names = {f.name for f in dataclasses.fields(config_cls)}
    values = {k: v for k, v in vars(args).items() if k in names}
    for key in ("channels", "strides"):
        if key in values:
            values[key] = tuple(values[key])
    try:
        cfg = config_cls(**values)
    except ValueError as err:
        parser.exit(2, f"error: {err}\n")
    if args.resume and args.overwrite:
        parser.exit(2, "error: --resume and --overwrite exclude each other\n")
    if args.resume and args.out is None:
        parser.exit(2, "error: --resume needs --out, the folder of the run to continue\n")
    out = Path(args.out) if args.out else default_out(algo, cfg)
    try:
        rows = module.train(cfg, out=out, resume=args.resume, progress=args.progress, tensorboard=args.tensorboard,
                            overwrite=args.overwrite)
    except ValueError as err:
        parser.exit(2, f"error: {err}\n")
    print(finished_line(out, rows))
    return 0


def default_out(algo: str, cfg) -> Path:
    """A new folder under ``runs/`` for a run started without ``--out``."""
    stamp = time.strftime("%Y%m%d-%H%M%S")
    base = Path("runs") / f"{algo}-{cfg.env_id.replace('/', '-').lower()}-s{cfg.seed}-{stamp}"
    out, n = base, 1
    while out.exists():
        n += 1
        out = base.with_name(f"{base.name}-{n}")
    return out


def finished_line(out: Path, rows) -> str:
    """The one line a finished run prints: where its files are, its steps, its recent training return
    (``recent_return``: the mean over its last episodes) and its last evaluation."""
    last = rows[-1] if rows else {}
    recent = last.get("recent_return", float("nan"))
    ret = f"recent training return {recent:.4g}" if recent == recent else "no episode finished yet"
    line = f"run in {out}: {last.get('agent_steps', 0):,} agent steps, {ret}"
    evals = out / "eval.csv"
    if evals.exists():
        from .results import read_eval

        det = [r for r in read_eval(out) if r["policy"] == "deterministic"]
        if det:
            line += f"; last evaluation {det[-1]['return_mean']:.4g} over {det[-1]['episodes']} episodes"
    return line


if __name__ == "__main__":
    sys.exit(main())
