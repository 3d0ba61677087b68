"""The logistic ERM function and its dilogarithm against independent computations."""

import math
from fractions import Fraction

import casadi as ca
import numpy as np
import pytest
from support.numerics import assert_gradient_matches_central_differences

from erm_planner.optimization.distributions import DISTRIBUTIONS, get_distribution
from erm_planner.optimization.distributions.logistic import (SCALE_PER_SIGMA, dilog_neg,
                                                            logistic_erm,
                                                            logistic_erm_numeric)


def dilog_neg_exact(u: Fraction, terms: int = 200) -> float:
    """Li2(-u) = sum_k (-u)^k / k^2 in exact rationals (u <= 1/2: the tail after 200
    terms is below 2^-200)."""
    return float(sum((-u) ** k / Fraction(k * k) for k in range(1, terms + 1)))


@pytest.mark.heavy
def test_dilogarithm_matches_its_power_series_and_known_values():
    for u in [Fraction(0), Fraction(1, 10 ** 12), Fraction(1, 1000), Fraction(1, 10),
              Fraction(1, 4), Fraction(1, 3), Fraction(1, 2)]:
        exact = dilog_neg_exact(u)
        assert abs(float(dilog_neg(float(u))) - exact) <= 4e-16 * abs(exact), u
    # Li2(-1) = -pi^2/12; for u in (1/2, 1] the Landen-type identity
    # Li2(-u) = -Li2(u/(1+u)) - log(1+u)^2/2, whose argument u/(1+u) <= 1/2 takes the
    # positive power series (exact rationals again)
    assert abs(float(dilog_neg(1.0)) + math.pi ** 2 / 12) <= 4e-16
    for u in (0.6, 0.75, 0.9, 0.99, 1.0):
        v = Fraction(u) / (1 + Fraction(u))
        positive = float(sum(v ** k / Fraction(k * k) for k in range(1, 200)))
        exact = -positive - math.log1p(u) ** 2 / 2
        assert abs(float(dilog_neg(u)) - exact) <= 4e-16 * abs(exact), u


def test_registered_with_sigma_as_standard_deviation():
    assert "logistic" in DISTRIBUTIONS and "gaussian" in DISTRIBUTIONS
    samples = get_distribution("logistic").sample(np.random.default_rng(1), 0.3, 0.2,
                                                  400_000)
    # mean and standard deviation of the draws: the law's (m, sigma) to 4 standard errors
    assert abs(samples.mean() - 0.3) <= 4 * 0.2 / math.sqrt(samples.size)
    assert abs(samples.std() - 0.2) <= 0.002


def quadrature(z, mean, sigma, n=400_001):
    """E[min(z, F)^2] by the trapezoidal rule over the logistic density on +-60 scales
    (independent of the closed form: no dilogarithm)."""
    s = SCALE_PER_SIGMA * sigma
    x = np.linspace(-60.0, 60.0, n)
    density = np.exp(-np.abs(x)) / (1.0 + np.exp(-np.abs(x))) ** 2
    values = np.minimum(z, mean + s * x) ** 2 * density
    return float(np.sum((values[1:] + values[:-1]) * 0.5 * np.diff(x)))


@pytest.mark.heavy
def test_matches_quadrature_on_a_grid():
    worst = 0.0
    for z in (-2.0, -0.5, 0.0, 0.3, 1.2, 5.0):
        for mean in (-3.0, -0.4, 0.0, 0.5, 2.0):
            for sigma in (0.01, 0.05, 0.3, 1.0, 4.0):
                value = float(logistic_erm_numeric(z, mean, sigma)[0])
                ref = quadrature(z, mean, sigma)
                scale = max(z ** 2, mean ** 2 + sigma ** 2)
                worst = max(worst, abs(value - ref) / scale)
                assert abs(value - ref) <= 1e-8 * scale, (z, mean, sigma, value, ref)
    assert worst < 1e-8


# against Monte Carlo: test_erm.py::test_matches_monte_carlo[logistic]


@pytest.mark.parametrize("z,mean", [(0.3, 0.5), (0.5, 0.3), (-1.0, 0.2), (2.0, -1.0),
                                    (0.0, 0.0)])
def test_tends_to_min_squared_as_sigma_vanishes(z, mean):
    for sigma in (1e-3, 1e-6, 1e-9, 0.0):
        value = float(logistic_erm_numeric(z, mean, sigma)[0])
        # |E - min(z, m)^2| <= 2 s log 2 (|z| + |m|) + s^2 pi^2/3 (s the scale), + floor
        s = SCALE_PER_SIGMA * sigma
        bound = 2 * s * math.log(2) * (abs(z) + abs(mean)) + s ** 2 * math.pi ** 2 / 3
        assert abs(value - min(z, mean) ** 2) <= bound + 1e-12


