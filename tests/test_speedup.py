import json

import pytest
import torch

import minirt
from minirt import speedup as sp


@pytest.mark.parametrize("skip", sp.SPEEDUP_SKIPS)
@pytest.mark.parametrize("n", [1, 2, 3, 6])
def test_pipelined_methods_equal_the_pipelined_net(skip, n):
    H, B = 12, 3
    net = minirt.PipelinedMLP(H, H, hidden=H, num_layers=n, skip=skip)
    w = sp.PipelineWeights.from_net(net)
    state = {k: torch.randn_like(v) for k, v in net.initial_state(B).items()}
    out, new = net(torch.randn(B, H), state)
    latches = torch.stack([state["obs"]] + [state[f"h{j}"] for j in range(1, n)])
    expected = torch.stack([new[f"h{j}"] for j in range(1, n)] + [out])
    for method in ("stacked", "blockdiag", "blocksparse", "carried"):
        torch.testing.assert_close(sp.run_method(w, method, latches), expected, rtol=0, atol=1e-5)
    x = torch.randn(B, H)
    torch.testing.assert_close(sp.run_method(w, "sequential", x.expand(n, B, H))[0], net.instantaneous(x),
                               rtol=0, atol=1e-5)


@pytest.mark.parametrize("skip", sp.SPEEDUP_SKIPS)
def test_the_carried_tick_is_the_stacked_product_and_hands_on_the_nets_next_latches(skip):
    """``carried`` computes what ``stacked`` does, bit for bit, and its buffer's first rows are the next
    tick's latches: two carried ticks give the net's two ticks (float64)."""
    n, H, B = 4, 8, 3
    w = sp.PipelineWeights.random(n, H, skip=skip, dtype=torch.float64)
    latches = torch.randn(n, B, H, dtype=torch.float64)
    assert torch.equal(sp.run_method(w, "carried", latches), sp.run_method(w, "stacked", latches))
    net, prepared = sp.net_from_weights(w), sp.prepare(w, "carried")
    state = {k: torch.randn_like(v) for k, v in net.initial_state(B).items()}
    buffer = torch.stack([state["obs"]] + [state[f"h{j}"] for j in range(1, n)])
    with torch.no_grad():
        for _ in range(2):
            obs = torch.randn(B, H, dtype=torch.float64)
            out, state = net(obs, state)
            buffer = sp.carried_tick(w, obs, buffer[:n], prepared)
            assert torch.equal(buffer[0], obs)
            torch.testing.assert_close(buffer[1:], torch.stack([state[f"h{j}"] for j in range(1, n)] + [out]),
                                       rtol=0, atol=1e-12)


def test_benchmark_json_shape(tmp_path):
    data = sp.benchmark(layers=(1, 3), batches=(1,), threads=(1,), hidden=16, repeats=2, min_time=0.001,
                        progress=False)
    assert data["machine"]["cores"] >= 1 and "roofline" in data
    row = data["results"][1]
    assert row["layers"] == 3 and row["ideal_speedup_pct"] == 200
    for m in sp.METHODS:
        assert row[m]["median_s"] > 0
    assert "speedup_pct" in row["stacked"] and "speedup_pct" not in row["sequential"]
    sp.write_results(data, tmp_path / "x.json")
    assert json.loads((tmp_path / "x.json").read_text())["results"][0]["layers"] == 1
    assert not list(tmp_path.glob("*.tmp"))
    assert "stacked" in str(sp.summary_table(data, layers=(3,)))
    for name in sp.PAIRED_RATIOS:   # ratios of paired repeats
        assert row[name]["min"] <= row[name]["median"] <= row[name]["max"]
    assert len(row["net_tick"]["repeats_s"]) == 2
    assert sp.net_table(data, layers=(3,)).body[0][0] == "3"
    roof = data["roofline"]["1"]
    assert roof["read_bandwidth_gbs"] > 0 and roof["call_s"] > 0 and row["read_s"] > 0
    assert sp.bound_table(data, layers=(3,)).body[0][2] in ("L1", "L2", "L3", "memory", "unknown")
    assert [r["layers"] for r in sp.call_model(data, layers=(1, 3))["rows"]] == [3]   # N = 1 saves no call


