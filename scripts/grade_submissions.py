"""Grade a class's submissions with an assignment's autograder, locally and without containers.

    python scripts/grade_submissions.py _build/assignments/pipelining/autograder/autograder.zip \
        submissions/ --out scores.csv --jobs 2

Every ``*.ipynb`` in the submissions folder is executed and graded by ``otter run`` (in this
Python environment: nothing is installed and no network is used). The scores go to ``--out``, one
row per submission (one column per question, the total and the maximum), written atomically; an
existing file is kept unless ``--overwrite``. A submission that cannot be graded (not a notebook,
a kernel that dies) scores 0 with the reason in the ``error`` column; the others are still graded.
Manually graded questions (written answers) are not in the scores: grade them from the notebooks.
Each grading runs numpy's OpenBLAS on one thread (unless OPENBLAS_NUM_THREADS is set): with
several gradings at once, a thread per core each made the exact regret answers several times
slower.
"""
import argparse
import csv
import json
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


def grade_all(autograder: Path, notebooks: list[Path], jobs: int = 1, progress: bool = True) -> dict[Path, dict]:
    """Grade ``notebooks`` (``jobs`` at a time); ``{notebook: grade(...)}`` in the given order."""
    done = {}
    with ThreadPoolExecutor(max_workers=jobs) as pool:
        futures = {nb: pool.submit(grade, autograder, nb) for nb in notebooks}
        if progress:
            from tqdm import tqdm

            for nb in tqdm(notebooks, desc="grading", unit="notebook"):
                done[nb] = futures[nb].result()
        else:
            done = {nb: f.result() for nb, f in futures.items()}
    return done


def write_scores(path: Path, graded: dict[Path, dict]) -> None:
    from minirt.provenance import atomic_write

    questions = sorted({q for g in graded.values() for q in g["scores"]}, key=lambda q: (len(q), q))
    with atomic_write(path, newline="") as f:
        writer = csv.writer(f)
        writer.writerow(["submission", *questions, "total", "max_total", "error"])
        for nb, g in graded.items():
            row = [g["scores"].get(q, (0.0, 0.0))[0] for q in questions]
            writer.writerow([nb.name, *row, sum(row), sum(m for _, m in g["scores"].values()), g["error"]])


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("autograder", type=Path, help="an assignment's autograder.zip")
    parser.add_argument("submissions", type=Path, help="a folder of submitted .ipynb files")
    parser.add_argument("--out", type=Path, required=True, help="the scores CSV to write")
    parser.add_argument("--jobs", type=int, default=1, help="notebooks graded at once (default 1)")
    parser.add_argument("--overwrite", action="store_true", help="replace an existing --out")
    args = parser.parse_args(argv)
    if not args.autograder.is_file() or args.autograder.suffix != ".zip":
        parser.error(f"autograder {args.autograder} is not a .zip file (build it with make assignments)")
    if not args.submissions.is_dir():
        parser.error(f"submissions {args.submissions} is not a folder")
    if args.jobs < 1:
        parser.error(f"--jobs must be a positive integer; got {args.jobs}")
    from minirt.provenance import check_output_file

    try:
        check_output_file(args.out, "--out", overwrite=args.overwrite)
    except ValueError as e:
        parser.error(str(e))
    notebooks = sorted(args.submissions.glob("*.ipynb"))
    if not notebooks:
        parser.error(f"submissions {args.submissions} holds no .ipynb file")
    start = time.perf_counter()
    graded = grade_all(args.autograder.resolve(), notebooks, jobs=args.jobs)
    write_scores(args.out, graded)
    failed = sum(1 for g in graded.values() if g["error"])
    print(f"graded {len(notebooks)} submissions in {time.perf_counter() - start:.0f} s with {args.jobs} job(s); "
          f"{failed} could not be graded; scores in {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
