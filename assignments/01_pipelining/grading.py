"""The hidden tests of assignment 1 (pipelining), read by ``make assignments`` (scripts/grading.py says
how): each question's parts, their points, the probe whose value is compared with the reference
solution's, and what the student is told of a part that missed (``what``). Never handed out.

``pure``: the question's cells run in a Python without minirt, numpy or torch (the question says
*predict*). ``setup`` runs after the student's cells, before the probes."""

QUESTIONS = {
    "q1": dict(
        pure=True,
        setup="""
import random
_rng = random.Random(2024)
_sizes = [(n, d) for n in range(1, 13) for d in range(1, 7)]
VANILLA = _rng.sample(_sizes, 12)
SKIPS = [(n, d, s) for n, d in _rng.sample(_sizes, 12) for s in ("proj-from-obs", "proj-to-action", "all")]
""",
        parts=[
            dict(points=1, what="the lag of the vanilla network (skip='none'), on N and δ you have not seen",
                 probe="[predicted_lags(n, d, 'none') for n, d in VANILLA]"),
            dict(points=2, what="the lags with each skip connection, on N and δ you have not seen",
                 probe="[predicted_lags(n, d, s) for n, d, s in SKIPS]"),
        ]),
    "q2": dict(
        pure=True,
        setup="""
import random
_rng = random.Random(7)
_sizes = [(n, d) for n in range(1, 13) for d in range(1, 7)]
VANILLA = _rng.sample(_sizes, 12)
SKIPS = [(n, d, s) for n, d in _rng.sample(_sizes, 12) for s in ("proj-from-obs", "proj-to-action", "all")]
""",
        parts=[
            dict(points=1, what="the depths of the vanilla network, on N and δ you have not seen",
                 probe="[predicted_depths(n, d, 'none') for n, d in VANILLA]"),
            dict(points=2, what="the depths with each skip connection, on N and δ you have not seen",
                 probe="[predicted_depths(n, d, s) for n, d, s in SKIPS]"),
        ]),
    "q3": dict(
        setup="""
def _facts(obs_dim, act_dim, num_layers, skip):
    net = build_actor(obs_dim, act_dim, num_layers, skip)
    out, _ = net(torch.zeros(7, obs_dim), net.initial_state(7))
    audited = minirt.audit(net, delta=3)
    return {"class": type(net).__module__ + "." + type(net).__qualname__,
            "parameter shapes": [list(p.shape) for p in net.parameters()],
            "output shape": list(out.shape), "audit": [audited.ok, sorted(audited.paths)]}
CASES = [(5, 3, 2, "none"), (3, 4, 4, "proj-from-obs"), (6, 2, 3, "all"), (2, 5, 5, "proj-to-action")]
""",
        parts=[
            dict(points=1, what="build_actor: a minirt.PipelinedMLP of 32 hidden units per layer with the given "
                                "layers, skip and output size",
                 probe="[_facts(*case) for case in CASES]"),
            dict(points=1, what="report: the audit of actor at δ = 2",
                 probe="[report.delta, report.ok, sorted(report.paths)]"),
        ]),
    "q4": dict(
        setup="""
_seen = {}
def _leak(num_layers):
    if num_layers not in _seen:
        net = SubtleLeak(3, 2, hidden=8, num_layers=num_layers)
        audited = minirt.audit(net, raise_on_failure=False)
        try:
            minirt.audit(net)
            raised = False
        except minirt.DelayConstraintError:
            raised = True
        _seen[num_layers] = {"lag 0": 0 in audited.paths, "two layers at lag 1": 2 in audited.paths.get(1, ()),
                             "violation": (1, 2) in audited.violations, "raises": raised}
    return _seen[num_layers]
""",
        parts=[
            dict(points=2, what="SubtleLeak: s_(t-1) reaches the action through two layers, s_t never does",
                 probe="[[_leak(n)['lag 0'], _leak(n)['two layers at lag 1']] for n in (2, 3, 5)]"),
            dict(points=1, what="the audit reports that path as a violation and raises, and leak_report is the "
                                "failing audit of leak",
                 probe="[[_leak(n)['violation'], _leak(n)['raises']] for n in (2, 3, 5)] + "
                       "[[leak_report.ok, (1, 2) in leak_report.violations]]"),
        ]),
}
