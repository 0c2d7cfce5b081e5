"""Build the course assignments: each master notebook in assignments/<name>/ (Otter-Grader's
``otter assign`` format: questions, solutions and public tests in one notebook), with the hidden
tests in ``grading.py`` beside it, becomes

    <out>/<name>/student/<name>.ipynb        the notebook to hand out (no solutions, public tests only)
    <out>/<name>/autograder/grading.json     what grades a submission (scripts/grade_submissions.py):
                                             the hidden tests and the reference solution's answers to them
    <out>/<name>/autograder/<name>.ipynb     the solution notebook

The autograder folder is readable by its owner only. The reference's answers are computed here, each
question in a fresh process (scripts/grading.py).

    python scripts/build_assignments.py                   # every assignment, into _build/assignments
    python scripts/build_assignments.py --only pipelining --no-run-tests

By default otter assign also runs every test against the solution notebook and stops on a failure.
Each assignment is built in a temporary folder and moved into place only when it is complete.
"""
import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

import grading  # noqa: E402


def masters(source: Path) -> dict[str, Path]:
    """``{assignment name: master notebook}``: the one notebook in each folder of ``source``."""
    found = {}
    for folder in sorted(p for p in source.iterdir() if p.is_dir() and not p.name.startswith((".", "_"))):
        notebooks = sorted(folder.glob("*.ipynb"))
        if len(notebooks) != 1:
            raise ValueError(f"{folder} holds {len(notebooks)} notebooks; an assignment folder holds exactly one master")
        found[notebooks[0].stem] = notebooks[0]
    return found


def build(master: Path, out: Path, run_tests: bool = True) -> Path:
    """Run otter assign on ``master``; the result replaces ``out/<name>`` only once it is complete."""
    name = master.stem
    out.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(dir=out, prefix=f".{name}-") as tmp:
        dist = Path(tmp) / name
        command = [str(Path(sys.executable).with_name("otter")), "assign", str(master), str(dist)]
        if not run_tests:
            command.append("--no-run-tests")
        done = subprocess.run(command, cwd=master.parent, capture_output=True, text=True)
        if done.returncode != 0:
            raise RuntimeError(f"otter assign failed on {master}:\n{done.stdout[-3000:]}\n{done.stderr[-3000:]}")
        zips = sorted((dist / "autograder").glob("*.zip"))
        if len(zips) != 1:
            raise RuntimeError(f"otter assign left {len(zips)} autograder zips in {dist / 'autograder'}")
        zips[0].unlink()  # otter's grader would run the tests inside the student's kernel: grading.json replaces it
        built = grading.build_grading(master, dist / "autograder" / f"{name}.ipynb", dist / "student" / f"{name}.ipynb")
        (dist / "autograder" / "grading.json").write_text(json.dumps(built, indent=1))
        os.chmod(dist / "autograder", 0o700)
        target = out / name
        if target.exists():
            old = Path(tmp) / "old"
            target.rename(old)
        dist.rename(target)
    return target


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--source", type=Path, default=ROOT / "assignments", help="folder of assignment folders")
    parser.add_argument("--out", type=Path, default=ROOT / "_build" / "assignments", help="where to build")
    parser.add_argument("--only", action="append", default=[], metavar="NAME", help="build this assignment only (repeatable)")
    parser.add_argument("--no-run-tests", action="store_true", help="skip otter assign's check of the solutions")
    args = parser.parse_args(argv)
    if not args.source.is_dir():
        parser.error(f"--source {args.source} is not a folder")
    try:
        found = masters(args.source)
    except ValueError as e:
        parser.error(str(e))
    unknown = [n for n in args.only if n not in found]
    if unknown:
        parser.error(f"--only {unknown[0]!r} is not an assignment; allowed: {', '.join(found)}")
    if args.out.exists() and not args.out.is_dir():
        parser.error(f"--out {args.out} is a file; give a folder")
    # otter assign runs in the master's folder: a relative --out must mean relative to where we were called
    args.out = args.out.resolve()
    for name, master in found.items():
        if args.only and name not in args.only:
            continue
        start = time.perf_counter()
        target = build(master, args.out, run_tests=not args.no_run_tests)
        print(f"{name}: built in {time.perf_counter() - start:.0f} s -> {target}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
