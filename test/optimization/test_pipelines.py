"""Solve pipelines as scenario data (scenario ``reference.pipeline`` / ``erm.pipeline``).

The mechanism on the block (seconds): parsing and rejection by name, a feasibility
stage (no running cost) then the optimal stage warm-started from it, labels and reports
per stage, the slack-variable complementarity (the authors' nlcc_mode 2), stage IPOPT
options and sigmas, and that a scenario without a pipeline plans exactly as before.

The shipped cart and hopper pipelines, measured (slow: about 2 minutes on 2 cores): the
authors' chain for the cart (feasibility without running cost through slack
complementarity, then the optimal solve warm-started from it; each ERM from the optimal
plan) against the plain strict solve from the same guess, under the same cost function.
The numbers are in docs/replay-and-study.md ("Solve pipelines") and docs/results.md.
"""

import copy

import numpy as np
import pytest
import yaml

from erm_planner.planner import UNBOUNDED_STAGE_PREFIX, PlanRequest
from erm_planner.request import InvalidRequestError, resolve_request
from erm_planner.scenario import (PipelineStage, ReferenceSection, Scenario, config_dir,
                                  load_scenario)


def _block_data():
    with open(config_dir() / "block.yaml") as f:
        return yaml.safe_load(f)


def _scenario(reference_pipeline=None, erm_pipeline=None):
    data = copy.deepcopy(_block_data())
    data.setdefault("reference", {})
    data.setdefault("erm", {})
    if reference_pipeline is not None:
        data["reference"]["pipeline"] = reference_pipeline
    if erm_pipeline is not None:
        data["erm"]["pipeline"] = erm_pipeline
    return Scenario.from_mapping(data, source="test")


FEASIBLE_OPTIMAL = [{"label": "feasible", "running_cost": False},
                    {"label": "optimal"}]


def test_pipeline_parses_into_typed_stages():
    s = _scenario([{"label": "feasible", "handling": "slack", "running_cost": False,
                    "relaxation_schedule": [1, 0], "solver": {"max_iter": 50}},
                   {"label": "optimal"}])
    first, second = s.reference.pipeline
    assert first == PipelineStage("feasible", "slack", (1.0, 0.0), False, {"max_iter": 50})
    assert second.handling is None and second.relaxation_schedule is None
    assert second.running_cost is True


@pytest.mark.parametrize("stage, words", [
    ({"label": "x", "max_iters": 3}, ["max_iters", "running_cost"]),
    ({"handling": "strict"}, ["label"]),
    ({"label": "x", "running_cost": "no"}, ["running_cost"]),
    ({"label": "x", "relaxation_schedule": ["a"]}, ["relaxation_schedule"]),
    ({"label": "x", "relaxation_schedule": []}, ["relaxation_schedule"]),
    ({"label": "x", "height_sigma": -1}, ["height_sigma"]),
])
def test_pipeline_stage_errors_name_the_key(stage, words):
    with pytest.raises(ValueError) as err:
        _scenario([stage])
    for word in words:
        assert word in str(err.value)
    assert "pipeline[0]" in str(err.value)


@pytest.mark.parametrize("key, value, words", [
    ("warm_start_multipliers", "yes", ["warm_start_multipliers", "true or false"]),
    ("warm_start_multipliers", True, ["warm_start_multipliers", "pipeline"]),
    ("warm_start_solver", "fast", ["warm_start_solver", "mapping"]),
    ("warm_start_solver", {"mu_init": 1e-4}, ["warm_start_solver", "pipeline"]),
])   # the True and mu_init cases conflict with the pipeline below
def test_reference_warm_start_key_errors_name_the_key(key, value, words):
    data = copy.deepcopy(_block_data())
    data["reference"] = {key: value, "pipeline": [{"label": "x"}]}
    with pytest.raises(ValueError) as err:
        Scenario.from_mapping(data, source="test")
    for word in words:
        assert word in str(err.value)


@pytest.mark.heavy
def test_reference_warm_start_solver_applies_to_the_stages_after_the_first(planner):
    """reference.warm_start_solver: IPOPT options of the relaxation stages after the
    first only (the hopper's warm-started stages); max_iter 1 makes that visible."""
    data = copy.deepcopy(_block_data())
    data["reference"] = {"relaxation_schedule": [0.1, 0.01, 0.0],
                         "warm_start_solver": {"max_iter": 1}}
    s = Scenario.from_mapping(data, source="test")
    result = planner.plan(PlanRequest(model="block", method="reference"), scenario=s)
    first, *later = result.stages
    assert first.iterations > 1 and first.outcome.value == "success"
    assert later and all(st.iterations == 1 for st in later), result.stages
    assert later[0].outcome.value == "max_iterations"


