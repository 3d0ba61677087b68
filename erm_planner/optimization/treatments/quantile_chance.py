"""Chance-constrained complementarity (after the authors' follow-up work on chance
complementarity constraints), beside the expected residual.

For a pair whose function ``F`` is uncertain (``F ~ D(m, sigma)``, the problem's law of
the pair), the condition ``P(F >= 0) >= 1 - epsilon`` is, for a location-scale law,
the deterministic constraint on F's epsilon-quantile

    F_eps = m + q_eps sigma >= 0,        q_eps = D.quantile(epsilon) (< 0 for eps < 1/2),

and the complementarity is kept against that quantile, ``b * F_eps <= s`` (relaxed like
the enforced pairs): a contact force acts only where even the pessimistic quantile
of ``F`` is zero. For the friction pair, ``F_eps = (mu_bar + q_eps sigma_mu) lambda_N -
e^T lambda_T``: the friction cone at the epsilon-quantile friction coefficient; for the
normal pair, the contact distance to the surface at the (1 - epsilon)-quantile height.
``epsilon`` is CHANCE_EPSILON (0.1) for the registered handlings. (The module's name
sorts after the ERM modules', so these handlings follow the ERM ones in registration
order: handlings_for("erm") lists its defaults first.)
"""

from __future__ import annotations

import numpy as np

from ..distributions import GAUSSIAN, Distribution
from . import ContactHandling, KnotTerms, PairTerms, Treatment, register_handling

CHANCE_EPSILON = 0.1


class ChanceConstrained(Treatment):
    name = "chance-constrained"
    starts_from_plan = True
    uses_distribution = True

    def __init__(self, epsilon: float = CHANCE_EPSILON):
        if not 0.0 < epsilon < 0.5:
            raise ValueError(f"chance constraint: epsilon must be in (0, 0.5), got {epsilon}")
        self.epsilon = epsilon

    def law(self, pair: PairTerms) -> Distribution:
        return pair.distribution or GAUSSIAN

    def quantile_function(self, pair: PairTerms):
        """F's epsilon-quantile ``m + q_eps sigma`` as an expression."""
        if pair.uncertainty is None:
            raise ValueError(f"the {pair.name} pair has no uncertain quantity for a chance "
                             "constraint")
        mean, sigma = pair.uncertainty()
        return mean + self.law(pair).quantile(self.epsilon) * sigma

    def constraints(self, pair: PairTerms, knot: KnotTerms) -> None:
        lower = self.quantile_function(pair)
        knot.constrain(lower, 0.0, np.inf, f"{pair.name}_chance")
        knot.constrain(lower * pair.b - knot.parameters["relaxation"], -np.inf, 0.0,
                       f"{pair.name}_chance_product", curvature=False)

    def __repr__(self) -> str:
        return f"ChanceConstrained(epsilon={self.epsilon:g})"


_CHANCE = ChanceConstrained()
register_handling(ContactHandling(
    "chance-friction", {"friction": _CHANCE}, methods=("erm",), default_for_method=False,
    uncertain=frozenset({"friction_sigma"}),
    description="P(friction cone >= 0) >= 0.9: the cone at the 10 % quantile friction"))
register_handling(ContactHandling(
    "chance-distance", {"normal": _CHANCE}, methods=("erm",), default_for_method=False,
    uncertain=frozenset({"height_sigma"}),
    description="P(phi >= 0) >= 0.9: complementarity at the 90 % quantile height"))
