"""The chance-constrained treatment and the distributions' quantile functions."""

import math
from statistics import NormalDist

import numpy as np
import pytest

from erm_planner.optimization.distributions import get_distribution
from erm_planner.optimization.treatments.quantile_chance import CHANCE_EPSILON
from erm_planner.planner import Planner, PlanRequest


@pytest.mark.parametrize("law", ["gaussian", "logistic"])
def test_quantile_is_the_inverse_of_the_cdf_and_matches_samples(law):
    dist = get_distribution(law)
    for p in (1e-6, 0.01, 0.1, 0.5, 0.9, 0.999):
        q = dist.quantile(p)
        # the law's cdf at q, computed independently of the quantile code
        cdf = (NormalDist().cdf(q) if law == "gaussian"
               else 1.0 / (1.0 + math.exp(-q * math.pi / math.sqrt(3.0))))
        assert cdf == pytest.approx(p, rel=1e-9)
    draws = dist.sample(np.random.default_rng(0), 0.5, 0.1, 400_000)
    below = np.mean(draws <= 0.5 + dist.quantile(0.1) * 0.1)
    assert abs(below - 0.1) <= 4 * math.sqrt(0.1 * 0.9 / draws.size)
    with pytest.raises(ValueError, match="probability must be in"):
        dist.quantile(1.0)


@pytest.mark.parametrize("law", ["gaussian", "logistic"])
@pytest.mark.heavy
def test_chance_friction_plan_is_the_reference_at_the_quantile_friction(law):
    # P(mu lambda_N - e^T lambda_T >= 0) >= 1 - eps with mu ~ D(mu_bar, sigma_mu): the cone
    # at mu_bar + q_eps sigma_mu, so the plan is the strict reference at that friction
    planner = Planner()
    sigma = 0.1
    reference = planner.plan(PlanRequest(model="block", method="reference"))
    chance = planner.plan(PlanRequest(model="block", method="erm", friction_sigma=sigma,
                                      contact_handling="chance-friction",
                                      friction_distribution=law), warm_start=reference)
    mu_eps = 0.5 + get_distribution(law).quantile(CHANCE_EPSILON) * sigma
    at_quantile = planner.plan(PlanRequest(model="block", method="reference",
                                           friction_mean=mu_eps))
    assert chance.success and at_quantile.success
    # q, v, u, and the net friction force lambda_T+ - lambda_T- (where the block is at rest
    # any split of it satisfies both sliding pairs). The force to 2e-5 relative: it is the
    # velocity change over h = 0.01 s, so a solve to IPOPT's tol 1e-8 fixes it to ~1e-5
    # relative (each of the two plans is that close to a solve at tol 1e-12: 1.9e-5 and
    # 3.7e-5 of 3.65 N, at the first and last knots), not to 1e-6
    def net(plan):
        return plan.lambda_tangent_pos - plan.lambda_tangent_neg

    for name, value, rel in (("q", lambda r: r.q, 1e-6), ("v", lambda r: r.v, 1e-6),
                             ("u", lambda r: r.u, 1e-6), ("net friction", net, 2e-5)):
        expected = value(at_quantile)
        np.testing.assert_allclose(value(chance), expected, err_msg=name,
                                   atol=rel * max(1.0, np.max(np.abs(expected))))
    # the 10 % quantiles: -1.2816 sigma (Gaussian), sqrt(3)/pi log(1/9) = -1.2114 sigma
    # (logistic: heavier tails, yet a 10 % quantile closer to the mean)
    assert mu_eps == pytest.approx(0.5 + sigma * (NormalDist().inv_cdf(0.1) if law ==
                                                  "gaussian" else
                                                  math.sqrt(3) / math.pi * math.log(1 / 9)))
