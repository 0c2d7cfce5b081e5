"""The hidden tests of assignment 3 (learning_under_delay), read by ``make assignments``
(scripts/grading.py says how). Never handed out.

Question 2's answers depend on the CPU's kernels (a training run), so the reference's values for it
are recomputed when grading starts on a machine other than the one that built the autograder
(``machine``). Questions 3 and 5 are
graded on values of the grader's choosing (``given``), not on the student's training runs, so that
a run's noise cannot cost points there."""

VALUES = 'values = {"vanilla": [0.6705, 0.7215, 0.69475], "skip": [0.858, 0.80125, 0.877]}\n'

QUESTIONS = {
    "q1": dict(
        setup="import dataclasses",
        parts=[
            dict(points=1, what="make_config for the vanilla actor, on seeds you have not seen",
                 probe="[dataclasses.asdict(make_config('none', seed)) for seed in (0, 4, 17)]"),
            dict(points=1, what="make_config for the skip-connected actor, on seeds you have not seen",
                 probe="[dataclasses.asdict(make_config('proj-to-action', seed)) for seed in (0, 4, 17)]"),
        ]),
    "q2": dict(
        uses=["q1"],
        setup="import dataclasses",
        parts=[
            dict(points=2, what="greedy_value: the final greedy return per env step of a (short) run you have not seen",
                 machine=True, tol=1e-9,
                 probe="greedy_value(dataclasses.replace(make_config('proj-to-action', 5), total_steps=2048))"),
            dict(points=1, what="values: the greedy value of each seed, per variant", machine=True, tol=1e-9,
                 probe="values"),
        ]),
    "q3": dict(
        given=VALUES,
        setup="""
import random
_rng = random.Random(9)
SAMPLES = [[_rng.uniform(-5, 5) for _ in range(_rng.randint(2, 9))] for _ in range(20)]
def _identical():
    rerun_cells(values={"vanilla": [0.5, 0.5, 0.5], "skip": [0.5, 0.5, 0.5]})  # exact: scipy gives NaN
    return verdict
""",
        parts=[
            dict(points=1, what="mean_and_se's mean, on samples you have not seen", tol=1e-9,
                 probe="[mean_and_se(xs)[0] for xs in SAMPLES]"),
            dict(points=1, what="mean_and_se's standard error (n - 1 in the denominator), on samples you have not seen",
                 tol=1e-9, probe="[mean_and_se(xs)[1] for xs in SAMPLES]"),
            dict(points=0.5, what="p_value: Welch's two-sided p-value, on values you have not seen", tol=1e-6,
                 probe="p_value"),
            dict(points=0.5, what="verdict, also when both variants gave the same values (p is NaN then)",
                 probe="[verdict, _identical()]"),
        ]),
    "q4": dict(
        parts=[
            dict(points=1, what="exact_best of the vanilla actor", tol=1e-9, probe="exact_best['vanilla']"),
            dict(points=1, what="exact_best of the skip-connected actor", tol=1e-9, probe="exact_best['skip']"),
        ]),
    "q5": dict(
        given=VALUES,
        uses=["q3", "q4"],
        setup="""
def _plotted():
    ys = []
    for ax in fig.axes:
        for line in ax.get_lines():
            ys += [float(y) for y in line.get_ydata()]
        for collection in ax.collections:
            ys += [float(y) for _, y in collection.get_offsets()]
            for segment in getattr(collection, "get_segments", lambda: [])():
                ys += [float(y) for _, y in segment]
    return ys
def _labelled():
    return bool(fig.axes) and all(bool(ax.get_xlabel()) and bool(ax.get_ylabel()) for ax in fig.axes) and any(
        ax.get_legend() is not None for ax in fig.axes)
""",
        parts=[
            dict(points=0.5, compare="contains", tol=1e-9,
                 what="fig plots each seed's value, each mean with its standard error and each exact best value",
                 probe="sorted(set(_plotted()))"),
            dict(points=0.5, compare="true", what="fig labels both axes and has a legend", probe="_labelled()"),
        ]),
}
