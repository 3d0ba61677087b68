"""The penalty formulation, the polish stage and the Gauss-Newton Hessian (solve speed).

Each plan is checked against the strict complementarity conditions recomputed with numpy
from the returned trajectories, not against numbers of an earlier run.
"""

from __future__ import annotations

import dataclasses

import casadi as ca
import numpy as np
import pytest
import yaml

from erm_planner.optimization.distributions import GAUSSIAN
from erm_planner.optimization.treatments import get_contact_handling
from erm_planner.optimization.transcription import build_transcription
from erm_planner.outcome import Outcome
from erm_planner.planner import Planner, PlanRequest
from erm_planner.request import resolve_request
from erm_planner.robots import get_robot
from erm_planner.scenario import Scenario, config_dir, load_scenario

KNOTS = 41


@pytest.fixture(scope="module")
def planner():
    return Planner()


@pytest.fixture(scope="module")
def reference(planner):
    ref = planner.plan(PlanRequest(model="block", knots=KNOTS))
    assert ref.success
    return ref


def sliding_violation(plan) -> float:
    """max over knots of the sliding pairs' a*b, -a (gamma +- v_x pairs with lambda_T+-),
    recomputed from the plan: the block's tangential velocity is v_x."""
    vt = plan.v[1:, 0:1]
    worst = 0.0
    for a, b in ((plan.gamma + vt, plan.lambda_tangent_pos),
                 (plan.gamma - vt, plan.lambda_tangent_neg)):
        worst = max(worst, float(np.max(a * b)), float(np.max(-a)), float(np.max(-b)))
    return worst


@pytest.mark.heavy
def test_penalty_plans_meet_the_strict_conditions(planner, reference):
    for sigma in (0.03, 0.3):
        plan = planner.plan(PlanRequest(model="block", method="erm", knots=KNOTS,
                                        friction_sigma=sigma), warm_start=reference)
        assert plan.success, plan.summary()
        assert plan.request.contact_handling == "erm-friction-penalty"
        assert sliding_violation(plan) <= plan.request.complementarity_tolerance
        phi = plan.q[1:, 1] - 0.5
        assert np.max(np.abs(phi * plan.lambda_normal[:, 0])) <= 1e-6   # normal pair: strict
        strict = planner.plan(PlanRequest(model="block", method="erm", knots=KNOTS,
                                          friction_sigma=sigma, formulation="complementarity"),
                              warm_start=reference)
        assert strict.success
        # the same optimum (or a better one) as the paper's form
        assert plan.cost <= strict.cost * (1 + 1e-4)


def _scenario(**changes):
    return dataclasses.replace(load_scenario("block"), **changes)


@pytest.mark.heavy
def test_a_weak_penalty_is_polished_on_the_strict_nlp(planner, reference):
    """With rho = 1e-3 beta the penalty is not exact at sigma 0.01 (the sliding pairs end
    violated), so the planner polishes the point on erm-friction."""
    scenario = _scenario(penalty_ratio=1e-3)
    plan = planner.plan(PlanRequest(model="block", method="erm", knots=KNOTS,
                                    friction_sigma=0.01), scenario=scenario,
                        warm_start=reference)
    labels = [s.label for s in plan.stages]
    assert labels[-1].startswith("polish (erm-friction)"), labels
    assert plan.success and sliding_violation(plan) <= 1e-6


@pytest.mark.heavy
def test_a_plan_that_misses_the_tolerance_is_never_reported_converged(planner, reference):
    req = resolve_request(PlanRequest(model="block", method="erm", knots=KNOTS,
                                      friction_sigma=0.01))
    req = dataclasses.replace(req, complementarity_tolerance=1e-14)   # below IPOPT's 1e-8
    plan = planner.plan(req, warm_start=reference)
    assert plan.status is Outcome.SOLVER_FAILED and not plan.success
    assert "complementarity conditions are violated" in plan.message
    assert plan.stages[-1].label.startswith("polish")


