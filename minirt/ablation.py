"""The paper's figure-5 ablation on a stored sweep: cut one input of a trained skip-connected actor's output
layer at evaluation, and measure the return that is left.

    python -m minirt zero-out                  # CartPole, 'MLP w/ skip N=3', delta 1 and 2
    python -m minirt zero-out --deltas 2 --out /tmp/zero_out.json

Each run of the variant at each delta is trained again from its sweep config (one thread, as the sweep ran;
on the CPU the archive was made on, the same weights and the same evaluation, which is checked and
recorded), then evaluated with its greedy action on the episodes of the run's own last evaluation: as
learned, and with each input of the output layer zeroed in turn (``PipelinedMLP.zero_source``). The result
is stored with its provenance; an existing ``--out`` is kept unless ``--overwrite``.
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

from .checks import check_output_file, write_json
from .provenance import record
from .skips import layer_sources

DEFAULT_SWEEP = "configs/depth_delay_cartpole.yaml"
DEFAULT_VARIANT = "MLP w/ skip N=3"
DEFAULT_OUT = "results/zero_out_cartpole.json"


def source_name(source: int, num_layers: int) -> str:
    """What input ``source`` of the output layer of a ``num_layers``-layer net carries."""
    if source == 0:
        return "observation (skip)"
    return f"layer {source}" + (" (deep path)" if source == num_layers - 1 else " (skip)")


def zero_out_run(cfg, archived_eval: dict | None) -> dict:
    """Train one run of ``cfg`` (a PPO MLP config with a skip) again, and evaluate it as learned and with each
    input of its output layer cut, on the episodes of its last evaluation. ``archived_eval``: the archive's
    last deterministic evaluation row of the run, which the retrained one is compared with (None: none)."""
    from .rl import ppo
    from .rl.common import evaluation_seed
    from .runs import CHECKPOINT, read_checkpoint, read_eval

    with tempfile.TemporaryDirectory(prefix="minirt-zero-out-") as tmp:
        ppo.train(cfg, out=tmp, progress=False)
        evals = [r for r in read_eval(tmp) if r["policy"] == "deterministic"]
        actor = read_checkpoint(Path(tmp) / CHECKPOINT)["actor"]
    seed = evaluation_seed(cfg.seed, len(evals) - 1, cfg.eval_episodes)  # the last evaluation's episodes
    n = cfg.mlp_layers
    rows = [dict(cut="none", **ppo.evaluate_actor(cfg, actor, seed))]
    for source in layer_sources(n, cfg.skip)[n - 1]:
        row = ppo.evaluate_actor(cfg, actor, seed, edit=lambda net, s=source: net.zero_source(n, s))
        rows.append(dict(cut=source_name(source, n), source=source, **row))
    same = archived_eval is not None and all(
        archived_eval[k] == evals[-1][k] for k in ("return_mean", "return_se", "length_mean"))
    return dict(seed=cfg.seed, delta=cfg.delta, episode_seed=seed, retrained_eval_matches_archive=same,
                evaluations=rows)


def chosen_runs(sweep_file, variant: str = DEFAULT_VARIANT, deltas=("1", "2")) -> tuple[dict, list]:
    """``(spec, runs)``: the sweep file's runs of ``variant`` at ``deltas``, or a ``ValueError`` naming the
    argument: a variant the sweep lacks, a delta it lacks for that variant, a variant that is not a PPO MLP
    with a skip connection and no LSTM."""
    from . import sweep

    spec = sweep.load_sweep(sweep_file)
    grid = sweep.expand(spec)
    variants = sorted({r.variant for r in grid})
    if variant not in variants:
        raise ValueError(f"variant must be one of {variants}; got {variant!r}")
    known = sorted({r.delta for r in grid if r.variant == variant})
    deltas = [str(d) for d in deltas]
    if not deltas or any(d not in known for d in deltas):
        raise ValueError(f"deltas must be among {known}; got {deltas}")
    chosen = [r for r in grid if r.variant == variant and r.delta in deltas]
    if spec.get("algo", "ppo") != "ppo" or any(r.config.skip == "none" or r.config.lstm or r.config.net == "cnn"
                                                for r in chosen):
        raise ValueError("variant must be a PPO MLP with a skip connection and no LSTM")
    return spec, chosen


def zero_out(sweep_file=DEFAULT_SWEEP, variant: str = DEFAULT_VARIANT, deltas=("1", "2"), results_dir=None,
             progress: bool = True, command: str | None = None) -> dict:
    """The ablation of every chosen run (:func:`chosen_runs`), with one torch thread, as a record with its
    provenance (``command`` as given, default the one running). ``results_dir``: where the sweep's archive is
    (``results/``; its runs' last evaluations are compared with the retrained ones)."""
    import torch
    from tqdm.auto import tqdm

    from .runs import EVALS, read_eval

    spec, chosen = chosen_runs(sweep_file, variant, deltas)
    archive = Path(results_dir) / "runs" / spec["name"] if results_dir is not None else None
    threads = torch.get_num_threads()
    torch.set_num_threads(1)  # as the sweeps ran
    start = time.perf_counter()
    out = []
    try:
        for run in tqdm(chosen, desc="zero-out", unit="run", disable=not progress):
            stored = None
            if archive is not None and (archive / run.name / EVALS).exists():
                stored = [r for r in read_eval(archive / run.name) if r["policy"] == "deterministic"][-1]
            out.append(dict(run=run.name, **zero_out_run(run.config, stored)))
    finally:
        torch.set_num_threads(threads)
    cfg = chosen[0].config
    return record(command=command, sweep=str(sweep_file), variant=variant, deltas=[str(d) for d in deltas],
                  seeds=sorted({r.seed for r in chosen}), steps=cfg.total_steps, episodes=cfg.eval_episodes,
                  threads=1, runs=out, wall_time_s=round(time.perf_counter() - start, 1))


def add_arguments(parser):
    """The ``python -m minirt zero-out`` flags on ``parser``; returns the command's handler."""
    parser.add_argument("--sweep", default=DEFAULT_SWEEP, help=f"the sweep file whose runs are cut (default: {DEFAULT_SWEEP})")
    parser.add_argument("--variant", default=DEFAULT_VARIANT, help=f"its variant (default {DEFAULT_VARIANT!r})")
    parser.add_argument("--deltas", nargs="+", default=["1", "2"], help="its deltas (default 1 2)")
    parser.add_argument("--results-dir", default="results", help="where the sweep's archive is (default: results)")
    parser.add_argument("--out", default=DEFAULT_OUT, help=f"where the result goes (default: {DEFAULT_OUT})")
    parser.add_argument("--overwrite", action="store_true", help="replace an existing --out")
    return main_zero_out


def main_zero_out(args) -> int:
    chosen_runs(args.sweep, args.variant, args.deltas)  # its arguments refused before anything else
    check_output_file(args.out, "--out", overwrite=args.overwrite)
    result = zero_out(args.sweep, args.variant, args.deltas, results_dir=args.results_dir)
    write_json(args.out, result)
    print(f"stored in {args.out}")
    return 0
