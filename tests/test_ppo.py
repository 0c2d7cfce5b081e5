import csv
from pathlib import Path

import pytest

from minirt.__main__ import main
from minirt import runs
from minirt.rl import ppo

TINY = dict(num_envs=4, num_steps=8, num_minibatches=2, update_epochs=2, channels=(4, 8, 8), hidden=16)


def cfg(**kw):
    base = dict(env_id="MinAtar/Breakout-v0", total_steps=64, **TINY)
    base.update(kw)
    return ppo.PPOConfig(**base)


def strip_timing(rows):
    """The rows without their timing; NaN (no episode ended yet) as None, so that equal rows compare equal."""
    return [{k: (None if v != v else v) for k, v in r.items() if k != "steps_per_sec"} for r in rows]


@pytest.mark.parametrize("kwargs", [
    dict(skip="proj-to-action-res", last_actions=1),
    dict(skip="none", agent="sequential", last_actions=1),
    dict(agent="instantaneous"),
    dict(env_id="MiniGrid-Empty-Random-5x5-v0", skip="proj-to-action-res", frames=2),
    dict(env_id="CartPole-v1", skip="proj-from-obs", lstm=True, hidden=8),
    dict(skip="all", delta="2"),
    dict(skip="proj-to-action", delta="1/2"),
    dict(skip="proj-to-action-res", last_actions=1, last_actions_input="actor"),
    dict(skip="none", agent="sequential", last_actions=2, last_actions_input="actor"),
    dict(skip="proj-to-action", delta="1/2", last_actions=1, last_actions_input="actor", precision="bf16"),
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
    agent, timing, _, _ = ppo.make_agent(config)
    assert (timing.env_repeats, timing.layers_per_tick) == (5, 5)  # 5 layers x delta 1, all in one tick
    assert agent.actor.timing is timing and agent.actor.num_stages == 1
    envs = ppo.make_envs(config, timing)
    assert envs.envs[0].get_wrapper_attr("num_repeats") == 5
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


def test_bf16_on_a_cpu_without_bf16_instructions_warns(monkeypatch):
    # such a CPU emulates bfloat16, many times slower than fp32
    import warnings

    from minirt.rl import common

    monkeypatch.setattr(common, "native_bf16", lambda: False)
    with pytest.warns(RuntimeWarning, match="without bf16 instructions"):
        ppo.train(cfg(precision="bf16", total_steps=32), progress=False)
    monkeypatch.setattr(common, "native_bf16", lambda: True)
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)
        ppo.train(cfg(precision="bf16", total_steps=32), progress=False)
        monkeypatch.setattr(common, "native_bf16", lambda: False)
        ppo.train(cfg(total_steps=32), progress=False)  # fp32: no warning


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
                 eval_every=32, eval_episodes=2, eval_sampled=True)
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


def test_sampled_evaluation_replays_the_episodes_with_drawn_actions(tmp_path, monkeypatch):
    """eval_sampled: each evaluation also plays the stochastic policy, on the same env seeds, with actions
    drawn from a generator of its own; the deterministic rows and the training are unchanged by it."""
    from minirt.rl import common

    calls = []
    real = common.evaluate

    def recording(envs, policy, state, seed, max_steps=27_000):
        actions = []

        def watched(obs, policy_state, reset):
            action, policy_state = policy(obs, policy_state, reset)
            actions.append(action.copy())
            return action, policy_state

        row = real(envs, watched, state, seed, max_steps)
        calls.append((seed, actions))
        return row

    monkeypatch.setattr(common, "evaluate", recording)
    config = cfg(skip="proj-to-action-res", total_steps=3 * 32, eval_every=64, eval_episodes=3, eval_sampled=True)
    with_sampled = ppo.train(config, out=tmp_path / "a", progress=False)
    ppo.train(config, out=tmp_path / "b", progress=False)
    plain = ppo.train(cfg(skip="proj-to-action-res", total_steps=3 * 32, eval_every=64, eval_episodes=3),
                      out=tmp_path / "c", progress=False)
    assert strip_timing(with_sampled) == strip_timing(plain)
    rows = read_csv(tmp_path / "a" / "eval.csv")
    assert rows == read_csv(tmp_path / "b" / "eval.csv")                 # the draws are seeded
    assert [(r["agent_steps"], r["policy"]) for r in rows] == [("64", "deterministic"), ("64", "sampled"),
                                                               ("96", "deterministic"), ("96", "sampled")]
    assert [r for r in rows if r["policy"] == "deterministic"] == read_csv(tmp_path / "c" / "eval.csv")
    (d0, greedy), (s0, drawn) = calls[0], calls[1]
    assert d0 == s0                                                       # the same episodes, paired
    n = min(len(greedy), len(drawn))
    assert any((g != a).any() for g, a in zip(greedy[:n], drawn[:n]))   # ... played with other actions
    with pytest.raises(ValueError, match="sampled"):
        common.record_evaluation(cfg(eval_sampled=True, eval_episodes=1), runs.RunFiles(None, cfg(), "ppo", []),
                                 [], 0, None, None, None)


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


