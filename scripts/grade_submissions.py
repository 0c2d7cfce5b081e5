"""Grade a class's submissions, locally, each question of each in a sandbox of its own.

    sudo .venv/bin/python scripts/grade_submissions.py _build/assignments/pipelining/autograder \
        submissions/ --out scores.csv --jobs 2

Every ``*.ipynb`` in the submissions folder is graded against the autograder's ``grading.json`` (built
by ``make assignments``; ``scripts/grading.py`` says how a question is graded). Nothing is installed
and no network is used. Each question of each submission runs in a fresh process (``sandbox.py``):
its own empty folder, its own uid (so the grader must run as root), a mount namespace in which the
submissions, the autograder, the masters, the scores and the grader's home are empty folders,
resource limits, and every process of its uid killed when it ends. Without root the grader refuses,
unless ``--same-user`` (no isolation: a submission could then read and change your files).

The scores go to ``--out``, one row per submission: the points of each graded question, an empty
column per written question (``blank`` where the student left it as handed out) for you to fill,
``auto_total`` of ``auto_max`` points, ``written_max``, an ``error`` column (a submission that could
not be graded: its questions score 0, the others are still graded) and ``feedback``: the parts each
question missed, in the grader's words only. Each row is written as soon as its submission is graded
(the whole file replaced atomically); an existing file is kept unless ``--overwrite``, or continued
with ``--resume``, which grades only the submissions it lacks (after a Ctrl-C, say). ``--timeout``
bounds the seconds of one submission (default 900). ``--answers DIR`` writes one HTML page per
submission with its written answers (as text, with the figures it stored) for the person who grades
them.
"""
import argparse
import csv
import math
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

import grading  # noqa: E402
import sandbox  # noqa: E402


def hidden_paths(autograder: Path, submissions: Path, *outputs: Path) -> list[str]:
    """What no submission may see: the autograder's and the submissions' folders, the masters and the
    built assignments of this repository, and the folders the grader writes its outputs in."""
    autograder = autograder if autograder.is_dir() else autograder.parent
    paths = [autograder, submissions, ROOT / "assignments", ROOT / "_build", *outputs]
    return [str(p.resolve()) for p in paths if p.resolve().is_dir()]


def grade(graded: dict, notebook: Path, timeout: float = 900, same_user: bool = False, hidden=()) -> dict:
    """Grade one notebook (``grading.grade_notebook``)."""
    return grading.grade_notebook(graded, notebook, timeout=timeout, same_user=same_user, hidden=hidden)


def grade_all(graded: dict, notebooks: list[Path], jobs: int = 1, progress: bool = True, timeout: float = 900,
              on_graded=None, same_user: bool = False, hidden=()) -> dict[Path, dict]:
    """Grade ``notebooks`` (``jobs`` at a time, each given ``timeout`` seconds); ``{notebook: grade(...)}``
    in the given order. ``on_graded(notebook, grade)`` is called as each one is done, in that order."""

    def one(nb):
        return grade(graded, nb, timeout, same_user=same_user, hidden=hidden)

    done = {}
    with ThreadPoolExecutor(max_workers=jobs) as pool:
        futures = {nb: pool.submit(one, nb) for nb in notebooks}
        order = notebooks
        if progress:
            from tqdm import tqdm

            order = tqdm(notebooks, desc="grading", unit="notebook")
        for nb in order:
            done[nb] = futures[nb].result()
            if on_graded is not None:
                on_graded(nb, done[nb])
    return done


def header(graded: dict) -> list[str]:
    """The scores CSV's columns for an autograder: the graded questions, the written ones, the totals,
    ``error`` and ``feedback``."""
    return ["submission", *(q["name"] for q in graded["questions"]), *(w["name"] for w in graded["written"]),
            "auto_total", "auto_max", "written_max", "error", "feedback"]


def cell(text: str) -> str:
    """A text cell of the scores CSV that a spreadsheet shows as text: one that starts like a formula (``=``,
    ``+``, ``-``, ``@``, a tab or a carriage return: a submission's name or written answer is the student's)
    gets a leading ``'``."""
    return "'" + text if text[:1] in ("=", "+", "-", "@", "\t", "\r") else text


def score_row(name: str, graded: dict, result: dict) -> list:
    points = [result["scores"].get(q["name"], (0.0, q["points"]))[0] for q in graded["questions"]]
    written = [cell(result["written"].get(w["name"], "")) for w in graded["written"]]
    return [cell(name), *(f"{p:g}" for p in points), *written, f"{sum(points):g}",
            f"{sum(q['points'] for q in graded['questions']):g}", f"{sum(w['points'] for w in graded['written']):g}",
            cell(result["error"]), cell("; ".join(result["failed"]))]


def write_rows(path: Path, graded: dict, rows: list[list]) -> None:
    """The scores CSV with ``rows``, replaced atomically (a grading stopped at any moment leaves the
    rows graded before it, whole)."""
    from minirt.checks import atomic_write

    with atomic_write(path, newline="") as f:
        writer = csv.writer(f)
        writer.writerow(header(graded))
        writer.writerows(rows)


