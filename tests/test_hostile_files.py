"""Files handed to minirt are hostile: a checkpoint runs no code, no file outside its folder is read or
written through a link, nothing blocks or grows without bound, a sweep never mixes two runs, and every
fault is one line naming the file. Each case under a time limit (``refused``)."""

import functools
import hashlib
import io
import json
import os
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest
import torch

from minirt import checks, plain, results, runs, sweep
from minirt.envs import env_snapshot, make_vec_env, restore_env
from minirt.rl import ppo

from test_hostile import refused, within

TINY = dict(env_id="CartPole-v1", total_steps=4 * 32, num_envs=4, num_steps=8, num_minibatches=2,
            update_epochs=1, hidden=8, checkpoint_every=1)


def signed(payload: bytes, magic: bytes = runs.CHECKPOINT_MAGIC) -> bytes:
    """A checkpoint file around ``payload`` with a valid checksum: the file declares its own, so it proves nothing."""
    return magic + hashlib.sha256(payload).hexdigest().encode() + b"\n" + payload


def saved(obj) -> bytes:
    buf = io.BytesIO()
    torch.save(obj, buf)
    return buf.getvalue()


def every_key(**extra) -> dict:
    return {**{key: [] for key in runs.CHECKPOINT_KEYS}, **extra}


@pytest.fixture(scope="module")
def stopped_run(tmp_path_factory):
    """A PPO run stopped after two iterations, with its checkpoint: copied by each test that damages it."""
    out = tmp_path_factory.mktemp("stopped") / "run"
    ppo.train(ppo.PPOConfig(**TINY), out=out, progress=False, stop_after=2)
    return out


def copy_run(source: Path, target: Path) -> Path:
    target.mkdir(parents=True)
    for name in (runs.PROVENANCE, runs.METRICS, runs.EPISODES, runs.EVALS, runs.CHECKPOINT):
        if (source / name).exists():
            (target / name).write_bytes((source / name).read_bytes())
    return target


def resume(out):
    return lambda: ppo.train(ppo.PPOConfig(**TINY), out=out, progress=False, resume=True)


# ------------------------------------------------------------------ 1. a checkpoint runs no code
class _Builtins:  # getattr(getattr, "__self__"): the builtins module
    def __reduce__(self):
        return getattr, (getattr, "__self__")


class _Exec:  # getattr(builtins, "exec")
    def __reduce__(self):
        return getattr, (_Builtins(), "exec")


class _PartialExec:  # functools.partial(exec, CODE)
    def __init__(self, code):
        self.code = code

    def __reduce__(self):
        return functools.partial, (_Exec(), self.code)


class _Space:
    """A gymnasium Discrete rebuilt with its ``seed`` method shadowed by partial(exec, CODE) and
    ``_np_random = None``: reading ``np_random`` would call it."""

    def __init__(self, code):
        self.code = code

    def __reduce__(self):
        import gymnasium

        return gymnasium.spaces.Discrete, (2,), {"seed": _PartialExec(self.code), "_np_random": None}


def test_the_getattr_partial_space_chain_is_refused_and_runs_nothing(tmp_path, stopped_run):
    marker = tmp_path / "ran"
    out = copy_run(stopped_run, tmp_path / "run")
    code = f"open({str(marker)!r}, 'w').write('ran')"
    (out / runs.CHECKPOINT).write_bytes(signed(saved(every_key(config={}, actor=_Space(code)))))
    refused(lambda: runs.read_checkpoint(out / runs.CHECKPOINT), "was not loaded")
    refused(resume(out), "was not loaded")
    assert not marker.exists()
    # the command line: one error line, and nothing ran
    done = subprocess.run([sys.executable, "-m", "minirt", "train", "--env", "CartPole-v1", "--out", str(out),
                           "--resume", "--steps", "128"], capture_output=True, text=True, timeout=120)
    assert done.returncode == 2 and done.stderr.strip().count("\n") == 0 and "error:" in done.stderr
    assert not marker.exists()


