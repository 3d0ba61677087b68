"""Complementarity as an exact penalty: ``a >= 0``, ``b >= 0`` and ``rho * a * b`` in the cost.

With both factors kept non-negative (``a >= 0`` a constraint, ``b >= 0`` a variable
bound), ``a * b >= 0``, so the penalty ``rho * sum a b`` is an exact penalty of the
complementarity condition ``a * b = 0``: for ``rho`` above the condition's multiplier,
minimizers of the penalized problem satisfy it exactly. The product then needs no
constraint row, which removes the degenerate complementarity corner IPOPT otherwise
crosses one knot at a time. The weight is ``rho = penalty_ratio * beta`` (the NLP
parameter ``penalty_ratio``, so that the penalty keeps its size relative to the ERM
terms it competes with). In a Gauss-Newton Hessian the product contributes no
curvature. Plans solved with a penalty are checked against the strict conditions (see
the planner's polish stage).
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from . import ContactHandling, Curvature, KnotTerms, PairTerms, Treatment, register_handling
from .expected_residual import ExpectedResidual

_NO_CURVATURE = Curvature(ca.SX(0, 1), ca.SX(0, 0))


class Penalty(Treatment):
    name = "penalty"
    enforces = True          # the condition still holds at a solution: it is checked
    # a * b >= 0 only up to IPOPT's relaxation of the bounds a >= 0, b >= 0: with a free
    # factor (the sliding slack gamma under a friction ERM) a product of -1e-8 times 1e8
    # lowers the cost without limit, so a negative product counts as a violation
    penalizes_product = True

    def constraints(self, pair: PairTerms, knot: KnotTerms) -> None:
        knot.constrain(pair.a, 0.0, np.inf, f"{pair.name}_a")

    def cost(self, pair: PairTerms, knot: KnotTerms):
        return knot.parameters["penalty_ratio"] * ca.sum1(pair.a * pair.b)

    def curvature(self, pair: PairTerms, knot: KnotTerms) -> Curvature | None:
        return _NO_CURVATURE


_PENALTY = Penalty()
_ERM = ExpectedResidual()
_SLIDING = {"sliding_pos": _PENALTY, "sliding_neg": _PENALTY}
register_handling(ContactHandling(
    "erm-friction-penalty", {**_SLIDING, "friction": _ERM}, methods=("erm",),
    uncertain=frozenset({"friction_sigma"}), formulation="penalty",
    strict_counterpart="erm-friction",
    description="erm-friction with the sliding complementarity as an exact penalty"))
register_handling(ContactHandling(
    "erm-distance-penalty", {**_SLIDING, "normal": _ERM}, methods=("erm",),
    uncertain=frozenset({"height_sigma"}), formulation="penalty",
    strict_counterpart="erm-distance",
    description="erm-distance with the sliding complementarity as an exact penalty"))
register_handling(ContactHandling(
    "erm-combined-penalty", {**_SLIDING, "friction": _ERM, "normal": _ERM}, methods=("erm",),
    uncertain=frozenset({"friction_sigma", "height_sigma"}),
    formulation="penalty", strict_counterpart="erm-combined",
    description="erm-combined with the sliding complementarity as an exact penalty"))
register_handling(ContactHandling(
    "penalty", dict(_SLIDING), methods=("reference", "worst-case"), formulation="penalty",
    strict_counterpart="strict",
    description="strict (or relaxed) complementarity, the sliding pairs as an exact penalty"))
