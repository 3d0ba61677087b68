"""The shipped cart pipeline, measured (slow: about 2 minutes on 2 cores).

The authors' chain for the cart (feasibility without running cost through slack
complementarity, then the optimal solve warm-started from it; each ERM from the optimal
plan) against the plain strict solve from the same guess, under the same cost function.
The numbers are in docs/replay-and-study.md ("Solve pipelines") and docs/results.md.
"""

import numpy as np
import pytest

from erm_planner.planner import UNBOUNDED_STAGE_PREFIX, PlanRequest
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
    # measured 11056.3 and 0.751 m (the paper: 0.79 m), in momentum form with the speed
    # limits (config/cart.yaml; in the velocity form it was 9290.5 at 0.683 m)
    assert ref.cost == pytest.approx(11056.3, rel=0.02)
    assert _mean_tip_distance(planner, ref) == pytest.approx(0.751, abs=0.01)


def test_cart_chain_optimum_is_lower_than_the_plain_solve(planner, cart_pipeline_reference):
    """Under the same cost function, the chain's optimum costs less than the strict solve
    straight from the guess (measured 21088.0 at 0.185 m mean tip distance)."""
    from dataclasses import replace

    plain_scenario = replace(load_scenario("cart"), reference=ReferenceSection((0.0,)))
    plain = planner.plan(PlanRequest(model="cart", method="reference"), scenario=plain_scenario)
    assert plain.success, plain.summary()
    # its unbounded controls go beyond the limits, so it is solved again within them: the
    # plan reports the first solve's stages (marked) before the one it returns
    assert [s.label for s in plain.stages
            if not s.label.startswith(UNBOUNDED_STAGE_PREFIX)] == ["reference s=0"]
    assert plain.cost == pytest.approx(21088.0, rel=0.02)
    assert _mean_tip_distance(planner, plain) == pytest.approx(0.185, abs=0.01)
    assert cart_pipeline_reference.cost < 0.7 * plain.cost


@pytest.mark.parametrize("sigma_phi, expected", [(0.01, 0.765), (0.031623, 0.829)])
def test_cart_distance_erm_from_the_chain_raises_tip_distance(planner, cart_pipeline_reference,
                                                              sigma_phi, expected):
    erm = planner.plan(PlanRequest(model="cart", method="erm", height_sigma=sigma_phi),
                       warm_start=cart_pipeline_reference)
    assert erm.success, erm.summary()
    assert _mean_tip_distance(planner, erm) == pytest.approx(expected, abs=0.01)
    assert _mean_tip_distance(planner, erm) > _mean_tip_distance(planner,
                                                                 cart_pipeline_reference)


def _hopper_stats(planner, plan):
    model = planner.model("hopper")
    foot = np.array([float(np.min(np.asarray(model.phi(q, 0.0)))) for q in plan.q])
    return float(np.mean(foot)), float(np.max(foot)), float(np.mean(plan.q[:, 1]))


@pytest.fixture(scope="module")
def hopper_reference(planner):
    return planner.plan(PlanRequest(model="hopper", method="reference"))


def test_hopper_combined_erm_at_005_is_close_to_the_paper(planner, hopper_reference):
    """Paper: foot clearance +4.7 %, base +0.8 %; measured: peak foot +5.6 %, base +0.57 %."""
    ref = hopper_reference
    assert ref.success, ref.summary()
    assert ref.cost == pytest.approx(99.87, rel=0.01)
    erm = planner.plan(PlanRequest(model="hopper", method="erm", height_sigma=0.05,
                                   friction_sigma=0.01), warm_start=ref)
    assert erm.success, erm.summary()
    (m0, p0, b0), (m1, p1, b1) = _hopper_stats(planner, ref), _hopper_stats(planner, erm)
    assert 100 * (m1 / m0 - 1) == pytest.approx(18.3, abs=3.0)     # the mean over the plan
    assert 100 * (p1 / p0 - 1) == pytest.approx(5.6, abs=1.0)
    assert 100 * (b1 / b0 - 1) == pytest.approx(0.57, abs=0.2)


def test_hopper_authors_chain_lands_at_a_costlier_optimum(planner, hopper_reference):
    """The authors' hopper chain (feasibility from zeros through the schedule, no running
    cost, slack complementarity; then the optimal solve) under IPOPT: cost 230.1 with the
    base at 2.66 m, against 99.87 for the shipped chain under the same cost function."""
    from dataclasses import replace

    from erm_planner.scenario import PipelineStage

    data = load_scenario("hopper")
    chain = replace(data, reference=replace(data.reference, pipeline=(
        PipelineStage("feasible", "slack", None, running_cost=False),
        PipelineStage("optimal", "slack", (0.0,)))))
    result = planner.plan(PlanRequest(model="hopper", method="reference"), scenario=chain)
    assert result.success, result.summary()
    assert [s.label for s in result.stages][0] == "feasible: slack s=10"
    assert result.stages[-1].label == "optimal: slack s=0"
    assert result.cost == pytest.approx(230.1, rel=0.02)
    assert result.cost > 2 * hopper_reference.cost
