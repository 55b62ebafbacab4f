"""alpha tuning: Algorithm 1's step sized to the problem converges in a handful of evaluations."""

import math

import pytest

from ulmlpv.experiments.tuning import MAX_LOG_STEP, algorithm1, algorithm1_step, model_minimum, neighbours

# J(alpha) measured on scenarios/paper.yaml (5 runs each, README): 5: 0.519, 8: 0.529, 12: 0.550,
# 20: 0.584, 35: 0.628; a smooth stand-in of that shape, quadratic in log(alpha) near its minimum.
ALPHA_STAR = 5.6


def J_paper_like(alpha: float) -> float:
    x = math.log(alpha / ALPHA_STAR)
    return 0.518 + 0.03 * x * x + 0.004 * x ** 3


class FakeEvaluator:
    """The evaluator's interface on an analytic J; counts the distinct alphas (syntheses)."""

    def __init__(self, J, bounds=(1.0, 50.0)):
        self.J, self.bounds, self.cache = J, bounds, {}

    def clamp(self, a):
        return min(max(float(round(a, 6)), self.bounds[0]), self.bounds[1])

    def prefetch(self, alphas):
        pass

    def __call__(self, a):
        a = self.clamp(a)
        self.cache.setdefault(a, {"alpha": a, "J": self.J(a)})
        return self.cache[a]


def test_newton_step_on_log_alpha_is_exact_for_a_quadratic():
    J = lambda a: (math.log(a) - math.log(7.0)) ** 2  # noqa: E731
    a, h = 5.0, 0.15 * 5.0
    assert algorithm1_step(a, J(a), a + h, J(a + h), a - h, J(a - h), None) == pytest.approx(7.0, rel=1e-9)
    # unequal neighbours (a reused evaluation on one side): still the parabola's minimum
    assert algorithm1_step(a, J(a), 1.4 * a, J(1.4 * a), a - h, J(a - h), None) == pytest.approx(7.0, rel=1e-9)


def test_step_is_bounded_and_downhill_without_curvature():
    J = lambda a: -math.log(a)  # noqa: E731  (concave in log alpha: no Newton step)
    a, h = 5.0, 0.75
    new = algorithm1_step(a, J(a), a + h, J(a + h), a - h, J(a - h), None)
    assert new > a and math.log(new / a) <= MAX_LOG_STEP + 1e-12


def test_fixed_delta_is_the_papers_eq17_with_descent():
    a, h = 5.0, 0.5
    Jp, Jm = 1.0, 3.0
    assert algorithm1_step(a, 2.0, a + h, Jp, a - h, Jm, delta_alpha=0.5) == pytest.approx(
        5.0 - 0.5 * (Jp - Jm) / (2 * h))


def test_neighbours_reuse_nearby_evaluations_only():
    a, h = 10.0, 1.5
    assert neighbours([], a, h) == (8.5, 11.5)
    # 12.5 is within 2.5 steps above (log 1.25 < 2.5 log 1.15), 30 and 5 are not
    assert neighbours([5.0, 12.5, 30.0], a, h) == (8.5, 12.5)
    assert neighbours([9.0, 8.0, 12.5], a, h) == (9.0, 12.5)  # the nearest on each side


def test_model_minimum_is_the_parabola_minimum_and_capped():
    J = lambda a: (math.log(a) - math.log(6.0)) ** 2  # noqa: E731
    pts = {a: J(a) for a in (3.0, 10.0, 17.0, 20.0)}
    assert model_minimum(pts, 10.0) == pytest.approx(6.0, rel=1e-9)
    assert model_minimum(pts, 50.0) == pytest.approx(50.0 / 3.0, rel=1e-9)  # a factor of 3 at most
    assert model_minimum(dict(list(pts.items())[:3]), 10.0) is None  # fewer than 4 points
    assert model_minimum({a: -J(a) for a in pts}, 10.0) is None  # no positive curvature


@pytest.mark.parametrize("amp", [0.0, 0.001, 0.002])
@pytest.mark.parametrize("alpha0", [2.0, 20.0, 35.0])
def test_algorithm1_within_one_percent_in_eight_syntheses_despite_scatter(alpha0, amp):
    """J of 5 runs scatters by a few 1e-3 from alpha to alpha; the fit of every evaluation rides it out."""
    Jn = lambda a: J_paper_like(a) + amp * math.sin(37.0 * a)  # noqa: E731
    ev = FakeEvaluator(Jn)
    algorithm1(ev, alpha0, None, 0.15, 10, log=lambda msg: None)
    J_best = min(Jn(a) for a in [1, 2, 3, 5, 8, 12, 20, 35])
    assert min(Jn(a) for a in list(ev.cache)[:8]) <= 1.01 * J_best


@pytest.mark.parametrize("alpha0", [2.0, 5.0, 20.0, 35.0])
def test_algorithm1_reaches_the_minimum_within_eight_syntheses(alpha0):
    ev = FakeEvaluator(J_paper_like)
    best = algorithm1(ev, alpha0, None, 0.15, 10, log=lambda msg: None)
    J_best = min(J_paper_like(a) for a in [1, 2, 3, 5, 8, 12, 20, 35])  # the grid's best
    assert J_paper_like(best) <= 1.01 * J_best
    first_eight = list(ev.cache)[:8]  # dict order = evaluation order
    assert min(J_paper_like(a) for a in first_eight) <= 1.01 * J_best
    assert len(ev.cache) <= 12


def test_paper_fixed_step_crawls():
    """The reason for 'auto': with eq. 17's unit step alpha barely moves from 20 (J is flat)."""
    ev = FakeEvaluator(J_paper_like)
    best = algorithm1(ev, 20.0, 1.0, 0.05, 3, log=lambda msg: None)
    assert best > 18.9 and len(ev.cache) <= 9  # 3 steps of at most 3 syntheses; only an FD point helped
