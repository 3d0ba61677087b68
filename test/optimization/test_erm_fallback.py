"""The ERM chain's second try (the scenario's erm.fallback_solver): a chain whose last
stage does not converge runs again from the point it started from, with the fallback
options, and the plan says so in its stages. On the block, with a first try held to
too few iterations to converge."""

import dataclasses

import pytest

from erm_planner.planner import FALLBACK_STAGE_PREFIX, Planner, PlanRequest
from erm_planner.request import resolve_request
from erm_planner.scenario import load_scenario

REQUEST = PlanRequest(model="block", method="erm", knots=41, friction_sigma=0.1)


def _scenario(fallback):
    scenario = load_scenario("block")
    erm = dataclasses.replace(scenario.erm,
                              warm_start_solver={**scenario.erm.warm_start_solver,
                                                 "max_iter": 3},
                              fallback_solver=fallback)
    return dataclasses.replace(scenario, erm=erm)


@pytest.mark.heavy
def test_a_failed_erm_chain_is_tried_again_with_the_fallback_options():
    planner = Planner()
    without = planner.plan(REQUEST, scenario=_scenario(None))
    assert not without.success and without.status.value == "max_iterations"
    fallback = planner.plan(REQUEST, scenario=_scenario({"max_iter": 3000}))
    assert fallback.success, fallback.message
    labels = [s.label for s in fallback.stages]
    assert any(label.startswith(FALLBACK_STAGE_PREFIX) for label in labels)
    first = [s for s in fallback.stages if s.label.startswith("erm")]
    assert first and first[0].outcome.value == "max_iterations"
    # the second try reaches the plan the chain reaches with enough iterations
    plain = planner.plan(REQUEST)
    assert fallback.cost == pytest.approx(plain.cost, rel=1e-5)


def test_the_fallback_options_are_layered_over_the_scenarios_solver():
    req = resolve_request(REQUEST, _scenario({"mu_init": 1e-6}))
    assert req.erm_fallback_solver_options["mu_init"] == 1e-6
    assert req.erm_fallback_solver_options["warm_start_init_point"] == "yes"
    assert req.erm_fallback_solver_options["mumps_scaling"] == 8      # the block's solver
    assert resolve_request(PlanRequest(model="block")).erm_fallback_solver_options is None
