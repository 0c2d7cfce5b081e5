"""python -m minirt zero-out (minirt.ablation): the paper's figure-5 ablation on a stored sweep."""
import json

import pytest

from minirt import ablation
from minirt.__main__ import main


def zero_out(args):
    return main(["zero-out", *args])

SWEEP = """name: tiny_zero_out
algo: ppo
base: {total_steps: 64, num_envs: 4, num_steps: 8, num_minibatches: 2, hidden: 8, eval_episodes: 2}
grid:
  env_id: [CartPole-v1]
  variant:
    MLP N=3: {mlp_layers: 3}
    MLP w/ skip N=3: {mlp_layers: 3, skip: proj-to-action}
  delta: ["1", "2"]
  seed: [0, 1]
"""


@pytest.fixture
def sweep_file(tmp_path):
    path = tmp_path / "tiny.yaml"
    path.write_text(SWEEP)
    return path


@pytest.mark.parametrize("args, words", [
    (["--variant", "nope"], "variant must be one of"),
    (["--deltas", "5"], "deltas must be among"),
    (["--variant", "MLP N=3"], "with a skip connection"),
])
def test_bad_arguments_fail_in_one_line(sweep_file, tmp_path, capsys, args, words):
    with pytest.raises(SystemExit) as e:
        zero_out(["--sweep", str(sweep_file), "--out", str(tmp_path / "z.json"), *args])
    err = capsys.readouterr().err.strip().splitlines()
    assert e.value.code == 2 and words in err[-1] and err[-1].startswith("error:")
    assert not (tmp_path / "z.json").exists()


def test_cuts_each_input_of_the_output_layer_and_keeps_an_existing_result(sweep_file, tmp_path, capsys):
    out = tmp_path / "z.json"
    assert zero_out(["--sweep", str(sweep_file), "--deltas", "2", "--out", str(out), "--results-dir",
                     str(tmp_path / "results")]) == 0
    data = json.loads(out.read_text())
    assert data["variant"] == "MLP w/ skip N=3" and data["seeds"] == [0, 1] and data["steps"] == 64
    assert data["command"] and data["minirt_commit"] and data["cpu"] and data["wall_time_s"] >= 0
    assert [r["seed"] for r in data["runs"]] == [0, 1]
    for run in data["runs"]:
        cuts = [e["cut"] for e in run["evaluations"]]
        assert cuts == ["none", "layer 2 (deep path)", "observation (skip)", "layer 1 (skip)"]
        assert all(e["episodes"] == 2 for e in run["evaluations"])
        assert run["retrained_eval_matches_archive"] is False  # this sweep has no archive
    before = out.read_text()
    with pytest.raises(SystemExit):
        zero_out(["--sweep", str(sweep_file), "--deltas", "2", "--out", str(out)])
    assert "--overwrite" in capsys.readouterr().err and out.read_text() == before


def test_the_inputs_are_named_by_what_they_carry():
    assert [ablation.source_name(s, 3) for s in (0, 1, 2)] == ["observation (skip)", "layer 1 (skip)",
                                                             "layer 2 (deep path)"]
