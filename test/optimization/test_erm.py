"""The ERM closed forms (Gaussian; the logistic's Monte Carlo check too, the rest of it in
test_logistic.py) against independent computations."""

import numpy as np
import pytest
from support.numerics import assert_gradient_matches_central_differences

from erm_planner.optimization.distributions import get_distribution
from erm_planner.optimization.distributions.gaussian import gaussian_erm_numeric
from erm_planner.optimization.distributions.logistic import SCALE_PER_SIGMA


# each law's own numpy sampler (independent of the package's) and how many sigmas below
# the mean its lower tail still matters for the rare-event allowance (the logistic's is
# heavier)
MONTE_CARLO_LAWS = {
    "gaussian": (lambda rng, mean, sigma, n: rng.normal(mean, sigma, n), 6),
    "logistic": (lambda rng, mean, sigma, n: rng.logistic(mean, SCALE_PER_SIGMA * sigma, n),
                 10),
}


@pytest.mark.parametrize("law", MONTE_CARLO_LAWS)
@pytest.mark.heavy
def test_matches_monte_carlo(law):
    draw, tail_sigmas = MONTE_CARLO_LAWS[law]
    distribution = get_distribution(law)
    rng = np.random.default_rng(0)
    n = 400_000
    for z in (-0.5, 0.0, 0.3, 1.2):
        for mean in (-0.4, 0.0, 0.5, 2.0):
            for sigma in (0.05, 0.3, 1.0):
                samples = draw(rng, mean, sigma, n)
                residual = np.minimum(z, samples) ** 2
                estimate = residual.mean()
                stderr = residual.std() / np.sqrt(n)
                # events rarer than ~1/n may show up in no sample: allow their share
                rare = 20.0 / n * max(z ** 2, (abs(mean) + tail_sigmas * sigma) ** 2)
                value, _ = distribution.expected_residual_numeric(z, mean, sigma)
                assert abs(float(value) - estimate) <= 5 * stderr + rare, (law, z, mean, sigma)


@pytest.mark.parametrize("z,mean", [(0.3, 0.5), (0.5, 0.3), (-1.0, 0.2), (2.0, -1.0), (0.0, 0.0)])
def test_tends_to_min_squared_as_sigma_vanishes(z, mean):
    for sigma in (1e-3, 1e-6, 1e-9, 0.0):
        value, _ = gaussian_erm_numeric(z, mean, sigma)
        bound = 2 * sigma * (abs(z) + abs(mean)) + sigma ** 2 + 1e-12
        assert abs(float(value) - min(z, mean) ** 2) <= bound


def test_gradient_matches_finite_differences():
    rng = np.random.default_rng(4)
    eps = 1e-6
    for _ in range(50):
        z, mean = rng.normal(0, 1, 2)
        sigma = rng.uniform(0.05, 2.0)
        assert_gradient_matches_central_differences(
            gaussian_erm_numeric, [z, mean, sigma], eps=eps, rel=1e-5)


def test_finite_for_extreme_arguments():
    z = np.array([-1e6, -1e3, -1.0, 0.0, 1e-9, 1.0, 1e3, 1e6])
    mean = np.array([-1e6, -1.0, 0.0, 1.0, 1e6])
    sigma = np.logspace(-12, 6, 19)
    Z, Mn, S = np.meshgrid(z, mean, sigma, indexing="ij")
    value, grad = gaussian_erm_numeric(Z, Mn, S)
    assert np.all(np.isfinite(value))
    assert np.all(np.isfinite(grad))
    assert np.all(value >= -1e-9 * np.maximum(1.0, Z ** 2 + Mn ** 2))


def test_zero_sigma_is_finite_with_gradient():
    value, grad = gaussian_erm_numeric(0.2, 0.5, 0.0)
    assert np.isfinite(value) and np.all(np.isfinite(grad))
    assert abs(float(value) - 0.04) < 1e-12
