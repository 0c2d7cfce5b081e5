"""The paper's figure-5 ablation on a stored sweep: cut one input of a trained skip-connected actor's
output layer at evaluation, and measure the return that is left.

Each run of ``--variant`` at each ``--deltas`` is trained again from its sweep config (one thread, as
the sweep ran; on the CPU the archive was made on, the same weights and the same evaluation, which is
checked and recorded), then evaluated with its greedy action on the episodes of the run's own last
evaluation: as learned, and with each input of the output layer zeroed in turn
(``PipelinedMLP.zero_source``). Stored with its provenance in ``--out``.

    python scripts/zero_out.py                         # CartPole, MLP w/ skip N=3, delta 1 and 2
    python scripts/zero_out.py --deltas 2 --out /tmp/zero_out.json

An existing --out is kept unless --overwrite.
"""
import argparse
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import torch  # noqa: E402
from tqdm import tqdm  # noqa: E402

from minirt import checks, layer_sources, provenance, results, runs, sweep  # noqa: E402
from minirt.rl import ppo  # noqa: E402
from minirt.rl.common import evaluation_seed  # noqa: E402


def source_name(source: int, num_layers: int) -> str:
    """What an input of the output layer carries."""
    if source == 0:
        return "observation (skip)"
    return f"layer {source}" + (" (deep path)" if source == num_layers - 1 else " (skip)")


def zero_out_run(cfg, archived_eval: dict | None) -> dict:
    """Train one run again and evaluate it as learned and with each input of its output layer cut."""
    with tempfile.TemporaryDirectory(prefix="minirt-zero-out-") as tmp:
        ppo.train(cfg, out=tmp, progress=False)
        evals = [r for r in runs.read_eval(tmp) if r["policy"] == "deterministic"]
        actor = runs.read_checkpoint(Path(tmp) / runs.CHECKPOINT)["actor"]
    seed = evaluation_seed(cfg.seed, len(evals) - 1, cfg.eval_episodes)  # the last evaluation's episodes
    n = cfg.mlp_layers
    sources = layer_sources(n, cfg.skip)[n - 1]
    rows = [dict(cut="none", **ppo.evaluate_actor(cfg, actor, seed))]
    for source in sources:
        row = ppo.evaluate_actor(cfg, actor, seed, edit=lambda net, s=source: net.zero_source(n, s))
        rows.append(dict(cut=source_name(source, n), source=source, **row))
    same = archived_eval is not None and all(
        archived_eval[k] == evals[-1][k] for k in ("return_mean", "return_se", "length_mean"))
    return dict(seed=cfg.seed, delta=cfg.delta, episode_seed=seed, retrained_eval_matches_archive=same,
                evaluations=rows)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="zero_out.py", description=__doc__.split("\n\n")[0])
    parser.add_argument("--sweep", type=Path, default=ROOT / "configs" / "depth_delay_cartpole.yaml",
                        help="the sweep file whose runs are cut (default: configs/depth_delay_cartpole.yaml)")
    parser.add_argument("--variant", default="MLP w/ skip N=3", help="its variant (default 'MLP w/ skip N=3')")
    parser.add_argument("--deltas", nargs="+", default=["1", "2"], help="its deltas (default 1 2)")
    parser.add_argument("--out", type=Path, default=ROOT / "results" / "zero_out_cartpole.json")
    parser.add_argument("--overwrite", action="store_true", help="replace an existing --out")
    args = parser.parse_args(argv)
    try:
        spec = sweep.load_sweep(args.sweep)
        grid = sweep.expand(spec)
    except (OSError, ValueError) as e:
        parser.error(f"--sweep: {e}")
    variants = sorted({r.variant for r in grid})
    if args.variant not in variants:
        parser.error(f"--variant must be one of {variants}; got {args.variant!r}")
    deltas = sorted({r.delta for r in grid if r.variant == args.variant})
    if not args.deltas or any(d not in deltas for d in args.deltas):
        parser.error(f"--deltas must be among {deltas}; got {args.deltas}")
    chosen = [r for r in grid if r.variant == args.variant and r.delta in args.deltas]
    if spec["algo"] != "ppo" or any(r.config.skip == "none" or r.config.lstm or r.config.net == "cnn"
                                    for r in chosen):
        parser.error("--variant must be a PPO MLP with a skip connection and no LSTM")
    try:
        checks.check_output_file(args.out, "--out", overwrite=args.overwrite)
    except ValueError as e:
        parser.error(str(e))
    archive = results.RESULTS_DIR / "runs" / spec["name"] if results.RESULTS_DIR else None
    threads = torch.get_num_threads()
    torch.set_num_threads(1)  # as the sweeps ran
    start = time.perf_counter()
    out = []
    try:
        for run in tqdm(chosen, desc="zero-out", unit="run"):
            stored = None
            if archive is not None and (archive / run.name / runs.EVALS).exists():
                stored = [r for r in runs.read_eval(archive / run.name) if r["policy"] == "deterministic"][-1]
            out.append(dict(run=run.name, **zero_out_run(run.config, stored)))
    finally:
        torch.set_num_threads(threads)
    cfg = chosen[0].config
    result = provenance.record(sweep=str(args.sweep), variant=args.variant, deltas=args.deltas,
                               seeds=sorted({r.seed for r in chosen}), steps=cfg.total_steps,
                               episodes=cfg.eval_episodes, threads=1, runs=out,
                               wall_time_s=round(time.perf_counter() - start, 1))
    checks.write_json(args.out, result)
    print(f"stored in {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
