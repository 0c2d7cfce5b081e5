import csv
import json
import shutil

import pytest

from minirt import compare, runs, sweep

SPEC = """
name: tiny
algo: ppo
base: {total_steps: 64, num_envs: 4, num_steps: 8, num_minibatches: 2, update_epochs: 1,
       channels: [4, 8, 8], hidden: 16, eval_episodes: 2}
grid:
  env_id: [MinAtar/Breakout-v0]
  variant:
    PPO: {agent: instantaneous}
  delta: ["1"]
  seed: [0, 1]
"""


def test_sweep_on_the_local_executor(tmp_path, capsys):
    path = tmp_path / "tiny.yaml"
    path.write_text(SPEC)
    target = sweep.run_sweep(path, max_parallel=2, runs_dir=tmp_path / "runs", results_dir=tmp_path / "results")
    rows = list(csv.DictReader(target.open()))
    assert len(rows) == 1
    row = rows[0]
    assert row["variant"] == "PPO" and row["n_seeds"] == "2" and row["seeds"] == "0 1" and row["steps"] == "64"
    assert row["minirt_commit"] and row["command"].startswith("python -m minirt sweep")
    assert float(row["wall_time_s"]) > 0
    assert row["eval_episodes"] == "2 2" and float(row["eval_return_mean"]) >= 0
    finals = [float(v) for v in row["final_returns"].split()]  # each seed's, in the order of "seeds"
    assert len(finals) == 2 and finals[0] == pytest.approx(runs.final_return(
        tmp_path / "runs" / "tiny" / "minatar-breakout-v0-ppo-d1_s0"), rel=1e-5)
    assert sum(finals) / 2 == pytest.approx(float(row["final_return_mean"]), rel=1e-5)
    curves = list(csv.DictReader((tmp_path / "results" / "tiny_curves.csv").open()))
    assert len(curves) == runs.CURVE_BINS and int(curves[-1]["env_steps"]) == int(row["env_steps"]) > 0
    assert all(int(c["n_seeds"]) <= 2 for c in curves)
    assert all(c["command"] == row["command"] and c["minirt_commit"] == row["minirt_commit"] and c["seeds"] == "0 1"
               for c in curves)  # provenance on every curve row
    # every run has its provenance, and a second sweep skips finished runs
    for run in sweep.expand(sweep.load_sweep(path)):
        assert json.loads((tmp_path / "runs" / "tiny" / run.name / "provenance.json").read_text())["finished"]
    mtime = target.stat().st_mtime_ns
    capsys.readouterr()
    jobs = sorted((tmp_path / "runs" / "tiny" / "_submitit").iterdir())
    sweep.run_sweep(path, max_parallel=2, runs_dir=tmp_path / "runs", results_dir=tmp_path / "results")
    assert list(csv.DictReader(target.open())) == rows and target.stat().st_mtime_ns >= mtime
    out = capsys.readouterr().out
    assert out.count("(skipped)") == 2 and "submitted" not in out  # no job for a finished run
    assert sorted((tmp_path / "runs" / "tiny" / "_submitit").iterdir()) == jobs
    # the archive holds each run's record without its checkpoint, and is enough to aggregate
    archive = tmp_path / "results" / "runs" / "tiny"
    for run in sweep.expand(sweep.load_sweep(path)):
        kept = sorted(f.name for f in (archive / run.name).iterdir())
        assert kept == sorted(runs.RECORD_FILES)
    import shutil

    shutil.rmtree(tmp_path / "runs")
    sweep.aggregate(path, runs_dir=tmp_path / "runs", results_dir=tmp_path / "results")
    assert list(csv.DictReader(target.open())) == rows
    # a run resumed on another checkout brings that commit into the summary too
    prov_path = archive / "minatar-breakout-v0-ppo-d1_s0" / "provenance.json"
    prov = json.loads(prov_path.read_text())
    prov_path.write_text(json.dumps(dict(prov, resumed=[{"minirt_commit": "f" * 40, "agent_steps": 32}])))
    sweep.aggregate(path, runs_dir=tmp_path / "runs", results_dir=tmp_path / "results")
    commits = list(csv.DictReader(target.open()))[0]["minirt_commit"].split()
    assert set(commits) == set(row["minirt_commit"].split()) | {"f" * 12}
    prov_path.write_text(json.dumps(prov))
    sweep.aggregate(path, runs_dir=tmp_path / "runs", results_dir=tmp_path / "results")
    # a sweep in a new session (empty runs dir) skips the runs finished in the archive
    sweep.run_sweep(path, max_parallel=2, runs_dir=tmp_path / "runs", results_dir=tmp_path / "results")
    assert not any(p.name.startswith("minatar") for p in (tmp_path / "runs" / "tiny").iterdir())
    assert list(csv.DictReader(target.open())) == rows
    # ... and aggregation will not write a summary that lost a seed
    shutil.rmtree(archive / "minatar-breakout-v0-ppo-d1_s1")
    with pytest.raises(ValueError, match=r"seeds \['0', '1'\]"):
        sweep.aggregate(path, runs_dir=tmp_path / "runs", results_dir=tmp_path / "results")
    assert list(csv.DictReader(target.open())) == rows  # untouched
    # ``only`` runs part of the grid
    target = sweep.run_sweep(path, max_parallel=1, runs_dir=tmp_path / "runs2", results_dir=tmp_path / "results2",
                             only=["seed=1"], progress=True)  # with the bar of runs finished
    captured = capsys.readouterr()
    assert "tiny: 100%" in captured.err and "1/1" in captured.err and "finished minatar" in captured.out
    assert [r["seeds"] for r in csv.DictReader(target.open())] == ["1"]
    assert not (tmp_path / "runs2" / "tiny" / "minatar-breakout-v0-ppo-d1_s0").exists()


