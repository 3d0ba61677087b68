"""The robust counterpart of the friction complementarity over a friction set (IV-B).

For every ``mu_k`` of the request's finite friction set:
``mu_k lambda_N - e^T lambda_T >= 0`` and ``gamma (mu_k lambda_N - e^T lambda_T) <= eps``,
with the slack ``eps >= 0`` (a variable block of its own) minimized, weighted by beta.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from . import ContactHandling, KnotTerms, PairTerms, Treatment, register_handling


class RobustCounterpart(Treatment):
    name = "robust-counterpart"
    starts_from_plan = True
    needs_friction_set = True
    variables = ("eps",)

    def cost(self, pair: PairTerms, knot: KnotTerms):
        if pair.name != "friction":
            raise ValueError("the robust counterpart treats the friction pair only")
        V, frictions = knot.variables, knot.parameters["frictions"]
        lam_n, gamma, eps = V["lambda_normal"], V["gamma"], V["eps"]
        for j in range(knot.n_frictions):
            cone_j = frictions[j] * lam_n - V["lambda_tangent_pos"] - V["lambda_tangent_neg"]
            knot.constrain(cone_j, 0.0, np.inf, f"robust_cone_{j}")
            knot.constrain(gamma * cone_j - eps, -np.inf, 0.0, f"robust_product_{j}",
                           curvature=False)
        return ca.sum1(eps)


register_handling(ContactHandling(
    "robust-lcp", {"friction": RobustCounterpart()}, methods=("worst-case",),
    default_for_method=False,
    description="robust LCP counterpart over a friction set (IV-B)"))
