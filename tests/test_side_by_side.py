"""``bench-training --public-code``: the commands it gives each code, the measurement of a child process, the
paired ratios and the verdicts, without the public code (fake children stand in for both codes)."""
import sys

import pytest

from minirt import bench
from minirt.paper import PUBLIC_CODE_PPO


def commands(case, matched_size=False):
    return bench.side_by_side_commands(case, 2048, "/code", "/py", "/out", matched_size)


def value(command, flag, count=1):
    i = command.index(flag)
    return command[i + 1:i + 1 + count] if count > 1 else command[i + 1]


@pytest.mark.parametrize("case", bench.SIDE_BY_SIDE_CASES)
def test_both_codes_run_the_same_case(case):
    public, ours = commands(case)
    assert public[:3] == ["/py", "-c", bench.PUBLIC_CODE_LAUNCHER]
    assert public[3] == f"/code/train_{case[:3]}.py" and value(public, "--total-timesteps") == "2048"
    assert value(ours, "--steps") == "2048" and value(ours, "--threads") == "1" and value(ours, "--out") == "/out"
    assert "--no-eval-model" in public and "--no-save-model" in public and value(ours, "--eval-episodes") == "0"
    assert value(public, "--env-id") == value(ours, "--env")
    pipelined = case.endswith("pipelined")
    assert value(ours, "--agent") == ("pipelined" if pipelined else "instantaneous")
    if case.startswith("ppo"):
        assert value(ours, "--num-minibatches") == "1"  # the public PPO: one full-batch step per epoch
        if pipelined:
            assert value(public, "--agent") == "ActorSlowSkipResPPO" and "--add-last-action" in public
            assert value(ours, "--skip") == "proj-to-action-res" and value(ours, "--last-actions-input") == "actor"
        else:
            assert value(public, "--agent") == "AgentSeparateActorCritic"
            assert value(ours, "--channels", 3) == ["16", "32", "32"]
    else:
        assert value(public, "--learning-starts") == value(ours, "--learning-starts") == "1000"
        if pipelined:
            assert value(public, "--agent") == "ActorSlowConcat" and value(public, "--trainer") == "delayed"
            assert value(ours, "--skip") == "proj-from-obs"
        else:
            assert value(public, "--agent") == "Actor" and "--skip" not in ours
    with pytest.raises(ValueError, match="case must be one of"):
        bench.side_by_side_commands("ppo-lstm", 1, "/code", "/py", "/out")


def _config_of(command):
    """The config minirt's command line makes (its own parser)."""
    import argparse
    import dataclasses

    from minirt.__main__ import CONFIGS, add_train_arguments
    from minirt.rl import ppo

    algo = value(command, "--algo")
    parser = argparse.ArgumentParser()
    add_train_arguments(parser, algo)
    args = parser.parse_args(command[command.index("train") + 1:])
    config_cls = ppo.PPOConfig if CONFIGS[algo] is ppo else CONFIGS[algo].SACConfig
    values = {f.name: getattr(args, f.name) for f in dataclasses.fields(config_cls)}
    return config_cls(**{k: tuple(v) if isinstance(v, list) else v for k, v in values.items()})


def test_the_matched_size_actor_is_within_one_percent_of_the_public_one():
    from minirt.rl import ppo

    def actor_parameters(matched):
        cfg = _config_of(commands("ppo-pipelined", matched)[1])
        agent = ppo.make_agent(cfg)[0]
        return sum(p.numel() for p in agent.actor.parameters())

    public = PUBLIC_CODE_PPO["actor_parameters"]
    assert abs(actor_parameters(True) / public - 1) < 0.01
    assert actor_parameters(False) < public / 2   # the default set-up: a smaller actor than the public one
    plain = _config_of(commands("ppo-plain")[1])
    obs_space = ppo.make_agent(plain)[3]
    critic = ppo.make_net(plain, obs_space, 1, actor=False)
    assert sum(p.numel() for p in critic.parameters()) == PUBLIC_CODE_PPO["critic_parameters"]