def test_archive_run_is_whole_and_only_finished(tmp_path):
    run = tmp_path / "run"
    run.mkdir()
    (run / "provenance.json").write_text(json.dumps({"finished": False}))
    (run / "episodes.csv").write_text("env_steps,return,length\n")
    (run / "checkpoint.pt").write_bytes(b"x")
    assert not sweep.archive_run(run, tmp_path / "archive" / "run")  # unfinished: nothing copied
    assert not (tmp_path / "archive" / "run").exists()
    (run / "provenance.json").write_text(json.dumps({"finished": True}))
    assert sweep.archive_run(run, tmp_path / "archive" / "run")
    assert sorted(f.name for f in (tmp_path / "archive" / "run").iterdir()) == ["episodes.csv", "provenance.json"]
    assert not sweep.archive_run(run, tmp_path / "archive" / "run")  # same content: left alone
    assert not list((tmp_path / "archive").glob("*.tmp"))


@pytest.mark.parametrize("only,word", [(["seed"], "KEY=VALUE"), (["colour=red"], "KEY=VALUE"),
                                       (["seed=7"], "matches no run")])
def test_bad_only(tmp_path, only, word):
    path = tmp_path / "tiny.yaml"
    path.write_text(SPEC)
    with pytest.raises(ValueError, match=word):
        sweep.select(sweep.expand(sweep.load_sweep(path)), sweep.parse_only(only))


@pytest.mark.parametrize("text,word", [
    ("grid: {env_id: [x], seed: [0]}", "name"),
    ("name: a b\ngrid: {env_id: [x], seed: [0]}", "name must"),
    ("name: x\nalgo: dqn\ngrid: {env_id: [x], seed: [0]}", "algo"),
    ("name: x\ngrid: {env_id: [], seed: [0]}", "env_id"),
    ("name: x\ngrid: {env_id: [MinAtar/Breakout-v0], seed: [0], variant: {v: {colour: red}}}", "unknown config"),
    ("name: x\ngrid: {env_id: [MinAtar/Breakout-v0], seed: [0], variant: {v: {skip: bad}}}", "skip"),
])
def test_bad_sweep_files(tmp_path, text, word):
    path = tmp_path / "bad.yaml"
    path.write_text(text)
    with pytest.raises(ValueError, match=word):
        sweep.expand(sweep.load_sweep(path))


def test_binned_returns_and_mean_se(tmp_path):
    (tmp_path / "episodes.csv").write_text("env_steps,return,length\n5,1.0,5\n9,3.0,4\n95,10.0,8\n100,20.0,5\n")
    curve = runs.binned_returns(tmp_path, total_env_steps=100, bins=10)
    assert curve[0] == 2.0 and curve[9] == 15.0 and all(curve[1:9] != curve[1:9])  # nan in between
    mean, se, n = compare.mean_se([1.0, 3.0, float("nan")])
    assert (mean, n) == (2.0, 2) and abs(se - 1.0) < 1e-12


