"""The benchmark scripts' own logic (bench/formulations.py, bench/drake_baseline.py):
rows read from the scenarios, the paper's form of each request, and the Drake program's
exact quadratic form of the penalty, checked against the penalty recomputed by hand."""

import numpy as np
import pytest
from support.bench_scripts import load_bench_script

from erm_planner.planner import PlanRequest
from erm_planner.request import resolve_request
from erm_planner.scenario import load_scenario

formulations = load_bench_script("formulations")
drake_baseline = load_bench_script("drake_baseline")


@pytest.mark.parametrize("model", ["block", "cart", "hopper"])
def test_rows_come_from_the_scenario(model):
    scenario = load_scenario(model)
    cases = formulations.cases_for(model, 0, robust_lcp=model == "block")
    erm = [fields for _, method, fields in cases if method == "erm"]
    sigma_field = formulations.get_robot(model).study.sigma_field
    assert [f[sigma_field] for f in erm] == list(scenario.erm.sigma_sweep)
    methods = [method for _, method, _ in cases]
    assert methods[0] == "reference" and "worst-case" in methods
    three = formulations.cases_for(model, 3, robust_lcp=False)
    picked = [f[sigma_field] for _, m, f in three if m == "erm"]
    assert picked[0] == scenario.erm.sigma_sweep[0] and picked[-1] == scenario.erm.sigma_sweep[-1]
    assert len(picked) == min(3, len(scenario.erm.sigma_sweep))


def test_paper_form_is_the_complementarity_handling():
    paper = formulations.paper_request("block", "erm", {"friction_sigma": 0.1})
    assert resolve_request(paper).contact_handling == "erm-friction"
    default = resolve_request(PlanRequest(model="block", method="erm", friction_sigma=0.1))
    assert default.formulation == load_scenario("block").erm.formulation
    # a strict reference is its own paper form; the robust LCP has one form
    assert formulations.paper_request("block", "reference", {}) is None
    assert formulations.paper_request("block", "worst-case",
                                      {"contact_handling": "robust-lcp"}) is None
    # a default that is the paper's form already is solved once
    cart = resolve_request(PlanRequest(model="cart", method="erm", height_sigma=0.01))
    same = formulations.paper_request("cart", "erm", {"height_sigma": 0.01})
    assert (same is None) == (cart.formulation == "complementarity")
    penalized = formulations.paper_request("block", "reference", {"contact_handling": "penalty"})
    assert penalized is None     # a request naming its handling is compared as it is


@pytest.mark.heavy
def test_drake_penalty_quadratic_equals_the_penalty(planner):
    """beta * penalty_ratio * sum a*b over the sliding pairs, recomputed from the block's
    own sliding functions a = gamma +- v_x, b = lambda_T+-, equals the quadratic form the
    Drake program is given, at random points."""
    reference = planner.plan(PlanRequest(model="block", knots=11))
    request = PlanRequest(model="block", method="erm", friction_sigma=0.1, knots=11)
    case = drake_baseline.Case(planner, request, warm_start=reference)
    assert case.tr.handling.penalized_pairs() == ("sliding_pos", "sliding_neg")
    f0, b0, Q = drake_baseline._penalty_cost_quadratic(case.tr, case.p)
    req = resolve_request(request)
    rho = req.erm_weight * req.penalty_ratio
    rng = np.random.default_rng(1)
    for _ in range(3):
        w = case.w0 + rng.normal(size=case.w0.size)
        blocks = case.tr.variables.unpack(w)
        vx = blocks["x"][2, 1:]
        gamma = blocks["gamma"][0]
        by_hand = rho * np.sum((gamma + vx) * blocks["lambda_tangent_pos"][0]
                               + (gamma - vx) * blocks["lambda_tangent_neg"][0])
        quadratic = f0 + b0 @ w + 0.5 * w @ Q @ w
        assert quadratic == pytest.approx(by_hand, rel=1e-12, abs=1e-9)
