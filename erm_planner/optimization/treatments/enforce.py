"""Enforced complementarity, with the Scholtes relaxation ``a * b <= s``.

``a >= 0`` is a constraint, ``b >= 0`` a variable bound, and the product ``a * b`` is
bounded by the relaxation parameter ``s`` (an NLP parameter, so one built solver serves
every stage of a relaxation schedule; ``s = 0`` is strict complementarity).
"""

from __future__ import annotations

import numpy as np

from . import ContactHandling, KnotTerms, PairTerms, Treatment, register_handling


class Enforce(Treatment):
    name = "enforce"
    enforces = True

    def constraints(self, pair: PairTerms, knot: KnotTerms) -> None:
        knot.constrain(pair.a, 0.0, np.inf, f"{pair.name}_a")
        knot.constrain(pair.a * pair.b - knot.parameters["relaxation"], -np.inf, 0.0,
                       f"{pair.name}_product", curvature=False)


register_handling(ContactHandling(
    "strict", {}, methods=("reference", "worst-case"), structure_name="complementarity",
    description="strict complementarity, s = 0"))
register_handling(ContactHandling(
    "relaxed", {}, methods=("reference", "worst-case"), structure_name="complementarity",
    description="Scholtes relaxation a*b <= s, tightened to 0"))
