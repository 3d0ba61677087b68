"""The sliding block (paper V-A): reference, ERM limits, the Fig. 2 pattern.

Residuals are recomputed from the JSON with plain numpy written from the
block's equations of motion, not from the transcription's functions.
"""

import json

import numpy as np
import pytest

from erm_planner.planner import PlanRequest
from erm_planner.result import PlanResult

G = 9.81


def block_residuals(data: dict):
    """Backward-Euler defects and complementarity pairs of a 1 kg block plan (force units)."""
    q, v, u = (np.asarray(data[k]) for k in ("q", "v", "u"))
    lam_n = np.asarray(data["lambda_normal"])[:, 0]
    lam_tp = np.asarray(data["lambda_tangent_pos"])[:, 0]
    lam_tm = np.asarray(data["lambda_tangent_neg"])[:, 0]
    gamma = np.asarray(data["gamma"])[:, 0]
    t = np.asarray(data["time"])
    h = t[1] - t[0]
    mu = data["request"]["friction_mean"]
    mass = 1.0
    x, z, vx, vz = q[:, 0], q[:, 1], v[:, 0], v[:, 1]
    defects = np.concatenate([
        x[1:] - x[:-1] - h * vx[1:],
        z[1:] - z[:-1] - h * vz[1:],
        mass * (vx[1:] - vx[:-1]) - h * (u[:, 0] + lam_tp - lam_tm),
        mass * (vz[1:] - vz[:-1]) + h * mass * G - h * lam_n,
    ])
    phi = z[1:] - 0.5
    pairs = {
        "normal": (phi, lam_n),
        "sliding_pos": (gamma + vx[1:], lam_tp),
        "sliding_neg": (gamma - vx[1:], lam_tm),
        "friction": (mu * lam_n - lam_tp - lam_tm, gamma),
    }
    return defects, pairs


def test_reference_converges_to_goal(block_reference):
    result, path = block_reference
    data = json.loads(path.read_text())
    assert data["status"] == "success"
    assert data["solver_status"] == "Solve_Succeeded"
    final = np.concatenate([data["q"][-1], data["v"][-1]])
    np.testing.assert_allclose(final, data["request"]["goal_state"], atol=1e-6)
    initial = np.concatenate([data["q"][0], data["v"][0]])
    np.testing.assert_allclose(initial, data["request"]["initial_state"], atol=1e-6)


def test_reference_residuals_recomputed_from_json(block_reference):
    _, path = block_reference
    data = json.loads(path.read_text())
    defects, pairs = block_residuals(data)
    assert np.max(np.abs(defects)) <= 1e-8
    for name, (a, b) in pairs.items():
        assert np.min(a) >= -1e-6, name
        assert np.min(b) >= -1e-6, name
        assert np.max(a * b) <= 1e-6, name
    # the reported figures agree with the recomputed ones
    assert data["max_dynamics_residual"] <= 1e-8
    assert data["max_complementarity_violation"] <= 1e-6


def test_reference_physics(block_reference):
    """It slides the whole way: normal force = weight, kinetic friction = mu m g."""
    result, _ = block_reference
    np.testing.assert_allclose(result.lambda_normal[:, 0], G, atol=1e-4)
    friction = result.lambda_tangent_pos[:, 0] - result.lambda_tangent_neg[:, 0]
    moving = np.abs(result.v[1:, 0]) > 1e-3
    np.testing.assert_allclose(friction[moving], -0.5 * G * np.sign(result.v[1:, 0][moving]),
                               atol=1e-4)


def test_json_round_trip(block_reference, tmp_path):
    result, path = block_reference
    back = PlanResult.from_json(path)
    for key in PlanResult.ARRAYS:
        np.testing.assert_array_equal(getattr(back, key), getattr(result, key))
    assert back.request == result.request
    assert back.request.request_id == "ref"


