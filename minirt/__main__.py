"""Command line: ``python -m minirt train ...``, ``python -m minirt sweep FILE``, and the benchmarks
``python -m minirt bench-inference`` (:mod:`minirt.speedup`) and ``bench-training`` (:mod:`minirt.bench`).

    python -m minirt train --algo ppo --env MinAtar/Breakout-v0 --skip proj-to-action-res \\
        --delta 1 --last-actions 1 --steps 2000000 --seed 0 --out runs/breakout-skip
    python -m minirt sweep configs/minigrid_small.yaml
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time
import typing
from pathlib import Path

from .rl import ALGOS, algorithm
from .rl.common import config_flag


def _add_config_flags(parser: argparse.ArgumentParser, config_cls) -> None:
    """One flag per field of ``config_cls``, typed by the field's annotation, help from its metadata."""
    types = typing.get_type_hints(config_cls)
    for f in dataclasses.fields(config_cls):
        flag = config_flag(f.name)
        help_text = f"{f.metadata.get('help', '')} (default: {f.default})"
        kind = types[f.name]
        if kind is bool:
            parser.add_argument(flag, dest=f.name, action=argparse.BooleanOptionalAction, default=f.default,
                                help=help_text)
        elif kind is tuple:  # the CNN's channels and strides
            parser.add_argument(flag, dest=f.name, type=int, nargs="*", default=f.default, help=help_text)
        else:
            parser.add_argument(flag, dest=f.name, type=kind, default=f.default, help=help_text)


def add_train_arguments(parser, algo: str):
    """The ``python -m minirt train`` flags for ``algo`` (one per field of its config); returns the
    command's handler, :func:`main_train`."""
    parser.add_argument("--algo", choices=ALGOS, default="ppo", help="ppo (discrete actions) or sac (continuous)")
    parser.add_argument("--out", default=None, help="folder for metrics.csv, episodes.csv, provenance.json, "
                        "checkpoint.pt (default: a new folder runs/<algo>-<env>-s<seed>-<time>)")
    parser.add_argument("--resume", action="store_true", help="continue the run in --out from its checkpoint")
    parser.add_argument("--overwrite", action="store_true", help="replace the run that --out holds")
    parser.add_argument("--no-progress", dest="progress", action="store_false", help="no progress bar")
    parser.add_argument("--tensorboard", action="store_true", help="also log to OUT/tensorboard (needs tensorboard)")
    parser.add_argument("--check-finite", action="store_true",
                        help="debug check: stop at the first NaN or infinite observation or reward")
    _add_config_flags(parser, algorithm(algo).Config)
    return main_train


def main_train(args) -> int:
    """``python -m minirt train``: build the config from the flags, train, print one closing line."""
    module = algorithm(args.algo)
    config_cls = module.Config
    names = {f.name for f in dataclasses.fields(config_cls)}
    values = {k: v for k, v in vars(args).items() if k in names}
    for key in ("channels", "strides"):
        if key in values:
            values[key] = tuple(values[key])
    cfg = config_cls(**values)
    if args.resume and args.overwrite:
        raise ValueError("--resume and --overwrite exclude each other")
    if args.resume and args.out is None:
        raise ValueError("--resume needs --out, the folder of the run to continue")
    if args.out is not None and not str(args.out).strip():
        raise ValueError("--out is empty; give the run's folder (or leave --out out for a new folder under runs/)")
    out = Path(args.out) if args.out else default_out(args.algo, cfg)
    rows = module.train(cfg, out=out, resume=args.resume, progress=args.progress, tensorboard=args.tensorboard,
                        overwrite=args.overwrite, check_finite=args.check_finite)
    print(finished_line(out, rows))
    return 0


def main(argv=None) -> int:
    """``python -m minirt COMMAND ...``: each command's flags and handler live beside what it runs."""
    from . import ablation, bench, speedup, sweep

    argv = list(sys.argv[1:] if argv is None else argv)
    parser = argparse.ArgumentParser(prog="python -m minirt", description="minirt: real-time RL with pipelined networks")
    sub = parser.add_subparsers(dest="command", required=True)
    algo = "ppo"
    for i, arg in enumerate(argv):  # the train flags depend on --algo
        if arg == "--algo" and i + 1 < len(argv):
            algo = argv[i + 1]
        elif arg.startswith("--algo="):
            algo = arg.split("=", 1)[1]
    commands = {
        "train": add_train_arguments(sub.add_parser(
            "train", help="train one agent", description="Train one agent; metrics go to --out. The flags below "
            "are those of the chosen --algo (see --algo sac --help for SAC's)."), algo if algo in ALGOS else "ppo"),
        "sweep": sweep.add_arguments(sub.add_parser(
            "sweep", help="run a grid of trainings through submitit and aggregate them",
            description="Run every run of a sweep file (see minirt.sweep), then write results/<name>.csv.")),
        "bench-inference": speedup.add_arguments(sub.add_parser(
            "bench-inference", help="time sequential against pipelined inference",
            description="Time one action of an N-layer MLP: the kernels and minirt's own net (minirt.speedup); "
            "write JSON.")),
        "zero-out": ablation.add_arguments(sub.add_parser(
            "zero-out", help="the figure-5 ablation: cut each input of a trained actor's output layer",
            description=ablation.__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)),
        "bench-training": bench.add_arguments(sub.add_parser(
            "bench-training", help="training steps/s, pipelined against instantaneous actors",
            description=bench.__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)),
    }
    args = parser.parse_args(argv)
    try:
        return commands[args.command](args)
    except (ValueError, OSError) as err:
        _close_progress_bars()
        parser.exit(2, f"error: {err}\n")
    except KeyboardInterrupt:  # Ctrl-C, or SIGTERM to a sweep: one line, not a traceback
        _close_progress_bars()
        parser.exit(130, "interrupted\n")


def _close_progress_bars() -> None:
    """End the progress bars a failed command left open, so that its last line starts a line of its own."""
    tqdm = sys.modules.get("tqdm")
    for bar in list(getattr(getattr(tqdm, "tqdm", None), "_instances", ())):
        bar.close()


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
    from .runs import EVALS, read_eval

    if (out / EVALS).exists():
        det = [r for r in read_eval(out) if r["policy"] == "deterministic"]
        if det:
            line += f"; last evaluation {det[-1]['return_mean']:.4g} over {det[-1]['episodes']} episodes"
    return line


if __name__ == "__main__":
    sys.exit(main())
