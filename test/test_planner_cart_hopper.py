"""Cart (paper V-B) and hopper (V-C): the reference solves and ERM raises clearance.

Clearances are recomputed from the returned joint trajectories with the model's
forward kinematics written out here (not the model's own contact function).
"""

import dataclasses

import numpy as np
import pytest

from erm_planner.planner import PlanRequest
from erm_planner.scenario import ReferenceSection, load_scenario

pytestmark = pytest.mark.slow


def cart_tip_height(q, pivot_height=1.5, link=1.0):
    theta1, theta2 = q[:, 1], q[:, 2]
    return pivot_height - link * np.cos(theta1) - link * np.cos(theta1 + theta2)


def hopper_foot_heights(q, link=1.0, half_foot=1.0 / 6.0):
    """Heights of toe and heel, N x 2."""
    y, a1 = q[:, 1], q[:, 2]
    a2, a3 = a1 + q[:, 3], a1 + q[:, 3] + q[:, 4]
    ankle = y - link * np.cos(a1) - link * np.cos(a2)
    return np.stack([ankle - half_foot * np.cos(a3), ankle + half_foot * np.cos(a3)], axis=1)


@pytest.fixture(scope="module")
def cart_reference(planner):
    return planner.plan(PlanRequest(model="cart", method="reference"))


def test_cart_reference_solves(cart_reference):
    ref = cart_reference
    assert ref.success, ref.summary()
    assert ref.max_complementarity_violation <= 1e-6
    assert ref.max_dynamics_residual <= 1e-8
    np.testing.assert_allclose(cart_tip_height(ref.q)[[0, -1]], [0.0, 0.0], atol=1e-6)
    np.testing.assert_allclose(ref.q[-1, 0], 5.0, atol=1e-6)


@pytest.mark.parametrize("sigma_phi", [0.01, 0.0464])   # m; the paper's 0.1 and 0.46 (x 0.1 m)
def test_cart_distance_erm_raises_mean_tip_height(planner, cart_reference, sigma_phi):
    erm = planner.plan(PlanRequest(model="cart", method="erm", height_sigma=sigma_phi),
                       warm_start=cart_reference)
    assert erm.success, erm.summary()
    assert erm.request.contact_handling == "erm-distance"
    assert cart_tip_height(erm.q).mean() > cart_tip_height(cart_reference.q).mean() + 1e-3


@pytest.fixture(scope="module")
def hopper_reference(planner):
    return planner.plan(PlanRequest(model="hopper", method="reference"))


def test_hopper_reference_from_zero_guess_through_relaxation(hopper_reference):
    ref = hopper_reference
    assert ref.success, ref.summary()
    assert ref.request.initial_guess == "zeros"
    assert [s.relaxation for s in ref.stages] == [10.0, 1.0, 0.1, 0.01, 1e-3, 1e-4, 0.0]
    assert ref.stages[-1].relaxation == 0.0 and ref.stages[-1].outcome == "success"
    assert ref.max_complementarity_violation <= 1e-6
    feet = hopper_foot_heights(ref.q)
    assert feet.min() >= -1e-6
    assert np.all(ref.q[:, 2:] >= np.radians([-90, -120, 30]) - 1e-6)
    assert np.all(ref.q[:, 2:] <= np.radians([90, 60, 150]) + 1e-6)


def test_hopper_combined_erm_raises_foot_clearance(planner, hopper_reference):
    ref_feet = hopper_foot_heights(hopper_reference.q).max()
    ref_base = hopper_reference.q[:, 1].mean()
    clearances, base_rise = [], []
    for sigma_phi in (0.05, 0.28, 0.5):
        erm = planner.plan(PlanRequest(model="hopper", method="erm", friction_sigma=0.01,
                                       height_sigma=sigma_phi), warm_start=hopper_reference)
        assert erm.success, erm.summary()
        assert erm.request.contact_handling == "erm-combined"
        clearances.append(hopper_foot_heights(erm.q).max())
        base_rise.append(erm.q[:, 1].mean() - ref_base)
    assert clearances[0] > ref_feet
    assert clearances == sorted(clearances), clearances
    # the base rises much less than the foot does
    for clearance, rise in zip(clearances, base_rise):
        assert rise < 0.5 * (clearance - ref_feet)


def cart_enforced_violation(plan, enforce_normal=True) -> float:
    """The largest violation of the cart's complementarity pairs recomputed from the plan
    (at the friction coefficient it was planned for) with the kinematics written out here:
    the tip's tangential velocity xdot + cos(theta1) theta1dot + cos(theta1 + theta2)
    (theta1dot + theta2dot) and, when the normal pair is enforced (not replaced by the
    distance ERM), the tip height."""
    q, v = plan.q[1:], plan.v[1:]
    theta1, theta12 = q[:, 1], q[:, 1] + q[:, 2]
    vt = (v[:, 0] + np.cos(theta1) * v[:, 1] + np.cos(theta12) * (v[:, 1] + v[:, 2]))[:, None]
    lam_n, lam_p, lam_m, gamma = (plan.lambda_normal, plan.lambda_tangent_pos,
                                  plan.lambda_tangent_neg, plan.gamma)
    mu = plan.request.friction_mean
    pairs = [(gamma + vt, lam_p), (gamma - vt, lam_m), (mu * lam_n - lam_p - lam_m, gamma)]
    if enforce_normal:
        pairs.append((cart_tip_height(q)[:, None], lam_n))
    worst = float(np.max(-np.minimum(lam_n, 0.0)))
    for a, b in pairs:
        worst = max(worst, float(np.max(a * b)), float(np.max(-a)), float(np.max(-b)))
    return worst


