"""Hostile input gets a prompt, one-line refusal naming the argument (issue: nothing hangs, nothing is
silently wrong). Each case runs under a time limit."""

import math
import os
from pathlib import Path
import signal
from contextlib import contextmanager

import pytest

from minirt import regret, runs, sweep
from minirt.rl import ppo, sac


@contextmanager
def within(seconds: float):
    """Fail a case that takes longer than ``seconds`` (a refusal must be prompt)."""
    def expire(*_):
        raise TimeoutError(f"took more than {seconds} s")

    old = signal.signal(signal.SIGALRM, expire)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, old)


def refused(fn, word: str, seconds: float = 10):
    with within(seconds), pytest.raises(ValueError) as err:
        fn()
    message = str(err.value)
    assert word in message and "\n" not in message and len(message) < 400, message


@pytest.mark.parametrize("field, value", [
    ("gamma", 2.0), ("gamma", math.nan), ("gae_lambda", -0.1), ("clip_coef", -1.0), ("ent_coef", -0.5),
    ("checkpoint_every", -1), ("learning_rate", -1e-3), ("threads", 0), ("num_envs", 2.5), ("burn_in", -2),
    ("env_id", "MinAtar/Breakuot-v0"), ("env_id", "Hopper"),
])
def test_ppo_settings_out_of_range(field, value):
    refused(lambda: ppo.PPOConfig(**{field: value}), field if field != "env_id" else "env_id")


@pytest.mark.parametrize("field, value", [("gamma", 1.5), ("tau", -0.1), ("alpha", -1.0), ("q_lr", math.nan),
                                          ("history", -1), ("learning_starts", -5)])
def test_sac_settings_out_of_range(field, value):
    refused(lambda: sac.SACConfig(**{field: value}), field)


def test_a_typo_near_an_env_id_names_it():
    refused(lambda: ppo.PPOConfig(env_id="MinAtar/Breakuot-v0"), "did you mean 'MinAtar/Breakout-v0'")


BASE = {"name": "s", "algo": "ppo", "base": {"total_steps": 1024}, "grid": {"env_id": ["CartPole-v1"], "seed": [0]}}


@pytest.mark.parametrize("spec, word", [
    ({**BASE, "bse": {"total_steps": 64}}, "unknown key bse; did you mean base?"),
    ({**BASE, "algoo": "ppo"}, "unknown key algoo; did you mean algo?"),
    ({**BASE, "grid": {**BASE["grid"], "varaint": {"a": {}}}}, "unknown key grid.varaint; did you mean grid.variant?"),
    ({**BASE, "grid": {**BASE["grid"], "deltas": ["2"]}}, "unknown key grid.deltas; did you mean grid.delta?"),
    ({**BASE, "grid": [{"env_id": "CartPole-v1"}]}, "grid must be a mapping"),
    ({**BASE, "grid": {"env_id": "CartPole-v1", "seed": [0]}}, "grid.env_id must be a list"),
    ({**BASE, "base": ["total_steps"]}, "base must be a mapping"),
])
def test_sweep_files_are_checked_against_their_schema(spec, word):
    refused(lambda: sweep.load_sweep(spec), word)


def test_a_sweep_with_an_env_id_typo_fails_before_anything_runs():
    spec = {**BASE, "grid": {"env_id": ["CartPol-v1"], "seed": [0]}}
    refused(lambda: sweep.expand(sweep.load_sweep(spec)), "did you mean 'CartPole-v1'")


@pytest.mark.parametrize("value", [-1, 0, 1.5])
def test_max_parallel_below_one_is_refused_not_spun_on(tmp_path, value):
    refused(lambda: sweep.run_sweep(BASE, max_parallel=value, runs_dir=tmp_path / "runs",
                                    results_dir=tmp_path / "results"), "max_parallel")
    assert not (tmp_path / "runs").exists() and not (tmp_path / "results").exists()


@pytest.mark.parametrize("kwargs, word", [(dict(alpha=math.nan), "alpha"), (dict(epsilon=2.0), "epsilon"),
                                          (dict(eval_every=0), "eval_every"), (dict(gamma=1.0), "gamma")])
def test_q_learning_settings(kwargs, word):
    mdp = regret.sticky_guessing(3, 0.5)
    refused(lambda: regret.q_learning(mdp, 1, False, steps=100, **kwargs), word)


