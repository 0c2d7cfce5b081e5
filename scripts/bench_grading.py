"""How long the autograder takes for a class: builds every assignment, grades ``--copies`` copies of
each reference solution (``--jobs`` at a time, isolated as scripts/grade_submissions.py isolates them:
so as root) and stores the wall times with their provenance in results/assignment_grading.json.

    python scripts/bench_grading.py                    # 20 copies, 2 jobs
    python scripts/bench_grading.py --copies 5 --out /tmp/grading.json
    python scripts/bench_grading.py --copies 1 --only pipelining --out /tmp/grading.json

An existing --out is kept unless --overwrite.
"""
import argparse
import os
import shutil
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

import build_assignments  # noqa: E402
import grade_submissions  # noqa: E402
import grading  # noqa: E402
import sandbox  # noqa: E402
from minirt import checks, provenance  # noqa: E402


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--copies", type=int, default=20, help="submissions per assignment (default 20)")
    parser.add_argument("--jobs", type=int, default=2, help="notebooks graded at once (default 2)")
    parser.add_argument("--out", type=Path, default=ROOT / "results" / "assignment_grading.json")
    parser.add_argument("--overwrite", action="store_true", help="replace an existing --out")
    parser.add_argument("--only", action="append", default=[], metavar="NAME",
                        help="measure this assignment only (repeatable; default: every assignment)")
    args = parser.parse_args(argv)
    found = build_assignments.masters(ROOT / "assignments")
    unknown = [n for n in args.only if n not in found]
    if unknown:
        parser.error(f"--only {unknown[0]!r} is not an assignment; allowed: {', '.join(found)}")
    if args.copies < 1 or args.jobs < 1:
        parser.error(f"--copies and --jobs must be positive integers; got {args.copies} and {args.jobs}")
    try:
        checks.check_output_file(args.out, "--out", overwrite=args.overwrite)
    except ValueError as e:
        parser.error(str(e))
    if problem := sandbox.isolation_problem():
        parser.error(f"the benchmark measures the isolated grading: {problem.split(':')[0]}")
    start = time.perf_counter()
    timings = {}
    with tempfile.TemporaryDirectory(prefix="minirt-bench-grading-") as tmp:
        tmp = Path(tmp)
        for name, master in found.items():
            if args.only and name not in args.only:
                continue
            build_assignments.build(master, tmp / "built", run_tests=False)
            solution = tmp / "built" / name / "autograder" / f"{name}.ipynb"
            folder = tmp / name
            folder.mkdir()
            copies = [shutil.copy(solution, folder / f"student{i:02d}.ipynb") for i in range(args.copies)]
            begin = time.perf_counter()
            autograder = tmp / "built" / name / "autograder"
            rules = grading.refreshed(grading.load_grading(autograder))
            hidden = grade_submissions.hidden_paths(autograder, folder)
            graded = grade_submissions.grade_all(rules, [Path(c) for c in copies], jobs=args.jobs, hidden=hidden)
            seconds = time.perf_counter() - begin
            full = all(not g["error"] and g["scores"] and all(s == m for s, m in g["scores"].values())
                       for g in graded.values())
            timings[name] = {"seconds": round(seconds, 1), "seconds_per_submission": round(seconds / args.copies, 1),
                             "all_full_marks": full}
            print(f"{name}: {args.copies} submissions in {seconds:.0f} s, full marks: {full}", flush=True)
    result = provenance.record(copies=args.copies, jobs=args.jobs, cpu_count=os.cpu_count(), grading=timings, isolated=True,
                               wall_time_s=round(time.perf_counter() - start, 1))
    checks.write_json(args.out, result)
    print(f"stored in {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
