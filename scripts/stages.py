"""Run ``make`` targets one after the other and print how long each took, also when one fails.

    python scripts/stages.py unit nbval check-book      # what ``make test`` runs

Each target runs as ``make <target>`` in the current folder; the first failure stops the rest (as
make would) and is the exit status. The table of stage times is printed at the end either way.
"""
import os
import subprocess
import sys
import time


def main(targets: list[str]) -> int:
    if not targets:
        print("stages.py: error: name at least one make target", file=sys.stderr)
        return 2
    make = os.environ.get("MAKE", "make")
    times, status = [], 0
    start = time.perf_counter()
    for target in targets:
        began = time.perf_counter()
        status = subprocess.call([make, "--no-print-directory", target])
        times.append((target, time.perf_counter() - began, "ok" if status == 0 else f"FAILED ({status})"))
        if status != 0:
            break
    print("\nmake test, stage times:")
    for target, seconds, result in times:
        print(f"  {target:12s} {seconds / 60:5.1f} min  {result}")
    skipped = targets[len(times):]
    if skipped:
        print(f"  not run: {', '.join(skipped)}")
    print(f"  {'total':12s} {(time.perf_counter() - start) / 60:5.1f} min")
    return status


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
