"""The shipped cart pipeline, measured (slow: about 2 minutes on 2 cores).

The authors' chain for the cart (feasibility without running cost through slack
complementarity, then the optimal solve warm-started from it; each ERM from the optimal
plan) against the plain strict solve from the same guess, under the same cost function.
The numbers are in docs/replay-and-study.md ("Solve pipelines") and the README.
"""

import numpy as np
import pytest

from erm_planner.planner import PlanRequest
from erm_planner.scenario import ReferenceSection, load_scenario

pytestmark = pytest.mark.slow


def _mean_tip_distance(planner, plan) -> float:
    model = planner.model("cart")
    return float(np.mean([float(np.min(np.asarray(model.phi(q, 0.0)))) for q in plan.q]))


@pytest.fixture(scope="module")
def cart_pipeline_reference(planner):
    return planner.plan(PlanRequest(model="cart", method="reference"))


def test_cart_reference_runs_the_authors_chain(planner, cart_pipeline_reference):
    ref = cart_pipeline_reference
    assert ref.success, ref.summary()
    assert [s.label for s in ref.stages] == ["feasible: slack s=0", "optimal: slack s=0"]
    assert all(s.outcome.value == "success" for s in ref.stages)
    assert ref.max_complementarity_violation <= 1e-6 and ref.max_dynamics_residual <= 1e-8
    # measured 9290.5 and 0.683 m (the paper: 0.79 m)
    assert ref.cost == pytest.approx(9290.5, rel=0.02)
    assert _mean_tip_distance(planner, ref) == pytest.approx(0.683, abs=0.01)


def test_cart_chain_optimum_is_lower_than_the_plain_solve(planner, cart_pipeline_reference):
    """Under the same cost function, the chain's optimum costs less than the strict solve
    straight from the guess (measured 15982.3 at 0.626 m mean tip distance)."""
    from dataclasses import replace

    plain_scenario = replace(load_scenario("cart"), reference=ReferenceSection((0.0,)))
    plain = planner.plan(PlanRequest(model="cart", method="reference"), scenario=plain_scenario)
    assert plain.success, plain.summary()
    assert [s.label for s in plain.stages] == ["reference s=0"]
    assert plain.cost == pytest.approx(15982.3, rel=0.02)
    assert _mean_tip_distance(planner, plain) == pytest.approx(0.626, abs=0.01)
    assert cart_pipeline_reference.cost < 0.7 * plain.cost


@pytest.mark.parametrize("sigma_phi, expected", [(0.01, 0.710), (0.031623, 0.833)])
def test_cart_distance_erm_from_the_chain_raises_tip_distance(planner, cart_pipeline_reference,
                                                              sigma_phi, expected):
    erm = planner.plan(PlanRequest(model="cart", method="erm", height_sigma=sigma_phi),
                       warm_start=cart_pipeline_reference)
    assert erm.success, erm.summary()
    assert _mean_tip_distance(planner, erm) == pytest.approx(expected, abs=0.01)
    assert _mean_tip_distance(planner, erm) > _mean_tip_distance(planner,
                                                                 cart_pipeline_reference)
