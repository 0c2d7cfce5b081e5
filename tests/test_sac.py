import csv

import numpy as np
import pytest
import torch

from minirt.__main__ import main
from minirt.rl import sac

TINY = dict(total_steps=120, learning_starts=60, batch_size=8, hidden=16, log_every=40)


def cfg(**kw):
    base = dict(env_id="Hopper-v4", **TINY)
    base.update(kw)
    return sac.SACConfig(**base)


def strip_timing(rows):
    """Rows without the timing column, NaN made comparable."""
    return [{k: ("nan" if v != v else v) for k, v in r.items() if k != "steps_per_sec"} for r in rows]


@pytest.mark.parametrize("kwargs", [
    dict(skip="proj-from-obs", last_actions=2),
    dict(skip="all", delta="2"),
    dict(agent="instantaneous"),
    dict(agent="sequential", last_actions=2),
    dict(skip="proj-to-action-res", lstm=True, history=2),
    dict(env_id="Hopper-v5", skip="proj-to-action", delta="1/2"),
    dict(skip="proj-from-obs", last_actions=2, last_actions_input="actor", precision="bf16"),
    dict(agent="sequential", last_actions=1, last_actions_input="actor", delta="2"),
])
def test_short_runs(kwargs):
    rows = sac.train(cfg(**kwargs), progress=False)
    assert [r["agent_steps"] for r in rows] == [40, 80, 120]
    assert np.isfinite(rows[-1]["q_loss"]) and np.isfinite(rows[-1]["actor_loss"])


def test_same_seed_same_metrics():
    a = sac.train(cfg(skip="proj-from-obs", seed=1), progress=False)
    b = sac.train(cfg(skip="proj-from-obs", seed=1), progress=False)
    c = sac.train(cfg(skip="proj-from-obs", seed=2), progress=False)
    assert strip_timing(a) == strip_timing(b) != strip_timing(c)


def test_bf16_is_deterministic_and_close_to_fp32():
    a = sac.train(cfg(skip="proj-from-obs", precision="bf16"), progress=False)
    b = sac.train(cfg(skip="proj-from-obs", precision="bf16"), progress=False)
    f = sac.train(cfg(skip="proj-from-obs"), progress=False)
    assert strip_timing(a) == strip_timing(b) != strip_timing(f)
    # the first row is before learning starts: the same random actions in both precisions
    assert strip_timing(a)[0] == strip_timing(f)[0]
    for x, y in zip(a[1:], f[1:]):
        assert x["q_loss"] == pytest.approx(y["q_loss"], rel=0.05) and x["q_loss"] != y["q_loss"]


def test_twin_critics_under_bf16_autocast_give_float32_q_values():
    """Hidden layers in bf16, the output layer in float32: Q is not rounded to bf16's steps."""
    torch.manual_seed(0)
    twin = sac.TwinQNetwork(obs_dim=5, act_dim=2, hidden=64)
    with torch.no_grad():
        twin.biases[-1].fill_(300.0)  # Q-values of a few hundred, as in Hopper; bf16's step there is 2
    obs, act = torch.randn(32, 5), torch.randn(32, 2)
    with torch.autocast("cpu", dtype=torch.bfloat16):
        out = twin(obs, act)
    assert out.dtype == torch.float32
    x = torch.cat([obs, act], -1).bfloat16().expand(2, -1, -1)
    for w, b in zip(twin.weights[:-1], twin.biases[:-1]):
        x = torch.relu(torch.baddbmm(b.bfloat16(), x, w.bfloat16()))
    expected = torch.baddbmm(twin.biases[-1], x.float(), twin.weights[-1]).squeeze(-1)
    torch.testing.assert_close(out, expected, rtol=0, atol=1e-4)
    assert (out - out.bfloat16().float()).abs().max() > 0.1  # a bf16 output would have lost this
    torch.testing.assert_close(out, twin(obs, act), rtol=0.02, atol=0.0)  # close to float32 throughout


def read_csv(path):
    with open(path) as f:
        return [{k: v for k, v in r.items() if k != "steps_per_sec"} for r in csv.DictReader(f)]


