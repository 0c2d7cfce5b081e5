"""Training throughput: env steps/s of minirt PPO and SAC, pipelined actor against instantaneous.

    python -m minirt bench-training [--algos ppo sac] [--ppo-steps 8192] [--sac-steps 3000]
                                    [--precision fp32 bf16] [--repeats 1] [--threads 1] [--anatomy]
                                    [--out results/bench_training_cpu.json]

PPO: MinAtar/Breakout-v0, the paper's CNN with proj-to-action-res, 32 envs x 32 steps.
SAC: Hopper-v4, 3-layer MLP with proj-from-obs, learning from step 1000 on.
Each in every precision asked for (bf16: the configs' ``precision``, autocast; fast where the
CPU has AMX); by default float32, and bf16 too where the CPU runs it natively (the record's
``machine.native_bf16``).
Both are run with the pipelined actor and, in the same process, with an instantaneous actor of
the same size, with ``--threads`` torch threads (1 by default, as training runs use); the ratio is what
to read. No ratio against the paper's public code is printed:
its figures in ``minirt.paper.PUBLIC_CODE_STEPS_PER_S`` were measured on another day, and a
ratio against a constant on a machine whose speed swings by 2x is not a measurement. Steps/s is
the mean over the measured part (PPO: all iterations after the first; SAC: the steps after
learning starts, over their time). Seed 0 (the configs' default). With ``--repeats``, each
number is the median of the repeats (the ratio: the median of the repeats' ratios). With
``--out``, the numbers are also written as JSON (atomically), with the command, the minirt
commit, the machine and the wall time.

``--anatomy`` also says where a float32 pipelined SAC step's time goes: the floating-point
operations of its matrix products (counted by ``torch.utils.flop_counter``), the time they would
take at this machine's float32 matmul rate on large matrices (``minirt.speedup.measure_matmul``),
and the step measured again, back to back with the same SAC at every width cut to 16, where almost
nothing is arithmetic (medians of the repeats).
"""
from __future__ import annotations

import os
import statistics
import time
from functools import partial

import torch
from torch.utils.flop_counter import FlopCounterMode

from .provenance import check_output_file, record, write_json
from .rl import ppo, sac
from .rl.common import PRECISIONS, native_bf16
from .speedup import machine_description, measure_matmul


def ppo_rate(agent, steps, precision="fp32", threads=1):
    cfg = ppo.PPOConfig(env_id="MinAtar/Breakout-v0", total_steps=steps, skip="proj-to-action-res", agent=agent,
                        precision=precision, threads=threads)
    rows = ppo.train(cfg, progress=False)
    rates = [r["steps_per_sec"] for r in rows[1:]] or [rows[0]["steps_per_sec"]]
    return sum(rates) / len(rates)


def sac_config(**overrides):
    """The benchmark's SAC: Hopper, 3-layer MLP with proj-from-obs (``overrides``: the other settings)."""
    return sac.SACConfig(env_id="Hopper-v4", skip="proj-from-obs", **overrides)


def sac_rate(agent, steps, precision="fp32", hidden=256, threads=1):
    cfg = sac_config(total_steps=steps, agent=agent, learning_starts=1000, log_every=500, precision=precision,
                     hidden=hidden, threads=threads)
    rows = sac.train(cfg, progress=False)
    steps = [(b["agent_steps"] - a["agent_steps"], b["steps_per_sec"]) for a, b in zip(rows, rows[1:])
             if a["agent_steps"] >= 1000]
    return sum(n for n, _ in steps) / sum(n / rate for n, rate in steps)  # all learning steps over their time


def sac_matmul_flop_per_step(learning_steps=20):
    """Floating-point operations of the matrix products in one learning step of the benchmark's SAC."""
    def counted(total):
        cfg = sac_config(total_steps=total, learning_starts=10, eval_episodes=0, log_every=total)
        with FlopCounterMode(display=False) as counter:
            sac.train(cfg, progress=False)
        return counter.get_total_flops()

    # learning steps alternate with and without actor updates (policy_frequency 2): count an even number
    return (counted(10 + learning_steps) - counted(10)) / learning_steps