def test_status_names_the_state_of_every_run(tmp_path, capsys):
    """--status: archived, finished (not archived yet), partial (with or without a checkpoint), not started,
    by the rule the sweep acts on: a copy in runs_dir decides over the archive's."""
    from minirt.__main__ import main

    path = tmp_path / "tiny.yaml"
    path.write_text(SPEC.replace("seed: [0, 1]", "seed: [0, 1, 2, 3, 4, 5]"))
    names = [r.name for r in sweep.expand(sweep.load_sweep(path))]
    runs, archive = tmp_path / "runs" / "tiny", tmp_path / "results" / "runs" / "tiny"

    def make(folder, finished, steps, checkpoint=False):
        folder.mkdir(parents=True)
        (folder / "provenance.json").write_text(json.dumps({"finished": finished}))
        (folder / "metrics.csv").write_text("agent_steps,recent_return\n" + "".join(f"{s},0\n" for s in steps))
        if checkpoint:
            (folder / "checkpoint.pt").write_bytes(b"x")

    make(archive / names[0], True, [32, 64])
    make(runs / names[1], True, [32, 64])
    make(runs / names[2], False, [32], checkpoint=True)
    make(archive / names[4], True, [32, 64])
    make(runs / names[4], False, [32], checkpoint=True)  # begun again: the sweep resumes it
    make(runs / names[5], True, [32, 64])
    shutil.copytree(runs / names[5], archive / names[5])  # finished and archived as it is
    rows = sweep.status(path, runs_dir=tmp_path / "runs", results_dir=tmp_path / "results")
    assert [(r["state"], r["logged_steps"], r["checkpoint"]) for r in rows] == [
        ("archived", 64, False), ("finished", 64, False), ("partial", 32, True), ("not started", 0, False),
        ("partial", 32, True), ("archived", 64, False)]
    assert all(r["total_steps"] == 64 for r in rows)
    assert [r["name"] for r in sweep.status(path, runs_dir=tmp_path / "runs", results_dir=tmp_path / "results",
                                            only=["seed=2"])] == [names[2]]
    assert main(["sweep", str(path), "--status", "--runs-dir", str(tmp_path / "runs"),
                 "--results-dir", str(tmp_path / "results")]) == 0
    out = capsys.readouterr().out
    assert "32 / 64 steps (checkpoint: resumes)" in out
    assert out.strip().endswith("2 archived, 1 finished, 2 partial, 1 not started (of 6)")
    assert not (tmp_path / "results" / "tiny.csv").exists()  # status runs and writes nothing


# A stand-in for SLURM's commands, enough for submitit: sbatch keeps the job script and runs it
# in the background as job N, srun runs its command with the log files it is given, sacct
# reports RUNNING until the script has ended.
FAKE_SLURM = {
    "sbatch": r"""#!/bin/bash
n=$(( $(ls "$FAKE_SLURM_DIR" | grep -c '\.sbatch$') + 1000 ))
cp "$1" "$FAKE_SLURM_DIR/$n.sbatch"
( export SLURM_JOB_ID=$n SLURM_NTASKS=1 SLURM_JOB_NUM_NODES=1 SLURM_NODEID=0 SLURM_JOB_NODELIST=localhost \
         SLURM_PROCID=0 SLURM_LOCALID=0
  bash "$1"; echo $? > "$FAKE_SLURM_DIR/$n.rc" ) > /dev/null 2>&1 &
echo "Submitted batch job $n"
""",
    "srun": r"""#!/bin/bash
out=/dev/null; err=""
while [ $# -gt 0 ]; do
  case "$1" in --output) out="$2"; shift 2;; --error) err="$2"; shift 2;; --*) shift;; *) break;; esac
done
err="${err:-$out}"; out="${out//%j/$SLURM_JOB_ID}"; err="${err//%j/$SLURM_JOB_ID}"
exec "$@" >> "${out//%t/0}" 2>> "${err//%t/0}"
""",
    "sacct": r"""#!/bin/bash
echo "JobID|State|NodeList"
while [ $# -gt 0 ]; do
  if [ "$1" = -j ]; then
    state=RUNNING
    if [ -f "$FAKE_SLURM_DIR/$2.rc" ]; then state=COMPLETED; [ "$(cat "$FAKE_SLURM_DIR/$2.rc")" = 0 ] || state=FAILED; fi
    echo "$2|$state|localhost"; shift 2
  else shift; fi
done
""",
    "scancel": "#!/bin/bash\nexit 0\n",
}