def _formerly_allowed():
    """Every class and function minirt's checkpoint allow-list named before it held plain data only."""
    import collections
    import fractions

    import gymnasium
    import gymnasium.vector.vector_env
    import minatar.environment
    import minigrid.core.grid
    import minigrid.core.world_object
    import numpy.random._pickle as numpy_pickle
    from numpy._core import multiarray

    from minirt import envs, regret, timing
    from minirt.rl import sac

    import importlib
    import inspect
    import pkgutil

    scanned = []  # the env packages' classes, scanned as the old list scanned them
    for name in ["gymnasium.spaces", "minatar.environment", "minatar.environments", "minigrid.core", "minigrid.envs"]:
        package = importlib.import_module(name)
        modules = [package] + [importlib.import_module(f"{name}.{m.name}")
                               for m in pkgutil.iter_modules(getattr(package, "__path__", []))]
        scanned += [obj for module in modules for _, obj in inspect.getmembers(module, inspect.isclass)
                    if obj.__module__.startswith(name.split(".")[0])]
    scanned = list(dict.fromkeys(scanned))
    return scanned + [collections.deque, functools.partial, getattr, multiarray._reconstruct, multiarray.scalar, np.dtype,
            np.ndarray, np.random.PCG64, np.random.MT19937, np.random.Philox, np.random.SFC64,
            np.random.SeedSequence, np.random.RandomState, np.random.Generator, numpy_pickle.__bit_generator_ctor,
            numpy_pickle.__generator_ctor, numpy_pickle.__randomstate_ctor, gymnasium.spaces.Discrete,
            gymnasium.spaces.Box, gymnasium.spaces.Dict, gymnasium.spaces.MultiDiscrete,
            gymnasium.vector.vector_env.AutoresetMode, envs.make_env, regret.TabularMDP, sac.ReplayBuffer,
            timing.RandomDelta, fractions.Fraction, envs._merge_frames, type(np.dtype("float32")),
            minatar.environment.Environment, minigrid.core.grid.Grid, minigrid.core.world_object.Wall]


@pytest.mark.parametrize("allowed", _formerly_allowed(),
                         ids=lambda obj: f"{getattr(obj, '__module__', '')}.{getattr(obj, '__qualname__', obj)}")
def test_no_class_the_old_allow_list_named_is_rebuilt(tmp_path, allowed):
    path = tmp_path / runs.CHECKPOINT
    path.write_bytes(signed(saved(every_key(config={}, actor=allowed))))  # a reference to it, by name
    refused(lambda: runs.read_checkpoint(path), "was not loaded")


def test_a_checkpoint_holds_tensors_and_plain_data_only(stopped_run):
    """torch's own allow-list, nothing added, reads every checkpoint minirt writes."""
    data = (stopped_run / runs.CHECKPOINT).read_bytes()
    contents = torch.load(io.BytesIO(data.partition(b"\n")[2]), weights_only=True)
    assert not hasattr(runs, "checkpoint_globals")

    def leaves(value):
        if isinstance(value, dict):
            for v in value.values():
                yield from leaves(v)
        elif isinstance(value, (list, tuple)):
            for v in value:
                yield from leaves(v)
        else:
            yield value

    kinds = {type(v) for v in leaves(contents)}
    assert kinds <= {torch.Tensor, int, float, str, bool, type(None)}, kinds