def sac_anatomy(steps, repeats, narrow_hidden=16, threads=1):
    """Where a float32 pipelined SAC step's time goes: its matrix products against the step, and the
    step at widths ``narrow_hidden`` (measured back to back with the full-width one, repeat by repeat);
    the matrix-product rate and the steps with ``threads`` torch threads."""
    flop = sac_matmul_flop_per_step()
    old_threads = torch.get_num_threads()
    torch.set_num_threads(threads)
    try:
        matmul_gflop_s = measure_matmul()
    finally:
        torch.set_num_threads(old_threads)
    pairs = [(sac_rate("pipelined", steps, threads=threads),
              sac_rate("pipelined", steps, hidden=narrow_hidden, threads=threads)) for _ in range(repeats)]
    full, narrow = (statistics.median(rates) for rates in zip(*pairs))
    return dict(matmul_flop_per_step=flop, matmul_gflop_per_s=round(matmul_gflop_s, 1),
                step_ms_at_matmul_rate=round(flop / matmul_gflop_s / 1e6, 3),
                steps_per_s=round(full, 1), step_ms=round(1e3 / full, 2), narrow_hidden=narrow_hidden,
                narrow_steps_per_s=round(narrow, 1), narrow_step_ms=round(1e3 / narrow, 2),
                repeats=[[round(f, 3), round(n, 3)] for f, n in pairs])


def add_arguments(parser):
    """The ``python -m minirt bench-training`` flags on ``parser``; returns the handler, :func:`main`."""
    parser.add_argument("--algos", nargs="+", choices=("ppo", "sac"), default=["ppo", "sac"],
                        help="algorithms to measure")
    parser.add_argument("--ppo-steps", type=int, default=8192, help="agent steps per PPO run (multiple of 1024)")
    parser.add_argument("--sac-steps", type=int, default=3000, help="agent steps per SAC run (> 1000)")
    parser.add_argument("--precision", nargs="+", choices=PRECISIONS, default=None,
                        help="precisions to measure, for each algorithm (default: fp32, and bf16 where the CPU "
                             "runs it natively; emulated bf16 is many times slower)")
    parser.add_argument("--repeats", type=int, default=1,
                        help="measure each case this many times (pipelined, then instantaneous) and report medians; "
                             "a shared machine's speed drifts by tens of percent")
    parser.add_argument("--threads", type=int, default=1,
                        help="torch threads (default 1, as training runs use unless told otherwise)")
    parser.add_argument("--anatomy", action="store_true",
                        help="also say where a float32 SAC step's time goes (needs --algos sac and fp32)")
    parser.add_argument("--out", help="also write the results to this JSON file")
    parser.add_argument("--overwrite", action="store_true", help="replace the file --out names if it exists")
    return main


