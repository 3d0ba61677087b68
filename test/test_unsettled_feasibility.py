"""A feasibility stage of the solve without the actuator bounds that does not settle
within planner.UNBOUNDED_FEASIBILITY_MAX_ITER iterations ends that solve, and the solve
within the limits takes over from the same start (the cart's feasibility stage at
friction 0.3 otherwise runs to max_iter and an optimal stage whose plan is solved again
anyway). On the block with a two-stage reference pipeline like the cart's."""

import dataclasses

import pytest

from erm_planner import planner as planner_module
from erm_planner.outcome import Outcome
from erm_planner.planner import UNBOUNDED_STAGE_PREFIX, Planner, PlanRequest
from erm_planner.scenario import PipelineStage, load_scenario

REQUEST = PlanRequest(model="block", knots=21)


def _pipeline_scenario():
    scenario = load_scenario("block")
    pipeline = (PipelineStage("feasible", running_cost=False, proximal=1.0),
                PipelineStage("optimal"))
    return dataclasses.replace(scenario, reference=dataclasses.replace(
        scenario.reference, pipeline=pipeline))


@pytest.mark.heavy
def test_an_unsettled_feasibility_stage_hands_over_to_the_solve_within_the_limits(
        monkeypatch):
    scenario = _pipeline_scenario()
    planner = Planner()
    settled = planner.plan(REQUEST, scenario=scenario)
    assert settled.success, settled.message
    assert [s.label.split(":")[0] for s in settled.stages] == ["feasible", "optimal"]
    assert settled.stages[0].iterations > 3
    monkeypatch.setattr(planner_module, "UNBOUNDED_FEASIBILITY_MAX_ITER", 3, raising=False)
    handed = planner.plan(REQUEST, scenario=scenario)
    assert handed.success, handed.message
    first, *within = handed.stages
    assert first.label == f"{UNBOUNDED_STAGE_PREFIX}{settled.stages[0].label}"
    assert first.outcome is Outcome.MAX_ITERATIONS and first.iterations == 3
    # the solve within the limits runs the whole chain from the same start
    assert [s.label for s in within] == [s.label for s in settled.stages]
    assert handed.iterations == 3 + sum(s.iterations for s in within)
    # the limits (2000 N) are far from the plan's forces: the same optimum
    assert handed.cost == pytest.approx(settled.cost, rel=1e-4)
