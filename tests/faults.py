"""Kill a small training run where it writes its files, and at random times, resume it, and compare it
with the run that was never killed (used by ``tests/test_faults.py``).

    python tests/faults.py WORKDIR ALGO [--random-kills K] [--seed S]

Every kill is a real one: the process is ended by a signal that no code can catch or clean up after
(``SIGKILL`` at a chosen write, ``SIGALRM`` with no handler at a random time), in a child forked from
this driver, which imports torch but computes nothing (a fork is then safe and quick). The writes a
run makes are counted in an uninterrupted reference run: each temp file written by
:func:`minirt.checks.atomic_write` (killed after half its bytes), each ``os.replace`` (killed
before it) and each append to a CSV (killed with its last bytes torn off). For every write of the
fresh run, one child is killed there, a second child resumes and is killed at one of the writes of
its own resume (the CSV rewrites), and a third one finishes the run. Then ``K`` kills at random
times, each followed by a resume, until a child finishes. Prints one JSON line per case: its name
and what differs from the reference (nothing, when resume is exact).
"""

from __future__ import annotations

import argparse
import builtins
import csv
import json
import os
import random
import signal
import sys
import time
from pathlib import Path

import minirt.checks as checks
import minirt.runs as runs
from minirt.rl import ppo, sac

RUNS = {
    "ppo": (ppo.train, ppo.PPOConfig, dict(env_id="CartPole-v1", total_steps=3 * 32, num_envs=4, num_steps=8,
                                            num_minibatches=2, update_epochs=1, hidden=8, checkpoint_every=1,
                                            eval_every=32, eval_episodes=2)),
    "sac": (sac.train, sac.SACConfig, dict(env_id="Pendulum-v1", total_steps=60, learning_starts=30, batch_size=8,
                                           hidden=8, log_every=15, checkpoint_every=15, eval_every=30,
                                           eval_episodes=1)),
}

TIMING_COLUMNS = {"steps_per_sec"}


