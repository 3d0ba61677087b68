"""Contact-physics diagnostics against hand-made plans and a real solve."""

from __future__ import annotations

import math

import numpy as np
import pytest

from erm_planner.diagnostics import ContactDiagnostics, contact_diagnostics
from erm_planner.planner import Planner, PlanRequest
from erm_planner.request import resolve_request
from erm_planner.result import PlanResult
from erm_planner.robots import GRAVITY, get_robot


def _block_plan(heights, lam_n, lam_t, force_units="force", knots=None):
    """A block 'plan' whose contact heights and forces are given knot by knot."""
    n = len(heights)
    knots = knots or n + 1
    req = resolve_request(PlanRequest(model="block", knots=knots))
    q = np.zeros((knots, 2))
    q[:, 1] = 0.5
    q[1:, 1] = 0.5 + np.asarray(heights)            # phi of interval k is at q_{k+1}
    zeros = np.zeros((n, 1))
    return PlanResult(status="success", message="", request=req, force_units=force_units,
                      coordinate_names=["x", "z"], control_names=["force_x"],
                      contact_names=["bottom"], time=np.linspace(0, 1, knots), q=q,
                      v=np.zeros((knots, 2)), u=zeros, lambda_normal=np.c_[lam_n],
                      lambda_tangent_pos=np.c_[lam_t], lambda_tangent_neg=zeros,
                      gamma=zeros)


def test_diagnostics_of_a_hand_made_plan():
    model = get_robot("block").model()
    weight = model.total_mass * GRAVITY
    # phi: 0, 0.005, 0.02 (1 cm above: at distance), -0.003 (penetration), 0.5
    heights = [0.0, 0.005, 0.02, -0.003, 0.5]
    lam_n = [9.81, 2.0, 3.0, 5.0, 0.05]             # 0.05 N < 1 % of the weight (0.098 N)
    lam_t = [4.0, 0.0, 2.5, 0.0, 0.0]               # mu = 0.5: excess 4 - 4.905 < 0, 2.5 - 1.5
    d = contact_diagnostics(model, _block_plan(heights, lam_n, lam_t))
    assert d.min_phi == pytest.approx(-0.003)
    assert d.distance_impulse_fraction == pytest.approx((3.0 + 0.05) / sum(lam_n))
    assert d.max_phi_under_load == pytest.approx(0.02)   # the 0.5 m knot carries too little
    assert d.friction_cone_excess == pytest.approx(1.0)
    assert d.friction_cone_excess_ratio == pytest.approx(1.0 / weight)


def test_impulse_units_scale_the_load_threshold():
    model = get_robot("block").model()
    h = 1.0 / 5
    # 0.05 N*s per interval is above 1 % of weight x h (0.0196 N*s): loaded
    d = contact_diagnostics(model, _block_plan([0.0, 0.3, 0.0, 0.0, 0.0],
                                               [1.0, 0.05, 1.0, 1.0, 1.0], [0.0] * 5,
                                               force_units="impulse", knots=6))
    assert h == pytest.approx(0.2)
    assert d.max_phi_under_load == pytest.approx(0.3)


@pytest.mark.heavy
def test_a_solved_plan_carries_its_diagnostics_through_json(tmp_path):
    plan = Planner().plan(PlanRequest(model="block", knots=21))
    d = plan.contact
    assert abs(d.min_phi) < 1e-6 and d.distance_impulse_fraction == 0.0
    assert d.friction_cone_excess <= 1e-6          # the strict friction cone holds
    plan.to_json(tmp_path / "p.json")
    back = PlanResult.from_json(tmp_path / "p.json")
    assert back.contact == d
    assert math.isnan(ContactDiagnostics.from_dict(None).min_phi)


def test_planned_trajectory_carries_the_diagnostics():
    from erm_planner.ros import conversions as conv
    from erm_planner_msgs.msg import PlanRequest as PlanRequestMsg

    plan = _block_plan([0.0, 0.02, 0.0], [9.81, 3.0, 9.81], [0.0, 0.0, 0.0])
    plan.contact = contact_diagnostics(get_robot("block").model(), plan)
    msg = conv.trajectory_from_result(plan, PlanRequestMsg())
    assert msg.min_phi == pytest.approx(0.0, abs=1e-12)
    assert msg.distance_impulse_fraction == pytest.approx(3.0 / 22.62)
    assert msg.max_phi_under_load == pytest.approx(0.02)
    back = conv.result_from_trajectory(msg)
    assert back.contact.distance_impulse_fraction == plan.contact.distance_impulse_fraction
    error = conv.error_trajectory(PlanRequestMsg(), "invalid_request", "bad")
    assert math.isnan(error.min_phi) and math.isnan(error.friction_cone_excess)
