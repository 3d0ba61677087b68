"""Expected residual minimization (the paper's method, section IV-C).

The pair's complementarity condition is dropped and replaced by the cost
``E[min(b, F)^2]``, ``F`` the pair's function ``a`` under the terrain uncertainty, with
the law of a :class:`~erm_planner.optimization.distributions.Distribution`:

* friction pair: ``F = mu lambda_N - e^T lambda_T ~ D(mu_bar lambda_N - e^T lambda_T,
  sigma_mu lambda_N)`` (paper eq. 10);
* normal pair: ``F = phi(q) ~ D(phi(q; h_bar), sigma_phi)`` (section IV-C.2), both scaled
  by the scenario's ``distance_scale`` inside the term, as the authors' code did.

The law ``D`` is the problem's for that pair (``PairTerms.distribution``: the request's
``height_distribution`` for the normal pair, ``friction_distribution`` for the friction
pair; Gaussian by default), unless the treatment is built with a fixed one.

The sliding pairs have no uncertainty in the method and stay enforced.
"""

from __future__ import annotations

import casadi as ca

from ..distributions import GAUSSIAN, Distribution
from . import ContactHandling, Curvature, KnotTerms, PairTerms, Treatment, register_handling


class ExpectedResidual(Treatment):
    name = "expected-residual"
    starts_from_plan = True

    uses_distribution = True

    def __init__(self, distribution: Distribution | None = None):
        # None: the pair's distribution, as the problem gives it (PairTerms.distribution)
        self.distribution = distribution

    def law(self, pair: PairTerms) -> Distribution:
        """The distribution of the pair's uncertain function: the treatment's own if it
        was built with one, else the problem's for this pair (Gaussian if it names none)."""
        return self.distribution or pair.distribution or GAUSSIAN

    def cost(self, pair: PairTerms, knot: KnotTerms):
        if pair.uncertainty is None:
            raise ValueError(f"the {pair.name} pair has no uncertain quantity for an ERM term")
        mean, sigma = pair.uncertainty()
        return ca.sum1(self.law(pair).expected_residual(pair.b, mean, sigma))

    def curvature(self, pair: PairTerms, knot: KnotTerms) -> Curvature | None:
        """The Gauss-Newton model E[2 grad r grad r^T] of r = min(b, F), from the
        distribution (positive semidefinite; the exact Hessian of the expected residual
        is indefinite near the kink of the min-function)."""
        assert pair.uncertainty is not None
        mean, sigma = pair.uncertainty()
        model = self.law(pair).gauss_newton(pair.b, mean, sigma)
        if model is None:
            return None
        inputs, weights = model
        return Curvature(inputs, weights)

    def __repr__(self) -> str:
        return f"ExpectedResidual({self.distribution.name if self.distribution else 'pair'})"


_ERM = ExpectedResidual()
register_handling(ContactHandling(
    "erm-friction", {"friction": _ERM}, methods=("erm",),
    uncertain=frozenset({"friction_sigma"}),
    description="ERM cost replaces the friction-cone condition"))
register_handling(ContactHandling(
    "erm-distance", {"normal": _ERM}, methods=("erm",),
    uncertain=frozenset({"height_sigma"}),
    description="ERM cost replaces the normal-distance condition"))
register_handling(ContactHandling(
    "erm-combined", {"friction": _ERM, "normal": _ERM}, methods=("erm",),
    uncertain=frozenset({"friction_sigma", "height_sigma"}),
    description="ERM on both friction and distance"))