def main(args) -> int:
    """Measure the cases ``args`` asks for, print them, and write the JSON record with ``--out``."""
    if args.repeats < 1:
        raise ValueError(f"--repeats must be at least 1; got {args.repeats}")
    if args.out:
        check_output_file(args.out, overwrite=args.overwrite)
    if args.ppo_steps < 1024:
        raise ValueError(f"--ppo-steps must be at least 1024 (one PPO iteration); got {args.ppo_steps}")
    if args.sac_steps <= 1000:
        raise ValueError(f"--sac-steps must be more than 1000 (learning starts at step 1000); got {args.sac_steps}")
    native = native_bf16()
    left_out_bf16 = args.precision is None and not native
    if args.precision is None:
        args.precision = ["fp32", "bf16"] if native else ["fp32"]
    if args.anatomy and ("sac" not in args.algos or "fp32" not in args.precision):
        raise ValueError("--anatomy describes the float32 SAC step: it needs sac in --algos and fp32 in --precision")
    available = os.cpu_count() or 1
    if not (isinstance(args.threads, int) and 1 <= args.threads <= available):
        raise ValueError(f"--threads must be an integer from 1 to this machine's {available} cores; got {args.threads}")
    machine = dict(machine_description(), native_bf16=native)
    if left_out_bf16:
        print("# bf16 left out: this CPU has no native bf16 (--precision bf16 measures torch's emulation)")
    print(f"# {machine['cpu']}, {machine['cores']} cores, torch {machine['torch']}, {args.threads} thread(s)")
    cases = []
    if "ppo" in args.algos:
        cases += [dict(algo="ppo", env_id="MinAtar/Breakout-v0", actor="CNN proj-to-action-res", precision=p,
                       steps=args.ppo_steps, fn=partial(ppo_rate, precision=p, threads=args.threads))
                  for p in args.precision]
    if "sac" in args.algos:
        cases += [dict(algo="sac", env_id="Hopper-v4", actor="MLP proj-from-obs", precision=p,
                       steps=args.sac_steps, fn=partial(sac_rate, precision=p, threads=args.threads))
                  for p in args.precision]
    t_all, results = time.perf_counter(), []
    for case in cases:
        fn = case.pop("fn")
        t0 = time.perf_counter()
        pairs = [(fn("pipelined", case["steps"]), fn("instantaneous", case["steps"])) for _ in range(args.repeats)]
        pipelined = statistics.median(p for p, _ in pairs)
        instant = statistics.median(i for _, i in pairs)
        ratio = statistics.median(p / i for p, i in pairs)
        results.append(dict(case, pipelined_steps_per_s=round(pipelined, 1), instantaneous_steps_per_s=round(instant, 1),
                            ratio=round(ratio, 3), repeats=[[round(p, 3), round(i, 3)] for p, i in pairs]))
        spread = "" if args.repeats == 1 else (f", medians of {args.repeats}; pipelined from "
                                                f"{min(p for p, _ in pairs):.0f} to {max(p for p, _ in pairs):.0f}")
        print(f"{case['algo'].upper()} {case['env_id']}, {case['actor']}, {case['precision']}: pipelined "
              f"{pipelined:.0f} steps/s, "
              f"instantaneous {instant:.0f} steps/s, ratio {ratio:.2f} "
              f"({time.perf_counter() - t0:.0f} s{spread})", flush=True)
    extra = {}
    if args.anatomy:
        t0 = time.perf_counter()
        a = extra["sac_anatomy"] = sac_anatomy(args.sac_steps, args.repeats, threads=args.threads)
        print(f"SAC float32 pipelined step: matrix products {a['matmul_flop_per_step'] / 1e6:.0f} MFLOP, "
              f"{a['step_ms_at_matmul_rate']:.2f} ms at this machine's {a['matmul_gflop_per_s']:.0f} GFLOP/s "
              f"(large float32 matmuls); measured {a['step_ms']:.1f} ms per step, and "
              f"{a['narrow_step_ms']:.1f} ms with widths {a['narrow_hidden']} "
              f"({time.perf_counter() - t0:.0f} s)", flush=True)
    if args.out:
        write_json(args.out, record(seed=0, threads=args.threads,
                                    wall_time_s=round(time.perf_counter() - t_all, 1), machine=machine,
                                    results=results, **extra))
        print(f"wrote {args.out}")
    return 0


def ppo_sizes() -> dict[str, tuple[int, int]]:
    """The benchmark's pipelined PPO (MinAtar, the CNN with proj-to-action-res) beside the public code's
    (:data:`minirt.paper.PUBLIC_CODE_PPO`, counted on that code): ``{what: (minirt's, the public code's)}``
    for the actor's and the critic's parameters and the optimiser steps per iteration."""
    from .paper import PUBLIC_CODE_PPO

    cfg = ppo.PPOConfig(env_id="MinAtar/Breakout-v0", skip="proj-to-action-res")
    agent, _, _, obs_space = ppo.make_agent(cfg)
    count = lambda module: sum(p.numel() for p in module.parameters())  # noqa: E731
    ours = (count(agent.actor), count(ppo.make_net(cfg, obs_space, 1, actor=False)),
            cfg.update_epochs * cfg.num_minibatches)
    keys = ("actor_parameters", "critic_parameters", "optimiser_steps_per_iteration")
    names = ("actor parameters", "critic parameters", "optimiser steps per iteration")
    return {name: (a, PUBLIC_CODE_PPO[key]) for name, a, key in zip(names, ours, keys)}