@pytest.mark.heavy
def test_gaussian_gauss_newton_weights_match_monte_carlo():
    """E[2 grad r grad r^T] of r = min(z, m + s xi), against samples of xi."""
    z, m, s = 0.3, 0.25, 0.1
    inputs, W = GAUSSIAN.gauss_newton(ca.DM([z]), ca.DM([m]), ca.DM([s]))
    W = np.asarray(ca.evalf(W))
    xi = np.random.default_rng(0).standard_normal(2_000_000)
    f_branch = m + s * xi < z
    # grad r with respect to (z, m, s): (1, 0, 0) on the z branch, (0, 1, xi) on the F branch
    g = np.zeros((xi.size, 3))
    g[~f_branch, 0] = 1.0
    g[f_branch, 1] = 1.0
    g[f_branch, 2] = xi[f_branch]
    mc = 2.0 * g.T @ g / xi.size
    np.testing.assert_allclose(W, mc, atol=3e-3)
    assert np.min(np.linalg.eigvalsh(W)) >= -1e-12                  # positive semidefinite


@pytest.mark.heavy
def test_gauss_newton_hessian_solves_the_same_nlp(planner, reference):
    """Gradients are exact with either Hessian: both converge to the same KKT point."""
    exact = planner.plan(PlanRequest(model="block", method="erm", knots=KNOTS,
                                     friction_sigma=1e-3), warm_start=reference)
    gn = planner.plan(PlanRequest(model="block", method="erm", knots=KNOTS,
                                  friction_sigma=1e-3, hessian="gauss-newton"),
                      warm_start=reference)
    assert exact.success and gn.success
    assert gn.cost == pytest.approx(exact.cost, rel=1e-7)
    np.testing.assert_allclose(gn.u, exact.u, atol=1e-4 * np.max(np.abs(exact.u)))


def test_gauss_newton_hessian_drops_only_product_curvature():
    """At a point, the Gauss-Newton Hessian equals the exact one for a handling whose only
    nonlinear terms it keeps (the strict block: products are its only dropped rows), once
    the product rows' multipliers are zero."""
    model = get_robot("block").build()
    handling = get_contact_handling("strict")
    tr = build_transcription(model, 6, handling, hessian="gauss-newton")
    w = np.random.default_rng(1).uniform(0.1, 1.0, tr.nlp["x"].shape[0])
    p = tr.parameters.pack(h=0.2, friction_mean=0.5, friction_sigma=0.0, height_mean=0.0,
                           height_sigma=0.0, erm_weight=1e4, relaxation=0.0, distance_scale=1.0,
                           penalty_ratio=0.1, standoff=1e-3, goal_state=[5, 0.5, 0, 0],
                           state_weights=[1, 1, 1, 1], control_weights=[100.0], frictions=[])
    lam_g = np.random.default_rng(2).normal(size=tr.nlp["g"].shape[0])
    for name, rows in tr.constraint_groups.items():
        if name.endswith("_product"):
            lam_g[rows] = 0.0
    x, pp = tr.nlp["x"], tr.nlp["p"]
    lf, lg = ca.SX.sym("lf"), ca.SX.sym("lg", tr.nlp["g"].shape[0])
    exact = ca.Function("h", [x, pp, lf, lg],
                        [ca.triu(ca.hessian(lf * tr.nlp["f"] + ca.dot(lg, tr.nlp["g"]), x)[0])])
    np.testing.assert_allclose(np.asarray(tr.hess_lag(w, p, 1.0, lam_g)),
                               np.asarray(exact(w, p, 1.0, lam_g)), atol=1e-9)


@pytest.mark.heavy
def test_nonpenetrating_distance_erm_keeps_phi_and_bounds_the_standoff(planner):
    """phi >= 0 and phi * lambda_N <= 0.01 m x 1 % of the weight, recomputed from the plan."""
    fields = dict(model="block", method="erm", knots=31, height_sigma=0.05)
    plain = planner.plan(PlanRequest(**fields))
    safe = planner.plan(PlanRequest(**fields, contact_handling="erm-distance-nonpenetrating"))
    assert plain.success and safe.success, (plain.summary(), safe.summary())
    phi = safe.q[1:, 1] - 0.5
    lam = safe.lambda_normal[:, 0]
    assert np.min(phi) >= -1e-7
    bound = 0.01 * 0.01 * 9.81
    assert np.max(phi * lam) <= bound + 1e-7
    assert safe.contact.min_phi >= -1e-7
    # it pays for that with a cost no lower than the paper's form
    assert safe.cost >= plain.cost * (1 - 1e-6)