def read_rows(path: Path, graded: dict) -> list[list]:
    """The rows of an earlier, partial scores CSV of the same autograder (``--resume``); a file with
    other columns is refused."""
    with path.open(newline="") as f:
        lines = list(csv.reader(f))
    want = header(graded)
    if not lines or lines[0] != want:
        raise ValueError(f"--out {path} holds other columns ({', '.join(lines[0]) if lines else 'none'}) than this "
                         f"autograder's ({', '.join(want)}); give another --out, or --overwrite")
    return lines[1:]


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("autograder", type=Path, help="an assignment's autograder folder (or its grading.json)")
    parser.add_argument("submissions", type=Path, help="a folder of submitted .ipynb files")
    parser.add_argument("--out", type=Path, required=True, help="the scores CSV to write")
    parser.add_argument("--jobs", type=int, default=1, help="submissions graded at once (default 1)")
    parser.add_argument("--overwrite", action="store_true", help="replace an existing --out")
    parser.add_argument("--resume", action="store_true",
                        help="keep the rows of an existing --out and grade only the submissions it lacks")
    parser.add_argument("--timeout", type=float, default=900,
                        help="seconds one submission may take before its remaining questions score 0 (default 900)")
    parser.add_argument("--answers", type=Path, default=None,
                        help="a folder to write each submission's written answers to, as one HTML page each")
    parser.add_argument("--same-user", action="store_true",
                        help="run submissions under your own uid, without isolation (when you cannot be root)")
    args = parser.parse_args(argv)
    if not args.submissions.is_dir():
        parser.error(f"submissions {args.submissions} is not a folder")
    if args.jobs < 1:
        parser.error(f"--jobs must be a positive integer; got {args.jobs}")
    if not (args.timeout > 0 and math.isfinite(args.timeout)):
        parser.error(f"--timeout must be a positive number of seconds; got {args.timeout}")
    if args.overwrite and args.resume:
        parser.error("--overwrite and --resume exclude each other: replace the scores, or keep them")
    try:
        graded = grading.load_grading(args.autograder)
    except ValueError as e:
        parser.error(f"autograder {e}")
    if not args.same_user and (problem := sandbox.isolation_problem()):
        parser.error(problem)
    from minirt.checks import check_output_file, check_writable

    try:
        check_output_file(args.out, "--out", overwrite=args.overwrite or args.resume)
        if args.answers is not None:
            check_writable(args.answers, "--answers")
            if args.answers.is_file():
                raise ValueError(f"--answers {args.answers} is a file; give a folder")
    except ValueError as e:
        parser.error(f"{e}" + ("" if "--answers" in str(e) else " (or --resume to grade only the submissions it lacks)"))
    notebooks = sorted(args.submissions.glob("*.ipynb"))
    if not notebooks:
        parser.error(f"submissions {args.submissions} holds no .ipynb file")
    try:
        rows = read_rows(args.out, graded) if args.resume and args.out.exists() else []
    except (ValueError, OSError) as e:  # a CSV of another autograder
        parser.error(str(e))
    if args.answers is not None:
        args.answers.mkdir(parents=True, exist_ok=True)
    hidden = hidden_paths(args.autograder.resolve(), args.submissions.resolve(), args.out.resolve().parent,
                          *([args.answers.resolve()] if args.answers is not None else []))
    if not args.same_user:
        check = sandbox.run("import os, json\nos.write(RESULT_FD, json.dumps(os.getuid()).encode())", {},
                            pure=False, timeout=120, hidden=hidden)
        uid = check["result"]
        if not (isinstance(uid, int) and sandbox.SLOT_UID <= uid < sandbox.SLOT_UID + sandbox.SLOTS):
            why = uid.get("grader_error") if isinstance(uid, dict) else check["error"] or f"it ran as uid {uid}"
            parser.error(f"a submission could not be isolated here ({why}); pass --same-user to grade without isolation")
    else:
        print("warning: --same-user: submissions run under your uid and can read and change your files", file=sys.stderr)
    done = {row[0] for row in rows}
    todo = [nb for nb in notebooks if cell(nb.name) not in done]
    if rows:
        print(f"resuming: {len(rows)} submissions already in {args.out}, {len(todo)} to grade")

    def keep(nb, result):  # each row is on disk as soon as it is graded
        rows.append(score_row(nb.name, graded, result))
        write_rows(args.out, graded, rows)
        if args.answers is not None and graded["written"]:
            from minirt.checks import atomic_write

            with atomic_write(args.answers / f"{nb.stem}.html") as f:
                f.write(grading.answers_html(graded, nb))

    start = time.perf_counter()
    if not rows:
        write_rows(args.out, graded, rows)  # the header at once: --out is this grading's from now on
    if todo:
        graded = grading.refreshed(graded, same_user=args.same_user, hidden=hidden)
    results = grade_all(graded, todo, jobs=args.jobs, timeout=args.timeout, on_graded=keep,
                        same_user=args.same_user, hidden=hidden)
    failed = sum(1 for g in results.values() if g["error"])
    print(f"graded {len(todo)} submissions in {time.perf_counter() - start:.0f} s with {args.jobs} job(s); "
          f"{failed} could not be graded in full; scores in {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