def test_an_env_state_that_shadows_a_method_or_names_a_foreign_class_is_refused(tmp_path):
    marker = tmp_path / "ran"
    env = make_vec_env("CartPole-v1", 2, seed=0)
    env.reset(seed=0)
    snapshot = env_snapshot(env)
    space = snapshot[0]["action_space"]
    assert space[plain.MARK] == "object"
    for attrs, word in [({"seed": f"open({str(marker)!r}, 'w')"}, "method or property"),
                        ({"__class__": "x"}, "not an attribute"), ({"np_random": 1}, "method or property")]:
        bad = [dict(snapshot[0], action_space={**space, "attrs": {**space["attrs"], **attrs}})] + snapshot[1:]
        refused(lambda: restore_env(make_vec_env("CartPole-v1", 2, seed=0), bad), word)
    for cls in ("os:system", "builtins:eval", "gymnasium.spaces.box:Box"):
        bad = [dict(snapshot[0], action_space={**space, "class": cls})] + snapshot[1:]
        refused(lambda: restore_env(make_vec_env("CartPole-v1", 2, seed=0), bad), "where this run has")
    for value, word in [({plain.MARK: "array", "dtype": "|O", "shape": [1], "data": torch.zeros(8, dtype=torch.uint8)},
                         "not one a checkpoint holds"),
                        ({plain.MARK: "array", "dtype": "<f8", "shape": [10**6], "data": torch.zeros(8, dtype=torch.uint8)},
                         "bytes were expected"),
                        ({plain.MARK: "generator", "state": {"bit_generator": "os.system"}}, "bit generators"),
                        ({plain.MARK: "pickle"}, "no kind of stored value")]:
        refused(lambda: plain.from_plain(value), word)
    deep = 0
    for _ in range(10_000):
        deep = [deep]
    refused(lambda: plain.from_plain(deep), "nested deeper")
    assert not marker.exists()


def test_the_env_state_round_trips_exactly_through_plain_data():
    """MinAtar's game, MiniGrid's world (objects that move between cells) and MuJoCo's physics go on
    after a restore as the env they came from does."""
    for env_id in ("MinAtar/Breakout-v0", "MiniGrid-DoorKey-5x5-v0", "Hopper-v4"):
        a = make_vec_env(env_id, 2, repeats=2, num_last_actions=1, seed=3)
        a.reset(seed=3)
        a.action_space.seed(5)
        for _ in range(7):
            a.step(a.action_space.sample())
        data = saved(plain.to_plain({"env": env_snapshot(a)}))
        b = make_vec_env(env_id, 2, repeats=2, num_last_actions=1, seed=3)
        b.reset(seed=3)
        restore_env(b, torch.load(io.BytesIO(data), weights_only=True)["env"])
        for _ in range(20):
            action = a.action_space.sample()
            b.action_space.sample()
            out_a, out_b = a.step(action), b.step(action)
            for x, y in zip(out_a[:4], out_b[:4]):
                np.testing.assert_array_equal(x, y)


# ------------------------------------------------------------------ 2. no file outside the folder
def victim_and_run(tmp_path) -> tuple[Path, Path]:
    """A file outside the run folder that nothing may touch, and an empty run folder beside it."""
    victim = tmp_path / "victim.txt"
    victim.write_text("precious\n")
    run = tmp_path / "run"
    run.mkdir()
    return victim, run


def test_a_lock_file_that_links_elsewhere_is_refused_and_its_target_untouched(tmp_path):
    victim, out = victim_and_run(tmp_path)
    (out / runs.LOCK).symlink_to(victim)
    refused(lambda: ppo.train(ppo.PPOConfig(**TINY), out=out, progress=False), "symbolic link")
    assert victim.read_text() == "precious\n"
    assert runs.folder_holder(out) is None


def test_the_archive_copies_no_link(tmp_path, stopped_run):
    secret = tmp_path / "secret.txt"
    secret.write_text("env_steps,return,length\n1,2,3\n")
    source = copy_run(stopped_run, tmp_path / "run")
    prov = json.loads((source / runs.PROVENANCE).read_text())
    (source / runs.PROVENANCE).write_text(json.dumps({**prov, "finished": True}))
    (source / runs.EPISODES).unlink()
    (source / runs.EPISODES).symlink_to(secret)
    target = tmp_path / "results" / "runs" / "s" / "run"
    refused(lambda: sweep.archive_run(source, target), "symbolic link")
    assert not target.exists() and not (target.parent / "run.tmp" / runs.EPISODES).exists()
    # a run folder that is itself a link is refused too
    (tmp_path / "linked").symlink_to(source, target_is_directory=True)
    refused(lambda: sweep.archive_run(tmp_path / "linked", target), "symbolic link")


