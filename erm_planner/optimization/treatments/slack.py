"""Complementarity through a slack variable (the authors' ``nlcc_mode 2``).

The authors' cart and hopper scripts set ``nlcc_mode 2`` of their
``RelaxedNonlinearComplementarityConstraint`` (GTLIDAR/RobustContactERM): per pair a new
variable ``w >= 0`` (a bound), the equality ``w - a(x) = 0`` and the product of two
variables ``w * b <= s`` (``s`` the relaxation parameter; their ``compl_slack`` was 0,
strict). It is a lifted form of the same conditions, not an elastic relaxation: the
solution set is that of :mod:`.enforce`, but the product is bilinear in the variables
and ``a`` itself is free while the slack carries the sign condition, which changes the
path a solver takes from a given start.
"""

from __future__ import annotations

import numpy as np

from . import PAIR_NAMES, ContactHandling, KnotTerms, PairTerms, Treatment, register_handling


class SlackEnforce(Treatment):
    name = "slack"
    enforces = True

    def __init__(self, pair: str):
        self.block = f"slack_{pair}"
        self.variables = (self.block,)

    def constraints(self, pair: PairTerms, knot: KnotTerms) -> None:
        w = knot.variables[self.block]
        knot.constrain(w - pair.a, 0.0, 0.0, f"{pair.name}_slack")
        knot.constrain(w * pair.b - knot.parameters["relaxation"], -np.inf, 0.0,
                       f"{pair.name}_product", curvature=False)

    def initial_values(self, a: np.ndarray, b: np.ndarray) -> dict[str, np.ndarray]:
        return {self.block: np.maximum(a, 0.0)}

    def __repr__(self) -> str:
        return f"SlackEnforce({self.block!r})"


register_handling(ContactHandling(
    "slack", {p: SlackEnforce(p) for p in PAIR_NAMES}, methods=("reference", "worst-case"),
    description="complementarity through slack variables w = a, w >= 0, w*b <= s "
                "(the authors' nlcc_mode 2)"))
