"""The run folder's records: every stored run says, without a path of the machine that ran it, the command
that runs its config again and the sweep file and grid point it came from; a run records them itself."""
import dataclasses
import json
import shlex
import shutil
from pathlib import Path

import pytest

from minirt import runs, sweep
from minirt.__main__ import main
from minirt.rl import algorithm, ppo

ROOT = Path(__file__).resolve().parents[1]
ARCHIVE = ROOT / "results" / "runs"


def config_of(command: str, monkeypatch):
    """The config ``python -m minirt train`` builds from ``command`` (the training itself replaced)."""
    words = shlex.split(command)
    assert words[:4] == ["python", "-m", "minirt", "train"], command
    algo = words[words.index("--algo") + 1]
    seen = {}
    monkeypatch.setattr(algorithm(algo), "train", lambda cfg, **kw: seen.update(cfg=cfg, **kw) or [])
    monkeypatch.setattr("minirt.__main__.finished_line", lambda out, rows: "")
    assert main(words[3:]) == 0
    return seen["cfg"], seen["out"]


def archived():
    return sorted(ARCHIVE.glob("*/*/provenance.json"))


def test_the_archive_holds_runs():
    assert len(archived()) >= 800


def test_every_archived_run_records_a_command_that_runs_its_config_and_its_grid_point(monkeypatch):
    grids = {}
    for path in archived():
        prov = json.loads(path.read_text())
        text = json.dumps(prov)
        assert "/tmp/" not in text and "_submit" not in text and "/home/" not in text, path
        cfg, out = config_of(prov["command"], monkeypatch)
        built = json.loads(json.dumps(dataclasses.asdict(cfg)))   # tuples as JSON lists
        assert {k: built[k] for k in prov["config"]} == prov["config"], path
        added = {f.name: f.default for f in dataclasses.fields(cfg) if f.name not in prov["config"]}
        assert all(built[k] == v for k, v in added.items()), path   # settings minirt gained since: at their default
        assert str(out) == prov["out"] == f"runs/{path.parent.parent.name}/{path.parent.name}"
        origin = prov["sweep"]
        assert origin["name"] == path.parent.parent.name and origin["run"] == path.parent.name
        if origin["file"] not in grids:
            grids[origin["file"]] = {r.name: r for r in sweep.expand(sweep.load_sweep(ROOT / origin["file"]))}
        run = grids[origin["file"]][origin["run"]]
        assert (run.env_id, run.variant, run.delta, run.seed) == tuple(origin[k] for k in
                                                                      ("env_id", "variant", "delta", "seed"))
        assert run.config == cfg
        for entry in prov.get("resumed", []):
            assert entry["command"] == prov["command"] + " --resume"


TINY = dict(env_id="CartPole-v1", total_steps=96, num_envs=4, num_steps=8, num_minibatches=2, update_epochs=1,
            checkpoint_every=1,
            hidden=8, eval_episodes=1, learning_rate=3e-4, norm_adv=False)


def test_a_run_records_the_command_that_runs_its_config_again(tmp_path, monkeypatch):
    cfg = ppo.PPOConfig(**TINY)
    ppo.train(cfg, out=tmp_path / "run", progress=False, stop_after=2)
    prov = runs.read_provenance(tmp_path / "run")
    again, out = config_of(prov["command"], monkeypatch)
    assert again == cfg and Path(out) == tmp_path / "run" and prov["out"] == str(tmp_path / "run")
    assert "--no-norm-adv" in prov["command"] and "sweep" not in prov
    monkeypatch.undo()
    ppo.train(cfg, out=tmp_path / "run", progress=False, resume=True)
    prov = runs.read_provenance(tmp_path / "run")
    assert [e["command"] for e in prov["resumed"]] == [prov["command"] + " --resume"]


def test_a_sweeps_run_records_its_grid_point_and_a_folder_of_no_machine(tmp_path, monkeypatch):
    spec = tmp_path / "tiny.yaml"
    spec.write_text("name: tiny\nalgo: ppo\nbase: {total_steps: 64, num_envs: 4, num_steps: 8, num_minibatches: 2, "
                    "update_epochs: 1, hidden: 8, eval_episodes: 1}\ngrid:\n  env_id: [CartPole-v1]\n"
                    "  variant:\n    plain: {agent: instantaneous}\n  delta: ['2']\n  seed: [3]\n")
    monkeypatch.chdir(tmp_path)
    sweep.run_sweep("tiny.yaml", max_parallel=1, runs_dir=tmp_path / "elsewhere", results_dir=tmp_path / "results")
    (path,) = (tmp_path / "results" / "runs" / "tiny").glob("*/provenance.json")
    prov = json.loads(path.read_text())
    name = path.parent.name
    assert prov["out"] == f"runs/tiny/{name}" and prov["command"].endswith(f"--out runs/tiny/{name}")
    assert prov["sweep"] == {"file": "tiny.yaml", "name": "tiny", "run": name, "env_id": "CartPole-v1",
                             "variant": "plain", "delta": "2", "seed": 3}
    assert str(tmp_path) not in json.dumps({k: prov[k] for k in ("command", "out", "sweep")})
    (run,) = sweep.expand(sweep.load_sweep("tiny.yaml"))
    assert config_of(prov["command"], monkeypatch)[0] == run.config


def test_restating_an_old_record_gives_todays_and_a_second_time_changes_nothing(tmp_path):
    source = ARCHIVE / "depth_delay_toy"
    (first,) = [p for p in sorted(source.iterdir()) if (p / runs.PROVENANCE).exists()][:1]
    target = tmp_path / "runs" / "depth_delay_toy" / first.name
    shutil.copytree(first, target)
    prov = json.loads((target / runs.PROVENANCE).read_text())
    today = dict(prov)
    old = {**prov, "command": "/somewhere/submitit/_submit.py /tmp/x", "out": "/tmp/x/" + first.name}
    old.pop("sweep")
    (target / runs.PROVENANCE).write_text(json.dumps(old, indent=2))
    assert sweep.restate_provenance(ROOT / "configs" / "depth_delay_toy.yaml", results_dir=tmp_path) == 1
    restated = json.loads((target / runs.PROVENANCE).read_text())
    assert restated == {**today, "sweep": {**today["sweep"], "file": restated["sweep"]["file"]}}
    assert list(restated) == list(today)
    assert sweep.restate_provenance(ROOT / "configs" / "depth_delay_toy.yaml", results_dir=tmp_path) == 0
    stored = json.loads((target / runs.PROVENANCE).read_text())
    stored["config"]["hidden"] += 1
    (target / runs.PROVENANCE).write_text(json.dumps(stored))
    with pytest.raises(ValueError, match=r"differs from its grid point's in \['hidden'\]"):
        sweep.restate_provenance(ROOT / "configs" / "depth_delay_toy.yaml", results_dir=tmp_path)