def training_report(record: dict, width: int = 88) -> tuple[list[str], list]:
    """A stored ``bench-training`` record (``results/bench_training_cpu.json``) for a page: the lines
    that say where and how it was measured (the machine, the commit, the repeats, the public code's
    own figures, the SAC step's anatomy where measured), each at most ``width`` characters, and two
    :class:`minirt.results.Table`: the pipelined PPO's sizes beside the public code's
    (:func:`ppo_sizes`) and the throughput (each steps/s the median over the repeats, the ratio of the
    medians, and the median and range of the repeats' own paired ratios)."""
    import textwrap

    from .paper import PUBLIC_CODE_SOURCE, PUBLIC_CODE_STEPS_PER_S
    from .results import Table

    m, threads, commit = record["machine"], record["threads"], record["minirt_commit"]
    lines = [f"{m['cpu']}, {m['cores']} cores, torch {m['torch']}, {threads} thread{'s' * (threads != 1)}",
             f"minirt {commit[:7]}{'-dirty' * commit.endswith('-dirty')}; medians of "
             f"{len(record['results'][0]['repeats'])} repeats",
             "actors: " + "; ".join(dict.fromkeys(f"{r['algo'].upper()} {r['actor']}" for r in record["results"])),
             ""]
    public = ", ".join(f"{algo.upper()} {rate:.0f} env steps/s" for algo, rate in PUBLIC_CODE_STEPS_PER_S.items())
    lines += textwrap.wrap(f"the public code's pipelined agents, float32: {public} ({PUBLIC_CODE_SOURCE})", width)
    if m.get("native_bf16") is False:
        lines += [""] + textwrap.wrap("bf16 not measured: this CPU has no native bf16 (torch would emulate it, many times "
                               "slower)", width)
    if "sac_anatomy" in record:
        a = record["sac_anatomy"]
        lines += ["", f"SAC float32 pipelined step, measured again:  {a['step_ms']:5.1f} ms",
                  f"  its matrix products, {a['matmul_flop_per_step'] / 1e6:.0f} MFLOP, at "
                  f"{a['matmul_gflop_per_s']:.0f} GFLOP/s (large float32 matrices): {a['step_ms_at_matmul_rate']:5.1f} ms",
                  f"  the same step with every width {a['narrow_hidden']}, back to back: {a['narrow_step_ms']:5.1f} ms",
                  f"  the step takes {a['step_ms'] / a['step_ms_at_matmul_rate']:.1f} times its arithmetic at that rate"]
    sizes = Table(("pipelined PPO, MinAtar", "minirt", "the public code"),
                  [(name, f"{a:,}", f"{b:,}") for name, (a, b) in ppo_sizes().items()],
                  caption="the two set-ups: minirt's counted here, the public code's on that code (minirt.paper)",
                  numeric=(1, 2))
    body = []
    for r in record["results"]:
        paired = sorted(p / i for p, i in r["repeats"])  # each repeat runs both, back to back
        body.append((f"{r['algo'].upper()} {r['env_id'].split('/')[-1]}, {r['precision']}", str(r["steps"]),
                     f"{r['pipelined_steps_per_s']:.0f}", f"{r['instantaneous_steps_per_s']:.0f}",
                     f"{r['pipelined_steps_per_s'] / r['instantaneous_steps_per_s']:.2f}",
                     f"{r['ratio']:.2f} ({paired[0]:.2f}-{paired[-1]:.2f})"))
    throughput = Table(("case", "agent steps", "pipelined (env steps/s)", "instantaneous (env steps/s)",
                        "ratio of the medians", "paired ratios: median (min-max)"), body,
                       caption="Training throughput: each steps/s the median over the repeats; the ratio of the two "
                       "medians shown; and, each repeat running both actors back to back, the median of the "
                       "repeats' own pipelined / instantaneous ratios with their range", numeric=(1, 2, 3, 4, 5))
    return lines, [sizes, throughput]
