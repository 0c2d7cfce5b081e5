"""Grade a class's submissions with an assignment's autograder, locally and without containers.

    python scripts/grade_submissions.py _build/assignments/pipelining/autograder/autograder.zip \
        submissions/ --out scores.csv --jobs 2

Every ``*.ipynb`` in the submissions folder is executed and graded by ``otter run`` (in this
Python environment: nothing is installed and no network is used). The scores go to ``--out``, one
row per submission (one column per question, the total and the maximum), each row written as soon
as its submission is graded (the whole file replaced atomically); an existing file is kept unless
``--overwrite``, or continued with ``--resume``, which grades only the submissions it lacks (after a
Ctrl-C, say). ``--timeout`` bounds the seconds of one notebook (default 900). A submission that
cannot be graded (not a notebook, a kernel that dies) scores 0 with the reason in the ``error`` column; the others are still graded.
Manually graded questions (written answers) are not in the scores: grade them from the notebooks.
Each grading runs numpy's OpenBLAS on one thread (unless OPENBLAS_NUM_THREADS is set): with
several gradings at once, a thread per core each made the exact regret answers several times
slower.
"""
import argparse
import csv
import json
import math
import os
import subprocess
import sys
import tempfile
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def grade(autograder: Path, notebook: Path, timeout: float = 900) -> dict:
    """Grade one notebook: ``{"scores": {question: (score, max)}, "error": str}``."""
    otter = str(Path(sys.executable).with_name("otter"))
    env = {**os.environ, "OPENBLAS_NUM_THREADS": os.environ.get("OPENBLAS_NUM_THREADS", "1")}
    with tempfile.TemporaryDirectory(prefix="minirt-grade-") as tmp:
        try:
            done = subprocess.run([otter, "run", "-a", str(autograder), "-o", tmp, str(notebook)],
                                  capture_output=True, text=True, timeout=timeout, env=env)
        except subprocess.TimeoutExpired:
            return {"scores": {}, "error": f"grading took over {timeout:.0f} s"}
        results = Path(tmp) / "results.json"
        if done.returncode != 0 or not results.exists():
            last = (done.stderr.strip() or done.stdout.strip() or "no output").splitlines()[-1]
            return {"scores": {}, "error": f"otter run failed: {last}"}
        tests = json.loads(results.read_text())["tests"]
    scores = {t["name"]: (float(t["score"]), float(t["max_score"])) for t in tests
              if t.get("max_score") is not None and t["name"] != "Public Tests"}
    return {"scores": scores, "error": ""}


def questions_of(autograder: Path) -> list[str]:
    """The graded questions of an autograder zip (its ``tests/<question>.py`` files), in order."""
    import re
    import zipfile

    with zipfile.ZipFile(autograder) as z:
        names = [m.group(1) for n in z.namelist() if (m := re.fullmatch(r"tests/([A-Za-z]\w*)\.py", n))]
    return sorted(names, key=lambda q: (len(q), q))


def grade_all(autograder: Path, notebooks: list[Path], jobs: int = 1, progress: bool = True,
              timeout: float = 900, on_graded=None) -> dict[Path, dict]:
    """Grade ``notebooks`` (``jobs`` at a time, each given ``timeout`` seconds); ``{notebook: grade(...)}``
    in the given order. ``on_graded(notebook, grade)`` is called as each one is done, in that order."""
    done = {}
    with ThreadPoolExecutor(max_workers=jobs) as pool:
        futures = {nb: pool.submit(grade, autograder, nb, timeout) for nb in notebooks}
        order = notebooks
        if progress:
            from tqdm import tqdm

            order = tqdm(notebooks, desc="grading", unit="notebook")
        for nb in order:
            done[nb] = futures[nb].result()
            if on_graded is not None:
                on_graded(nb, done[nb])
    return done


def header(questions: list[str]) -> list[str]:
    """The scores CSV's columns for an autograder's ``questions``."""
    return ["submission", *questions, "total", "max_total", "error"]


