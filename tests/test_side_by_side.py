"""``bench-training --public-code``: the commands it gives each code, the measurement of a child process, the
paired ratios and the verdicts, without the public code (fake children stand in for both codes)."""
import sys

import pytest

from minirt import bench, compare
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

    from minirt.__main__ import add_train_arguments
    from minirt.rl import algorithm

    algo = value(command, "--algo")
    parser = argparse.ArgumentParser()
    add_train_arguments(parser, algo)
    args = parser.parse_args(command[command.index("train") + 1:])
    config_cls = algorithm(algo).Config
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


def _row(case, speed, cpu, target=3.0, matched_size=False):
    """A side-by-side row whose repeats give these paired ratios (the public code at 100 steps/s and
    0.01 CPU-s per step)."""
    return {"case": case, "target": target, "matched_size": matched_size, "minirt_peak_mb": 1.0,
            "public_peak_mb": 2.0, "repeats": {
                "public": [{"steps_per_s": 100.0, "cpu_s_per_step": 0.01} for _ in speed],
                "minirt": [{"steps_per_s": 100.0 * a, "cpu_s_per_step": 0.01 / b} for a, b in zip(speed, cpu)]}}


def test_the_verdicts_are_one_stated_test_holm_corrected_over_the_cases():
    """Far above the target on both measures: met; far below on either: not met; every repeat on one
    side but too few or too spread to tell: undecided. The family is every case read together."""
    rows = [_row("ppo-pipelined", [3.5, 3.6, 3.55], [3.5, 3.52, 3.6]),
            _row("sac-pipelined", [1.6, 1.62, 1.61], [4.0, 4.1, 4.05]),
            _row("ppo-plain", [1.55, 2.5, 1.51], [1.6, 2.4, 1.52], target=1.5),
            _row("sac-plain", [2.9, 2.95], [2.0, 2.05])]
    found = bench.target_verdicts(rows)
    assert [v["verdict"] for v in found] == ["met", "not met", "undecided", "undecided"]
    assert found[1]["speed"][2] == "below" and found[1]["cpu"][2] == "above"
    p_values = [v[m][0] for v in found for m in ("speed", "cpu")]
    assert [v[m][1] for v in found for m in ("speed", "cpu")] == pytest.approx(compare.holm(p_values))
    alone = bench.target_verdicts(rows[:1])[0]["speed"]
    assert alone[0] == found[0]["speed"][0] and alone[1] <= found[0]["speed"][1]   # a family of 2, not 8
    with pytest.raises(ValueError, match="at least 2 paired repeats"):
        bench.target_verdicts([_row("ppo-plain", [2.0], [2.0])])
    with pytest.raises(ValueError, match="positive"):
        bench.target_verdicts([_row("ppo-plain", [2.0, 0.0], [2.0, 2.0])])


def test_the_summary_names_each_verdict_and_the_heavier_cases():
    rows = [_row("ppo-pipelined", [3.5, 3.6, 3.55], [3.5, 3.52, 3.6]),
            _row("ppo-pipelined", [1.0, 1.02, 1.01], [1.0, 1.01, 1.02], matched_size=True)]
    for r in rows:
        r.update(steps=[10, 20], minirt_steps_per_s=1.0, public_steps_per_s=1.0,
                 speed_ratio={"median": 1.0, "min": 1.0, "max": 1.0}, cpu_ratio={"median": 1.0, "min": 1.0, "max": 1.0})
    rows[1]["minirt_peak_mb"] = 3.0
    records = [{"results": [row], "machine": {"cpu": "a CPU", "cores": 2}, "minirt_commit": "a" * 40} for row in rows]
    reports, lines = bench.side_by_side_summary(records)
    assert [table.body[0][6] for _, table in reports] == ["3x: met", "3x: not met"]
    assert lines == ["target met: ppo-pipelined", "target not met: ppo-pipelined (matched size)",
                     "target undecided: none", "more peak memory than the public code: ppo-pipelined (matched size)"]
    with pytest.raises(ValueError, match="family must hold"):
        bench.side_by_side_report(records[0], family=records[1]["results"])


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
    assert row["verdict"] == bench.target_verdicts(rows)[0]["verdict"]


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