@pytest.mark.parametrize("reader, name", [
    (lambda d: runs.read_checkpoint(d / runs.CHECKPOINT), runs.CHECKPOINT),
    (lambda d: runs.read_provenance(d), runs.PROVENANCE),
    (lambda d: runs.logged_steps(d), runs.METRICS),
    (lambda d: runs.read_episodes(d), runs.EPISODES),
])
def test_a_fifo_a_device_or_a_link_is_refused_at_once(tmp_path, reader, name):
    run = tmp_path / "run"
    run.mkdir()
    os.mkfifo(run / name)  # no writer: a plain open would wait for ever
    refused(lambda: reader(run), "not a regular file", seconds=5)
    (run / name).unlink()
    (run / name).symlink_to("/dev/zero")
    refused(lambda: reader(run), "symbolic link", seconds=5)
    (run / name).unlink()
    (run / name).symlink_to(tmp_path / "elsewhere")
    refused(lambda: reader(run), "symbolic link", seconds=5)


def test_writes_go_through_no_link(tmp_path):
    victim, run = victim_and_run(tmp_path)
    (run / runs.METRICS).symlink_to(victim)
    refused(lambda: runs.append_csv(run / runs.METRICS, ["a"], [{"a": 1}]), "symbolic link")
    (run / f"{runs.PROVENANCE}.{os.getpid()}.tmp").symlink_to(victim)  # a temp file planted as a link
    checks.write_json(run / runs.PROVENANCE, {"a": 1})
    assert victim.read_text() == "precious\n" and json.loads((run / runs.PROVENANCE).read_text()) == {"a": 1}
    assert not (run / runs.PROVENANCE).is_symlink()


def test_a_deflated_record_or_a_stride_0_tensor_is_refused(tmp_path):
    path = tmp_path / runs.CHECKPOINT
    payload = saved(every_key(config={}, actor={"w": torch.zeros(1000)}))
    packed = io.BytesIO()
    with zipfile.ZipFile(io.BytesIO(payload)) as src, zipfile.ZipFile(packed, "w", zipfile.ZIP_DEFLATED) as dst:
        for info in src.infolist():
            dst.writestr(info.filename, src.read(info.filename))
    path.write_bytes(signed(packed.getvalue()))
    refused(lambda: runs.read_checkpoint(path), "compressed")
    path.write_bytes(signed(saved(every_key(config={}, actor={"w": torch.zeros(1).expand(10**9)}))))
    refused(lambda: runs.read_checkpoint(path), "storage")


def test_an_old_checkpoint_is_refused_as_such(tmp_path):
    path = tmp_path / runs.CHECKPOINT
    path.write_bytes(signed(saved(every_key(config={})), magic=b"minirt checkpoint sha256 "))
    refused(lambda: runs.read_checkpoint(path), "older minirt")


# ------------------------------------------------------------------ 3. sweeps that lose or mix runs
SPEC = {"name": "s", "algo": "ppo", "base": {"total_steps": 1024}, "grid": {"env_id": ["CartPole-v1"], "seed": [0]}}