def test_a_resume_with_another_thread_count_is_refused(tmp_path):
    cfg = dict(env_id="CartPole-v1", total_steps=3 * 32, num_envs=4, num_steps=8, num_minibatches=2,
               update_epochs=1, hidden=8, checkpoint_every=1)
    ppo.train(ppo.PPOConfig(**cfg), out=tmp_path, progress=False, stop_after=2)
    refused(lambda: ppo.train(ppo.PPOConfig(**cfg, threads=2), out=tmp_path, progress=False, resume=True),
            "threads=1 there, 2 here")


@pytest.mark.parametrize("make, word", [
    (lambda: __import__("minirt").PipelineDAG(10**4), "limit"),
    (lambda: __import__("minirt").PipelineDAG(3, delta="1/10000000"), "limit"),
    (lambda: __import__("minirt").PipelineDAG(3, horizon=10**8), "limit"),
    (lambda: __import__("minirt").PipelineDAG(3, delta=1e-7), "delta"),
    (lambda: __import__("minirt").PipelineDAG(3, delta=1e-300), "delta"),
    (lambda: regret.action_pattern(10**5), "limit"),
    (lambda: __import__("minirt").PipelinedMLP(11, 6, num_layers=10**6), "num_layers"),
    (lambda: __import__("minirt").RandomDelta({1: 0.5, 1000: 0.5}).lag(1000), "values"),
    (lambda: __import__("minirt").RandomDelta({1: 0.5, 2: 0.5}).age(10**6), "values"),
])
def test_huge_requests_are_refused_at_once(make, word):
    refused(make, word, seconds=5)


def test_the_closed_forms_answer_at_once():
    with within(1):
        assert regret.pipelined_delay(10**6) == 10**6
        assert regret.pipelined_delay(10**6, skip="proj-to-action") == 1
    refused(lambda: regret.pipelined_delay(3, skip="bogus"), "skip", seconds=1)


TINY_PPO = dict(env_id="CartPole-v1", total_steps=4 * 32, num_envs=4, num_steps=8, num_minibatches=2,
                update_epochs=1, hidden=8, checkpoint_every=1)


def metrics(path):
    import csv

    with open(path) as f:
        return [{k: v for k, v in r.items() if k != "steps_per_sec"} for r in csv.DictReader(f)]


