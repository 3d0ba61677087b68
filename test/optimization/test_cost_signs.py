"""The negative total cost once seen on the hopper: every cost term is >= 0 in exact
arithmetic, so where does a hopper combined-ERM penalty plan's cost of -3e5 come from?

* The closed forms are not it: the Gaussian expected residual goes below 0 only by
  rounding (at most 1.7e-17 (z^2 + m^2 + sigma^2), in its lower tail), the logistic's
  never, over grids of extreme arguments.
* The penalty term rho a b (penalty.py) is >= 0 for a, b >= 0, but IPOPT relaxes the
  bound b = lambda_T >= 0 to about -1e-8 (bound_relax_factor), and with the friction
  pair under the ERM the sliding slack gamma is unbounded above at no cost (E[min(gamma,
  F)^2] tends to E[F^2] as gamma grows), so a = gamma -+ J_T v can grow without bound:
  rho a b -> -infinity along that direction. The reproduced plan (``erm-plan plan
  --model hopper --method erm --contact-handling erm-combined-penalty --height-sigma 0.5
  --friction-sigma 0.01``) had a = 2.6e8, b = -1e-8 at its worst knots.
"""

import casadi as ca
import numpy as np
import pytest

from erm_planner.optimization.distributions.gaussian import gaussian_erm_numeric
from erm_planner.optimization.distributions.logistic import logistic_erm_numeric
from erm_planner.optimization.transcription import build_transcription
from erm_planner.optimization.treatments import KnotTerms, PairTerms
from erm_planner.optimization.treatments.penalty import Penalty
from erm_planner.planner import Planner, PlanRequest
from erm_planner.request import resolve_request


def extreme_grid():
    values = np.concatenate([-np.logspace(-12, 6, 41), [0.0], np.logspace(-12, 6, 41)])
    sigmas = np.concatenate([[0.0], np.logspace(-12, 6, 41)])
    return np.meshgrid(values, values, sigmas, indexing="ij")


@pytest.mark.heavy
def test_gaussian_closed_form_is_non_negative_up_to_rounding():
    z, m, s = extreme_grid()
    value, grad = gaussian_erm_numeric(z, m, s)
    assert np.all(np.isfinite(value)) and np.all(np.isfinite(grad))
    scale = z ** 2 + m ** 2 + s ** 2
    # rounding of erf near -1 in the lower tail: -1.7e-17 scale at worst on this grid
    assert np.all(value >= -1e-16 * scale)
    negative = value < 0
    x = (z - m) / np.sqrt(s ** 2 + 1e-24)
    assert np.all(x[negative] < -5)          # only in the lower tail (z far below the mean)


@pytest.mark.heavy
def test_logistic_closed_form_is_non_negative():
    z, m, s = extreme_grid()
    value, _ = logistic_erm_numeric(z, m, s)
    assert np.all(value >= 0.0)


def penalty_term(a, b, rho):
    """The penalty treatment's own cost expression, evaluated numerically."""
    pair = PairTerms("sliding_pos", ca.DM(a), ca.DM(b))
    knot = KnotTerms(0, {"penalty_ratio": rho}, {}, lambda *args, **kw: None)
    return float(Penalty().cost(pair, knot))


def test_penalty_term_is_non_negative_on_its_domain_and_not_beyond():
    rng = np.random.default_rng(3)
    for a, b in zip(10.0 ** rng.uniform(-12, 12, 300), 10.0 ** rng.uniform(-12, 12, 300)):
        assert penalty_term([a, 0.0], [b, b], 1e3) >= 0.0
    # b at IPOPT's relaxed bound: negative, in proportion to a
    assert penalty_term([2.6e8], [-1e-8], 0.1) < -0.25


def hopper_penalty_problem():
    req = resolve_request(PlanRequest(model="hopper", method="erm", knots=4,
                                      contact_handling="erm-combined-penalty",
                                      height_sigma=0.5, friction_sigma=0.01))
    planner = Planner()
    stage = planner._stages(req, have_warm_start=True)[-1]
    tr = build_transcription(planner.model("hopper"), req.knots, stage.handling,
                             req.force_units)
    return tr, Planner._parameters(tr, req, stage)


def test_the_negative_cost_is_the_penalty_along_an_unbounded_slack():
    tr, p = hopper_penalty_problem()
    nc = tr.model.nc
    x = np.zeros((tr.model.nx, tr.shape.knots))
    x[1, :] = 3.0                                   # the base raised: the feet above ground

    def treatment_cost(gamma, lam_t):
        shape = (nc, tr.shape.knots - 1)
        w = tr.variables.pack({"x": x, "gamma": np.full(shape, gamma),
                               "lambda_normal": np.full(shape, 1.0),
                               "lambda_tangent_pos": np.full(shape, lam_t),
                               "lambda_tangent_neg": np.full(shape, lam_t)})
        values = tr.diagnostic_values(w, p)
        return values["erm_cost"].item(), values

    # with b = lambda_T = 0 (its true bound) the cost stays >= 0 however large gamma is
    bounded = [treatment_cost(g, 0.0)[0] for g in (1.0, 1e4, 1e8, 1e12)]
    assert np.all(treatment_cost(1.0, 0.0)[1]["a_normal"] > 0)      # feet above ground
    assert min(bounded) >= 0.0
    assert bounded[-1] <= 2 * bounded[1]            # the ERM term saturates in gamma
    # at the relaxed bound -1e-8 it falls linearly with gamma, without a floor
    relaxed = [treatment_cost(g, -1e-8)[0] for g in (1e4, 1e8, 1e12)]
    assert relaxed[0] > relaxed[1] > relaxed[2] and relaxed[2] < -1.0


def test_a_negative_penalized_product_counts_as_a_violation():
    """The planner's guard: at the relaxed-bound point above, the strict measure sees only
    |lambda_T| = 1e-8 (within tolerance), but the penalized sliding pairs' products are
    about -1e4, so the plan is not accepted (it is polished on the strict counterpart,
    and reported failed if that does not meet the conditions either)."""
    from erm_planner.planner import complementarity_violation

    tr, p = hopper_penalty_problem()
    nc, shape = tr.model.nc, (tr.model.nc, tr.shape.knots - 1)
    x = np.zeros((tr.model.nx, tr.shape.knots))
    x[1, :] = 3.0
    w = tr.variables.pack({"x": x, "gamma": np.full(shape, 1e12),
                           "lambda_normal": np.zeros(shape),
                           "lambda_tangent_pos": np.full(shape, -1e-8),
                           "lambda_tangent_neg": np.full(shape, -1e-8)})
    values = tr.diagnostic_values(w, p)
    handling = tr.handling
    assert set(handling.penalized_pairs()) == {"sliding_pos", "sliding_neg"}
    assert nc == 2
    tolerance = resolve_request(PlanRequest(model="hopper")).complementarity_tolerance
    products = values["a_sliding_pos"] * values["b_sliding_pos"]
    assert products.min() < -1e3                     # recomputed: 1e12 * -1e-8
    assert complementarity_violation(values, handling.enforced_pairs()) <= tolerance
    assert complementarity_violation(values, handling.enforced_pairs(),
                                     handling.penalized_pairs()) == -products.min()
