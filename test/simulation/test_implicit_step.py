"""The implicit (backward-Euler) step where plain Newton does not end on a solution
(erm_planner/simulation/simulator.py, lcp.py; docs/robots.md "Plan against simulation").

The states in test/data/implicit_steps.json are knots of the hopper's and Solo 12's
reference plans: the hopper's toe sliding at the friction cone's edge (full Newton steps
cycle there), its flat foot with toe and heel down (the tangent rows of the step's LCP
equal to round-off: Lemke's first path ends in an ill-conditioned basis), and Solo 12's
front-right foot sliding under load (the step has two solutions). Every step is checked
against the planner's equations computed here from the model: momentum balance with M,
C and J at q+, and the complementarity conditions at q+.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from erm_planner.simulation.simulator import Simulator, replay  # noqa: F401
from erm_planner.simulation.terrain import Terrain

CASES = json.loads((Path(__file__).parents[1] / "data" / "implicit_steps.json").read_text())


def _case(name):
    c = CASES[name]
    return (np.array(c["q"]), np.array(c["v"]), np.array(c["u"]), float(c["dt"]),
            Terrain(c["friction"], c["height"]))


def _equations(model, q, v, u, h, terrain, step) -> dict:
    """The residuals of the planner's backward-Euler equations at the step's end:
    momentum (N s), and per complementarity pair the violation of z >= 0, w >= 0 and
    |z w| (w: phi(q+), gamma +- J_T v+, mu p_N - p_T+ - p_T-)."""
    qp, vp, z = step.q, step.v, step.z
    nc = model.nc
    pN, pT, pTm, gamma = z[:nc], z[nc:2 * nc], z[2 * nc:3 * nc], z[3 * nc:4 * nc]
    JN = np.asarray(model.normal_jacobian(qp))
    JT = np.asarray(model.tangent_jacobian(qp))
    R = (np.asarray(model.mass_matrix(qp)) @ (vp - v)
         + h * (np.asarray(model.bias_forces(qp, vp)).ravel() - model.B @ u)
         - JN.T @ pN - JT.T @ (pT - pTm))
    phi = np.asarray(model.phi(qp, terrain.height)).ravel()
    slide = JT @ vp
    pairs = [(pN, phi), (pT, gamma + slide), (pTm, gamma - slide),
             (gamma, terrain.friction * pN - pT - pTm)]
    comp = max(max(0.0, -a.min(), -b.min(), float(np.abs(a * b).max())) for a, b in pairs)
    return {"momentum": float(np.abs(R).max()), "complementarity": comp, "slide": slide}


def _assert_solves(model, q, v, u, h, terrain, step):
    assert not step.failure, step.failure
    eq = _equations(model, q, v, u, h, terrain, step)
    assert eq["momentum"] <= 1e-7, eq
    assert eq["complementarity"] <= 1e-7, eq
    return eq


def test_a_step_where_full_newton_steps_cycle_is_solved_damped():
    """The hopper's toe at the friction cone's edge: full Newton steps do not converge
    (30 iterations, v still changing by 4e-5); the damped iteration (a line search on
    the equations' residual) ends on a solution, and says so."""
    sim = Simulator("hopper", integrator="implicit")
    q, v, u, h, terrain = _case("hopper_cone_edge")
    step = sim.step(q, v, u, h, terrain)
    _assert_solves(sim.model, q, v, u, h, terrain, step)
    assert "line_search" in step.fallback.split()


def test_nearly_dependent_contact_rows_are_solved_by_the_implicit_step():
    """Toe and heel of the hopper's flat foot both down: the semi-implicit LCP (the
    implicit step's start) defeats Lemke's first path; the implicit step still ends on
    the planner's equations, not on the (regularized) semi-implicit step."""
    sim = Simulator("hopper", integrator="implicit")
    q, v, u, h, terrain = _case("hopper_flat_foot")
    step = sim.step(q, v, u, h, terrain)
    eq = _assert_solves(sim.model, q, v, u, h, terrain, step)
    assert np.all(step.z[:2] > 0.0)               # both contacts carry load
    assert np.abs(eq["slide"][0] - eq["slide"][1]) < 1e-6    # the foot's points move alike


def test_lemke_on_dependent_rows_falls_back_on_other_covering_vectors():
    """The flat foot's semi-implicit LCP: Lemke's method with d = 1 ends in a basis that
    does not solve it; solve_lcp answers from another covering vector's path, with a
    solution checked here (z >= 0, w = A z + b >= 0, z . w = 0)."""
    from erm_planner.simulation.lcp import OTHER_COVERING, lemke, solve_lcp
    sim = Simulator("hopper", integrator="implicit")
    q, v, u, h, terrain = _case("hopper_flat_foot")
    A, b = sim.lcp(q, v, u, h, terrain)
    assert not lemke(A, b)[2].ok
    z, w, status, how = solve_lcp(A, b, 1e-10)
    assert status.ok and how == OTHER_COVERING
    w = A @ z + b
    assert z.min() >= 0.0 and w.min() >= -1e-10 and np.abs(z * w).max() <= 1e-10


def test_fallbacks_are_counted_and_an_unsolved_step_stops_the_replay():
    """Two knot intervals from the cone-edge state: the replay's record counts the steps a
    fallback solved (``step_fallbacks``); with a tolerance no step can reach, the first
    step fails and the replay stops there as ``lcp_failed`` (never kept silently)."""
    from erm_planner.simulation.outcomes import STOP_LCP
    q, v, u, h, terrain = _case("hopper_cone_edge")
    knots = np.array([0.0, h, 2 * h])
    controls = np.vstack([u, u])
    solved = Simulator("hopper", integrator="implicit").simulate(q, v, controls, knots,
                                                                 terrain, h)
    assert solved["status"] == "ok" and not solved["lcp_failures"]
    assert solved["step_fallbacks"].get("line_search", 0) >= 1
    strict = Simulator("hopper", integrator="implicit", implicit_tol=1e-300)
    out = strict.simulate(q, v, controls, knots, terrain, h)
    assert out["status"] == "aborted" and out["stop_reason"] == STOP_LCP
    assert "implicit step" in out["lcp_failures"][0][1]
    assert np.all(np.isnan(out["q"][1:]))


@pytest.mark.heavy
def test_the_step_continues_the_previous_contact_mode(robot_registry_restored):
    """Solo 12's front-right foot sliding under load: the step has two solutions, the
    foot sliding on (the plan's) and the foot sticking. The simulator takes the one in
    the previous step's contact mode: from the sliding mode the foot slides (gamma > 0,
    friction at the cone's edge), from no contact it sticks (Lemke's solution); both
    solve the planner's equations, checked here."""
    from erm_planner.robots import get_robot
    from erm_planner.scenario import config_dir
    c = CASES["solo12_sliding_foot"]
    model = get_robot(str(config_dir() / "robots" / "solo12.yaml")).model()
    sim = Simulator(model, integrator="implicit")
    q, v, u, h, terrain = _case("solo12_sliding_foot")
    sliding_mode = np.array(c["sliding_mode"])
    slid = sim.step(q, v, u, h, terrain, sliding_mode)
    stuck = sim.step(q, v, u, h, terrain)
    nc, foot = model.nc, 1                      # the front-right foot
    slid_eq = _assert_solves(model, q, v, u, h, terrain, slid)
    stuck_eq = _assert_solves(model, q, v, u, h, terrain, stuck)
    assert np.max(np.abs(slid.v - stuck.v)) > 1.0            # two solutions
    np.testing.assert_array_equal(slid.basis, sliding_mode)  # the mode continued
    pN, pT, pTm, gamma = (slid.z[i * nc + foot] for i in range(4))
    assert gamma > 1e-3 and abs(slid_eq["slide"][foot] - gamma) <= 1e-7
    assert abs(terrain.friction * pN - pT - pTm) <= 1e-7 and pN > 0
    assert stuck.z[3 * nc + foot] <= 1e-9 and abs(stuck_eq["slide"][foot]) <= 1e-7