@pytest.mark.heavy
def test_erm_converges_to_reference_as_sigma_vanishes(planner, block_reference):
    """Remark 1 / section VI-C: sigma_mu = 1e-4 gives (nearly) the reference."""
    reference, _ = block_reference
    for formulation, handling in (("complementarity", "erm-friction"),
                                  ("penalty", "erm-friction-penalty")):
        erm = planner.plan(PlanRequest(model="block", method="erm", friction_sigma=1e-4,
                                       formulation=formulation), warm_start=reference)
        assert erm.success, erm.summary()
        assert erm.request.contact_handling == handling
        assert np.mean((erm.states - reference.states) ** 2) < 1e-6
        assert np.mean((erm.u - reference.u) ** 2) < 1e-4


@pytest.mark.heavy
def test_erm_without_warm_start_solves_reference_first(planner):
    erm = planner.plan(PlanRequest(model="block", method="erm", friction_sigma=1e-3))
    assert erm.success
    # the block scenario: a strict reference, then the ERM with the sliding pairs as a penalty
    assert [s.handling for s in erm.stages] == ["strict", "erm-friction-penalty"]


def test_worst_case_uses_lowest_friction(planner):
    result = planner.plan(PlanRequest(model="block", method="worst-case",
                                      worst_case_frictions=[0.7, 0.3, 0.5]))
    assert result.success
    assert result.stages[-1].friction == pytest.approx(0.3)
    friction = result.lambda_tangent_pos[:, 0] - result.lambda_tangent_neg[:, 0]
    moving = np.abs(result.v[1:, 0]) > 1e-3
    np.testing.assert_allclose(np.abs(friction[moving]), 0.3 * G, atol=1e-4)


def test_worst_case_starts_on_the_sliding_branch_of_its_lowest_friction(planner):
    """The worst case's start point is a complementarity point of the stage it starts
    (the reference at the lowest friction), and the worst case is that reference: the
    same plan as the reference requested at that friction (an independent solve)."""
    from erm_planner.request import resolve_request

    request = PlanRequest(model="block", method="worst-case", goal_state=[8.0, 0.5, 0.0, 0.0],
                          worst_case_frictions=[0.7, 0.3, 0.5])
    guess = planner.initial_guess(planner.model("block"), resolve_request(request), 0.3)
    sliding = guess["lambda_tangent_pos"] + guess["lambda_tangent_neg"]
    moving = (guess["lambda_normal"] > 0) & (guess["gamma"] > 0)
    assert np.count_nonzero(moving) >= 90
    np.testing.assert_allclose(sliding[moving], 0.3 * G)
    worst = planner.plan(request)
    same = planner.plan(PlanRequest(model="block", goal_state=[8.0, 0.5, 0.0, 0.0],
                                    friction_mean=0.3))
    assert worst.success and same.success
    assert worst.cost == pytest.approx(same.cost, rel=1e-9)
    np.testing.assert_allclose(worst.u, same.u, atol=1e-5)
    defects, pairs = block_residuals(json.loads(json.dumps(worst.to_dict())))
    assert np.max(np.abs(defects)) <= 1e-8
    for name in ("normal", "sliding_pos", "sliding_neg"):
        a, b = pairs[name]
        assert np.min(a) >= -1e-6 and np.min(b) >= -1e-6 and np.max(a * b) <= 1e-6, name


@pytest.mark.heavy
def test_robust_lcp_counterpart_solves(planner, block_reference):
    result = planner.plan(PlanRequest(model="block", method="worst-case",
                                      contact_handling="robust-lcp",
                                      worst_case_frictions=[0.3, 0.7]))
    assert result.success, result.summary()
    # the friction force obeys the cone of the lowest friction in the set
    friction = result.lambda_tangent_pos[:, 0] + result.lambda_tangent_neg[:, 0]
    assert np.all(friction <= 0.3 * result.lambda_normal[:, 0] + 1e-6)