def test_gradient_matches_finite_differences():
    rng = np.random.default_rng(4)
    eps = 1e-6
    points = [np.array([z, m, s]) for z, m, s in
              zip(rng.normal(0, 1, 60), rng.normal(0, 1, 60), rng.uniform(0.05, 2.0, 60))]
    points += [np.array([0.4, 0.4, 0.3]), np.array([0.0, 0.0, 1.0])]     # t = 0 exactly
    for point in points:
        assert_gradient_matches_central_differences(logistic_erm_numeric, point, eps=eps,
                                                    rel=1e-6)


def test_branches_join_smoothly_at_t_zero():
    # value, gradient and Hessian just below and just above t = 0 agree to rounding
    z, m, s = ca.SX.sym("z"), ca.SX.sym("m"), ca.SX.sym("s")
    value = logistic_erm(z, m, s)
    hess, grad = ca.hessian(value, ca.vertcat(z, m, s))
    fn = ca.Function("f", [z, m, s], [value, grad, hess])
    for mean, sigma in ((0.5, 0.2), (-1.0, 3.0), (2.0, 1e-3)):
        below = [np.asarray(a) for a in fn(mean - 1e-9 * sigma, mean, sigma)]
        above = [np.asarray(a) for a in fn(mean + 1e-9 * sigma, mean, sigma)]
        for b, a in zip(below, above):
            assert np.allclose(b, a, rtol=1e-6, atol=1e-6 * max(1.0, mean ** 2)), (mean, sigma)


@pytest.mark.heavy
def test_finite_and_non_negative_for_extreme_arguments():
    z = np.concatenate([-np.logspace(-12, 6, 31), [0.0], np.logspace(-12, 6, 31)])
    sigma = np.concatenate([[0.0], np.logspace(-12, 6, 31)])
    Z, M, S = np.meshgrid(z, z, sigma, indexing="ij")
    value, grad = logistic_erm_numeric(Z, M, S)
    assert np.all(np.isfinite(value)) and np.all(np.isfinite(grad))
    # exact value >= 0; the evaluation has no cancellation, so no rounding below 0 either
    assert np.all(value >= 0.0)
    # second derivatives finite too (IPOPT's exact Hessian)
    zs, ms, ss = ca.SX.sym("z"), ca.SX.sym("m"), ca.SX.sym("s")
    hess, _ = ca.hessian(logistic_erm(zs, ms, ss), ca.vertcat(zs, ms, ss))
    fn = ca.Function("h", [zs, ms, ss], [hess]).map(Z.size)
    assert np.all(np.isfinite(np.asarray(fn(Z.ravel(), M.ravel(), S.ravel()))))


def test_heavier_tails_than_the_gaussian_at_equal_variance():
    # far below the mean (z << m) the logistic's lower tail makes E[min(z, F)^2] - z^2
    # larger in magnitude than the Gaussian's: the two laws differ where a plan's
    # robustness is decided
    from erm_planner.optimization.distributions.gaussian import gaussian_erm_numeric
    z, mean, sigma = 0.0, 1.0, 0.25
    logistic = float(logistic_erm_numeric(z, mean, sigma)[0])
    gaussian = float(gaussian_erm_numeric(z, mean, sigma)[0])
    assert logistic > 10 * gaussian > 0


@pytest.mark.heavy
def test_gauss_newton_weights_are_the_monte_carlo_gram_matrix():
    # W = 2 E[grad r grad r^T] in (z, m, sigma) coordinates, r = min(z, m + c sigma X)
    dist = get_distribution("logistic")
    zs, ms, ss = ca.SX.sym("z", 1), ca.SX.sym("m", 1), ca.SX.sym("s", 1)
    _, W = dist.gauss_newton(zs, ms, ss)
    fn = ca.Function("W", [zs, ms, ss], [W])
    rng = np.random.default_rng(2)
    n = 1_000_000
    for z, mean, sigma in ((0.3, 0.5, 0.2), (0.5, 0.3, 0.2), (0.0, 0.0, 1.0), (2.0, -1.0, 0.5)):
        x = rng.logistic(0.0, 1.0, n)
        below = mean + SCALE_PER_SIGMA * sigma * x < z
        g = np.zeros((n, 3))
        g[~below, 0] = 1.0
        g[below, 1] = 1.0
        g[below, 2] = SCALE_PER_SIGMA * x[below]
        mc = 2.0 * g.T @ g / n
        assert np.allclose(np.asarray(fn(z, mean, sigma)), mc, atol=0.01), (z, mean, sigma)
        assert np.all(np.linalg.eigvalsh(np.asarray(fn(z, mean, sigma))) >= -1e-12)
