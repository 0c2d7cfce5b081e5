"""Training throughput: env steps/s of minirt PPO and SAC, pipelined actor against instantaneous.

    python scripts/bench_training.py [--algos ppo sac] [--ppo-steps 8192] [--sac-steps 3000]
                                     [--precision fp32 bf16] [--repeats 1] [--out results/bench_training_cpu.json]

PPO: MinAtar/Breakout-v0, the paper's CNN with proj-to-action-res, 32 envs x 32 steps.
SAC: Hopper-v4, 3-layer MLP with proj-from-obs, learning from step 1000 on.
Each in every precision asked for (bf16: the configs' ``precision``, autocast; fast where the
CPU has AMX).
Both are run with the pipelined actor and, in the same process, with an instantaneous actor of
the same size; the ratio is what to read. The pipelined rate is also given as a multiple of the
paper's public code on the same settings (``minirt.paper.PUBLIC_CODE_STEPS_PER_S``). Steps/s is
the mean over the measured part (PPO: all iterations after the first; SAC: the steps after
learning starts, over their time). Seed 0 (the configs' default). With ``--repeats``, each
number is the median of the repeats (the ratio: the median of the repeats' ratios). With
``--out``, the numbers are also written as JSON (atomically), with the command, the minirt
commit, the machine and the wall time.
"""
import argparse
import statistics
import time
from functools import partial

import torch

from minirt.paper import PUBLIC_CODE_STEPS_PER_S
from minirt.provenance import command_line, git_commit, write_json
from minirt.rl import ppo, sac
from minirt.rl.common import PRECISIONS
from minirt.speedup import machine_description


def ppo_rate(agent, steps, precision="fp32"):
    cfg = ppo.PPOConfig(env_id="MinAtar/Breakout-v0", total_steps=steps, skip="proj-to-action-res", agent=agent,
                        precision=precision)
    rows = ppo.train(cfg, progress=False)
    rates = [r["steps_per_sec"] for r in rows[1:]] or [rows[0]["steps_per_sec"]]
    return sum(rates) / len(rates)


def sac_rate(agent, steps, precision="fp32"):
    cfg = sac.SACConfig(env_id="Hopper-v4", total_steps=steps, skip="proj-from-obs", agent=agent,
                        learning_starts=1000, log_every=500, precision=precision)
    rows = sac.train(cfg, progress=False)
    steps = [(b["agent_steps"] - a["agent_steps"], b["steps_per_sec"]) for a, b in zip(rows, rows[1:])
             if a["agent_steps"] >= 1000]
    return sum(n for n, _ in steps) / sum(n / rate for n, rate in steps)  # all learning steps over their time


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--algos", nargs="+", choices=("ppo", "sac"), default=["ppo", "sac"],
                        help="algorithms to measure")
    parser.add_argument("--ppo-steps", type=int, default=8192, help="agent steps per PPO run (multiple of 1024)")
    parser.add_argument("--sac-steps", type=int, default=3000, help="agent steps per SAC run (> 1000)")
    parser.add_argument("--precision", nargs="+", choices=PRECISIONS, default=list(PRECISIONS),
                        help="precisions to measure, for each algorithm")
    parser.add_argument("--repeats", type=int, default=1,
                        help="measure each case this many times (pipelined, then instantaneous) and report medians; "
                             "a shared machine's speed drifts by tens of percent")
    parser.add_argument("--out", help="also write the results to this JSON file")
    args = parser.parse_args()
    if args.repeats < 1:
        parser.error(f"--repeats must be at least 1; got {args.repeats}")
    if args.ppo_steps < 1024:
        parser.error(f"--ppo-steps must be at least 1024 (one PPO iteration); got {args.ppo_steps}")
    if args.sac_steps <= 1000:
        parser.error(f"--sac-steps must be more than 1000 (learning starts at step 1000); got {args.sac_steps}")
    machine = machine_description()
    print(f"# {machine['cpu']}, {machine['cores']} cores, torch {machine['torch']}, {torch.get_num_threads()} threads")
    cases = []
    if "ppo" in args.algos:
        cases += [dict(algo="ppo", env_id="MinAtar/Breakout-v0", actor="CNN proj-to-action-res", precision=p,
                       steps=args.ppo_steps, fn=partial(ppo_rate, precision=p)) for p in args.precision]
    if "sac" in args.algos:
        cases += [dict(algo="sac", env_id="Hopper-v4", actor="MLP proj-from-obs", precision=p,
                       steps=args.sac_steps, fn=partial(sac_rate, precision=p)) for p in args.precision]
    t_all, results = time.perf_counter(), []
    for case in cases:
        fn = case.pop("fn")
        t0 = time.perf_counter()
        pairs = [(fn("pipelined", case["steps"]), fn("instantaneous", case["steps"])) for _ in range(args.repeats)]
        pipelined = statistics.median(p for p, _ in pairs)
        instant = statistics.median(i for _, i in pairs)
        ratio = statistics.median(p / i for p, i in pairs)
        public = PUBLIC_CODE_STEPS_PER_S[case["algo"]]
        results.append(dict(case, pipelined_steps_per_s=round(pipelined, 1), instantaneous_steps_per_s=round(instant, 1),
                            ratio=round(ratio, 3), public_code_steps_per_s=public,
                            times_public_code=round(pipelined / public, 2),
                            repeats=[[round(p, 3), round(i, 3)] for p, i in pairs]))
        spread = "" if args.repeats == 1 else (f", medians of {args.repeats}; pipelined from "
                                                f"{min(p for p, _ in pairs):.0f} to {max(p for p, _ in pairs):.0f}")
        print(f"{case['algo'].upper()} {case['env_id']}, {case['actor']}, {case['precision']}: pipelined "
              f"{pipelined:.0f} steps/s ({pipelined / public:.2f}x the public code's {public:.0f}), "
              f"instantaneous {instant:.0f} steps/s, ratio {ratio:.2f} "
              f"({time.perf_counter() - t0:.0f} s{spread})", flush=True)
    if args.out:
        write_json(args.out, dict(command=command_line(), minirt_commit=git_commit(), seed=0,
                                  threads=torch.get_num_threads(), wall_time_s=round(time.perf_counter() - t_all, 1),
                                  machine=machine, results=results))
        print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