def test_second_request_of_same_shape_reuses_solver(planner):
    planner.plan(PlanRequest(model="block", method="reference", knots=21))
    builds = planner.solvers.builds
    other = planner.plan(PlanRequest(model="block", method="reference", knots=21,
                                     friction_mean=0.4, goal_state=[3.0, 0.5, 0.0, 0.0]))
    assert other.success
    assert planner.solvers.builds == builds
    np.testing.assert_allclose(other.q[-1], [3.0, 0.5], atol=1e-6)


@pytest.mark.slow
def test_erm_moderate_sigma_shortens_sliding_and_pushes_harder(planner, block_reference):
    """Fig. 2: at sigma_mu = 0.3 friction acts over fewer knots and the push is stronger."""
    reference, _ = block_reference
    erm = planner.plan(PlanRequest(model="block", method="erm", friction_sigma=0.3),
                       warm_start=reference)
    assert erm.success, erm.summary()
    np.testing.assert_allclose(erm.q[-1], reference.q[-1], atol=1e-6)

    def sliding_knots(res):
        friction = res.lambda_tangent_pos[:, 0] - res.lambda_tangent_neg[:, 0]
        return int(np.sum(np.abs(friction) > 1e-3))

    assert sliding_knots(erm) < sliding_knots(reference)
    assert np.max(np.abs(erm.u)) > 2 * np.max(np.abs(reference.u))


def test_progress_is_reported_per_iteration(planner):
    seen = []
    result = planner.plan(PlanRequest(model="block", knots=31), on_progress=seen.append)
    assert result.success
    assert len(seen) >= result.iterations
    assert seen[0].stages == 1 and seen[0].stage_label.startswith("reference")
    assert all(np.isfinite(p.iteration.primal_infeasibility) for p in seen)
    assert seen[-1].iteration.primal_infeasibility <= 1e-6


def test_stop_request_cancels_the_solve(planner):
    calls = {"n": 0}

    def should_stop():
        calls["n"] += 1
        return calls["n"] >= 3

    result = planner.plan(PlanRequest(model="block", knots=31), should_stop=should_stop)
    assert result.status == "canceled"
    assert result.solver_status == "User_Requested_Stop"
    assert result.iterations <= 3


@pytest.mark.heavy
def test_time_limit_gives_timeout(planner):
    result = planner.plan(PlanRequest(model="block", method="erm", friction_sigma=0.3,
                                      knots=51, max_solve_time=1e-3))
    assert result.status == "timeout"
    assert not result.success


@pytest.mark.heavy
def test_unreachable_goal_is_a_failure_not_a_success(planner):
    # the block has no vertical actuation: it cannot end 2 m above the ground at rest
    result = planner.plan(PlanRequest(model="block", knots=21,
                                      goal_state=[5.0, 2.5, 0.0, 0.0],
                                      solver_options={"max_iter": 300}))
    assert not result.success
    assert result.status in ("infeasible", "solver_failed", "max_iterations")
    assert result.solver_status != "Solve_Succeeded"


def test_terrain_mean_height_shifts_phi(planner):
    """Terrain 0.2 m higher: the block rides 0.2 m higher, with the same horizontal plan."""
    base = planner.plan(PlanRequest(model="block", knots=21))
    raised = planner.plan(PlanRequest(model="block", knots=21, height_mean=0.2,
                                      initial_state=[0.0, 0.7, 0.0, 0.0],
                                      goal_state=[5.0, 0.7, 0.0, 0.0]))
    assert raised.success
    np.testing.assert_allclose(raised.q[:, 1], 0.7, atol=1e-6)
    np.testing.assert_allclose(raised.q[:, 0], base.q[:, 0], atol=1e-5)
    np.testing.assert_allclose(raised.u, base.u, atol=1e-4)


