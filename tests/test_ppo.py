import csv

import pytest

from minirt.__main__ import main
from minirt.rl import ppo

TINY = dict(num_envs=4, num_steps=8, num_minibatches=2, update_epochs=2, channels=(4, 8, 8), hidden=16)


def cfg(**kw):
    base = dict(env_id="MinAtar/Breakout-v0", total_steps=64, **TINY)
    base.update(kw)
    return ppo.PPOConfig(**base)


def strip_timing(rows):
    return [{k: v for k, v in r.items() if k != "steps_per_sec"} for r in rows]


@pytest.mark.parametrize("kwargs", [
    dict(skip="proj-to-action-res", last_actions=1),
    dict(skip="none", agent="sequential", last_actions=1),
    dict(agent="instantaneous"),
    dict(env_id="MiniGrid-Empty-Random-5x5-v0", skip="proj-to-action-res", frames=2),
    dict(env_id="CartPole-v1", skip="proj-from-obs", lstm=True, hidden=8),
    dict(skip="all", delta="2"),
    dict(skip="proj-to-action", delta="1/2"),
])
def test_short_runs(kwargs):
    rows = ppo.train(cfg(**kwargs), progress=False)
    assert len(rows) == 2 and rows[-1]["agent_steps"] == 64
    for row in rows:
        assert all(v == v for k, v in row.items() if k != "recent_return")  # no NaN losses
    if kwargs.get("delta") == "2":
        assert rows[-1]["env_steps"] > rows[-1]["agent_steps"]  # each agent step is up to 2 env steps


def test_sequential_agent_acts_every_n_steps():
    config = cfg(agent="sequential", total_steps=32)
    envs = ppo.make_envs(config, num_layers=5)
    assert envs.envs[0].get_wrapper_attr("num_repeats") == 5  # 5 layers x delta 1
    rows = ppo.train(config, progress=False)
    # each agent step is five env steps, fewer when an episode ends inside the repeat
    assert 2 * 32 < rows[-1]["env_steps"] <= 5 * 32


def test_same_seed_same_metrics():
    a = ppo.train(cfg(skip="proj-to-action-res", seed=3), progress=False)
    b = ppo.train(cfg(skip="proj-to-action-res", seed=3), progress=False)
    c = ppo.train(cfg(skip="proj-to-action-res", seed=4), progress=False)
    assert strip_timing(a) == strip_timing(b) != strip_timing(c)


def test_bf16_is_deterministic_and_close_to_fp32():
    a = ppo.train(cfg(skip="proj-to-action-res", precision="bf16"), progress=False)
    b = ppo.train(cfg(skip="proj-to-action-res", precision="bf16"), progress=False)
    f = ppo.train(cfg(skip="proj-to-action-res"), progress=False)
    assert strip_timing(a) == strip_timing(b) != strip_timing(f)
    # the policy that acted and the one re-unrolled in the update are the same bf16 network,
    # so the KL estimate (averaged over the update's epochs) stays small
    assert all(abs(r["approx_kl"]) < 1e-3 for r in a)


def test_bf16_resume_matches(tmp_path):
    config = cfg(skip="proj-to-action-res", precision="bf16", total_steps=3 * 32, checkpoint_every=1)
    ppo.train(config, out=tmp_path / "full", progress=False)
    ppo.train(config, out=tmp_path / "cut", progress=False, stop_after=2)
    ppo.train(config, out=tmp_path / "cut", progress=False, resume=True)
    assert read_csv(tmp_path / "cut" / "metrics.csv") == read_csv(tmp_path / "full" / "metrics.csv")


def read_csv(path):
    with open(path) as f:
        return [{k: v for k, v in r.items() if k != "steps_per_sec"} for r in csv.DictReader(f)]


def test_resume_matches_an_uninterrupted_run(tmp_path):
    config = cfg(skip="proj-to-action-res", last_actions=1, total_steps=4 * 32, checkpoint_every=2,
                 eval_every=32, eval_episodes=2)
    ppo.train(config, out=tmp_path / "full", progress=False)
    ppo.train(config, out=tmp_path / "cut", progress=False, stop_after=3)  # stops after iteration 3
    assert len(read_csv(tmp_path / "cut" / "metrics.csv")) == 3          # checkpoint is from iteration 2
    ppo.train(config, out=tmp_path / "cut", progress=False, resume=True)
    for name in ("metrics.csv", "episodes.csv", "eval.csv"):
        assert read_csv(tmp_path / "cut" / name) == read_csv(tmp_path / "full" / name)
    assert len(read_csv(tmp_path / "full" / "metrics.csv")) == 4
    import json

    prov = json.loads((tmp_path / "cut" / "provenance.json").read_text())
    assert [r["agent_steps"] for r in prov["resumed"]] == [2 * 32]  # went on from the iteration-2 checkpoint
    assert prov["resumed"][0]["minirt_commit"] and prov["finished"]
    assert "resumed" not in json.loads((tmp_path / "full" / "provenance.json").read_text())