@pytest.mark.parametrize("precision", ["fp32", "bf16"])
def test_resume_matches_an_uninterrupted_run(tmp_path, precision):
    config = cfg(skip="proj-from-obs", last_actions=2, total_steps=160, checkpoint_every=80, eval_every=50,
                 eval_episodes=2, precision=precision, eval_sampled=True)
    sac.train(config, out=tmp_path / "full", progress=False)
    sac.train(config, out=tmp_path / "cut", progress=False, stop_after=110)  # checkpoint at 80
    sac.train(config, out=tmp_path / "cut", progress=False, resume=True)
    assert [r["agent_steps"] for r in read_csv(tmp_path / "full" / "eval.csv")] == ["50", "50", "100", "100", "150",
                                                                                  "150", "160", "160"]
    for name in ("metrics.csv", "episodes.csv", "eval.csv"):
        assert read_csv(tmp_path / "cut" / name) == read_csv(tmp_path / "full" / name)


def test_evaluation_uses_the_mean_action_and_leaves_training_untouched(tmp_path):
    with_eval = sac.train(cfg(skip="proj-from-obs", eval_every=60, eval_episodes=2), out=tmp_path / "a",
                          progress=False)
    sac.train(cfg(skip="proj-from-obs", eval_every=60, eval_episodes=2), out=tmp_path / "b", progress=False)
    without = sac.train(cfg(skip="proj-from-obs", eval_episodes=0), progress=False)
    assert strip_timing(with_eval) == strip_timing(without)
    assert read_csv(tmp_path / "a" / "eval.csv") == read_csv(tmp_path / "b" / "eval.csv")
    sampled = sac.train(cfg(skip="proj-from-obs", eval_every=60, eval_episodes=2, eval_sampled=True),
                        out=tmp_path / "s", progress=False)
    assert strip_timing(sampled) == strip_timing(without)
    rows = read_csv(tmp_path / "s" / "eval.csv")
    assert [r for r in rows if r["policy"] == "deterministic"] == read_csv(tmp_path / "a" / "eval.csv")
    drawn = [r for r in rows if r["policy"] == "sampled"]
    assert len(drawn) == len(rows) // 2 and all(d["return_mean"] != r["return_mean"] for d, r in zip(
        drawn, read_csv(tmp_path / "a" / "eval.csv")))  # the mean action and a drawn one play differently
    out = torch.zeros(1, 6)
    out[0, :3] = torch.tensor([0.3, -2.0, 0.0])
    action, _ = sac.squash(out, torch.ones(3), torch.zeros(3), deterministic=True)
    torch.testing.assert_close(action[0], torch.tanh(out[0, :3]))


def test_replay_windows_never_cross_an_episode_boundary():
    buf = sac.ReplayBuffer(50, obs_dim=1, act_dim=1)
    episode, start = 0, 0
    for step in range(120):  # episodes of length 7; obs = episode id; capacity wraps twice
        if step and step % 7 == 0:
            episode, start = episode + 1, step
        buf.add([episode], [episode], [0.0], 0.0, 0.0, start)
    rng = np.random.default_rng(0)
    obs, resets, o, *_ = buf.sample(500, length=5, rng=rng)
    ids = obs[:-1, :, 0]                                   # (length, B), last = step t
    for b in range(500):
        first = int(np.nonzero(resets[:-1, b].numpy())[0][0])
        assert (ids[first:, b] == o[b, 0]).all()          # from the reset on: t's episode only
        assert resets[:-1, b].sum() == 1


def test_window_masking_hides_the_previous_episode():
    """What precedes the reset cannot reach the actor's output at t."""
    net = sac.PipelinedMLP(1, 2, hidden=4, num_layers=3, skip="all").double()
    seq = torch.randn(5, 1, 1, dtype=torch.float64)
    resets = torch.tensor([[False], [False], [True], [False], [False]])
    out, _ = net.unroll(seq, net.initial_state(1), resets=resets)
    seq2 = seq.clone()
    seq2[:2] = 100.0
    out2, _ = net.unroll(seq2, net.initial_state(1), resets=resets)
    torch.testing.assert_close(out[-1], out2[-1])


@pytest.mark.parametrize("kwargs,word", [
    (dict(env_id="MinAtar/Breakout-v0"), "Box"),
    (dict(skip="residual"), "skip"),
    (dict(delta="0.4"), "delta"),
    (dict(agent="sequential", delta="1/2"), "integer delta"),
    (dict(batch_size=0), "batch_size"),
    (dict(precision="fp16"), "precision"),
])
def test_bad_configs(kwargs, word):
    with pytest.raises(ValueError, match=word):
        sac.train(cfg(**kwargs), progress=False)


