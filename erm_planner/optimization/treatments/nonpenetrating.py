"""The distance ERM with non-penetration kept hard and the impulse at a distance bounded.

Beyond the paper: its distance ERM (expected_residual.py) drops the normal-distance
complementarity altogether, so a plan may press on the ground from a distance or sink
into it, paying only the ERM cost (the authors' code did the same). This treatment keeps
the expected residual in the cost and adds, for the normal pair,

    phi(q) >= 0                          (no penetration of the mean terrain), and
    phi(q) * lambda_N <= b               (little force from a distance),

with ``b = standoff_distance * standoff_load * W`` (the NLP parameter ``standoff``; W the
robot's weight in the plan's force units): at phi = 1 cm the normal force may reach
``standoff_load`` (1 %) of the weight, at 10 cm a tenth of that.
"""

from __future__ import annotations

import numpy as np

from . import ContactHandling, KnotTerms, PairTerms, register_handling
from .expected_residual import ExpectedResidual


class NonPenetratingExpectedResidual(ExpectedResidual):
    name = "expected-residual-nonpenetrating"

    def constraints(self, pair: PairTerms, knot: KnotTerms) -> None:
        if pair.name != "normal":
            raise ValueError("the non-penetrating ERM treats the normal pair only")
        knot.constrain(pair.a, 0.0, np.inf, "normal_a")
        knot.constrain(pair.a * pair.b - knot.parameters["standoff"], -np.inf, 0.0,
                       "normal_standoff", curvature=False)

    def __repr__(self) -> str:
        return ("NonPenetratingExpectedResidual("
                f"{self.distribution.name if self.distribution else 'pair'})")


_DISTANCE = NonPenetratingExpectedResidual()
_FRICTION = ExpectedResidual()
register_handling(ContactHandling(
    "erm-distance-nonpenetrating", {"normal": _DISTANCE}, methods=("erm",),
    uncertain=frozenset({"height_sigma"}), default_for_method=False,
    description="erm-distance with phi >= 0 hard and phi * lambda_N bounded"))
register_handling(ContactHandling(
    "erm-combined-nonpenetrating", {"normal": _DISTANCE, "friction": _FRICTION},
    methods=("erm",), uncertain=frozenset({"friction_sigma", "height_sigma"}),
    default_for_method=False,
    description="erm-combined with phi >= 0 hard and phi * lambda_N bounded"))