def _stored(layers, stacked_s, sequential_s, read_s, call_s=5e-6, read_gbs=10.0, hidden=256, caches=None):
    rows = [{"layers": n, "batch": 1, "threads": 1, "weight_bytes": n * hidden * hidden * 4, "read_s": r,
             "stacked": {"median_s": t}, "sequential": {"median_s": q}}
            for n, t, q, r in zip(layers, stacked_s, sequential_s, read_s)]
    return {"roofline": {"1": {"read_bandwidth_gbs": read_gbs, "call_s": call_s}}, "results": rows,
            "machine": {"caches": caches if caches is not None else {"L1": 2**15, "L2": 2**19, "L3": 2**25}}}


def test_net_findings_read_the_paired_ratios_of_the_rows_with_enough_layers():
    def ratios(**medians):
        return {name: {"median": v, "min": v, "max": v} for name, v in medians.items()}

    rows = [{"layers": n, "batch": 1, "threads": 1, "net_tick": {"median_s": 1.0},
             **ratios(net_tick_over_stacked=a, net_tick_over_carried=b, carried_over_stacked=c,
                      net_pass_over_net_tick=d, net_layers_over_net_tick=e)}
            for n, a, b, c, d, e in [(1, 9.0, 9.0, 9.0, 0.5, 0.5), (3, 2.0, 1.3, 1.5, 1.7, 3.0),
                                     (10, 1.5, 1.1, 1.4, 0.9, 5.0)]]
    rows.append({"layers": 30, "batch": 64, "threads": 1, "net_tick": {"median_s": 1.0},
                 **ratios(net_tick_over_stacked=99.0)})
    found = sp.net_findings({"results": rows})
    assert found["layers"] == [3, 10] and found["most_over_stacked"] == (2.0, 3)
    assert found["most_over_carried"] == (1.3, 3) and found["carried_over_stacked"] == (1.4, 1.5)
    assert found["pass_not_slower"] == [10] and found["least_layers_gain"] == 3.0
    for row in rows:   # rows stored before carried was timed
        row.pop("net_tick_over_carried", None), row.pop("carried_over_stacked", None)
    found = sp.net_findings({"results": rows})
    assert found["most_over_carried"] is None and found["carried_over_stacked"] is None


def test_the_call_model_reads_back_c_and_r_and_its_gain_stays_below_one_plus_c_over_r():
    """Times made from t_stacked = c + N r and t_sequential = N (c + r) give back c and r, and the cap
    1 + c / r, which every gain of the model stays below."""
    c, r = 5e-6, 10e-6
    layers = (1, 3, 10, 100)
    data = _stored(layers, [c + n * r for n in layers], [n * (c + r) for n in layers], [n * r for n in layers],
                   call_s=4e-6)
    model = sp.call_model(data, layers=layers)
    assert model["call_s"] == 4e-6 and [row["layers"] for row in model["rows"]] == [3, 10, 100]
    for row in model["rows"]:
        n = row["layers"]
        assert row["c_s"] == pytest.approx(c) and row["r_s"] == pytest.approx(r)
        assert row["cap"] == pytest.approx(1.5) and row["gain"] == pytest.approx(n * (c + r) / (c + n * r))
        assert row["gain"] < row["cap"]
    assert "4.0 us" in sp.call_table(model).caption
    assert list(sp.call_table(model).body[0][1:4]) == ["1.29", "5.0", "10.0"]   # 3 (15) / (5 + 30)


def test_the_bound_table_names_the_smallest_cache_that_holds_the_weights():
    data = _stored((1, 2, 3, 200), [10e-6, 30e-6, 60e-6, 9e-3], [10e-6, 50e-6, 70e-6, 9e-3],
                   [5e-6, 8e-6, 9e-6, 5e-3])
    table = sp.bound_table(data, layers=(1, 2, 3, 200))
    assert [row[2] for row in table.body] == ["L2", "L2", "L3", "memory"]   # 0.25, 0.5 (= L2), 0.75, 50 MiB
    assert table.body[0][1] == "0.25" and table.body[0][7] == "2.00" and table.body[0][4] == "52.4"
    assert sp.fits_in(2**19, {"L2": 2**19}) == "L2" and sp.fits_in(1, {}) == "unknown"
    data["machine"] = {}
    assert [row[2] for row in sp.bound_table(data, layers=(1,)).body] == ["unknown"]