def test_evaluation_is_greedy_and_leaves_training_untouched(tmp_path):
    config = cfg(skip="proj-to-action-res", total_steps=3 * 32, eval_every=64, eval_episodes=3)
    with_eval = ppo.train(config, out=tmp_path / "a", progress=False)
    ppo.train(config, out=tmp_path / "b", progress=False)
    without = ppo.train(cfg(skip="proj-to-action-res", total_steps=3 * 32, eval_episodes=0), progress=False)
    assert strip_timing(with_eval) == strip_timing(without)  # evaluation draws from no training stream
    rows = read_csv(tmp_path / "a" / "eval.csv")
    assert rows == read_csv(tmp_path / "b" / "eval.csv")
    assert [int(r["agent_steps"]) for r in rows] == [64, 96] and all(r["episodes"] == "3" for r in rows)


def test_resume_with_stacked_frames(tmp_path):
    config = cfg(env_id="MiniGrid-Empty-Random-5x5-v0", frames=2, total_steps=3 * 32, checkpoint_every=1)
    ppo.train(config, out=tmp_path / "full", progress=False)
    ppo.train(config, out=tmp_path / "cut", progress=False, stop_after=2)
    ppo.train(config, out=tmp_path / "cut", progress=False, resume=True)
    assert read_csv(tmp_path / "cut" / "metrics.csv") == read_csv(tmp_path / "full" / "metrics.csv")


def test_outputs_and_provenance(tmp_path):
    import json

    ppo.train(cfg(), out=tmp_path, progress=False)
    prov = json.loads((tmp_path / "provenance.json").read_text())
    assert prov["seed"] == 0 and prov["steps"] == 64 and prov["wall_time_s"] > 0 and prov["minirt_commit"]
    assert (tmp_path / "checkpoint.pt").exists()


@pytest.mark.parametrize("kwargs,word", [
    (dict(env_id="NoSuchEnv-v0"), "env_id"),
    (dict(skip="residual"), "skip"),
    (dict(delta="1.5"), "delta"),
    (dict(agent="fast"), "agent"),
    (dict(env_id="CartPole-v1", net="cnn"), "image"),
    (dict(env_id="Hopper-v4"), "discrete"),
    (dict(num_envs=3), "divisible"),
    (dict(agent="sequential", delta="1/2"), "integer delta"),
    (dict(num_steps=4), "burn_in"),
    (dict(eval_every=-1), "eval_every"),
    (dict(precision="fp16"), "precision"),
])
def test_bad_configs_fail_before_training(kwargs, word):
    with pytest.raises(ValueError, match=word):
        ppo.train(cfg(**kwargs), progress=False)


def test_resume_without_checkpoint(tmp_path):
    with pytest.raises(ValueError, match="checkpoint"):
        ppo.train(cfg(), out=tmp_path, resume=True, progress=False)


def test_cli_help_and_errors(capsys):
    with pytest.raises(SystemExit) as exit_info:
        main(["train", "--help"])
    assert exit_info.value.code == 0
    text = capsys.readouterr().out
    for flag in ("--env", "--skip", "--delta", "--last-actions", "--steps", "--seed", "--out", "--resume"):
        assert flag in text
    with pytest.raises(SystemExit) as exit_info:
        main(["train", "--env", "MinAtar/Breakout-v0", "--skip", "bogus", "--no-progress"])
    assert exit_info.value.code == 2 and "skip must be one of" in capsys.readouterr().err


def test_tensorboard_logging(tmp_path):
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    ppo.train(cfg(eval_episodes=2), out=tmp_path, progress=False, tensorboard=True)
    acc = EventAccumulator(str(tmp_path / "tensorboard"))
    acc.Reload()
    tags = acc.Tags()["scalars"]
    assert {"train/recent_return", "train/policy_loss", "eval/return_mean"} <= set(tags)
    assert [e.step for e in acc.Scalars("train/policy_loss")] == [32, 64]
    with pytest.raises(ValueError, match="output folder"):
        ppo.train(cfg(), progress=False, tensorboard=True)