def test_cli_trains_sac(tmp_path):
    code = main(["train", "--algo", "sac", "--env", "Hopper-v4", "--steps", "60", "--learning-starts", "30",
                 "--batch-size", "8", "--hidden", "16", "--log-every", "30", "--out", str(tmp_path), "--no-progress"])
    assert code == 0 and len(read_csv(tmp_path / "metrics.csv")) == 2


def test_twin_critics_are_two_ordinary_q_networks():
    """The stacked critics compute, copy by copy, what two separate 2-hidden-layer MLPs would."""
    torch.manual_seed(0)
    twin = sac.TwinQNetwork(obs_dim=5, act_dim=2, hidden=8)
    obs, act = torch.randn(4, 5), torch.randn(4, 2)
    out = twin(obs, act)
    assert out.shape == (2, 4)
    for c in range(2):
        layers = []
        for i, (w, b) in enumerate(zip(twin.weights, twin.biases)):
            lin = torch.nn.Linear(*w.shape[1:])
            with torch.no_grad():
                lin.weight.copy_(w[c].T)
                lin.bias.copy_(b[c, 0])
            layers += [lin, torch.nn.ReLU()] if i < 2 else [lin]
        torch.testing.assert_close(out[c], torch.nn.Sequential(*layers)(torch.cat([obs, act], -1)).squeeze(-1))
    # independent initialisation, within nn.Linear's bounds (1 / sqrt(fan_in))
    assert not torch.equal(twin.weights[0][0], twin.weights[0][1])
    for w in twin.weights:
        assert w.abs().max() <= 1 / w.shape[1] ** 0.5