def score_row(name: str, questions: list[str], graded: dict) -> list:
    row = [graded["scores"].get(q, (0.0, 0.0))[0] for q in questions]
    return [name, *row, sum(row), sum(m for _, m in graded["scores"].values()), graded["error"]]


def write_rows(path: Path, questions: list[str], rows: list[list]) -> None:
    """The scores CSV with ``rows``, replaced atomically (a grading stopped at any moment leaves the
    rows graded before it, whole)."""
    from minirt.provenance import atomic_write

    with atomic_write(path, newline="") as f:
        writer = csv.writer(f)
        writer.writerow(header(questions))
        writer.writerows(rows)


def read_rows(path: Path, questions: list[str]) -> list[list]:
    """The rows of an earlier, partial scores CSV of the same autograder (``--resume``); a file with
    other columns is refused."""
    with path.open(newline="") as f:
        lines = list(csv.reader(f))
    want = header(questions)
    if not lines or lines[0] != want:
        raise ValueError(f"--out {path} holds other columns ({', '.join(lines[0]) if lines else 'none'}) than this "
                         f"autograder's ({', '.join(want)}); give another --out, or --overwrite")
    return lines[1:]


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("autograder", type=Path, help="an assignment's autograder.zip")
    parser.add_argument("submissions", type=Path, help="a folder of submitted .ipynb files")
    parser.add_argument("--out", type=Path, required=True, help="the scores CSV to write")
    parser.add_argument("--jobs", type=int, default=1, help="notebooks graded at once (default 1)")
    parser.add_argument("--overwrite", action="store_true", help="replace an existing --out")
    parser.add_argument("--resume", action="store_true",
                        help="keep the rows of an existing --out and grade only the submissions it lacks")
    parser.add_argument("--timeout", type=float, default=900,
                        help="seconds one notebook may take before it scores 0 (default 900)")
    args = parser.parse_args(argv)
    if not args.autograder.is_file() or args.autograder.suffix != ".zip":
        parser.error(f"autograder {args.autograder} is not a .zip file (build it with make assignments)")
    if not args.submissions.is_dir():
        parser.error(f"submissions {args.submissions} is not a folder")
    if args.jobs < 1:
        parser.error(f"--jobs must be a positive integer; got {args.jobs}")
    if not (args.timeout > 0 and math.isfinite(args.timeout)):
        parser.error(f"--timeout must be a positive number of seconds; got {args.timeout}")
    if args.overwrite and args.resume:
        parser.error("--overwrite and --resume exclude each other: replace the scores, or keep them")
    from minirt.provenance import check_output_file

    try:
        check_output_file(args.out, "--out", overwrite=args.overwrite or args.resume)
    except ValueError as e:
        parser.error(f"{e} (or --resume to grade only the submissions it lacks)")
    notebooks = sorted(args.submissions.glob("*.ipynb"))
    if not notebooks:
        parser.error(f"submissions {args.submissions} holds no .ipynb file")
    try:
        questions = questions_of(args.autograder)
        rows = read_rows(args.out, questions) if args.resume and args.out.exists() else []
    except (ValueError, OSError) as e:  # a zip that is not one, a CSV of another autograder
        parser.error(str(e))
    done = {row[0] for row in rows}
    todo = [nb for nb in notebooks if nb.name not in done]
    if rows:
        print(f"resuming: {len(rows)} submissions already in {args.out}, {len(todo)} to grade")

    def keep(nb, graded):  # each row is on disk as soon as it is graded
        rows.append(score_row(nb.name, questions, graded))
        write_rows(args.out, questions, rows)

    start = time.perf_counter()
    if not rows:
        write_rows(args.out, questions, rows)  # the header at once: --out is this grading's from now on
    graded = grade_all(args.autograder.resolve(), todo, jobs=args.jobs, timeout=args.timeout, on_graded=keep)
    failed = sum(1 for g in graded.values() if g["error"])
    print(f"graded {len(todo)} submissions in {time.perf_counter() - start:.0f} s with {args.jobs} job(s); "
          f"{failed} could not be graded; scores in {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
