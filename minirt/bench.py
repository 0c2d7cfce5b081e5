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
to read. The paper's public code is measured only side by side (``--public-code``, below): a
ratio against figures of another day, on a machine whose speed swings by 2x, is not a measurement. Steps/s is
the mean over the measured part (PPO: all iterations after the first; SAC: the steps after
learning starts, over their time). Seed 0 (the configs' default). With ``--repeats``, each
number is the median of the repeats (the ratio: the median of the repeats' ratios). With
``--out``, the numbers are also written as JSON (atomically), with the command, the minirt
commit, the machine and the wall time.

``--public-code DIR --public-python PYTHON`` measures the paper's public code (a checkout of
github.com/avecplezir/realtime-agent, in its own Python) and minirt side by side instead, each run a
child process, the settings matched (:func:`side_by_side_commands`; ``--matched-size`` gives minirt's
pipelined PPO actor the public one's size): steps/s, CPU-seconds per step and peak memory, the ratios
paired repeat by repeat (:func:`side_by_side`). The public code is only run, never copied.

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

from .compare import ALPHA, holm, versus_exact
from .checks import check_output_file, write_json
from .provenance import record
from .rl import ppo, sac
from .rl.common import PRECISIONS, native_bf16
from .speedup import machine_description, measure_matmul


def ppo_rate(agent_name, steps, precision="fp32", threads=1):
    cfg = ppo.PPOConfig(env_id="MinAtar/Breakout-v0", total_steps=steps, skip="proj-to-action-res", agent=agent_name,
                        precision=precision, threads=threads)
    rows = ppo.train(cfg, progress=False)
    rates = [r["steps_per_sec"] for r in rows[1:]] or [rows[0]["steps_per_sec"]]
    return sum(rates) / len(rates)


def sac_config(**overrides):
    """The benchmark's SAC: Hopper, 3-layer MLP with proj-from-obs (``overrides``: the other settings)."""
    return sac.SACConfig(env_id="Hopper-v4", skip="proj-from-obs", **overrides)


def sac_rate(agent_name, steps, precision="fp32", hidden=256, threads=1):
    cfg = sac_config(total_steps=steps, agent=agent_name, learning_starts=1000, log_every=500, precision=precision,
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


TRAINING_DEFAULTS = {"algos": ["ppo", "sac"], "ppo_steps": 8192, "sac_steps": 3000, "precision": None,
                     "threads": 1, "anatomy": False}
"""The defaults of the flags that choose the pipelined-against-instantaneous measurement (and that the
side-by-side mode refuses when they are changed)."""


def add_arguments(parser):
    """The ``python -m minirt bench-training`` flags on ``parser``; returns the handler, :func:`main`."""
    d = TRAINING_DEFAULTS
    parser.add_argument("--algos", nargs="+", choices=("ppo", "sac"), default=list(d["algos"]),
                        help="algorithms to measure")
    parser.add_argument("--ppo-steps", type=int, default=d["ppo_steps"], help="agent steps per PPO run (multiple of 1024)")
    parser.add_argument("--sac-steps", type=int, default=d["sac_steps"], help="agent steps per SAC run (> 1000)")
    parser.add_argument("--precision", nargs="+", choices=PRECISIONS, default=d["precision"],
                        help="precisions to measure, for each algorithm (default: fp32, and bf16 where the CPU "
                             "runs it natively; emulated bf16 is many times slower)")
    parser.add_argument("--repeats", type=int, default=1,
                        help="measure each case this many times (pipelined, then instantaneous) and report medians; "
                             "a shared machine's speed drifts by tens of percent")
    parser.add_argument("--threads", type=int, default=d["threads"],
                        help="torch threads (default 1, as training runs use unless told otherwise)")
    parser.add_argument("--anatomy", action="store_true",
                        help="also say where a float32 SAC step's time goes (needs --algos sac and fp32)")
    parser.add_argument("--out", help="also write the results to this JSON file")
    parser.add_argument("--overwrite", action="store_true", help="replace the file --out names if it exists")
    side = parser.add_argument_group("beside the paper's public code (github.com/avecplezir/realtime-agent)")
    side.add_argument("--public-code", metavar="DIR",
                      help="a checkout of the public code: measure it and minirt side by side instead")
    side.add_argument("--public-python", metavar="PYTHON",
                      help="the Python the public code runs in (its own environment: torch, gymnasium 0.29, tyro, "
                           "stable-baselines3, MinAtar, MuJoCo, numpy 1)")
    side.add_argument("--cases", nargs="+", choices=SIDE_BY_SIDE_CASES, default=list(SIDE_BY_SIDE_CASES))
    side.add_argument("--matched-size", action="store_true",
                      help="minirt's pipelined PPO actor with the public one's size (its 'all' skips)")
    return main


def main(args) -> int:
    """Measure the cases ``args`` asks for, print them, and write the JSON record with ``--out``."""
    if args.repeats < 1:
        raise ValueError(f"--repeats must be at least 1; got {args.repeats}")
    if args.out:
        check_output_file(args.out, overwrite=args.overwrite)
    if args.public_code or args.public_python:
        return main_side_by_side(args)
    if args.matched_size or args.cases != list(SIDE_BY_SIDE_CASES):
        raise ValueError("--cases and --matched-size choose what --public-code measures; give --public-code and "
                         "--public-python with them")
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


def main_side_by_side(args) -> int:
    """``bench-training --public-code DIR --public-python PYTHON``: :func:`side_by_side`, printed, and written
    with ``--out`` (the public code's commit in the record)."""
    import subprocess
    from pathlib import Path

    unused = ["--" + name.replace("_", "-") for name, default in TRAINING_DEFAULTS.items()
              if getattr(args, name) != default]
    if unused:
        raise ValueError(f"{', '.join(unused)} do not apply beside the public code (it runs its own cases at one "
                         "thread, float32; choose them with --cases)")
    code, python = Path(args.public_code or ""), Path(args.public_python or "")
    if not args.public_code or not all((code / name).is_file() for name in ("train_ppo.py", "train_sac.py")):
        raise ValueError(f"--public-code must be a checkout of the public code (train_ppo.py and train_sac.py in it); "
                         f"got {args.public_code!r}")
    if not args.public_python or not (python.is_file() and os.access(python, os.X_OK)):
        raise ValueError(f"--public-python must be an executable Python; got {args.public_python!r}")
    try:
        commit = subprocess.run(["git", "-C", str(code), "rev-parse", "HEAD"], capture_output=True, text=True,
                                timeout=10).stdout.strip() or "unknown"
    except (OSError, subprocess.SubprocessError):
        commit = "unknown"
    start = time.perf_counter()
    rows = side_by_side(code.resolve(), python.absolute(), cases=args.cases, repeats=args.repeats,
                        matched_size=args.matched_size)
    for r in rows:
        print(f"{r['case']}: minirt {r['minirt_steps_per_s']:.0f} env steps/s, the public code "
              f"{r['public_steps_per_s']:.0f}: {r['speed_ratio']['median']:.2f}x (CPU-seconds per step "
              f"{r['cpu_ratio']['median']:.2f}x less), peak memory {r['minirt_peak_mb']:.0f} MB against "
              f"{r['public_peak_mb']:.0f} MB; target {r['target']}x: {r['verdict']}", flush=True)
    if args.out:
        write_json(args.out, record(seed=0, threads=1, wall_time_s=round(time.perf_counter() - start, 1),
                                    machine=machine_description(), public_code_commit=commit,
                                    public_python_versions=_python_versions(python), results=rows))
        print(f"wrote {args.out}")
    return 0


def _python_versions(python) -> dict:
    """The versions of the public code's Python and its main packages (as it reports them)."""
    import json
    import subprocess

    probe = ("import json, platform, numpy, torch, gymnasium; print(json.dumps({'python': platform.python_version(), "
             "'numpy': numpy.__version__, 'torch': torch.__version__, 'gymnasium': gymnasium.__version__}))")
    try:
        done = subprocess.run([str(python), "-c", probe], capture_output=True, text=True, timeout=120)
        return json.loads(done.stdout)
    except (OSError, subprocess.SubprocessError, ValueError):
        return {}


# ----------------------------------------------------------------------------- beside the public code
SIDE_BY_SIDE_CASES = ("ppo-plain", "ppo-pipelined", "sac-plain", "sac-pipelined")
"""The cases ``--public-code`` measures, PPO on MinAtar Breakout and SAC on Hopper, each with the plain
(instantaneous) actor and the pipelined one, every setting matched between the two codes as far as both
allow (see ``side_by_side_commands``)."""
SIDE_BY_SIDE_TARGETS = {"ppo-plain": 1.5, "ppo-pipelined": 3.0, "sac-plain": 1.5, "sac-pipelined": 3.0}
"""The speed-up over the public code each case is held to, 3x on the pipelined cases and 1.5x on the plain
ones."""


PUBLIC_CODE_LAUNCHER = """
import os, runpy, sys
import tyro
parse = tyro.cli
def cli(*args, **kwargs):
    parsed = parse(*args, **kwargs)
    if not hasattr(parsed, "train_only_last_layer"):
        parsed.train_only_last_layer = False
    return parsed
tyro.cli = cli
script = sys.argv[1]
sys.argv = sys.argv[1:]
sys.path.insert(0, os.path.dirname(os.path.abspath(script)))
runpy.run_path(script, run_name="__main__")
"""
"""How every public-code run is started. Its script runs as ``__main__``, its arguments parsed by its own
``tyro.cli``, with one attribute added where its ``Args`` lacks it. The plain SAC actor reads
``args.train_only_last_layer``, which ``train_sac.py``'s ``Args`` does not define (at 4f685ed the run stops
at its first learned action); False is the value under which that actor trains all its layers. Nothing else
is changed, and no line of that code is copied here."""


def side_by_side_commands(case: str, steps: int, public_code, public_python, out, matched_size: bool = False):
    """``(the public code's command, minirt's command)`` for ``case`` at ``steps`` agent steps, minirt's run
    written to ``out``. Matched: the env, one torch thread (``OMP_NUM_THREADS=1`` for the public code, which
    sets none), no evaluation, no saved model; PPO: 32 envs x 32 steps, 4 epochs of one full-batch step each
    (the public code's PPO takes one step per epoch), the plain actor and critic both with channels 16/32/32
    (the public plain agent's, parameter for parameter); the pipelined actor reads its last action in its
    fully connected layers (the public ``--add-last-action``), with proj-to-action-res, or with
    ``matched_size`` minirt's "all" skips, whose actor (8,581,546 parameters) is within 1 % of the public one
    (8,515,402; :data:`minirt.paper.PUBLIC_CODE_PPO`); minirt's pipelined critic keeps channels 32/64/64
    (3,334,433 parameters against the public 1,653,905: more work on minirt's side). SAC: Hopper-v4, learning
    from step 1000, the 3-layer actor of width 256, pipelined with the observation into every layer (the
    public ``ActorSlowConcat``, minirt's proj-from-obs)."""
    import sys
    from pathlib import Path

    if case not in SIDE_BY_SIDE_CASES:
        raise ValueError(f"case must be one of {SIDE_BY_SIDE_CASES}; got {case!r}")
    algo, actor = case.split("-")
    code = Path(public_code)
    ours = [sys.executable, "-m", "minirt", "train", "--algo", algo, "--steps", str(steps), "--threads", "1",
            "--no-progress", "--out", str(out), "--eval-episodes", "0", "--checkpoint-every", "0",
            "--agent", "pipelined" if actor == "pipelined" else "instantaneous"]
    if algo == "ppo":
        public = [str(public_python), "-c", PUBLIC_CODE_LAUNCHER, str(code / "train_ppo.py"),
                  "--env-id", "MinAtar/Breakout-v0",
                  "--total-timesteps", str(steps), "--no-cuda", "--no-eval-model", "--no-save-model"]
        ours += ["--env", "MinAtar/Breakout-v0", "--num-minibatches", "1"]
        if actor == "plain":
            public += ["--agent", "AgentSeparateActorCritic"]
            ours += ["--channels", "16", "32", "32"]
        else:
            public += ["--agent", "ActorSlowSkipResPPO", "--add-last-action", "--frame-skip", "1"]
            ours += ["--skip", "all" if matched_size else "proj-to-action-res", "--last-actions", "1",
                     "--last-actions-input", "actor"]
    else:
        public = [str(public_python), "-c", PUBLIC_CODE_LAUNCHER, str(code / "train_sac.py"),
                  "--env-id", "Hopper-v4", "--total-timesteps",
                  str(steps), "--learning-starts", "1000", "--no-cuda", "--no-eval-model", "--no-save-model"]
        ours += ["--env", "Hopper-v4", "--learning-starts", "1000"]
        if actor == "plain":
            public += ["--agent", "Actor"]
        else:
            public += ["--trainer", "delayed", "--agent", "ActorSlowConcat", "--frame-skip", "1"]
            ours += ["--skip", "proj-from-obs"]
    return public, ours


def run_child(command, cwd, timeout: float = 3600.0) -> dict:
    """Run ``command`` in ``cwd`` with one thread; its wall time, CPU time (user + system, its own, from
    ``os.wait4``) and peak resident memory (bytes). A failure raises ``RuntimeError`` with its last output."""
    import os
    import signal
    import subprocess
    import tempfile

    env = {**os.environ, "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1", "PYTHONWARNINGS": "ignore"}
    with tempfile.TemporaryFile() as log:
        start = time.perf_counter()
        child = subprocess.Popen(command, cwd=cwd, env=env, stdout=log, stderr=subprocess.STDOUT,
                                 start_new_session=True)
        deadline = start + timeout
        while True:
            pid, status, usage = os.wait4(child.pid, os.WNOHANG)
            if pid:
                break
            if time.perf_counter() > deadline:
                os.killpg(child.pid, signal.SIGKILL)
                pid, status, usage = os.wait4(child.pid, 0)
                break
            time.sleep(0.05)
        wall = time.perf_counter() - start
        child.returncode = os.waitstatus_to_exitcode(status)
        if child.returncode != 0:
            log.seek(0)
            tail = log.read().decode(errors="replace")[-2000:]
            raise RuntimeError(f"{' '.join(map(str, command))} exited with {child.returncode}:\n{tail}")
    return {"wall_s": wall, "cpu_s": usage.ru_utime + usage.ru_stime, "peak_bytes": usage.ru_maxrss * 1024}


SIDE_BY_SIDE_STEPS = {"ppo": (2048, 6144), "sac": (1200, 2200)}
"""The two budgets of agent steps each code runs a case at. The rate is the difference of the steps over the
difference of the times, so that start-up (imports, env creation, the first iteration, SAC's random steps
before learning) is left out on both sides."""


def side_by_side(public_code, public_python, cases=SIDE_BY_SIDE_CASES, repeats: int = 3, matched_size=False,
                 steps=None, progress=True) -> list[dict]:
    """Each case run by the public code and by minirt, alternately (who goes first swaps each repeat), at the
    two budgets of :data:`SIDE_BY_SIDE_STEPS` (or ``steps``: ``{algo: (short, long)}``). Per case: each
    code's env steps/s, CPU-seconds per step and peak memory (MB), medians over the repeats, and the paired
    ratios (minirt's rate over the public code's; the public code's CPU-seconds per step over minirt's),
    repeat by repeat, with the verdict on the case's target (:func:`target_verdicts`, the cases one family;
    none with a single repeat)."""
    import tempfile

    steps = {**SIDE_BY_SIDE_STEPS, **(steps or {})}
    bar = None
    if progress:
        from tqdm.auto import tqdm

        bar = tqdm(total=len(cases) * repeats * 4, unit="run")
    results = []
    try:
        for case in cases:
            short, long = steps[case.split("-")[0]]
            measured = {"public": [], "minirt": []}
            for k in range(repeats):
                order = ("public", "minirt") if k % 2 == 0 else ("minirt", "public")
                for who in order:
                    runs = []
                    for budget in (short, long):
                        with tempfile.TemporaryDirectory() as tmp:
                            public, ours = side_by_side_commands(case, budget, public_code, public_python,
                                                                 f"{tmp}/run", matched_size)
                            runs.append(run_child(public if who == "public" else ours, cwd=tmp))
                        if bar is not None:
                            bar.update(1)
                    span = long - short
                    measured[who].append({"steps_per_s": span / (runs[1]["wall_s"] - runs[0]["wall_s"]),
                                          "cpu_s_per_step": (runs[1]["cpu_s"] - runs[0]["cpu_s"]) / span,
                                          "peak_mb": runs[1]["peak_bytes"] / 2**20, "runs": runs})
            pairs = list(zip(measured["minirt"], measured["public"]))
            speed = [m["steps_per_s"] / p["steps_per_s"] for m, p in pairs]
            cpu = [p["cpu_s_per_step"] / m["cpu_s_per_step"] for m, p in pairs]
            row = {"case": case, "steps": [short, long], "matched_size": matched_size,
                   "target": SIDE_BY_SIDE_TARGETS[case], "speed_ratio": _spread(speed), "cpu_ratio": _spread(cpu),
                   "repeats": measured}
            for who in measured:
                for key in ("steps_per_s", "cpu_s_per_step", "peak_mb"):
                    row[f"{who}_{key}"] = statistics.median(m[key] for m in measured[who])
            results.append(row)
        if repeats >= 2:
            for row, verdict in zip(results, target_verdicts(results)):
                row["verdict"] = verdict["verdict"]
    finally:
        if bar is not None:
            bar.close()
    return results


def _spread(values) -> dict:
    return {"median": statistics.median(values), "min": min(values), "max": max(values)}


TARGET_TEST = ("a one-sample t-test of the mean log paired ratio against the log of the target (two-sided, alpha = "
               f"{ALPHA}, n - 1 degrees of freedom: minirt.compare.versus_exact on the logs), one per case and "
               "measure (speed, CPU time), Holm's correction over all of them read together")
"""The test :func:`target_verdicts` states a side-by-side verdict with."""


def paired_ratios(row: dict) -> dict[str, list[float]]:
    """A side-by-side row's ratios repeat by repeat: ``{"speed": minirt's steps/s over the public code's,
    "cpu": the public code's CPU-seconds per step over minirt's}``."""
    pairs = list(zip(row["repeats"]["minirt"], row["repeats"]["public"]))
    return {"speed": [m["steps_per_s"] / p["steps_per_s"] for m, p in pairs],
            "cpu": [p["cpu_s_per_step"] / m["cpu_s_per_step"] for m, p in pairs]}


def target_verdicts(rows, alpha: float = ALPHA) -> list[dict]:
    """The verdict on each side-by-side row's target by :data:`TARGET_TEST`, the rows one family. For each
    row, in order: ``{"case", "matched_size", "speed": (p, p_holm, "above" | "below" | "undecided"), "cpu":
    (the same), "verdict"}``, the verdict ``"met"`` where both measures are decided above the target,
    ``"not met"`` where either is decided below it, else ``"undecided"`` (too few or too noisy repeats to
    tell). A ``ValueError`` for a row of fewer than 2 repeats or a ratio that is not a positive number."""
    import math

    tests = []
    for row in rows:
        target = float(row["target"])
        for measure, ratios in paired_ratios(row).items():
            if len(ratios) < 2:
                raise ValueError(f"a verdict needs at least 2 paired repeats; case {row['case']} has {len(ratios)}")
            if not all(math.isfinite(r) and r > 0 for r in ratios):
                raise ValueError(f"case {row['case']}: {measure} ratios must be positive numbers; got {ratios}")
            logs = [math.log(r) for r in ratios]
            mean = statistics.fmean(logs)
            se = statistics.stdev(logs) / math.sqrt(len(logs))
            p, side = versus_exact(mean, se, len(logs), math.log(target), alpha=alpha)
            tests.append((p, side))
    adjusted = holm([p for p, _ in tests])
    out = []
    for k, row in enumerate(rows):
        decided = {}
        for j, measure in enumerate(("speed", "cpu")):
            p, side = tests[2 * k + j]
            decided[measure] = (p, adjusted[2 * k + j],
                                "undecided" if adjusted[2 * k + j] >= alpha else side)
        sides = {decided[m][2] for m in decided}
        verdict = "met" if sides == {"above"} else "not met" if "below" in sides else "undecided"
        out.append({"case": row["case"], "matched_size": bool(row.get("matched_size")), **decided, "verdict": verdict})
    return out


def side_by_side_report(record: dict, width: int = 80, family=None):
    """A stored ``bench-training --public-code`` record for a page: the lines that say where and how it was
    measured (the machine, both commits, the public code's Python, the repeats, the budgets), each at most
    ``width`` characters, and a :class:`minirt.results.Table`, a row per case: each code's env steps/s and
    peak memory (medians over the repeats), the paired ratios (median and range) of the speed and of the
    CPU-seconds per step, the target and the verdict, computed from the repeats by :func:`target_verdicts`
    over ``family`` (the rows tested together, this record's among them; by default this record's rows)."""
    import textwrap

    from .results import Table

    rows = record["results"]
    m, versions = record["machine"], record.get("public_python_versions", {})
    repeats = len(rows[0]["repeats"]["minirt"]) if rows else 0
    budgets = "; ".join(dict.fromkeys(f"{r['case'].split('-')[0].upper()} {r['steps'][0]:,} and "
                                      f"{r['steps'][1]:,} steps" for r in rows))
    text = (f"{m['cpu']}, {m['cores']} cores, one thread each; minirt {record['minirt_commit'][:7]}, the public "
            f"code {record.get('public_code_commit', 'unknown')[:7]} "
            f"({', '.join(f'{k} {v}' for k, v in versions.items())}); "
            f"{repeats} repeats; budgets {budgets}")
    lines = textwrap.wrap(text, width, break_on_hyphens=False)

    def ratio(v):
        return f"{v['median']:.2f} ({v['min']:.2f}-{v['max']:.2f})"

    family = list(rows if family is None else family)
    if not all(any(r is f for f in family) for r in rows):
        raise ValueError("family must hold every row of the record (the rows tested together)")
    verdicts = {id(r): v["verdict"] for r, v in zip(family, target_verdicts(family))}
    body = [(r["case"] + (" (matched size)" if r.get("matched_size") and r["case"] == "ppo-pipelined" else ""),
             f"{r['minirt_steps_per_s']:.0f}", f"{r['public_steps_per_s']:.0f}", ratio(r["speed_ratio"]),
             ratio(r["cpu_ratio"]), f"{r['minirt_peak_mb']:.0f} / {r['public_peak_mb']:.0f}",
             f"{r['target']:g}x: {verdicts[id(r)]}") for r in rows]
    table = Table(("case", "minirt (steps/s)", "public (steps/s)", "speed: minirt / public",
                   "CPU s per step: public / minirt", "peak MB: minirt / public", "target: verdict"), body,
                  caption="minirt beside the paper's public code, measured in one run: rates and memory the medians "
                  "over the repeats, ratios paired repeat by repeat (median, min-max)", numeric=(1, 2, 3, 4))
    return lines, table


def side_by_side_summary(records, width: int = 80) -> tuple[list, list[str]]:
    """Stored side-by-side records read together, for a page: their rows one family of
    :func:`target_verdicts`. Returns ``(reports, lines)``: a :func:`side_by_side_report` per record, and
    lines (each at most ``width`` characters) naming the cases whose target is met, not met and
    undecided, and those where minirt's peak memory is above the public code's."""
    import textwrap

    records = list(records)
    family = [r for record in records for r in record["results"]]
    reports = [side_by_side_report(record, width, family=family) for record in records]
    label = [r["case"] + " (matched size)" * bool(r.get("matched_size")) for r in family]
    verdicts = [v["verdict"] for v in target_verdicts(family)] if family else []
    lines = []
    for verdict in ("met", "not met", "undecided"):
        cases = [name for name, v in zip(label, verdicts) if v == verdict]
        lines += textwrap.wrap(f"target {verdict}: {', '.join(cases) or 'none'}", width, break_on_hyphens=False)
    heavier = [name for name, r in zip(label, family) if r["minirt_peak_mb"] > r["public_peak_mb"]]
    lines += textwrap.wrap(f"more peak memory than the public code: {', '.join(heavier) or 'none'}", width,
                           break_on_hyphens=False)
    return reports, lines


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
    that say where and how it was measured (the machine, the commit, the repeats, the SAC step's anatomy
    where measured), each at most ``width`` characters, and two
    :class:`minirt.results.Table`: the pipelined PPO's sizes beside the public code's
    (:func:`ppo_sizes`) and the throughput (each steps/s the median over the repeats, the ratio of the
    medians, and the median and range of the repeats' own paired ratios)."""
    import textwrap

    from .results import Table

    m, threads, commit = record["machine"], record["threads"], record["minirt_commit"]
    lines = [f"{m['cpu']}, {m['cores']} cores, torch {m['torch']}, {threads} thread{'s' * (threads != 1)}",
             f"minirt {commit[:7]}{'-dirty' * commit.endswith('-dirty')}; medians of "
             f"{len(record['results'][0]['repeats'])} repeats",
             "actors: " + "; ".join(dict.fromkeys(f"{r['algo'].upper()} {r['actor']}" for r in record["results"]))]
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