@pytest.mark.parametrize("damage, word", [
    (lambda p: p.write_bytes(b""), "not a minirt checkpoint"),
    (lambda p: p.write_bytes(bytes(range(256)) * 8), "not a minirt checkpoint"),
    (lambda p: p.write_text("hello"), "not a minirt checkpoint"),
    (lambda p: p.write_bytes(p.read_bytes()[: len(p.read_bytes()) // 2]), "damaged"),
    (lambda p: p.write_bytes(p.read_bytes()[:-100] + bytes(b ^ 1 for b in p.read_bytes()[-100:])), "damaged"),
    (lambda p: (p.unlink(), p.mkdir()), "is a folder"),
])
def test_a_damaged_checkpoint_is_refused_in_one_line_and_the_previous_one_resumes(tmp_path, damage, word):
    full, cut = tmp_path / "full", tmp_path / "cut"
    ppo.train(ppo.PPOConfig(**TINY_PPO), out=full, progress=False)
    ppo.train(ppo.PPOConfig(**TINY_PPO), out=cut, progress=False, stop_after=3)
    assert (cut / "checkpoint.prev.pt").exists()
    damage(cut / "checkpoint.pt")
    refused(lambda: ppo.train(ppo.PPOConfig(**TINY_PPO), out=cut, progress=False, resume=True), word)
    # what the message says to do: the previous checkpoint goes on, exactly
    if (cut / "checkpoint.pt").is_dir():
        (cut / "checkpoint.pt").rmdir()
    (cut / "checkpoint.prev.pt").replace(cut / "checkpoint.pt")
    ppo.train(ppo.PPOConfig(**TINY_PPO), out=cut, progress=False, resume=True)
    assert metrics(cut / "metrics.csv") == metrics(full / "metrics.csv")


def test_a_run_cut_off_between_the_two_checkpoint_renames_resumes_from_the_previous_one(tmp_path):
    full, cut = tmp_path / "full", tmp_path / "cut"
    ppo.train(ppo.PPOConfig(**TINY_PPO), out=full, progress=False)
    ppo.train(ppo.PPOConfig(**TINY_PPO), out=cut, progress=False, stop_after=3)
    (cut / "checkpoint.pt").unlink()  # as if killed after keeping the previous one
    ppo.train(ppo.PPOConfig(**TINY_PPO), out=cut, progress=False, resume=True)
    assert metrics(cut / "metrics.csv") == metrics(full / "metrics.csv")


def test_a_state_of_another_net_and_odd_observations_are_refused_by_name():
    import numpy as np
    import torch

    import minirt

    net3, net4 = (minirt.PipelinedMLP(4, 2, hidden=8, num_layers=n) for n in (3, 4))
    wide = minirt.PipelinedMLP(4, 2, hidden=16, num_layers=3)
    x = torch.zeros(2, 4)
    refused(lambda: net3(x, net4.initial_state(2)), "state has latches")
    refused(lambda: net3(x, wide.initial_state(2)), "state['h1'] has shape (2, 16)")
    refused(lambda: net3(x, None), "state must be the dict")
    refused(lambda: net3.unroll(torch.zeros(0, 2, 4), net3.initial_state(2)), "T >= 1")
    refused(lambda: net3(torch.zeros(2, 4, dtype=torch.complex64), net3.initial_state(2)), "must be real")
    out, _ = net3(np.zeros((2, 4), np.float32), net3.initial_state(2))  # numpy arrays are accepted
    assert out.shape == (2, 2)
    with pytest.raises(TypeError, match="obs must be a tensor"):
        net3(object(), net3.initial_state(2))


def test_a_sweep_whose_folders_cannot_be_made_spends_no_compute(tmp_path):
    blocker = tmp_path / "a_file"
    blocker.write_text("")
    for kwargs in (dict(runs_dir=blocker, results_dir=tmp_path / "r"), dict(runs_dir=tmp_path / "runs",
                                                                          results_dir=blocker / "sub")):
        refused(lambda: sweep.run_sweep(BASE, **kwargs), "is a file")
    assert not (tmp_path / "runs").exists()


class _NanAfter(__import__("gymnasium").Env):
    """A 3-entry observation that turns NaN at step 2 (the reward at step 3 is infinite)."""

    def __init__(self):
        import gymnasium as gym
        import numpy as np

        self.observation_space = gym.spaces.Box(-1, 1, (3,), np.float32)
        self.action_space = gym.spaces.Discrete(2)
        self.t = 0

    def reset(self, seed=None, options=None):
        import numpy as np

        super().reset(seed=seed)
        self.t = 0
        return np.zeros(3, np.float32), {}

    def step(self, action):
        import numpy as np

        self.t += 1
        obs = np.full(3, np.nan if self.t == 2 else 0.0, np.float32)
        return obs, (math.inf if self.t == 3 else 0.0), False, False, {}


def test_check_finite_stops_at_the_first_nan_observation_or_reward():
    import gymnasium as gym
    import numpy as np

    import minirt

    if "minirt-test/NanAfter-v0" not in gym.registry:
        gym.register("minirt-test/NanAfter-v0", entry_point=_NanAfter)
    quiet = minirt.make_env("minirt-test/NanAfter-v0")
    quiet.reset(seed=0)
    for _ in range(3):  # without the check the NaN flows on silently
        obs, *_ = quiet.step(0)
    checked = minirt.make_env("minirt-test/NanAfter-v0", check_finite=True, num_last_actions=1)
    checked.reset(seed=0)
    checked.step(0)
    with within(5), pytest.raises(ValueError, match=r"observation at step 2 after the reset is not finite "
                                                    r"\(3 NaN and 0 infinite of 3 entries\); check_finite"):
        checked.step(0)
    env = minirt.make_env("minirt-test/NanAfter-v0", check_finite=True)
    env.reset(seed=0)
    env.unwrapped.t = 2  # the next step's reward is infinite, its observation finite
    with pytest.warns(UserWarning, match="inf"), pytest.raises(ValueError, match=r"the reward at step 1 after "
                                                                               r"the reset is not finite \(0 NaN"):
        env.step(0)
    refused(lambda: minirt.make_env("CartPole-v1", check_finite="yes"), "check_finite")
    venv = minirt.make_vec_env("CartPole-v1", 2, check_finite=True)  # finite envs pass unchanged
    plain = minirt.make_vec_env("CartPole-v1", 2)
    for _ in range(20):
        a, b = venv.step(np.array([0, 1])), plain.step(np.array([0, 1]))
        assert np.array_equal(a[0], b[0]) and np.array_equal(a[1], b[1])


def test_the_out_folder_that_cannot_be_made_is_named(tmp_path):
    blocker = tmp_path / "a_file"
    blocker.write_text("")
    refused(lambda: ppo.train(ppo.PPOConfig(**TINY_PPO), out=blocker / "run", progress=False),
            f"out {blocker / 'run'} cannot be made: {blocker} is a file")
    refused(lambda: ppo.train(ppo.PPOConfig(**TINY_PPO), out=blocker, progress=False), "out must be a folder")


def test_the_command_line_refuses_in_one_error_line_and_writes_nothing(tmp_path, capsys):
    from minirt.__main__ import main

    spec = tmp_path / "s.yaml"
    spec.write_text("name: s\nalgo: ppo\nbase: {total_steps: 1024}\ngrid: {env_id: [CartPol-v1], seed: [0]}\n")
    out = ["--out", str(tmp_path / "run")]
    dirs = ["--runs-dir", str(tmp_path / "runs"), "--results-dir", str(tmp_path / "results")]
    for argv, word in [
        (["train", "--gamma", "2", *out], "gamma"), (["train", "--checkpoint-every", "-1", *out], "checkpoint_every"),
        (["train", "--steps", "64", *out], "total_steps"), (["train", "--env", "Hoper-v4", *out], "Hopper-v4"),
        (["train", "--resume", *out], "no run in"), (["sweep", str(spec), "--status", *dirs], "CartPole-v1"),
        (["sweep", str(spec), "--max-parallel", "-1", *dirs], "max_parallel"),
    ]:
        with within(30), pytest.raises(SystemExit) as ended:
            main(argv)
        err = capsys.readouterr().err
        assert ended.value.code == 2 and err.startswith("error: ") and err.count("\n") == 1 and word in err, err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["s.yaml"]


def test_folders_that_cannot_be_written_are_refused_before_any_work(tmp_path, monkeypatch):
    import os
    from types import SimpleNamespace

    from minirt import checks
    from minirt.__main__ import main

    locked = tmp_path / "locked"
    locked.mkdir()
    real_access, real_statvfs = os.access, os.statvfs
    monkeypatch.setattr(checks.os, "access", lambda p, mode: Path(p) != locked and real_access(p, mode))
    for read_only, word in ((True, "is on a read-only file system"), (False, "no permission to write in")):
        flag = os.ST_RDONLY if read_only else 0
        monkeypatch.setattr(checks.os, "statvfs", lambda p: SimpleNamespace(f_flag=flag)
                            if Path(p) == locked else real_statvfs(p))
        refused(lambda: ppo.train(ppo.PPOConfig(**TINY_PPO), out=locked / "run", progress=False),
                f"out {locked / 'run'} cannot be written: {locked} {word}".replace(f"{locked} no", "no"))
        refused(lambda: sweep.run_sweep(BASE, runs_dir=locked / "runs", results_dir=tmp_path / "r"),
                "runs_dir")
        for command in ("bench-inference", "bench-training"):
            with within(10), pytest.raises(SystemExit) as ended:
                main([command, "--out", str(locked / "out.json")])
            assert ended.value.code == 2
    assert list(locked.iterdir()) == [] and not (tmp_path / "r").exists()


def test_an_existing_output_file_is_kept_unless_overwrite(tmp_path):
    from minirt.checks import check_output_file

    out = tmp_path / "out.json"
    assert check_output_file(out, "--out", overwrite=False) == out  # not there yet
    out.write_text("{}")
    with pytest.raises(ValueError, match=r"--out .*out.json exists; pass --overwrite to replace it"):
        check_output_file(out, "--out", overwrite=False)
    assert check_output_file(out, "--out", overwrite=True) == out and out.read_text() == "{}"
    assert check_output_file(out, "--out") == out  # the default: the caller decides


def test_a_real_read_only_mount_is_refused(tmp_path):
    import subprocess

    ro = tmp_path / "ro"
    ro.mkdir()
    if subprocess.run(["mount", "-t", "tmpfs", "-o", "ro", "tmpfs", str(ro)], capture_output=True).returncode:
        pytest.skip("mounting a read-only tmpfs needs privileges this machine does not give")
    try:
        refused(lambda: ppo.train(ppo.PPOConfig(**TINY_PPO), out=ro / "run", progress=False),
                "is on a read-only file system")
    finally:
        subprocess.run(["umount", str(ro)], check=True)


BOMB = """name: &a0 [x, x, x, x, x, x, x, x, x]
a1: &a1 [*a0, *a0, *a0, *a0, *a0, *a0, *a0, *a0, *a0]
a2: &a2 [*a1, *a1, *a1, *a1, *a1, *a1, *a1, *a1, *a1]
a3: &a3 [*a2, *a2, *a2, *a2, *a2, *a2, *a2, *a2, *a2]
a4: &a4 [*a3, *a3, *a3, *a3, *a3, *a3, *a3, *a3, *a3]
a5: &a5 [*a4, *a4, *a4, *a4, *a4, *a4, *a4, *a4, *a4]
a6: &a6 [*a5, *a5, *a5, *a5, *a5, *a5, *a5, *a5, *a5]
a7: &a7 [*a6, *a6, *a6, *a6, *a6, *a6, *a6, *a6, *a6]
a8: &a8 [*a7, *a7, *a7, *a7, *a7, *a7, *a7, *a7, *a7]
grid: {env_id: [*a8], seed: [0]}
"""


@pytest.mark.parametrize("text, word", [
    (BOMB, "not allowed"),
    ("name: a\nbase: &b {hidden: 8}\ngrid: {env_id: [CartPole-v1], seed: [0]}\n", "anchors"),
    ("name: a\nalgo: ppo\nalgo: sac\ngrid: {env_id: [CartPole-v1], seed: [0]}\n", "appears twice"),
    ("name: a\ngrid: {env_id: [CartPole-v1], seed: ['0', 1.7, true]}\n", "non-negative integers"),
    ("name: a\ngrid: {env_id: [CartPole-v1], seed: [1, 1]}\n", "twice"),
    ("name: a\ngrid: {env_id: [CartPole-v1], seed: [-1]}\n", "non-negative integers"),
    ("name: a\ngrid: {env_id: [[CartPole-v1]], seed: [0]}\n", "env ids"),
    ("name: a\ngrid: {env_id: [" + ", ".join(f"e{i}" for i in range(100)) + "], delta: ["
     + ", ".join(str(i) for i in range(1, 101)) + "], seed: [" + ", ".join(str(i) for i in range(100)) + "]}\n",
     "1,000,000 runs"),
])
def test_hostile_sweep_files_are_refused_at_once_in_one_line(tmp_path, text, word):
    path = tmp_path / "sweep.yaml"
    path.write_text(text)
    refused(lambda: sweep.load_sweep(path), word, seconds=5)


def test_an_oversized_or_binary_sweep_file_is_refused_unread(tmp_path):
    big = tmp_path / "big.yaml"
    big.write_text("name: a\n" + "# padding\n" * 200_000)
    refused(lambda: sweep.load_sweep(big), "at most")
    binary = tmp_path / "binary.yaml"
    binary.write_bytes(b"\xff\xfe\x00name")
    refused(lambda: sweep.load_sweep(binary), "not a text file")


class _Payload:
    """What a crafted checkpoint would carry: unpickling it calls ``os.system``."""

    def __init__(self, marker):
        self.marker = marker

    def __reduce__(self):
        import os

        return os.system, (f"touch {self.marker}",)


class _Sneaky:
    """The same through an allowed name: a ``functools.partial`` of ``os.system``."""

    def __init__(self, marker):
        self.marker = marker

    def __reduce__(self):
        import functools
        import os

        return functools.partial(os.system, f"touch {self.marker}"), ()


@pytest.mark.parametrize("payload", [_Payload, _Sneaky])
def test_a_checkpoint_that_would_run_code_is_refused_in_one_line_and_runs_nothing(tmp_path, payload):
    import hashlib
    import io

    import torch

    from minirt.runs import CHECKPOINT_MAGIC, read_checkpoint

    marker = tmp_path / "ran"
    buf = io.BytesIO()
    torch.save({"config": {}, "rows": [], "actor": payload(marker)}, buf)
    data = buf.getvalue()  # a valid checksum: the file declares its own, so it proves nothing
    path = tmp_path / "checkpoint.pt"
    path.write_bytes(CHECKPOINT_MAGIC + hashlib.sha256(data).hexdigest().encode() + b"\n" + data)
    refused(lambda: read_checkpoint(path), "was not loaded")
    assert not marker.exists()


def test_numpy_numbers_are_read_as_the_numbers_they_print():
    import numpy as np

    from minirt import PipelineDAG
    from minirt.timing import as_fraction

    assert as_fraction(np.float64(0.5)) == as_fraction(0.5) and as_fraction(np.float32(0.4)) == as_fraction("2/5")
    assert as_fraction(np.int64(3)) == 3
    assert PipelineDAG(3, delta=np.float64(0.5)).delta == PipelineDAG(3, delta=0.5).delta
    refused(lambda: as_fraction(np.bool_(True)), "positive number")
    regret.q_learning(regret.sticky_guessing(3, 0.8), 0, False, steps=200, alpha=np.float32(0.1), eval_every=100)


def test_a_dag_too_large_to_count_is_refused_in_one_line():
    from fractions import Fraction

    from minirt import PipelineDAG

    refused(lambda: PipelineDAG(3, delta=Fraction(1, 10**400)), "10^401 nodes")
    refused(lambda: PipelineDAG(3, delta=Fraction(1, 10**6)), "more than the limit")


@pytest.mark.parametrize("flags, word", [
    (["--threads", "0"], "threads must be an integer >= 1"),
    (["--repeats", "0"], "repeats must be an integer >= 1"),
    (["--device", "cuda:7"], "cuda:7"),
    (["--device", "tpu"], "device must be"),
    (["--hidden", "10000000"], "GiB of weights"),
    (["--layers", "0"], "layers must be an integer >= 1"),
])
def test_bench_inference_refuses_what_it_cannot_time_in_one_line(flags, word, capsys):
    import torch

    from minirt.__main__ import main

    if flags[0] == "--device" and "cuda" in flags[1] and torch.cuda.device_count() > 7:
        pytest.skip("this machine has a cuda:7")
    with within(20), pytest.raises(SystemExit) as ended:
        main(["bench-inference", "--layers", "2", "--batches", "1", "--threads", "1", "--repeats", "1", *flags])
    assert ended.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error:") and word in err[0], err


def test_an_empty_out_and_an_absurd_step_count_are_refused(tmp_path, capsys, monkeypatch):
    from minirt.__main__ import main

    monkeypatch.chdir(tmp_path)
    for flags, word in ((["--out", ""], "--out is empty"), (["--steps", str(10**21)], "at most 1,000,000,000,000")):
        with pytest.raises(SystemExit) as ended:
            main(["train", "--algo", "ppo", "--env", "CartPole-v1", *flags])
        err = capsys.readouterr().err.strip().splitlines()
        assert ended.value.code == 2 and len(err) == 1 and word in err[0], err
    assert not (tmp_path / "runs").exists()


def test_a_path_delay_before_the_pipeline_fills_is_refused_by_name():
    from fractions import Fraction

    from minirt import PipelineDAG

    refused(lambda: PipelineDAG(6, delta=Fraction(3, 4)).shortest_path_delay(step=4), "still filling")


def test_an_audit_horizon_that_would_exhaust_memory_is_refused_at_once():
    import minirt

    net = minirt.PipelinedMLP(3, 2, hidden=4, num_layers=2)
    refused(lambda: minirt.audit(net, horizon=10**6), "horizon must be at most 512")


def test_masks_and_batch_sizes_a_net_cannot_use_are_refused_by_name():
    import torch

    import minirt

    net = minirt.PipelinedMLP(3, 2, hidden=4, num_layers=2)
    state = net.initial_state(2)
    out, state = net(torch.zeros(2, 3), state, reset=[True, False])  # a list of bools is a mask
    refused(lambda: net(torch.zeros(2, 3), state, reset=[True, False, True]), "reset must have shape")
    refused(lambda: net(torch.zeros(2, 3), state, reset=["yes", 1]), "reset must be a bool tensor")
    refused(lambda: net.reset_state(state, torch.tensor([True])), "mask must have shape")
    refused(lambda: net.initial_state(10**12), "state values")


def test_exact_solvers_refuse_what_they_would_answer_wrongly_or_slowly():
    import numpy as np

    P = np.zeros((2, 1, 2))
    P[0, 0, 0] = P[1, 0, 1] = 1  # two absorbing states: the gain depends on where one starts
    multichain = regret.TabularMDP(P, [[1.0], [0.0]])
    refused(lambda: regret.optimal_gain(multichain), "multichain", seconds=2)
    refused(lambda: regret.evaluate_average(multichain, [0, 0]), "multichain", seconds=2)
    mdp = regret.sticky_guessing(3, 0.8)
    refused(lambda: regret.solve_finite(mdp, 3, start=[5, 5, 5]), "probability vector")
    refused(lambda: regret.solve_finite(mdp, 3, start=[float("nan")] * 3), "probability vector")
    refused(lambda: regret.evaluate_average(mdp, [-1, -1, -1]), "policy must give an action")
    refused(lambda: regret.random_delay_regret(mdp, {1: float("nan"), 2: 1}), "sum to 1")
    refused(lambda: regret.TabularMDP(mdp.P, np.full((3, 3), 1e308)), "at most")


def test_a_resume_with_another_algorithm_says_so_in_a_short_line(tmp_path, capsys):
    from minirt.__main__ import main

    out = tmp_path / "run"
    assert main(["train", "--algo", "ppo", "--env", "CartPole-v1", "--steps", "512", "--num-envs", "4",
                 "--num-steps", "64", "--eval-episodes", "1", "--out", str(out)]) == 0
    capsys.readouterr()
    # (on CartPole SAC refuses the action space first: the config check is reached with another env id)
    with pytest.raises(SystemExit) as ended:
        main(["train", "--algo", "sac", "--env", "Pendulum-v1", "--steps", "512", "--out", str(out), "--resume"])
    err = capsys.readouterr().err.strip().splitlines()
    assert ended.value.code == 2 and len(err) == 1 and err[0].startswith("error:") and len(err[0]) < 400, err


def test_q_learning_refuses_a_step_count_it_would_loop_over_for_days():
    refused(lambda: regret.q_learning(regret.sticky_guessing(3, 0.8), 0, False, steps=10**12), "at most")


# --------------------------------------------------------------------------- results files
SUMMARY_HEADER = ("env_id,variant,delta,n_seeds,seeds,steps,final_return_mean,final_return_se,final_returns,"
                  "eval_return_mean,eval_return_se,minirt_commit")
GOOD_ROWS = ["E,PPO,1,2,0 1,100,1.5,0.5,1 2,2.0,0.5,abc", "E,CNN,1,2,0 1,100,0.5,0.5,0 1,1.0,0.5,abc"]


def summary_file(folder: Path, rows=GOOD_ROWS, header=SUMMARY_HEADER, name="x") -> Path:
    path = folder / f"{name}.csv"
    path.write_text("\n".join([header, *rows]) + "\n")
    return path


def test_a_good_summary_loads_and_a_byte_order_mark_is_dropped(tmp_path):
    from minirt import results

    assert [r["variant"] for r in results.load_results("x", results_dir=summary_file(tmp_path).parent)] == ["PPO", "CNN"]
    (tmp_path / "bom.csv").write_bytes(b"\xef\xbb\xbf" + (tmp_path / "x.csv").read_bytes())
    (row, _) = results.load_results("bom", results_dir=tmp_path)
    assert row["env_id"] == "E" and "\ufeffenv_id" not in row


@pytest.mark.parametrize("rows, word", [
    (GOOD_ROWS + [GOOD_ROWS[0]], "line 4 repeats line 2 (env_id=E, variant=PPO, delta=1)"),
    ([GOOD_ROWS[0].replace(",0.5,1 2", ",nan,1 2")], "final_return_se = nan with final_return_mean = 1.5"),
    ([GOOD_ROWS[0].replace(",0.5,1 2", ",-0.5,1 2")], "final_return_se = -0.5"),
    ([GOOD_ROWS[0].replace(",1.5,", ",inf,")], "'inf' is not a finite number"),
    ([GOOD_ROWS[0].replace(",1.5,", ",1e999,")], "'1e999' is not a finite number"),
    ([GOOD_ROWS[0].replace(",1.5,", ",lots,")], "column final_return_mean: 'lots' is not a number"),
    ([GOOD_ROWS[0].replace("E,PPO,1,2", "E,PPO,1,2.5")], "column n_seeds: '2.5' is not a whole number"),
    ([GOOD_ROWS[0].replace(",1 2,", ",1 2 3,")], "3 final_returns for n_seeds = 2"),
    ([GOOD_ROWS[0].replace("E,PPO,1,", "E,PPO,0,")], "column delta: '0' is not a delta"),
    ([GOOD_ROWS[0].rsplit(",", 3)[0]], "line 2: 9 fields, the header has 12"),
    ([GOOD_ROWS[0] + ",extra"], "line 2: 13 fields, the header has 12"),
])
def test_a_damaged_summary_is_refused_naming_the_file_and_line(tmp_path, rows, word):
    from minirt import results

    summary_file(tmp_path, rows)
    refused(lambda: results.load_results("x", results_dir=tmp_path), word)
    refused(lambda: results.load_results("x", results_dir=tmp_path), str(tmp_path / "x.csv"))


def test_files_that_are_not_summaries_are_refused_by_name(tmp_path):
    from minirt import results

    summary_file(tmp_path, header=SUMMARY_HEADER.replace(",minirt_commit", ""),
                 rows=[r.rsplit(",", 1)[0] for r in GOOD_ROWS])
    refused(lambda: results.load_results("x", results_dir=tmp_path), "lacks the columns ['minirt_commit']")
    summary_file(tmp_path, header=SUMMARY_HEADER + ",steps", rows=[r + ",1" for r in GOOD_ROWS])
    refused(lambda: results.load_results("x", results_dir=tmp_path), "the header repeats ['steps']")
    (tmp_path / "x.csv").write_bytes(b"env_id,variant\x00\x01\x02" * 10)
    refused(lambda: results.load_results("x", results_dir=tmp_path), "binary data (a NUL byte at offset 14)")
    (tmp_path / "x.csv").write_bytes(b"env_id,\xff\xfe\n")
    refused(lambda: results.load_results("x", results_dir=tmp_path), "not UTF-8 text (byte 7)")
    (tmp_path / "x.csv").write_text(SUMMARY_HEADER + "\n" + GOOD_ROWS[0].replace("abc", "a" * 200_000) + "\n")
    refused(lambda: results.load_results("x", results_dir=tmp_path), "after line 1: not a readable CSV (field larger")
    (tmp_path / "x.csv").write_text("")
    refused(lambda: results.load_results("x", results_dir=tmp_path), "is empty")
    (tmp_path / "x.csv").unlink()
    (tmp_path / "x.csv").mkdir()
    refused(lambda: results.load_results("x", results_dir=tmp_path), "x.csv is a folder")
    (tmp_path / "loop.csv").symlink_to(tmp_path / "loop.csv")
    refused(lambda: results.load_results("loop", results_dir=tmp_path), "is a symbolic link")
    with open(tmp_path / "big.csv", "wb") as f:
        f.truncate(runs.MAX_RESULTS_BYTES + 1)
    refused(lambda: results.load_results("big", results_dir=tmp_path), "larger than 67,108,864 bytes")


def test_a_duplicated_row_no_longer_doubles_the_verdicts(tmp_path):
    from minirt import results

    summary_file(tmp_path, GOOD_ROWS + [GOOD_ROWS[1]])  # the case: PPO compared with PPO
    refused(lambda: results.load_results("x", results_dir=tmp_path), "repeats line 3")


def test_damaged_curves_and_evaluations_are_refused_too(tmp_path):
    from minirt import results

    header = "env_id,variant,delta,env_steps,n_seeds,return_mean,return_se,seeds"
    (tmp_path / "x_curves.csv").write_text(f"{header}\nE,PPO,1,10,0,nan,nan,0 1\nE,PPO,1,10,2,1.0,0.5,0 1\n")
    refused(lambda: results.load_curves("x", results_dir=tmp_path), "line 3 repeats line 2")
    (tmp_path / "x_curves.csv").write_text(f"{header}\nE,PPO,1,10,0,nan,nan,0 1\n")
    assert math.isnan(results.load_curves("x", results_dir=tmp_path)[0]["return_mean"])  # an empty bin: missing
    (tmp_path / "eval.csv").write_text("agent_steps,episodes,return_mean,return_se,length_mean,unfinished\n"
                                       "100,-4,1.5,0.5,10.0,1\n")
    refused(lambda: runs.read_eval(tmp_path), "column episodes: '-4' is not a whole number >= 0")


def test_a_full_disk_is_named_by_the_file_it_stopped(tmp_path, capsys, monkeypatch):
    # /dev/full answers every write with ENOSPC, as a full disk does: the checkpoint's writes go there
    from minirt import checks
    from minirt.__main__ import main

    real_fdopen = checks.os.fdopen

    def full_for_checkpoints(fd, mode="r", *args, **kwargs):  # atomic_write's new temp file of a checkpoint
        if "checkpoint" in os.readlink(f"/proc/self/fd/{fd}") and "w" in mode:
            os.close(fd)
            return open("/dev/full", mode, *args, **kwargs)
        return real_fdopen(fd, mode, *args, **kwargs)

    monkeypatch.setattr(checks.os, "fdopen", full_for_checkpoints)
    out = tmp_path / "run"
    with within(60), pytest.raises(SystemExit) as ended:
        main(["train", "--algo", "ppo", "--env", "CartPole-v1", "--steps", "1024", "--out", str(out)])
    err = capsys.readouterr().err.strip().splitlines()
    assert ended.value.code == 2 and err[-1] == f"error: [Errno 28] No space left on device: '{out / 'checkpoint.pt'}'"
    assert not list(out.glob("*.tmp"))  # the half-written checkpoint is gone


@pytest.mark.parametrize("threads", ["0", "-1", "100000"])
def test_bench_training_refuses_a_thread_count_it_cannot_run(threads, capsys):
    from minirt.__main__ import main

    with within(10), pytest.raises(SystemExit) as ended:
        main(["bench-training", "--algos", "sac", "--threads", threads])
    err = capsys.readouterr().err.strip().splitlines()
    assert ended.value.code == 2 and len(err) == 1 and err[0].startswith("error:") and "--threads" in err[0], err