def test_a_child_is_measured_by_its_own_usage():
    busy = ("import time\nx = bytearray(60 * 2**20)\nt = time.process_time()\n"
            "while time.process_time() - t < 0.3:\n    pass")
    got = bench.run_child([sys.executable, "-c", busy], cwd=".")
    assert got["cpu_s"] >= 0.3 and got["wall_s"] >= 0.3 and got["peak_bytes"] >= 60 * 2**20
    with pytest.raises(RuntimeError, match="exited with 3:\nboom"):
        bench.run_child([sys.executable, "-c", "print('boom'); raise SystemExit(3)"], cwd=".")
    with pytest.raises(RuntimeError, match="exited with -9"):
        bench.run_child([sys.executable, "-c", "import time; time.sleep(30)"], cwd=".", timeout=0.5)


def test_the_verdict_rule():
    assert bench.target_verdict([3.1, 3.5], 3) == "met"
    assert bench.target_verdict([2.9, 1.0], 3) == "not met"
    assert bench.target_verdict([2.9, 3.0], 3) == "undecided"


def test_the_rates_leave_out_start_up_and_the_ratios_pair_the_repeats(monkeypatch):
    """Fake children that spend CPU time per step (the public one twice minirt's) after a start-up of their
    own: the CPU ratio comes out near 2 whatever the start-up, and the record reads as a table."""
    def fake(case, steps, public_code, public_python, out, matched_size=False):
        def child(per_step, start):
            return [sys.executable, "-c", f"import time\nt = time.process_time()\nwhile time.process_time() - t < "
                    f"{start} + {steps} * {per_step}:\n    pass"]
        return child(0.002, 0.2), child(0.001, 0.05)

    monkeypatch.setattr(bench, "side_by_side_commands", fake)
    rows = bench.side_by_side("/code", "/py", cases=("ppo-plain",), repeats=2, steps={"ppo": (50, 250)},
                              progress=False)
    (row,) = rows
    assert 1.6 < row["cpu_ratio"]["median"] < 2.5 and row["speed_ratio"]["min"] <= row["speed_ratio"]["median"]
    assert len(row["repeats"]["minirt"]) == len(row["repeats"]["public"]) == 2
    assert row["public_cpu_s_per_step"] == pytest.approx(0.002, rel=0.25)
    record = {"results": rows, "machine": {"cpu": "a CPU", "cores": 2}, "minirt_commit": "abcdef0" * 6,
              "public_code_commit": "4f685ed" * 6, "public_python_versions": {"python": "3.11"}}
    lines, table = bench.side_by_side_report(record)
    assert all(len(line) <= 80 for line in lines) and "2 repeats" in " ".join(lines) and len(lines) <= 3
    assert table.body[0][0] == "ppo-plain" and table.body[0][6] == f"1.5x: {row['verdict']}"


def test_the_command_refuses_what_is_not_the_public_code_in_one_line(tmp_path, capsys):
    from minirt.__main__ import main

    (tmp_path / "train_ppo.py").write_text("")
    for flags, word in (([], "--public-code must be"), (["--public-code", str(tmp_path)], "--public-code must be"),
                        (["--public-code", str(tmp_path.parent)], "--public-code must be")):
        with pytest.raises(SystemExit) as ended:
            main(["bench-training", "--public-python", sys.executable, *flags])
        err = capsys.readouterr().err.strip().splitlines()
        assert ended.value.code == 2 and len(err) == 1 and word in err[0], err
    (tmp_path / "train_sac.py").write_text("")
    with pytest.raises(SystemExit) as ended:
        main(["bench-training", "--public-code", str(tmp_path), "--public-python", str(tmp_path / "train_sac.py")])
    err = capsys.readouterr().err.strip().splitlines()
    assert ended.value.code == 2 and len(err) == 1 and "--public-python must be" in err[0], err


@pytest.mark.parametrize("flags, word", [
    (["--matched-size"], "--cases and --matched-size choose what --public-code measures"),
    (["--cases", "sac-plain"], "--cases and --matched-size choose what --public-code measures"),
    (["--public-code", ".", "--public-python", sys.executable, "--ppo-steps", "2048"], "--ppo-steps do not apply"),
    (["--public-code", ".", "--public-python", sys.executable, "--anatomy", "--threads", "2"],
     "--threads, --anatomy do not apply"),
])
def test_flags_of_the_other_mode_are_refused_not_ignored(flags, word, capsys):
    from minirt.__main__ import main

    with pytest.raises(SystemExit) as ended:
        main(["bench-training", *flags])
    err = capsys.readouterr().err.strip().splitlines()
    assert ended.value.code == 2 and len(err) == 1 and word in err[0], err
