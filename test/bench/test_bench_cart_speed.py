"""bench/cart_speed.py's own logic: its candidate reference chains are the shipped chain
with the named change, and its family summary compares each with the shipped chain."""

from dataclasses import replace

import numpy as np
from support.bench_scripts import load_bench_script

from erm_planner.planner import PlanRequest
from erm_planner.request import resolve_request

cart_speed = load_bench_script("cart_speed")


def _pipeline(scenario=None):
    return resolve_request(PlanRequest(model="cart", method="reference"),
                           scenario).reference_pipeline


def test_the_unchanged_chain_is_the_shipped_one_and_every_candidate_differs():
    shipped = _pipeline()
    base = cart_speed.load_scenario("cart")
    plain = replace(base, reference=replace(base.reference, pipeline=cart_speed._chain()))
    assert _pipeline(plain) == shipped
    for name in cart_speed.CANDIDATES:
        assert _pipeline(cart_speed.candidate_scenario(name)) != shipped, name
    # the earlier numeric form: the first-feasible chain with that mu_init
    assert _pipeline(cart_speed.candidate_scenario(1e-2)) == \
        _pipeline(cart_speed.candidate_scenario("first-feasible"))


def test_the_family_summary_says_lower_same_higher_and_failures(capsys):
    def row(cost, erm_cost, status="success"):
        return {"iterations": 10, "cost": cost, "status": "success",
                "erm": {"0.1": {"cost": erm_cost, "status": status}}}
    rows = [{"fields": {}, "shipped": row(100.0, 1000.0), "c": row(90.0, 1000.0)},
            {"fields": {"knots": 51}, "shipped": row(100.0, 1000.0),
             "c": row(100.0, 1100.0, "max_iterations")}]
    cart_speed._family_summary(rows, ["c"], [0.1])
    out = capsys.readouterr().out.splitlines()
    assert "reference -10.0% lower" in out[1] and "ERM 0.1: +0e+00 same" in out[1]
    assert "reference +0e+00 same" in out[2]
    assert "ERM 0.1: +10.0% higher (max_iterations / success)" in out[2]
    assert "20 / 20 (x1.00)" in out[3]


def test_the_refined_iterate_keeps_the_coarse_values_and_interpolates_between():
    x = np.array([[0.0, 1.0, 4.0], [2.0, 2.0, 2.0]])           # 3 knots
    u = np.array([[1.0, 3.0]])                                  # 2 intervals
    fine = cart_speed.refined_iterate(cart_speed.Iterate({"x": x, "u": u}), 5)
    assert fine.knots == 5
    np.testing.assert_allclose(fine.blocks["x"], [[0.0, 0.5, 1.0, 2.5, 4.0], [2.0] * 5])
    # interval midpoints 1/8 .. 7/8 against the coarse ones at 1/4, 3/4 (held outside)
    np.testing.assert_allclose(fine.blocks["u"], [[1.0, 1.5, 2.5, 3.0]])