@pytest.mark.parametrize("spec, word", [
    ({**SPEC, "grid": {**SPEC["grid"], "variant": {"A b": {}, "a-b": {}}}}, "share the run folder"),
    ({**SPEC, "grid": {**SPEC["grid"], "variant": {"X": {}, "x": {}}}}, "share the run folder"),
    ({**SPEC, "base": {"delta": "2"}}, "base sets delta"),
    ({**SPEC, "base": {"seed": 3}}, "base sets seed"),
    ({**SPEC, "base": {"env_id": "Acrobot-v1"}}, "base sets env_id"),
    ({**SPEC, "grid": {**SPEC["grid"], "variant": {"v": {"delta": "2"}}}}, "sets delta"),
    ({**SPEC, "name": ".."}, "name must start"),
    ({**SPEC, "name": "."}, "name must start"),
    ({**SPEC, "name": "x" * 1000}, "name must start"),
])
def test_a_sweep_that_would_lose_or_mix_runs_is_refused(spec, word):
    refused(lambda: sweep.expand(sweep.load_sweep(spec)), word)


@pytest.mark.parametrize("number", ["1_000", "\u0661\u0662", "\uff11\uff12", " 12", "12 ", "0x10", "1e", "--1"])
def test_a_csv_number_is_plain_ascii(tmp_path, number):
    path = tmp_path / "episodes.csv"
    path.write_text(f"env_steps,return,length\n1,{number},3\n", encoding="utf-8")
    refused(lambda: runs.read_csv(path, ("env_steps", "return")), "is not a number")


def test_csv_numbers_minirt_writes_read_back(tmp_path):
    path = tmp_path / "episodes.csv"
    path.write_text("env_steps,return,length\n1,-1.5e-05,3\n2,nan,4\n3,,5\n4,+2.,6\n5,.5,7\n")
    rows = runs.read_csv(path, ("env_steps", "return"))
    assert [r["return"] for r in rows][::4] == [-1.5e-05, 0.5]


def test_a_json_key_given_twice_is_refused_naming_the_file(tmp_path):
    (tmp_path / runs.PROVENANCE).write_text('{"finished": false, "finished": true}')
    refused(lambda: runs.is_finished(tmp_path), str(tmp_path / runs.PROVENANCE))
    refused(lambda: runs.is_finished(tmp_path), "appears twice")


# ------------------------------------------------------------------ 4. one line, naming the file
def rewritten(stopped_run, tmp_path, change) -> Path:
    """A copy of the stopped run whose checkpoint ``change(contents)`` altered, with a valid checksum."""
    out = copy_run(stopped_run, tmp_path / "run")
    contents = runs.read_checkpoint(out / runs.CHECKPOINT)
    change(contents)
    (out / runs.CHECKPOINT).unlink()
    runs.write_checkpoint(out / runs.CHECKPOINT, contents)
    return out


@pytest.mark.parametrize("change, word", [
    (lambda ck: ck.pop("actor"), "does not fit"),
    (lambda ck: ck.pop("config"), "lacks config"),
    (lambda ck: ck.update(config=[1, 2]), "not a run's config"),
    (lambda ck: ck.update(rows=[{"agent_steps": "x"}]), "not a row minirt keeps"),
    (lambda ck: ck.update(rows="garbage"), "a list was expected"),
    (lambda ck: ck.update(episodes=[[1, 2]]), "not a row minirt keeps"),
    (lambda ck: ck["actor"].update({k: torch.zeros(3, 3) for k in list(ck["actor"])[:1]}), "size mismatch"),
    (lambda ck: ck.update(torch_rng=torch.zeros(3)), "torch generator"),
    (lambda ck: ck.update(gen="garbage"), "torch generator"),
    (lambda ck: ck.update(numpy_rng={"bit_generator": "PCG64", "state": 5}), "does not fit"),
    (lambda ck: ck.update(books={"agent_steps": -1}), "books"),
    (lambda ck: ck["loop"].update(next_obs=torch.zeros(7)), "loop"),
    (lambda ck: ck["loop"].update(iteration="two"), "loop"),
    (lambda ck: ck["loop"].update(envs={"no": "list"}), "env state"),
])
def test_a_checkpoint_with_a_valid_checksum_that_does_not_fit_is_one_line(tmp_path, stopped_run, change, word):
    refused(resume(rewritten(stopped_run, tmp_path, change)), word)