class _Writes:
    """Counts the run's writes; at write number ``kill_at`` it ends the process mid-write."""

    def __init__(self, kill_at: int | None):
        self.kill_at, self.count = kill_at, 0

    def _due(self) -> bool:
        self.count += 1
        return self.count == self.kill_at

    @staticmethod
    def die():
        os.kill(os.getpid(), signal.SIGKILL)

    def install(self):
        real_open, real_replace, real_append = builtins.open, os.replace, runs.append_csv
        writes = self

        class HalfWritten:  # a temp file of atomic_write that gets half its bytes, then the kill
            def __init__(self, f):
                self.f = f

            def write(self, data):
                self.f.write(data[: len(data) // 2])
                self.f.flush()
                writes.die()

            def __enter__(self):
                return self

            def __exit__(self, *exc):
                return self.f.__exit__(*exc)

        def counted_open(path, mode="r", *args, **kwargs):
            f = real_open(path, mode, *args, **kwargs)
            return HalfWritten(f) if "w" in mode and writes._due() else f

        def counted_replace(src, dst):
            if writes._due():
                writes.die()
            return real_replace(src, dst)

        def counted_append(path, fields, rows):
            due = writes._due()
            size = path.stat().st_size if path.exists() else 0
            real_append(path, fields, rows)
            if due:
                grown = path.stat().st_size - size
                if grown:  # the last line torn, as a kill inside the write leaves it
                    os.truncate(path, path.stat().st_size - max(1, min(7, grown // 2)))
                writes.die()

        checks.open = counted_open  # atomic_write's open (a module global shadows the builtin)
        os.replace = counted_replace
        runs.append_csv = counted_append


def child(algo: str, out: Path, kill_at: int | None = None, alarm_s: float | None = None) -> tuple[int, int]:
    """Run (resume when a checkpoint is there, else start afresh) in a forked child; returns the
    child's end (0: finished; -9 or -14: killed) and the writes it made (``kill_at`` None only)."""
    read_end, write_end = os.pipe()
    pid = os.fork()
    if pid == 0:  # the child: never returns
        code = 1
        try:
            os.close(read_end)
            writes = _Writes(kill_at)
            writes.install()
            if alarm_s is not None:
                signal.signal(signal.SIGALRM, signal.SIG_DFL)  # the alarm ends the process where it is
                signal.setitimer(signal.ITIMER_REAL, alarm_s)
            train, config, fields = RUNS[algo]
            has_checkpoint = (out / "checkpoint.pt").exists() or (out / "checkpoint.prev.pt").exists()
            train(config(**fields), out=out, progress=False, resume=has_checkpoint, overwrite=not has_checkpoint)
            signal.setitimer(signal.ITIMER_REAL, 0)
            os.write(write_end, str(writes.count).encode())
            code = 0
        except BaseException as err:  # noqa: BLE001 - any error is the case's result
            os.write(write_end, f"error {type(err).__name__}: {err}".encode())
        finally:
            os._exit(code)
    os.close(write_end)
    with os.fdopen(read_end) as f:
        said = f.read()
    _, status = os.waitpid(pid, 0)
    end = os.waitstatus_to_exitcode(status)
    if said.startswith("error"):
        raise RuntimeError(f"the child failed: {said}")
    return end, int(said) if said else 0


def files_of(out: Path) -> dict:
    """What a run leaves that resume must reproduce: the three CSVs (timings aside), the provenance's
    ``finished``, and the names of the files in the folder."""
    books = {}
    for name in ("metrics.csv", "episodes.csv", "eval.csv"):
        with open(out / name, newline="") as f:
            books[name] = [{k: v for k, v in row.items() if k not in TIMING_COLUMNS} for row in csv.DictReader(f)]
    books["finished"] = json.loads((out / "provenance.json").read_text()).get("finished")
    books["files"] = sorted(p.name for p in out.iterdir())
    return books


def differences(got: dict, want: dict) -> list[str]:
    return [key for key in want if got.get(key) != want[key]]


def finish(algo: str, out: Path, kills: list) -> None:
    """Resume until a child finishes (a few tries: each resume must get there)."""
    for _ in range(3):
        end, _ = child(algo, out)
        if end == 0:
            return
        kills.append(end)
    raise RuntimeError(f"{out}: three resumes in a row did not finish")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser()
    parser.add_argument("workdir", type=Path)
    parser.add_argument("algo", choices=sorted(RUNS))
    parser.add_argument("--random-kills", type=int, default=10)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    root = args.workdir / args.algo
    import torch._dynamo  # noqa: F401 - imported once here, not in every child (the optimisers import it)
    from minirt.envs import _register_families

    _register_families()  # the env registries (MinAtar's import is slow), once here as well
    start = time.perf_counter()
    end, writes = child(args.algo, root / "reference")
    duration = time.perf_counter() - start
    assert end == 0, end
    want = files_of(root / "reference")
    # the resume of a run killed after its first checkpoint: how many writes it makes before it goes on
    probe = root / "probe"
    child(args.algo, probe, kill_at=writes)  # killed at the last write: a checkpoint is there
    _, resume_writes = child(args.algo, probe)
    print(json.dumps({"case": "counts", "writes": writes, "resume_writes": resume_writes,
                      "reference_s": round(duration, 3)}), flush=True)
    for n in range(1, writes + 1):  # at every write of the fresh run, then at one write of the resume
        out = root / f"write{n}"
        first, _ = child(args.algo, out, kill_at=n)
        second, _ = child(args.algo, out, kill_at=1 + n % min(resume_writes, 6))
        finish(args.algo, out, kills := [first, second])
        print(json.dumps({"case": out.name, "kills": kills, "differs": differences(files_of(out), want)}), flush=True)
    rng = random.Random(args.seed)
    killed, chain = 0, 0
    while killed < args.random_kills:  # runs killed at random times, resumed until one finishes
        chain += 1
        out, kills = root / f"random{chain}", []
        while killed < args.random_kills:
            end, _ = child(args.algo, out, alarm_s=rng.uniform(0.05, 1.0) * duration)
            if end == 0:
                break
            kills.append(end)
            killed += 1
        finish(args.algo, out, kills)
        print(json.dumps({"case": out.name, "kills": kills, "differs": differences(files_of(out), want)}), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