def test_training_benchmark_writes_its_numbers_with_provenance(tmp_path):
    """python -m minirt bench-training: a short SAC measurement, stored as JSON with where it came from."""
    import json
    import subprocess
    import sys

    from minirt.rl.common import native_bf16

    # bf16 is measured too where the CPU has it; emulated, one bf16 SAC run takes minutes
    precisions = ["fp32", "bf16"] if native_bf16() else ["fp32"]
    out = tmp_path / "bench.json"
    done = subprocess.run([sys.executable, "-m", "minirt", "bench-training", "--algos", "sac",
                           "--sac-steps", "1050", "--precision", *precisions, "--repeats", "2", "--anatomy",
                           "--out", str(out)], capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr
    data = json.loads(out.read_text())
    assert data["command"].endswith("--out " + str(out)) and data["minirt_commit"] and data["wall_time_s"] > 0
    assert [r["precision"] for r in data["results"]] == precisions
    assert data["threads"] == 1 and data["machine"]["native_bf16"] == native_bf16()  # as the training runs
    row = data["results"][-1]
    assert row["algo"] == "sac" and row["steps"] == 1050
    assert len(row["repeats"]) == 2
    assert row["pipelined_steps_per_s"] == pytest.approx(np.median([p for p, _ in row["repeats"]]), abs=0.1)
    assert row["ratio"] == pytest.approx(np.median([p / i for p, i in row["repeats"]]), rel=1e-2)
    assert "public_code_steps_per_s" not in row and "times_public_code" not in row  # no ratio against a constant
    assert "public code" not in done.stdout
    anatomy = data["sac_anatomy"]
    assert anatomy["matmul_flop_per_step"] == sac_step_matmul_flop(obs_dim=11, act_dim=3)
    assert anatomy["step_ms"] == pytest.approx(1e3 / np.median([f for f, _ in anatomy["repeats"]]), rel=1e-2)
    assert anatomy["narrow_step_ms"] == pytest.approx(1e3 / np.median([n for _, n in anatomy["repeats"]]), rel=1e-2)
    assert anatomy["step_ms_at_matmul_rate"] == pytest.approx(
        anatomy["matmul_flop_per_step"] / anatomy["matmul_gflop_per_s"] / 1e6, rel=1e-2)
    assert anatomy["narrow_hidden"] == 16 and anatomy["narrow_steps_per_s"] > 0
    assert "MFLOP" in done.stdout
    for args, word in ((["--sac-steps", "10"], "--sac-steps"), (["--precision", "bf16", "--anatomy"], "--anatomy")):
        bad = subprocess.run([sys.executable, "-m", "minirt", "bench-training", *args],
                             capture_output=True, text=True, timeout=60)
        assert bad.returncode == 2 and bad.stderr.startswith("error:") and word in bad.stderr


def sac_step_matmul_flop(obs_dim, act_dim, hidden=256, batch=256):
    """The matrix products of one learning step of SAC with a 3-layer proj-from-obs actor (delta 1),
    counted by hand: each layer of the actor evaluated at one tick of the replayed windows, no
    critic weight gradients in the actor update, one actor update per step on average."""
    h, b = hidden, batch
    critic = 2 * b * ((obs_dim + act_dim) * h + h * h + h)       # both copies, forward
    critic_input_grads = 2 * b * (h * h + h)                     # through layers 3 and 2 (not into the data)
    actor_row = obs_dim * h + (h + obs_dim) * h + (h + obs_dim) * 2 * act_dim  # one observation, one tick
    actor = b * actor_row
    actor_input_grads = b * ((h + obs_dim) * 2 * act_dim + (h + obs_dim) * h)
    target = actor + critic
    critic_update = critic + critic + critic_input_grads         # forward, weight gradients, input gradients
    actor_update = actor + critic + critic + actor + actor_input_grads  # critic backward: input gradients only
    return 2 * (target + critic_update + actor_update + actor_row)  # acting: actor_row; a multiply-add is 2 FLOP


def test_the_benchmark_counts_the_matrix_products_of_a_sac_step():
    """Counted with torch's flop counter on the real training loop, equal to the count by hand."""
    from minirt import bench

    assert bench.sac_matmul_flop_per_step(learning_steps=4) == sac_step_matmul_flop(obs_dim=11, act_dim=3)


def test_replay_gives_the_last_actions_of_each_step_within_its_episode():
    buf = sac.ReplayBuffer(40, obs_dim=1, act_dim=1)
    start = 0
    for step in range(100):  # episodes of length 6; action = step index; capacity wraps
        if step and step % 6 == 0:
            start = step
        buf.add([step], [step + 1], [float(step)], 0.0, 0.0, start)
    rng = np.random.default_rng(1)
    k, length = 3, 4
    obs, resets, o, a, *_, last = buf.sample(300, length=length, rng=rng, num_last_actions=k)
    assert last.shape == (length + 1, 300, k)
    for b in range(300):
        t = int(o[b, 0])
        episode_start = t - t % 6
        for i in range(length + 1):
            s = t - length + 1 + i  # the step at position i (the last position: t + 1)
            for p in range(k):
                want = float(s - 1 - p) if s - 1 - p >= episode_start and s >= episode_start else 0.0
                if s < episode_start:
                    continue  # before the reset: never reaches the output
                assert float(last[i, b, p]) == want, (t, i, p)
    # without last actions: an empty last axis
    assert buf.sample(5, length=2, rng=rng)[-1].shape == (3, 5, 0)


def test_sac_with_the_last_actions_in_the_actor_resumes_exactly(tmp_path):
    config = cfg(skip="proj-from-obs", last_actions=2, last_actions_input="actor", total_steps=160,
                 checkpoint_every=80, eval_every=80, eval_episodes=2)
    full = sac.train(config, out=tmp_path / "full", progress=False)
    sac.train(config, out=tmp_path / "cut", progress=False, stop_after=100)
    resumed = sac.train(config, out=tmp_path / "cut", progress=False, resume=True)
    assert strip_timing(resumed) == strip_timing(full)
    assert (tmp_path / "cut" / "eval.csv").read_text() == (tmp_path / "full" / "eval.csv").read_text()


def test_make_agent_refuses_spaces_sac_cannot_act_in():
    import gymnasium as gym

    config = sac.SACConfig(env_id="Pendulum-v1")
    box = gym.spaces.Box(-1, 1, (3,))
    with pytest.raises(ValueError, match="1-D Box action space"):
        sac.make_agent(config, box, gym.spaces.Discrete(2))
    with pytest.raises(ValueError, match="vector observations"):
        sac.make_agent(config, gym.spaces.Box(0, 1, (4, 4, 3)), box)
