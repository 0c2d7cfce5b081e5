"""The hidden tests of assignment 2 (delay_regret), read by ``make assignments`` (scripts/grading.py says
how). Never handed out. Question 3 builds on question 1 through the *reference* windy ring
(``uses``), so a wrong question 1 costs question 1 only."""

QUESTIONS = {
    "q1": dict(
        setup="""
import random
_rng = random.Random(11)
CASES = [(_rng.randint(3, 9), round(_rng.uniform(0.05, 0.95), 3)) for _ in range(12)]
""",
        parts=[
            dict(points=2, what="windy_ring's P, on rings you have not seen (3 to 9 cells)", tol=1e-12,
                 probe="[windy_ring(n, w).P for n, w in CASES]"),
            dict(points=1, what="windy_ring's R, on rings you have not seen", tol=1e-12,
                 probe="[windy_ring(n, w).R for n, w in CASES]"),
        ]),
    "q2": dict(
        pure=True,
        setup="""
import random
_rng = random.Random(5)
SMALL = [(_rng.randint(3, 9), round(_rng.uniform(0.01, 0.99), 3)) for _ in range(20)]
LARGE = [(10**9 + _rng.randint(0, 10**6), round(_rng.uniform(0.01, 0.99), 3)) for _ in range(5)]
""",
        parts=[
            dict(points=1, what="windy_p_minimax on rings of 3 to 9 cells you have not seen", tol=1e-9,
                 probe="[windy_p_minimax(n, w) for n, w in SMALL]"),
            dict(points=1, what="windy_p_minimax on rings of a billion cells (a closed form answers at once)",
                 tol=1e-9, probe="[windy_p_minimax(n, w) for n, w in LARGE]"),
        ]),
    "q3": dict(
        uses=["q1"],
        setup="CASES = [(3, 0.4), (4, 0.15), (6, 0.7)]",
        parts=[
            dict(points=1, what="regret_by_delay with augment_actions=True, on rings you have not seen", tol=1e-6,
                 probe="[regret_by_delay(windy_ring(n, w), 2, augment_actions=True) for n, w in CASES]"),
            dict(points=1, what="regret_by_delay with augment_actions=False, on rings you have not seen", tol=1e-6,
                 probe="[regret_by_delay(windy_ring(n, w), 2, augment_actions=False) for n, w in CASES]"),
            dict(points=1, what="with_actions and state_only for ring", tol=1e-6,
                 probe="[with_actions, state_only]"),
        ]),
    "q4": dict(
        pure=True,
        setup="""
import random
_rng = random.Random(3)
CASES = [(_rng.randint(2, 50), _rng.randint(2, 9), _rng.randint(0, 8)) for _ in range(20)]
""",
        parts=[
            dict(points=1, what="augmented_states on sizes you have not seen",
                 probe="[augmented_states(s, a, d) for s, a, d in CASES]"),
            dict(points=1, what="max_delay_1e6", probe="max_delay_1e6"),
        ]),
}