TINY_FLAGS = ["--env", "MinAtar/Breakout-v0", "--steps", "64", "--num-envs", "4", "--num-steps", "8",
              "--hidden", "16", "--channels", "4", "8", "8", "--no-progress"]


def error_line(capsys, argv) -> str:
    """The command line's answer to ``argv``: exit status 2 and one ``error:`` line."""
    with pytest.raises(SystemExit) as exit_info:
        main(argv)
    err = capsys.readouterr().err.strip()
    assert exit_info.value.code == 2 and err.startswith("error: ") and "\n" not in err, err
    return err


def test_cli_never_replaces_a_run_it_was_not_asked_to(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main(["train", *TINY_FLAGS]) == 0                      # no --out: a new folder under runs/
    (first,) = (tmp_path / "runs").iterdir()
    line = capsys.readouterr().out.strip()
    assert line.startswith(f"run in {Path('runs') / first.name}: 64 agent steps") and "last evaluation" in line
    assert main(["train", *TINY_FLAGS]) == 0
    assert len(list((tmp_path / "runs").iterdir())) == 2          # ... and another one, never the same
    capsys.readouterr()
    before = (first / "metrics.csv").read_text()
    assert "already holds a run" in error_line(capsys, ["train", *TINY_FLAGS, "--out", str(first), "--seed", "1"])
    assert (first / "metrics.csv").read_text() == before
    assert main(["train", *TINY_FLAGS, "--out", str(first), "--seed", "1", "--overwrite"]) == 0
    assert '"seed": 1' in (first / "provenance.json").read_text()
    (tmp_path / "file").write_text("x")
    assert "is a file" in error_line(capsys, ["train", *TINY_FLAGS, "--out", str(tmp_path / "file")])
    assert "needs its version" in error_line(capsys, ["train", *TINY_FLAGS, "--env", "MinAtar/Breakout"])
    assert "no sweep file" in error_line(capsys, ["sweep", "configs/does_not_exist.yaml"])
    assert "--resume needs --out" in error_line(capsys, ["train", *TINY_FLAGS, "--resume"])
    with pytest.raises(ValueError, match="already holds a run"):
        ppo.train(cfg(), out=first, progress=False)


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


def test_the_actor_reads_its_own_last_actions_undelayed(monkeypatch):
    """With last_actions_input='actor', every acting tick reads (a_(t-1), ..., a_(t-K)) of its env,
    one-hot, zero across episode starts; the update re-reads exactly the histories of the rollout."""
    import numpy as np
    import torch
    from gymnasium.vector import SyncVectorEnv

    from minirt.nets import PipelinedCNN

    calls, taken = [], []
    unroll = PipelinedCNN.unroll

    def recording_unroll(self, obs_seq, state, resets=None, last_actions=None):
        calls.append((obs_seq.shape[0], resets.clone(), last_actions.clone()))
        return unroll(self, obs_seq, state, resets=resets, last_actions=last_actions)

    step = SyncVectorEnv.step

    def recording_step(self, actions):
        taken.append(np.array(actions))
        return step(self, actions)

    monkeypatch.setattr(PipelinedCNN, "unroll", recording_unroll)
    monkeypatch.setattr(SyncVectorEnv, "step", recording_step)
    k, n = 2, 6
    ppo.train(cfg(skip="proj-to-action-res", last_actions=k, last_actions_input="actor", total_steps=32,
                  eval_episodes=0), progress=False)
    acting = [c for c in calls if c[0] == 1]
    assert len(acting) == 8 and len(taken) == 8
    hist = torch.stack([c[2][0] for c in acting])                      # (T, B, K * n)
    resets = torch.stack([c[1][0] for c in acting])                    # (T, B)
    onehot = torch.nn.functional.one_hot(torch.as_tensor(np.stack(taken)), n).float()
    assert (hist[0] == 0).all()
    for t in range(1, 8):
        for slot in range(k):
            if t - 1 - slot < 0:
                continue
            want = onehot[t - 1 - slot].clone()
            # zero unless a_(t-1-slot) belongs to the episode running at t
            fresh = resets[t - slot:t + 1].any(dim=0)
            want[fresh] = 0
            torch.testing.assert_close(hist[t][:, slot * n:(slot + 1) * n], want)
    updates = [c for c in calls if c[0] == 8]
    assert updates
    for _, _, seen in updates:  # each minibatch column is one env's rollout history
        for b in range(seen.shape[1]):
            assert any(torch.equal(seen[:, b], hist[:, e]) for e in range(hist.shape[1]))


def test_actor_input_bad_settings():
    with pytest.raises(ValueError, match="last_actions_input"):
        ppo.train(cfg(last_actions=1, last_actions_input="critic"), progress=False)
    with pytest.raises(ValueError, match="last_actions >= 1"):
        ppo.train(cfg(last_actions_input="actor"), progress=False)
    with pytest.raises(ValueError, match="delayed agent"):
        ppo.train(cfg(agent="instantaneous", last_actions=1, last_actions_input="actor"), progress=False)
    with pytest.raises(ValueError, match="seed"):
        ppo.train(cfg(seed=2**16), progress=False)


def test_runs_of_different_seeds_share_no_env_seed(monkeypatch):
    """Training envs and evaluation episodes: no seed is used by two runs of a sweep, or twice in one."""
    from minirt.rl import common

    used = {}

    def fake_evaluate(envs, policy, state, seed, max_steps=0):
        used.setdefault("eval", []).append([seed + i for i in range(envs.num_envs)])
        return dict(episodes=envs.num_envs, return_mean=0.0, return_se=0.0, length_mean=0.0, unfinished=0)

    monkeypatch.setattr(common, "evaluate", fake_evaluate)
    seeds = {}
    for run_seed in (0, 1, 2):
        used.clear()
        config = cfg(seed=run_seed, eval_every=32, eval_episodes=16, total_steps=96)
        ppo.train(config, progress=False)
        train = [common.train_env_seed(config, config.num_envs) + i for i in range(config.num_envs)]
        seeds[run_seed] = (set(train), [s for batch in used["eval"] for s in batch])
    all_eval = [s for _, ev in seeds.values() for s in ev]
    assert len(all_eval) == len(set(all_eval)) == 3 * 3 * 16       # no evaluation episode repeats
    all_train = [s for tr, _ in seeds.values() for s in tr]
    assert len(all_train) == len(set(all_train))                      # no training env seed repeats
    assert not set(all_train) & set(all_eval)


def test_train_command_runs_the_same_config(monkeypatch):
    from minirt.rl.common import train_command

    config = cfg(skip="proj-to-action-res", learning_rate=1e-3, norm_adv=False, channels=(4, 8, 8), eval_episodes=3)
    command = train_command(config, out="runs/x")
    assert command.startswith("python -m minirt train --algo ppo") and "--no-norm-adv" in command
    seen = {}
    monkeypatch.setattr(ppo, "train", lambda c, **kw: seen.update(cfg=c, **kw) or [])
    assert main(command.split()[3:]) == 0
    assert seen["cfg"] == config and str(seen["out"]) == "runs/x"


@pytest.mark.parametrize("kwargs", [
    dict(env_id="CartPole-v1", mlp_layers=3, skip="proj-to-action", delta="2"),
    dict(skip="proj-to-action-res", last_actions=2, last_actions_input="actor"),
])
def test_evaluate_actor_replays_the_runs_last_evaluation(tmp_path, kwargs):
    from minirt.rl.common import evaluation_seed
    from minirt.runs import read_checkpoint

    config = cfg(total_steps=2 * 32, eval_episodes=3, seed=2, **kwargs)
    ppo.train(config, out=tmp_path, progress=False)
    stored = read_csv(tmp_path / "eval.csv")[-1]  # the one evaluation, at the end
    actor = read_checkpoint(tmp_path / "checkpoint.pt")["actor"]
    row = ppo.evaluate_actor(config, actor, evaluation_seed(config.seed, 0, config.eval_episodes))
    assert {k: str(v) for k, v in row.items()} == {k: stored[k] for k in row}
    with pytest.raises(ValueError, match="episodes"):
        ppo.evaluate_actor(config, actor, 0, episodes=0)


def test_evaluate_actor_with_a_connection_cut():
    """The edit reaches the evaluated net: with every input of the output layer cut, the logits are the
    bias alone, one action always, as a net whose output weights are zero by construction plays."""
    import torch

    config = cfg(env_id="CartPole-v1", mlp_layers=3, skip="proj-to-action", eval_episodes=2)
    agent, _, _, _ = ppo.make_agent(config)
    state = agent.actor.state_dict()

    def cut_all(net):
        for source in net.sources[2]:
            net.zero_source(3, source)

    def zero_weights(net):
        with torch.no_grad():
            net.layers[2].op.weight.zero_()

    kept = {k: v.clone() for k, v in state.items()}
    assert ppo.evaluate_actor(config, state, 5, edit=cut_all) == ppo.evaluate_actor(config, state, 5, edit=zero_weights)
    assert all(torch.equal(state[k], kept[k]) for k in state)  # the caller's weights are left as they were


@pytest.mark.parametrize("kwargs", [
    dict(skip="proj-to-action"), dict(skip="all", delta="2"), dict(skip="proj-to-action-res", delta="1/2"),
    dict(agent="sequential", delta="2"), dict(lstm=True, delta="3"),
    dict(skip="proj-to-action", last_actions=2, last_actions_input="actor", delta="2"),
])
def test_a_runs_actor_passes_the_audit_at_the_timing_its_env_runs(kwargs):
    """One timing, built once: the actor is built for it, the env repeats its ticks, the audit reads it."""
    import minirt

    config = cfg(**{"env_id": "CartPole-v1", "hidden": 8, **kwargs})  # MLP actors: the CNN's audit is slow
    agent, timing, _, _ = ppo.make_agent(config)
    assert agent.actor.timing is timing == config.timing(agent.actor.num_layers)
    report = minirt.audit(agent.actor, horizon=4 * timing.stages + 4)
    assert report.ok and report.delta == timing.delta and report.paths == report.dag_paths
    envs = ppo.make_envs(config, timing, num_envs=1)
    repeats = envs.envs[0].get_wrapper_attr("num_repeats") if timing.env_repeats > 1 else 1
    assert repeats == timing.env_repeats == timing.tick_steps


def test_make_envs_takes_the_runs_timing_and_the_envs_it_is_told():
    config = cfg(env_id="CartPole-v1", hidden=8)
    _, timing, _, _ = ppo.make_agent(config)
    with pytest.raises(ValueError, match="num_envs"):
        ppo.make_envs(config, timing, num_envs=0)
    for bad in (2, None, "2"):
        with pytest.raises(ValueError, match="timing must be"):
            ppo.make_envs(config, bad)
