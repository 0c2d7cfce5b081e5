"""Fingerprint the code that made every stored result: for each minirt commit a summary in ``results/``
names, the run-code fingerprint of that commit (``minirt.compare.run_code_fingerprint``: the modules a
training run executes, docstrings aside, and the pinned packages), read from the git history, written
to ``results/run_code.json`` with its provenance. ``minirt.compare.ordering_verdicts`` pairs two runs as
the same code only where their commits share a fingerprint.

    python scripts/run_code.py              # writes results/run_code.json (kept unless --overwrite)
    python scripts/run_code.py --check      # compare the stored file with the history; exit 1 if not equal
"""
import argparse
import subprocess
import sys
import time
from pathlib import Path

from minirt import checks, compare, provenance, results

ROOT = Path(__file__).resolve().parents[1]


def git(*args: str) -> str:
    return subprocess.run(["git", "-C", str(ROOT), *args], capture_output=True, text=True, check=True).stdout


def fingerprint(commit: str) -> str:
    """The run-code fingerprint of one commit of this repository's history."""
    paths = [p for p in git("ls-tree", "-r", "--name-only", commit, "minirt").split() if p.endswith(".py")]
    sources = {p: git("show", f"{commit}:{p}") for p in paths}
    try:
        requirements = git("show", f"{commit}:requirements.txt")
    except subprocess.CalledProcessError:
        requirements = ""
    return compare.run_code_fingerprint(sources, requirements)


def stored_commits() -> list[str]:
    """Every commit (12 hex digits, ``-dirty`` dropped) that a stored summary names."""
    commits = set()
    for path in sorted(results.RESULTS_DIR.glob("*.csv")):
        if path.stem.endswith("_curves"):
            continue
        for row in results.load_results(path.stem):
            commits.update(c.removesuffix("-dirty") for c in row["minirt_commit"].split())
    return sorted(commits)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", type=Path, default=None, help="where to write (default results/run_code.json)")
    parser.add_argument("--overwrite", action="store_true", help="replace an existing --out")
    parser.add_argument("--check", action="store_true", help="compare the stored file with the history")
    args = parser.parse_args(argv)
    if results.RESULTS_DIR is None:
        parser.error("run from a checkout of minirt (its results/ and git history)")
    out = args.out or results.RESULTS_DIR / results.RUN_CODE_FILE
    start = time.time()
    try:
        table = {c: fingerprint(c) for c in stored_commits()}
    except subprocess.CalledProcessError as error:
        parser.error(f"git failed: {error.stderr.strip()[:200] or error}")
    if args.check:
        stored = results.load_run_code()
        if stored != table:
            changed = sorted(set(stored.items()) ^ set(table.items()))[:3]
            print(f"error: {out} differs from the history, e.g. {changed}; rerun scripts/run_code.py --overwrite",
                  file=sys.stderr)
            return 1
        print(f"{out}: {len(table)} commits, {len(set(table.values()))} versions of the run code, as the history has them")
        return 0
    if out.exists() and not args.overwrite:
        parser.error(f"{out} exists; pass --overwrite to replace it")
    record = provenance.record(command="python scripts/run_code.py" + (" --overwrite" if args.overwrite else ""),
                               wall_time_s=round(time.time() - start, 2), fingerprints=table,
                               excluded=list(compare.RUN_CODE_EXCLUDED), packages=list(compare.RUN_CODE_PACKAGES))
    checks.write_json(out, record)
    print(f"{out}: {len(table)} commits, {len(set(table.values()))} versions of the run code")
    return 0


if __name__ == "__main__":
    sys.exit(main())