def test_pipeline_must_be_a_list():
    with pytest.raises(ValueError, match="list of stages"):
        _scenario({"label": "x"})


def test_unknown_pipeline_handling_is_a_request_error():
    s = _scenario([{"label": "x", "handling": "erm-friction"}])
    with pytest.raises(InvalidRequestError) as err:
        resolve_request(PlanRequest(model="block"), s)
    assert err.value.field == "scenario" and "erm-friction" in str(err.value)


def test_resolved_pipeline_fills_defaults_and_layers_options():
    data = copy.deepcopy(_block_data())
    data["solver"] = {"tol": 1e-7, "max_iter": 100}
    data["reference"] = {"pipeline": [{"label": "feasible", "running_cost": False,
                                       "solver": {"max_iter": 200, "mu_init": 0.1}},
                                      {"label": "optimal", "relaxation_schedule": [0.1, 0]}]}
    s = Scenario.from_mapping(data)
    req = resolve_request(PlanRequest(model="block", solver_options={"mu_init": 0.01}), s)
    feasible, optimal = req.reference_pipeline
    assert feasible["handling"] == "strict" and feasible["relaxation_schedule"] == [0.0]
    # scenario < stage < request
    assert feasible["solver_options"] == {"tol": 1e-7, "max_iter": 200, "mu_init": 0.01}
    assert optimal["relaxation_schedule"] == [0.1, 0.0] and optimal["running_cost"]
    assert req.erm_pipeline == []
    # the plan's request records the pipeline (JSON round trip)
    assert type(req).from_dict(req.to_dict()) == req


def test_shipped_scenarios_without_pipeline_resolve_empty():
    req = resolve_request(PlanRequest(model="block"), load_scenario("block"))
    assert req.reference_pipeline == [] and req.erm_pipeline == []


@pytest.mark.heavy
def test_feasible_then_optimal_reference(planner):
    s = _scenario(FEASIBLE_OPTIMAL)
    result = planner.plan(PlanRequest(model="block", method="reference"), scenario=s)
    assert result.success, result.message
    labels = [r.label for r in result.stages]
    assert labels == ["feasible: strict s=0", "optimal: strict s=0"]
    feasible, optimal = result.stages
    assert feasible.objective == pytest.approx(0.0, abs=1e-9)   # no running cost
    assert optimal.objective > 0 and optimal.iterations > 0
    assert result.iterations == feasible.iterations + optimal.iterations
    # it lands at the plain reference's optimum (the block's problem has one)
    plain = planner.plan(PlanRequest(model="block", method="reference"))
    assert result.cost == pytest.approx(plain.cost, rel=1e-5)
    np.testing.assert_allclose(result.q, plain.q, atol=1e-4)


@pytest.mark.heavy
def test_slack_handling_solves_the_same_problem(planner):
    s = _scenario([{"label": "feasible", "handling": "slack", "running_cost": False},
                   {"label": "optimal", "handling": "slack"}])
    result = planner.plan(PlanRequest(model="block", method="reference"), scenario=s)
    assert result.success, result.message
    assert [r.handling for r in result.stages] == ["slack", "slack"]
    assert result.max_complementarity_violation <= 1e-6
    plain = planner.plan(PlanRequest(model="block", method="reference"))
    assert result.cost == pytest.approx(plain.cost, rel=1e-4)


@pytest.mark.heavy
def test_stage_solver_options_apply_to_that_stage(planner):
    s = _scenario([{"label": "feasible", "running_cost": False, "solver": {"max_iter": 2}},
                   {"label": "optimal"}])
    result = planner.plan(PlanRequest(model="block", method="reference"), scenario=s)
    first = result.stages[0]
    assert first.iterations == 2 and first.outcome.value == "max_iterations"
    # a stage that ran out of iterations still warm-starts the next, as a schedule does
    assert result.stages[1].iterations > 0
    assert result.success


@pytest.mark.heavy
def test_erm_pipeline_intermediate_sigma_then_request_sigma(planner, block_reference):
    s = _scenario(erm_pipeline=[{"label": "erm at 0.1", "friction_sigma": 0.1},
                                {"label": "erm"}])
    ref, _ = block_reference
    result = planner.plan(PlanRequest(model="block", method="erm", friction_sigma=0.01),
                          scenario=s, warm_start=ref)
    assert result.success, result.message
    labels = [r.label for r in result.stages]
    assert labels[0].startswith("erm at 0.1: erm-friction") and labels[1].startswith("erm: ")
    # the first stage solved the ERM at sigma 0.1 from the reference: the same solve
    at_01 = planner.plan(PlanRequest(model="block", method="erm", friction_sigma=0.1),
                         warm_start=ref)
    assert result.stages[0].objective == pytest.approx(at_01.stages[0].objective, rel=1e-9)
    assert result.stages[0].iterations == at_01.stages[0].iterations
    # the plan is the request's problem (sigma 0.01) at the point the chain reached
    assert result.request.friction_sigma == 0.01
    assert result.stages[1].objective != pytest.approx(result.stages[0].objective)


