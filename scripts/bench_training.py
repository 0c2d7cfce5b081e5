"""Training throughput: env steps/s of minirt PPO and SAC, pipelined actor against instantaneous.

    python scripts/bench_training.py [--ppo-steps 8192] [--sac-steps 3000] [--precision fp32 bf16]

PPO: MinAtar/Breakout-v0, the paper's CNN with proj-to-action-res, 32 envs x 32 steps, in each
precision asked for (bf16: ``PPOConfig.precision``, autocast; fast where the CPU has AMX).
SAC: Hopper-v4, 3-layer MLP with proj-from-obs, learning from step 1000 on (float32).
Both are run with the pipelined actor and, in the same process, with an instantaneous actor of
the same size; the ratio is what to read. Steps/s is the mean over the measured part (PPO: all
iterations after the first; SAC: the steps after learning starts).
"""
import argparse
import os
import platform
import time
from functools import partial

import torch

from minirt.rl import ppo, sac


def ppo_rate(agent, steps, precision="fp32"):
    cfg = ppo.PPOConfig(env_id="MinAtar/Breakout-v0", total_steps=steps, skip="proj-to-action-res", agent=agent,
                        precision=precision)
    rows = ppo.train(cfg, progress=False)
    rates = [r["steps_per_sec"] for r in rows[1:]] or [rows[0]["steps_per_sec"]]
    return sum(rates) / len(rates)


def sac_rate(agent, steps):
    cfg = sac.SACConfig(env_id="Hopper-v4", total_steps=steps, skip="proj-from-obs", agent=agent,
                        learning_starts=1000, log_every=500)
    rows = sac.train(cfg, progress=False)
    learn = [r["steps_per_sec"] for r in rows if r["agent_steps"] > 1000]
    return sum(learn) / len(learn)


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--ppo-steps", type=int, default=8192)
    parser.add_argument("--sac-steps", type=int, default=3000)
    parser.add_argument("--precision", nargs="+", choices=ppo.PRECISIONS, default=list(ppo.PRECISIONS),
                        help="PPO precisions to measure")
    args = parser.parse_args()
    print(f"# {platform.processor() or platform.machine()}, {os.cpu_count()} cores, torch {torch.__version__}, "
          f"{torch.get_num_threads()} threads")
    cases = [(f"PPO MinAtar Breakout, CNN proj-to-action-res, {p}", partial(ppo_rate, precision=p), args.ppo_steps)
             for p in args.precision]
    cases.append(("SAC Hopper-v4, MLP proj-from-obs, fp32", sac_rate, args.sac_steps))
    for name, fn, steps in cases:
        t0 = time.perf_counter()
        pipelined = fn("pipelined", steps)
        instant = fn("instantaneous", steps)
        print(f"{name}: pipelined {pipelined:.0f} steps/s, instantaneous {instant:.0f} steps/s, "
              f"ratio {pipelined / instant:.2f} ({time.perf_counter() - t0:.0f} s)", flush=True)


if __name__ == "__main__":
    main()