def test_solver_cache_is_bounded():
    from erm_planner.planner import Planner

    small = Planner()
    small.solvers.max_size = 2
    for knots in (5, 6, 7):
        assert small.plan(PlanRequest(model="block", knots=knots)).success
    assert len(small.solvers) == 2
    builds = small.solvers.builds
    small.plan(PlanRequest(model="block", knots=7))      # still cached
    assert small.solvers.builds == builds
    small.plan(PlanRequest(model="block", knots=5))      # evicted: rebuilt
    assert small.solvers.builds == builds + 1


def test_multipliers_are_the_kkt_multipliers(block_reference):
    """The result's multipliers, read back from JSON, satisfy stationarity in u.

    With L = f + lambda^T g, d/du_k of the running cost h/2 R u_k^2 and of the vx
    dynamics defect m (vx_{k+1} - vx_k) - h (u_k + ...) gives h R u_k - h nu_k = 0:
    the defect multiplier of the x-velocity row equals R u_k at every knot.
    """
    _, path = block_reference
    data = json.loads(path.read_text())
    multipliers = PlanResult.from_dict(data).multipliers
    u = np.asarray(data["u"])[:, 0]
    R = data["request"]["control_weights"][0]
    nu = np.asarray(multipliers["defect"]).reshape(-1, 4)[:, 2]    # (x, z, vx, vz) rows
    assert np.max(np.abs(nu - R * u)) <= 1e-6 * np.max(np.abs(R * u))
    assert np.abs(R * u).max() > 1.0                                # not trivially zero
    assert np.all(np.asarray(multipliers["bound_u"]) == 0.0)        # u has no bounds


@pytest.mark.heavy
def test_erm_warm_start_reuses_multipliers_to_the_same_optimum(planner, block_reference):
    """The block scenario warm-starts the ERM from the reference's multipliers too: a
    result read from JSON warm-starts exactly as the in-memory one, and the optimum is the
    one a primal-only warm start reaches."""
    result, path = block_reference
    from_json = PlanResult.from_json(path)
    request = PlanRequest(model="block", method="erm", friction_sigma=1e-3)
    in_memory = planner.plan(request, warm_start=result)
    read_back = planner.plan(request, warm_start=from_json)
    assert in_memory.success and read_back.success
    assert in_memory.iterations == read_back.iterations
    assert in_memory.cost == pytest.approx(read_back.cost, rel=1e-12)
    primal_only = planner.plan(
        PlanRequest(model="block", method="erm", friction_sigma=1e-3,
                    solver_options={"warm_start_init_point": "no"}), warm_start=result)
    assert primal_only.success
    assert in_memory.cost == pytest.approx(primal_only.cost, rel=1e-6)
    assert "friction_a" not in in_memory.multipliers      # the ERM NLP has no friction rows
    assert "friction_a" in result.multipliers


@pytest.mark.heavy
def test_a_plan_solved_again_within_the_actuator_limits_counts_both_solves(planner):
    """A plan whose unbounded controls exceed control_limits is solved again with the
    bounds; its result counts both solves: the first one's stages (marked) come first,
    and the iterations add up over every stage reported."""
    from erm_planner.planner import UNBOUNDED_STAGE_PREFIX
    free = planner.plan(PlanRequest(model="block", knots=41))
    limit = 0.8 * float(np.max(np.abs(free.u)))
    bounded = planner.plan(PlanRequest(model="block", knots=41, control_limits=[limit]))
    assert bounded.success, bounded.summary()
    assert float(np.max(np.abs(bounded.u))) <= limit * (1 + 1e-6)
    labels = [s.label for s in bounded.stages]
    assert labels[0] == UNBOUNDED_STAGE_PREFIX + free.stages[0].label, labels
    assert bounded.stages[0].iterations == free.iterations
    assert not labels[-1].startswith(UNBOUNDED_STAGE_PREFIX)
    assert bounded.iterations == sum(s.iterations for s in bounded.stages) > free.iterations
    assert bounded.solve_time >= sum(s.solve_time for s in bounded.stages) * 0.99