@pytest.mark.parametrize("sigma_phi", [0.01, 0.1])
def test_cart_default_erm_meets_the_conditions_at_no_higher_cost(planner, cart_reference,
                                                                sigma_phi):
    """The cart's default (formulation warm-barrier: a small monotone barrier from the
    reference) against formulation: complementarity (IPOPT's default path), both from the
    same reference: both meet the strict conditions that stay enforced, recomputed from
    the trajectories, and the default costs no more (measured: the same optimum at
    0.01 m, 7.7 % lower at 0.1 m, in 344 instead of 1007 iterations)."""
    assert cart_enforced_violation(cart_reference) <= 1e-6
    plans = {form: planner.plan(PlanRequest(model="cart", method="erm", height_sigma=sigma_phi,
                                            formulation=form), warm_start=cart_reference)
             for form in ("warm-barrier", "complementarity")}
    for form, plan in plans.items():
        assert plan.success, (form, plan.summary())
        assert plan.request.contact_handling == "erm-distance"
        assert cart_enforced_violation(plan, enforce_normal=False) <= 1e-6, form
        assert plan.max_dynamics_residual <= 1e-8
    assert plans["warm-barrier"].cost <= plans["complementarity"].cost * (1 + 1e-6)


def _hopper_scenario(schedule, warm_start_multipliers):
    """config/hopper.yaml with another reference section."""
    return dataclasses.replace(load_scenario("hopper"), reference=ReferenceSection(
        relaxation_schedule=tuple(schedule), warm_start_multipliers=warm_start_multipliers))


def strict_violation(planner, plan) -> float:
    """max over knots and contacts of a*b, -a, -b for the normal, friction-cone and sliding
    pairs, recomputed from the plan: phi from the forward kinematics above, the tangential
    velocity J_T(q_k+1) v_k+1 (lambda_k pairs with knot k+1)."""
    model = planner.model("hopper")
    q, v = plan.q[1:], plan.v[1:]
    phi = hopper_foot_heights(q) - plan.request.height_mean
    vt = np.stack([np.asarray(model.tangent_jacobian(qk)) @ vk for qk, vk in zip(q, v)])
    lam_t = plan.lambda_tangent_pos + plan.lambda_tangent_neg
    pairs = ((phi, plan.lambda_normal),
             (plan.request.friction_mean * plan.lambda_normal - lam_t, plan.gamma),
             (plan.gamma + vt, plan.lambda_tangent_pos),
             (plan.gamma - vt, plan.lambda_tangent_neg))
    return max(max(float(np.max(a * b)), float(np.max(-a)), float(np.max(-b)))
               for a, b in pairs)


def test_hopper_reference_stages_reuse_multipliers_when_the_scenario_says(planner):
    """reference.warm_start_multipliers: a relaxation stage after the first starts from
    the previous stage's multipliers, so repeating a solved stage is nearly free (without
    them IPOPT starts its duals afresh); the plans meet the strict conditions. 31 knots
    (the full 101 take 10-40 s a chain); about 15 s on 2 loaded cores."""
    plans = {}
    for reuse in (True, False):
        scenario = _hopper_scenario([1.0, 1.0, 0.0, 0.0],
                                    warm_start_multipliers=reuse)
        plans[reuse] = planner.plan(PlanRequest(model="hopper", method="reference", knots=31),
                                    scenario=scenario)
    for plan in plans.values():
        assert plan.success, plan.summary()
        assert strict_violation(planner, plan) <= plan.request.complementarity_tolerance
    with_multipliers, without = ([s.iterations for s in plans[r].stages] for r in (True, False))
    assert with_multipliers[0] == without[0]           # the first stage is the same solve
    assert with_multipliers[1] < without[1] / 2, (with_multipliers, without)
    assert with_multipliers[3] < without[3] / 2, (with_multipliers, without)


def test_hopper_reference_continuation_candidates_meet_strict_complementarity(planner):
    """The shipped schedule (10 .. 0) and the fastest candidate measured in
    docs/notebook/performance.md (from s = 1, each later stage from the previous multipliers) both
    end at strict local optima of the same NLP: the conditions recomputed from the plans
    hold and their costs are within a few percent (which is lower depends on the knots:
    the reason the candidate is not the default). 31 knots, about 10 s."""
    shipped = planner.plan(PlanRequest(model="hopper", method="reference", knots=31))
    candidate = planner.plan(
        PlanRequest(model="hopper", method="reference", knots=31),
        scenario=_hopper_scenario([1.0, 0.1, 0.01, 1e-3, 1e-4, 0.0],
                                  warm_start_multipliers=True))
    for plan in (shipped, candidate):
        assert plan.success, plan.summary()
        assert plan.stages[-1].relaxation == 0.0
        assert strict_violation(planner, plan) <= plan.request.complementarity_tolerance
        assert hopper_foot_heights(plan.q).min() >= -1e-6
    assert abs(candidate.cost / shipped.cost - 1) < 0.05, (candidate.cost, shipped.cost)