@pytest.mark.heavy
def test_worst_case_runs_the_reference_pipeline_at_lowest_friction(planner):
    s = _scenario(FEASIBLE_OPTIMAL)
    result = planner.plan(PlanRequest(model="block", method="worst-case"), scenario=s)
    assert result.success, result.message
    assert [r.label for r in result.stages] == ["worst-case mu=0.3 feasible: strict s=0",
                                                "worst-case mu=0.3 optimal: strict s=0"]
    assert all(r.friction == 0.3 for r in result.stages)


def test_paper_comparison_rows_from_a_study_table():
    from types import SimpleNamespace

    from erm_planner.study.paper import format_paper_table, paper_comparison

    nan = float("nan")
    table = [{"label": "reference", "method": "reference", "sigma": nan,
              "plan_clearance_mean": 0.70, "plan_clearance_max": 1.0},
             {"label": "erm sigma=0.1", "method": "erm", "sigma": 0.1,
              "plan_clearance_mean": 0.80, "plan_clearance_max": 1.1}]
    result = SimpleNamespace(
        config=SimpleNamespace(model="cart"), table=table, plans={},
        row=lambda label: next(r for r in table if r["label"] == label))
    rows = paper_comparison(result)
    assert [r["paper"] for r in rows] == ["0.79", "about 0.84 (0.84-0.87)"]
    assert [r["ours"] for r in rows] == [0.70, 0.80]
    assert "0.800" in format_paper_table(rows)
    result.config.model = "hopper"
    rows = paper_comparison(result)
    assert len(rows) == 9 and all(not np.isfinite(r["ours"]) for r in rows)   # no such sigmas


@pytest.mark.heavy
def test_proximal_feasibility_stays_near_its_start(planner):
    """A feasibility stage with ``proximal`` is the projection of its start onto the
    feasible set (as the authors' SNOPT takes minimum-norm steps from the guess)."""
    from erm_planner.planner import Planner

    def distance(stage):
        s = _scenario([{"label": "feasible", "running_cost": False, **stage}])
        req = resolve_request(PlanRequest(model="block", method="reference"), s)
        guess = Planner.initial_guess(planner.model("block"), req)["x"]
        result = planner.plan(req)
        assert result.success, result.message
        x = np.hstack([result.q, result.v]).T
        return float(np.sum((x - guess)[:, 1:] ** 2)), result

    free, _ = distance({})
    near, result = distance({"proximal": 1.0})
    assert near <= free
    # the stage's objective is the proximal term itself, the plan's cost excludes it
    h = 1.0 / 100
    assert result.stages[0].objective == pytest.approx(0.5 * h * near, rel=1e-6)


def test_proximal_parameters_default_to_zero():
    from erm_planner.optimization.transcription import ParameterLayout

    layout = ParameterLayout(2, 1, 0, knots=3)
    base = dict(h=0.1, friction_mean=0.5, friction_sigma=0, height_mean=0, height_sigma=0,
                erm_weight=1, relaxation=0, distance_scale=1, penalty_ratio=0.1, standoff=0,
                goal_state=[0, 0], state_weights=[1, 1], control_weights=[1], frictions=[])
    p = layout.pack(**base)
    assert layout.split(p)["proximal_weight"] == 0 and not np.any(layout.split(p)["proximal_point"])
    p = layout.pack(**base, proximal_weight=2.0, proximal_point=np.arange(6.0))
    assert layout.split(p)["proximal_weight"] == 2.0
    np.testing.assert_array_equal(layout.split(p)["proximal_point"], np.arange(6.0))


# --- the shipped cart and hopper chains (slow)

def _mean_tip_distance(planner, plan) -> float:
    model = planner.model("cart")
    return float(np.mean([float(np.min(np.asarray(model.phi(q, 0.0)))) for q in plan.q]))


@pytest.fixture(scope="module")
def cart_pipeline_reference(planner):
    return planner.plan(PlanRequest(model="cart", method="reference"))


@pytest.mark.slow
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


@pytest.mark.slow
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


@pytest.mark.slow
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


@pytest.mark.slow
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


@pytest.mark.slow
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