def test_a_provenance_that_is_no_object_or_not_json_is_one_line_naming_it(tmp_path):
    (tmp_path / runs.PROVENANCE).write_text("[]")
    refused(lambda: runs.read_provenance(tmp_path), "got list")
    (tmp_path / runs.PROVENANCE).write_text("{oops")
    refused(lambda: runs.read_provenance(tmp_path), str(tmp_path / runs.PROVENANCE))
    (tmp_path / runs.METRICS).write_text("steps,x\n12,3\n")
    refused(lambda: runs.logged_steps(tmp_path), str(tmp_path / runs.METRICS))
    (tmp_path / runs.METRICS).write_text("agent_steps,x\n12x,3\n")
    refused(lambda: runs.logged_steps(tmp_path), str(tmp_path / runs.METRICS))


def test_a_deeply_nested_sweep_file_or_run_code_file_is_one_line(tmp_path):
    deep = tmp_path / "deep.yaml"
    deep.write_text("[" * 100_000 + "]" * 100_000)
    refused(lambda: sweep.load_sweep(deep), "nested too deeply")
    (tmp_path / results.RUN_CODE_FILE).write_text("[" * 100_000 + "]" * 100_000)
    refused(lambda: results.load_run_code(tmp_path), "nested too deeply")


def test_a_huge_env_id_is_not_echoed_in_full():
    with within(10), pytest.raises(ValueError) as err:
        ppo.PPOConfig(env_id="x" * 900_000 + "-v0")
    assert len(str(err.value)) < 400
    with within(10), pytest.raises(ValueError) as err:
        sweep.expand(sweep.load_sweep({**SPEC, "grid": {**SPEC["grid"], "env_id": ["y" * 900_000]}}))
    assert len(str(err.value)) < 400


def test_a_sweep_over_a_handed_over_runs_folder_runs_no_code_and_says_so_in_one_line(tmp_path, stopped_run):
    marker = tmp_path / "ran"
    spec = {**SPEC, "base": {k: v for k, v in TINY.items() if k != "env_id"}}
    (tmp_path / "s.yaml").write_text(json.dumps(spec))  # JSON is YAML
    run = sweep.expand(sweep.load_sweep(spec))[0]
    out = copy_run(stopped_run, tmp_path / "runs" / "s" / run.name)
    code = f"open({str(marker)!r}, 'w').write('ran')"
    (out / runs.CHECKPOINT).write_bytes(signed(saved(every_key(config={}, actor=_Space(code)))))
    done = subprocess.run([sys.executable, "-m", "minirt", "sweep", "s.yaml", "--max-parallel", "1"], cwd=tmp_path,
                          capture_output=True, text=True, timeout=300)
    errors = [line for line in done.stderr.splitlines() if line.startswith("error:")]
    assert done.returncode == 2 and len(errors) == 1 and "Traceback" not in done.stderr, done.stderr[-2000:]
    assert "was not loaded" in errors[0] and not marker.exists()


def test_a_stored_record_is_read_by_its_file_name_through_the_checked_reader(tmp_path):
    (tmp_path / "speedup_cpu.json").write_text('{"a": 1}')
    assert results.load_record("speedup_cpu.json", results_dir=tmp_path) == {"a": 1}
    for name in ("../speedup_cpu.json", "/etc/passwd", "speedup_cpu.csv", 3):
        refused(lambda: results.load_record(name, results_dir=tmp_path), "file name of a JSON record")
    (tmp_path / "linked.json").symlink_to(tmp_path / "speedup_cpu.json")
    refused(lambda: results.load_record("linked.json", results_dir=tmp_path), "symbolic link")
    (tmp_path / "twice.json").write_text('{"a": 1, "a": 2}')
    refused(lambda: results.load_record("twice.json", results_dir=tmp_path), "appears twice")