def test_cache_sizes_are_read_as_bytes_or_not_at_all():
    sizes = sp.cache_sizes()
    assert all(name in ("L1", "L2", "L3", "L4") and size > 0 for name, size in sizes.items())



def test_bad_arguments():
    with pytest.raises(ValueError, match="skip"):
        sp.PipelineWeights.random(3, 8, skip="all")
    with pytest.raises(ValueError, match="method"):
        sp.run_method(sp.PipelineWeights.random(2, 4), "magic", torch.zeros(2, 1, 4))

@pytest.mark.parametrize("skip", sp.SPEEDUP_SKIPS)
def test_at_one_layer_the_sequential_pass_is_the_pipelined_tick(skip):
    """The baseline computes each layer with the tick's own kernel, so at N = 1 the two are the
    same computation (bit for bit), and a speed-up there could only be noise."""
    w = sp.PipelineWeights.random(1, 16, skip=skip)
    latches = torch.randn(1, 4, 16)
    assert torch.equal(sp.run_method(w, "sequential", latches), sp.run_method(w, "stacked", latches))


@pytest.mark.parametrize("skip", sp.SPEEDUP_SKIPS)
@pytest.mark.parametrize("n", [1, 2, 5])
def test_the_net_the_benchmark_times_computes_what_the_kernels_compute(skip, n):
    w = sp.PipelineWeights.random(n, 8, skip=skip, dtype=torch.float64)
    net = sp.net_from_weights(w)
    assert net._stackable and net.layers[0].op.weight.dtype == torch.float64
    state = {k: torch.randn_like(v) for k, v in net.initial_state(3).items()}
    latches = torch.stack([state["obs"]] + [state[f"h{j}"] for j in range(1, n)])
    with torch.no_grad():
        out, new = net(torch.randn(3, 8, dtype=torch.float64), state)   # the stacked tick
    expected = sp.run_method(w, "stacked", latches)
    torch.testing.assert_close(torch.stack([new[f"h{j}"] for j in range(1, n)] + [out]), expected,
                               rtol=0, atol=1e-12)
    x = torch.randn(3, 8, dtype=torch.float64)
    torch.testing.assert_close(net.instantaneous(x), sp.run_method(w, "sequential", x.expand(n, 3, 8))[0],
                               rtol=0, atol=1e-12)
    with pytest.raises(ValueError, match="timed by time_method"):
        sp.run_method(w, "net_tick", latches)


def test_the_gpu_script_asks_the_benchmark_for_the_figure_1a_setting_and_refuses_without_a_gpu(tmp_path):
    """scripts/gpu_speedup.sh: its flags parse as bench-inference's; on a machine without CUDA it stops
    with one error line and writes nothing."""
    import argparse
    import os
    import re
    import shlex
    import subprocess
    import sys
    from pathlib import Path

    script = Path(__file__).resolve().parents[1] / "scripts" / "gpu_speedup.sh"
    text = script.read_text()
    line = re.search(r"-m minirt bench-inference (.*?)\"\$@\"", text.replace("\\\n", " "), re.S).group(1)
    parser = argparse.ArgumentParser()
    sp.add_arguments(parser)
    parsed = parser.parse_args(shlex.split(line.replace('"$OUTFILE"', str(tmp_path / "gpu.json"))))
    assert (parsed.device, parsed.cuda_graph, parsed.batches, parsed.layers[-1]) == ("cuda", True, [1], 100)
    assert parsed.hidden == 256
    if torch.cuda.is_available():
        pytest.skip("this machine has a GPU: the script would measure it")
    env = {**os.environ, "PYTHON": sys.executable}
    done = subprocess.run(["bash", str(script)], cwd=tmp_path, env=env, capture_output=True, text=True, timeout=120)
    assert done.returncode == 2 and done.stderr.strip().startswith("error:") and len(done.stderr.splitlines()) == 1
    assert not list(tmp_path.iterdir())