def test_cart_formulations_resolve_to_their_warm_start_paths():
    """The cart's default formulation (warm-barrier) keeps the complementarity handlings
    and starts its ERM stage with a small monotone barrier; ``formulation:
    complementarity`` gives IPOPT's default path, as before; the reference is the same."""
    default = resolve_request(PlanRequest(model="cart", method="erm", height_sigma=0.01))
    paper = resolve_request(PlanRequest(model="cart", method="erm", height_sigma=0.01,
                                        formulation="complementarity"))
    assert (default.formulation, paper.formulation) == ("warm-barrier", "complementarity")
    assert default.contact_handling == paper.contact_handling == "erm-distance"
    assert default.warm_stage_solver_options["mu_strategy"] == "monotone"
    assert default.warm_stage_solver_options["mu_init"] == pytest.approx(1e-6)
    assert "mu_strategy" not in paper.warm_stage_solver_options
    penalty = resolve_request(PlanRequest(model="cart", method="erm", height_sigma=0.01,
                                          formulation="penalty"))
    assert penalty.contact_handling == "erm-distance-penalty"
    assert "mu_strategy" not in penalty.warm_stage_solver_options
    assert default.reference_pipeline == paper.reference_pipeline
    # a friction sigma under warm-barrier still picks the complementarity handling
    friction = resolve_request(PlanRequest(model="cart", method="erm", friction_sigma=0.1))
    assert friction.contact_handling == "erm-friction"
    # the block (no per-formulation options) plans warm-barrier like complementarity
    block = resolve_request(PlanRequest(model="block", method="erm", friction_sigma=0.1,
                                        formulation="warm-barrier"))
    assert block.contact_handling == "erm-friction"


def test_the_cart_formulation_options_stay_with_its_erm_requests():
    """erm.formulation_warm_start_solver is the ERM method's: a cart robust-LCP worst case
    (a stage warm-started from the reference) keeps erm.warm_start_solver, IPOPT's
    default barrier."""
    worst = resolve_request(PlanRequest(model="cart", method="worst-case",
                                        contact_handling="robust-lcp"))
    assert "mu_strategy" not in worst.warm_stage_solver_options
    erm = resolve_request(PlanRequest(model="cart", method="erm", height_sigma=0.01))
    assert erm.warm_stage_solver_options["mu_strategy"] == "monotone"


@pytest.mark.parametrize("options, words", [({"fast": {}}, r"unknown formulations \['fast'\]"),
                                            ({"complementarity": [1]},
                                             r"complementarity: expected a mapping")])
def test_bad_formulation_options_in_a_scenario_are_named(options, words):
    with open(config_dir() / "cart.yaml") as f:
        data = yaml.safe_load(f)
    data["erm"]["formulation_warm_start_solver"] = options
    with pytest.raises(ValueError, match=rf"erm: formulation_warm_start_solver.*{words}"):
        Scenario.from_mapping(data, source="test")


@pytest.mark.heavy
def test_plan_command_selects_the_formulation(tmp_path):
    from erm_planner.cli import main
    from erm_planner.result import PlanResult

    out = tmp_path / "erm.json"
    assert main(["plan", "--model", "block", "--method", "erm", "--friction-sigma", "0.1",
                 "--knots", "31", "--formulation", "complementarity",
                 "--output", str(out)]) == 0
    plan = PlanResult.from_json(out)
    assert plan.request.formulation == "complementarity"
    assert plan.request.contact_handling == "erm-friction"
    assert sliding_violation(plan) <= 1e-6


@pytest.mark.heavy
def test_the_block_erm_stage_stops_at_its_optimum_before_the_regularization_detour(planner):
    """config/block.yaml's ERM stage tolerance (tol 1e-7): at sigma 0.0316 the stage reaches
    its optimum, then at IPOPT's 1e-8 spends tens of iterations on a cut step that returns
    to the same point. Same optimum, fewer iterations; both meet the strict conditions."""
    reference = planner.plan(PlanRequest(model="block"))
    fields = dict(model="block", method="erm", friction_sigma=0.031623)
    shipped = planner.plan(PlanRequest(**fields), warm_start=reference)
    tight = planner.plan(PlanRequest(**fields, solver_options={"tol": 1e-8}),
                         warm_start=reference)
    assert shipped.success and tight.success
    assert shipped.cost == pytest.approx(tight.cost, rel=1e-8)
    for plan in (shipped, tight):
        assert sliding_violation(plan) <= plan.request.complementarity_tolerance
    assert shipped.iterations <= 200                             # the budget: <= 200 a stage
    assert shipped.iterations < tight.iterations - 20
