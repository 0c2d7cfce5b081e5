"""nbval over every notebook under several of torch's CPU kernel sets, side by side.

    python scripts/nbval.py default avx2          # what ``make nbval`` runs
    python scripts/nbval.py default -- notebooks/01_pipelining.ipynb

torch picks its CPU kernels (``ATEN_CPU_CAPABILITY``: ``default``, ``avx2``, ``avx512``) when it
loads, and their last bits differ: a stored output that only one kernel set reproduces is an output
that another CPU would fail on. Each capability gets its own pytest run (one thread each, so that
two runs share a 2-core machine without slowing each other down); all must pass. Before the runs,
each capability is checked to be one this CPU can execute: torch would fall back silently to
another one, so a capability the CPU lacks is left out with a note (an error if none is left).
"""
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
CAPABILITIES = ("default", "avx2", "avx512")
NBVAL = ["-m", "pytest", "-q", "--nbval", "--nbval-current-env", "--nbval-sanitize-with",
         str(ROOT / "notebooks" / "sanitize.cfg"), "-p", "no:cacheprovider"]


def environment(capability: str) -> dict:
    env = dict(os.environ, ATEN_CPU_CAPABILITY=capability, OMP_NUM_THREADS="1", MKL_NUM_THREADS="1")
    env.setdefault("OPENBLAS_NUM_THREADS", "1")
    return env


def reported(capability: str) -> str:
    """The kernel set torch uses under ``ATEN_CPU_CAPABILITY=capability`` on this CPU."""
    done = subprocess.run([sys.executable, "-c", "import torch; print(torch.backends.cpu.get_cpu_capability())"],
                          env=environment(capability), capture_output=True, text=True, check=True)
    return done.stdout.strip()


def main(argv: list[str]) -> int:
    if "--" in argv:
        split = argv.index("--")
        capabilities, paths = argv[:split], argv[split + 1:]
    else:
        capabilities, paths = argv, [str(ROOT / "notebooks")]
    bad = [c for c in capabilities if c not in CAPABILITIES]
    if not capabilities or bad:
        print(f"nbval.py: error: capabilities must be some of {', '.join(CAPABILITIES)}; got "
              f"{', '.join(bad) or 'none'}", file=sys.stderr)
        return 2
    runnable = []
    for capability in capabilities:
        got = reported(capability)
        if got.lower() == capability:
            runnable.append(capability)
        else:  # e.g. avx2 on a CPU without it: torch would run another set, and the pass would test nothing new
            print(f"nbval.py: note: ATEN_CPU_CAPABILITY={capability} runs torch's {got} kernels on this CPU "
                  f"(it lacks the instructions); that pass is left out", file=sys.stderr)
    if not runnable:
        print(f"nbval.py: error: none of {', '.join(capabilities)} runs on this CPU", file=sys.stderr)
        return 2
    capabilities = runnable
    start = time.perf_counter()
    with tempfile.TemporaryDirectory() as tmp:
        runs = {}
        for capability in capabilities:
            log = open(Path(tmp) / f"{capability}.log", "w+")
            runs[capability] = (subprocess.Popen([sys.executable, *NBVAL, *paths], env=environment(capability),
                                                 stdout=log, stderr=subprocess.STDOUT, cwd=ROOT), log)
        failed = []
        for capability, (process, log) in runs.items():
            status = process.wait()
            log.seek(0)
            print(f"===== nbval under ATEN_CPU_CAPABILITY={capability}: "
                  f"{'passed' if status == 0 else f'FAILED ({status})'}")
            print(log.read().rstrip(), flush=True)
            log.close()
            if status != 0:
                failed.append(capability)
    print(f"nbval under {', '.join(capabilities)}: {time.perf_counter() - start:.0f} s; "
          + (f"FAILED under {', '.join(failed)}" if failed else "passed under each"), flush=True)
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