def test_sweep_on_slurm_with_a_partition(tmp_path, monkeypatch):
    """The same sweep through submitit's SLURM executor (SLURM's commands faked): the job scripts
    ask for the partition, and the runs finish and are aggregated as on the local executor."""
    import os

    bin_dir, jobs = tmp_path / "bin", tmp_path / "jobs"
    bin_dir.mkdir()
    jobs.mkdir()
    for name, text in FAKE_SLURM.items():
        (bin_dir / name).write_text(text)
        (bin_dir / name).chmod(0o755)
    monkeypatch.setenv("PATH", f"{bin_dir}{os.pathsep}{os.environ['PATH']}")
    monkeypatch.setenv("FAKE_SLURM_DIR", str(jobs))
    path = tmp_path / "tiny.yaml"
    path.write_text(SPEC)
    with pytest.raises(ValueError, match="--partition"):
        sweep.run_sweep(path, executor="slurm", runs_dir=tmp_path / "runs", results_dir=tmp_path / "results")
    with pytest.raises(ValueError, match="'local' or 'slurm'"):
        sweep.run_sweep(path, executor="pbs", runs_dir=tmp_path / "runs", results_dir=tmp_path / "results")
    target = sweep.run_sweep(path, executor="slurm", partition="debug", runs_dir=tmp_path / "runs",
                             results_dir=tmp_path / "results")
    scripts = sorted(jobs.glob("*.sbatch"))
    assert len(scripts) == 2  # one job per run
    for script in scripts:
        text = script.read_text()
        assert "#SBATCH --partition=debug" in text and "#SBATCH --cpus-per-task=2" in text
        assert (tmp_path / "runs" / "tiny" / "_submitit" / f"{script.stem}_0_log.out").exists()  # written by srun
    (row,) = csv.DictReader(target.open())
    assert row["seeds"] == "0 1" and row["steps"] == "64" and row["command"].startswith("python -m minirt sweep")


def test_a_sweep_from_a_dict_is_the_sweep_from_its_file(tmp_path):
    import yaml

    spec = yaml.safe_load(SPEC)
    path = tmp_path / "spec.yaml"
    path.write_text(SPEC)
    from_dict, from_file = sweep.expand(sweep.load_sweep(spec)), sweep.expand(sweep.load_sweep(path))
    assert [(r.name, r.config) for r in from_dict] == [(r.name, r.config) for r in from_file]
    with pytest.raises(ValueError, match="the sweep: a sweep file needs"):
        sweep.load_sweep({"name": "x"})


def test_a_killed_sweep_stops_its_runs(tmp_path):
    """SIGTERM to a sweep stops its jobs too (submitit's local jobs ignore SIGTERM): nothing is
    left writing the run, so that the next sweep resumes it alone; while a job runs, its folder
    is refused to any other process."""
    import signal
    import subprocess
    import sys
    import time
    from pathlib import Path

    path = tmp_path / "long.yaml"
    path.write_text(SPEC.replace("total_steps: 64", "total_steps: 10000000").replace("[0, 1]", "[0]"))
    proc = subprocess.Popen(
        [sys.executable, "-m", "minirt", "sweep", str(path), "--max-parallel", "1",
         "--runs-dir", str(tmp_path / "runs"), "--results-dir", str(tmp_path / "results")],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=Path(__file__).resolve().parents[1])
    run_dir = tmp_path / "runs" / "tiny" / "minatar-breakout-v0-ppo-d1_s0"
    try:
        deadline = time.monotonic() + 120
        while not (run_dir / "metrics.csv").exists():
            assert proc.poll() is None and time.monotonic() < deadline, proc.stderr.read() if proc.poll() is not None else ""
            time.sleep(0.2)
        with pytest.raises(ValueError, match=r"in use by another process \(pid \d+\)"):
            runs.hold_folder(run_dir)
        proc.send_signal(signal.SIGTERM)
        out, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 130 and err.splitlines()[-1] == "interrupted"
    assert "interrupted; runs stopped: minatar-breakout-v0-ppo-d1_s0" in out
    runs.hold_folder(run_dir)  # free now: the job is gone
    runs.hold_folder(run_dir)  # and this process may take again what it holds
    runs.release_folder(run_dir)
