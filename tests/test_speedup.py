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
    for method in ("stacked", "blockdiag", "blocksparse"):
        torch.testing.assert_close(sp.run_method(w, method, latches), expected, rtol=0, atol=1e-5)
    x = torch.randn(B, H)
    torch.testing.assert_close(sp.run_method(w, "sequential", x.expand(n, B, H))[0], net.instantaneous(x),
                               rtol=0, atol=1e-5)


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
    assert sp.bound_table(data, layers=(3,)).body[0][4] in ("cache", "memory")
    assert [r["layers"] for r in sp.call_model(data, layers=(1, 3))["rows"]] == [1, 3]


def _stored(layers, stacked_s, sequential_s, read_s, call_s=5e-6, read_gbs=10.0, hidden=256):
    rows = [{"layers": n, "batch": 1, "threads": 1, "weight_bytes": n * hidden * hidden * 4, "read_s": r,
             "stacked": {"median_s": t}, "sequential": {"median_s": q}}
            for n, t, q, r in zip(layers, stacked_s, sequential_s, read_s)]
    return {"roofline": {"1": {"read_bandwidth_gbs": read_gbs, "call_s": call_s}}, "results": rows}


def test_the_call_model_is_its_formula_and_its_gain_tends_to_one_plus_c_over_r():
    """t_stacked = c + N r and t_sequential = N (c + r): the model gives back the measured ratio where the
    measurements follow it, and its cap is 1 + c / r."""
    c, r = 5e-6, 10e-6
    layers = (1, 3, 10, 100)
    data = _stored(layers, [c + n * r for n in layers], [n * (c + r) for n in layers], [n * r for n in layers],
                   call_s=c)
    model = sp.call_model(data, layers=layers)
    assert model["call_s"] == c
    for row, n in zip(model["rows"], layers):
        assert row["r_s"] == pytest.approx(r) and row["cap"] == pytest.approx(1.5)
        assert row["predicted"] == pytest.approx(n * (c + r) / (c + n * r)) == pytest.approx(row["measured"])
    assert model["rows"][0]["predicted"] == pytest.approx(1.0)  # one layer: nothing to gain
    gains = [row["predicted"] for row in model["rows"]]
    assert gains == sorted(gains) and gains[-1] < 1.5


def test_the_bound_table_says_where_the_weights_came_from():
    # 0.25 MiB at 10 GB/s takes 26 us from memory: read in 5 us it came from cache, in 25 us from memory
    data = _stored((1, 2), [10e-6, 60e-6], [10e-6, 70e-6], [5e-6, 2 * 26.2e-6])
    table = sp.bound_table(data, layers=(1, 2))
    assert [row[4] for row in table.body] == ["cache", "memory"]
    assert table.body[0][1] == "0.25" and table.body[0][6] == "2.00"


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
