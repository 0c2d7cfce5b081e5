"""Kills at every write of a run and at random times; each killed run resumes to exactly the files of
the run that was never killed (``tests/faults.py`` does the killing, in forked children)."""

import json
import subprocess
import sys
from pathlib import Path

import pytest

RANDOM_KILLS = 10


@pytest.mark.parametrize("algo", ["ppo", "sac"])
def test_killed_runs_resume_to_the_uninterrupted_files(tmp_path, algo):
    driver = Path(__file__).with_name("faults.py")
    done = subprocess.run([sys.executable, str(driver), str(tmp_path), algo, "--random-kills", str(RANDOM_KILLS)],
                          capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-3000:]
    cases = [json.loads(line) for line in done.stdout.splitlines()]
    counts, killed = cases[0], cases[1:]
    writes = [c for c in killed if c["case"].startswith("write")]
    assert len(writes) == counts["writes"] >= 10  # one case per write the run makes
    assert all(c["kills"] == [-9, -9] for c in writes)  # each killed twice: in the run and in its resume
    assert sum(len(c["kills"]) for c in killed if c["case"].startswith("random")) >= RANDOM_KILLS
    assert [c for c in killed if c["differs"]] == []
