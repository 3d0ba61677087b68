"""The solve plan a request resolves to: typed, frozen, self-describing, and what the
planner runs (erm_planner/solve_plan.py, docs/architecture.md)."""
import dataclasses
import json

import pytest

from erm_planner.library import PlanLibrary
from erm_planner.planner import Planner, PlanRequest
from erm_planner.request import ResolvedRequest, resolve_request
from erm_planner.outcome import Outcome
from erm_planner.solve_plan import (DEFAULT_SOLVER_OPTIONS, UNUSABLE_WARM_START,
                                    WARM_START_INIT_POINT, SolvePlan, Stage, Start,
                                    layered_options)

KNOTS = 11


def test_the_plan_is_typed_frozen_and_survives_json():
    req = resolve_request(PlanRequest(model="block", method="erm", friction_sigma=0.1))
    plan = req.plan
    assert isinstance(plan, SolvePlan) and all(isinstance(s, Stage) for s in plan.stages)
    with pytest.raises(dataclasses.FrozenInstanceError):
        plan.stages[0].relaxation = 1.0            # type: ignore[misc]
    assert plan.problem.robot == "block" and plan.problem.knots == req.knots
    reference, erm = plan.stages
    assert (reference.label, reference.handling, reference.reference) == \
        ("reference s=0", "strict", True)
    assert erm.handling == req.contact_handling and not erm.reference
    assert erm.friction == req.friction_mean and erm.friction_sigma is None   # the request's
    # the block's erm.warm_start_multipliers: the ERM stage starts from the reference's
    # multipliers; the reference (from the initial guess) does not
    assert erm.reuse_multipliers and erm.solver_options[WARM_START_INIT_POINT] == "yes"
    assert WARM_START_INIT_POINT not in reference.solver_options
    assert WARM_START_INIT_POINT not in erm.ipopt_options(have_multipliers=False)
    # fully layered: the library's defaults under the scenario's solver
    assert erm.solver_options["linear_solver"] == DEFAULT_SOLVER_OPTIONS["linear_solver"]
    assert erm.solver_options["mumps_scaling"] == 8                 # config/block.yaml
    again = ResolvedRequest.from_json(json.loads(json.dumps(req.to_json())))
    assert again == req and again.plan == plan


def test_the_start_rule_is_the_plans():
    planner = Planner()
    near = PlanRequest(model="block", method="erm", friction_sigma=0.1, knots=KNOTS)
    req = resolve_request(near)
    plan = req.plan
    erm = planner.plan(near)
    reference = planner.plan(PlanRequest(model="block", method="reference", knots=KNOTS))
    assert erm.success and reference.success
    cold = plan.stages_for(Start.cold(), "erm")
    warm = plan.stages_for(Start.given(erm, KNOTS), "erm")
    other = plan.stages_for(Start.stored_plan(reference, req), "erm")
    same = plan.stages_for(Start.stored_plan(erm, req), "erm")
    assert cold == list(plan.stages)
    assert warm == other == [s for s in plan.stages if not s.reference]
    assert same == list(plan.stages[-1:])
    everything = dataclasses.replace(plan, stored_plan_stages="all")
    assert everything.stages_for(Start.stored_plan(erm, req), "erm") == warm


def test_a_start_names_what_it_starts_from():
    planner = Planner()
    req = resolve_request(PlanRequest(model="block", knots=KNOTS))
    plan = planner.plan(req)
    assert plan.success
    given = Start.given(plan, KNOTS)
    assert (given.source, given.stored, given.note) == ("plan", False, "")
    assert given.iterate is not None and given.iterate.knots == KNOTS
    # a warm start of other knots, or a failed plan, is not used: cold, saying so
    for unusable in (Start.given(plan, KNOTS + 2),
                     Start.given(dataclasses.replace(plan, status=Outcome.MAX_ITERATIONS),
                                 KNOTS)):
        assert (unusable.source, unusable.iterate) == ("cold", None)
        assert unusable.note == UNUSABLE_WARM_START
    stored = Start.stored_plan(plan, resolve_request(PlanRequest(model="block", knots=21)),
                               entry="e1", distance=0.5)
    assert (stored.source, stored.stored, stored.same_handling) == ("library", True, True)
    assert (stored.entry, stored.distance) == ("e1", 0.5)
    assert stored.iterate is not None and stored.iterate.knots == 21
    shifted = Start.stored_plan(plan, resolve_request(PlanRequest(model="block", method="erm",
                                                                  knots=KNOTS)))
    assert (shifted.source, shifted.stored, shifted.same_handling) == ("plan", True, False)


def test_the_planner_runs_the_plans_stages_from_each_start():
    """Cold: the whole chain; from a stored plan of the same handling (library start):
    only its final stage, as the resolved plan says."""
    planner = Planner(library=PlanLibrary())
    cold = planner.plan(PlanRequest(model="block", method="erm", friction_sigma=0.1,
                                    knots=KNOTS, start="cold"))
    assert cold.success, cold.message
    assert [s.label for s in cold.stages] == [s.label for s in cold.request.plan.stages]
    near = planner.plan(PlanRequest(model="block", method="erm", friction_sigma=0.2,
                                    knots=KNOTS))
    assert near.success and near.start.source == "library"
    final = near.request.plan.stages_for(
        Start.stored_plan(cold, near.request, entry=near.start.entry), "erm")
    assert [s.label for s in near.stages] == [s.label for s in final] == \
        [near.request.plan.stages[-1].label]


def test_a_request_without_its_plan_does_not_load():
    data = resolve_request(PlanRequest(model="block")).to_dict()
    del data["plan"]
    with pytest.raises(ValueError, match="no solve plan"):
        ResolvedRequest.from_dict(data)


def test_option_layers_in_order_defaults_scenario_stage_node_request():
    options = layered_options({"tol": 1e-6, "mu_init": 0.1, "max_iter": 100},
                              {"mu_init": 0.2, "bound_push": 1e-3},
                              node_options={"ipopt.max_iter": 50, "bound_push": 1e-4},
                              request_options={"max_iter": 40})
    assert options == {**DEFAULT_SOLVER_OPTIONS, "tol": 1e-6, "mu_init": 0.2,
                       "bound_push": 1e-4, "max_iter": 40}
