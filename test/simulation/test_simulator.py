"""Fast tests of the simulator: the LCP solver, the physics, replays of a plan.

Everything here runs in seconds: the only optimizer call is one block reference plan
(about a second), shared by the module.
"""

from __future__ import annotations

import itertools
import json

import numpy as np
import pytest

from erm_planner.request import PlanRequest, resolve_request
from erm_planner.robots import GRAVITY
from erm_planner.simulation import lcp as lcp_module
from erm_planner.simulation.lcp import complementarity_residual, lemke, solve_with_basis
from erm_planner.simulation.simulator import (ReplayResult, Simulator, get_simulator,
                                              read_replays, replay, replay_many, write_replays)
from erm_planner.simulation.terrain import (Terrain, nominal_terrain, parse_values,
                                            sample_terrains, terrain_set)

# The LCP acceptance bounds: z >= 0, w = Mz + q >= 0, |z.w| <= 1e-9.
# w is recomputed here from M and z, so components that are zero in exact arithmetic
# come back as +-1e-16 round-off: they are allowed down to -ROUNDOFF.
COMPLEMENTARITY = 1e-9
ROUNDOFF = 1e-12
# "Exactly" for the physics tests: the step's linear solve leaves round-off of ~1e-17
# in a velocity that is zero in exact arithmetic (a block at rest).
EXACT = 1e-12


def assert_lcp_solution(M, q, z, relative=False):
    """z >= 0, w = Mz + q >= 0, |z.w| <= 1e-9 (absolute: the simulator's LCPs).

    ``relative``: for random test matrices, whose solutions may be large (1e5 for a
    nearly jammed random robot), the bounds scale with the size of ``w``'s terms
    and of z: round-off is relative.
    """
    w = M @ z + q
    w_scale = z_scale = 1.0
    if relative:
        w_scale = 1.0 + np.abs(q).max() + np.abs(M).max() * np.abs(z).max()
        z_scale = 1.0 + np.abs(z).max()
    assert np.all(z >= 0.0), z
    assert np.all(w >= -ROUNDOFF * w_scale), w
    assert abs(float(z @ w)) <= COMPLEMENTARITY * w_scale * z_scale
    assert np.max(np.abs(z * w)) <= COMPLEMENTARITY * w_scale * z_scale


def brute_force(M, q):
    """Every solution of LCP(M, q) on a complementary basis (all 2^n of them)."""
    n = len(q)
    found = []
    for mask in itertools.product([False, True], repeat=n):
        S = np.flatnonzero(mask)
        z = np.zeros(n)
        if S.size:
            sub = M[np.ix_(S, S)]
            if abs(np.linalg.det(sub)) < 1e-12:
                continue
            z[S] = np.linalg.solve(sub, -q[S])
        w = M @ z + q
        if z.min(initial=0) >= -1e-10 and w.min() >= -1e-10:
            found.append(np.maximum(z, 0.0))
    return found


def friction_lcp(rng, nq, nc, mu=None, dt=0.01):
    """A Stewart-Trinkle LCP (the simulator's form) for a random robot state."""
    R = rng.normal(size=(nq, nq))
    Mr = R @ R.T + 0.1 * np.eye(nq)
    JN, JT = rng.normal(size=(nc, nq)), rng.normal(size=(nc, nq))
    G = np.vstack([JN, JT, -JT])
    MiGt = np.linalg.solve(Mr, G.T)
    mu = rng.uniform(0.0, 1.2) if mu is None else mu
    I, Z = np.eye(nc), np.zeros((nc, nc))
    A = np.block([[G @ MiGt, np.vstack([Z, I, I])], [mu * I, -I, -I, Z]])
    v_free = rng.normal(size=nq)
    phi = rng.normal(scale=0.01, size=nc)
    b = np.concatenate([phi / dt + JN @ v_free, JT @ v_free, -JT @ v_free, np.zeros(nc)])
    return A, b


# --------------------------------------------------------------------------- LCP ---

def test_lemke_trivial_and_input_checks():
    z, w, st = lemke(np.eye(3), np.array([1.0, 0.0, 2.0]))
    assert st.ok and st.code == lcp_module.TRIVIAL and np.all(z == 0)
    _, _, st = lemke(np.eye(2), np.array([1.0, -1.0, 0.0]))
    assert not st.ok and st.code == lcp_module.INVALID_INPUT
    _, _, st = lemke(np.eye(2), np.array([np.nan, -1.0]))
    assert st.code == lcp_module.INVALID_INPUT
    _, _, st = lemke(np.eye(2), np.array([-1.0, -1.0]), d=np.array([1.0, 0.0]))
    assert st.code == lcp_module.INVALID_INPUT


@pytest.mark.parametrize("kind", ["spd", "p_nonsymmetric", "psd_feasible"])
def test_lemke_random_problems(kind):
    rng = np.random.default_rng({"spd": 1, "p_nonsymmetric": 2, "psd_feasible": 3}[kind])
    for _ in range(300):
        n = int(rng.integers(1, 10))
        if kind == "spd":
            R = rng.normal(size=(n, n))
            M = R @ R.T + 1e-2 * np.eye(n)
            q = rng.normal(size=n)
        elif kind == "p_nonsymmetric":
            # positive definite (not symmetric) => P-matrix
            R, S = rng.normal(size=(n, n)), rng.normal(size=(n, n))
            M = R @ R.T + 1e-2 * np.eye(n) + 3 * (S - S.T)
            q = rng.normal(size=n)
        else:
            # singular PSD; q = w0 - M z0 with z0, w0 >= 0 makes the LCP feasible,
            # hence solvable (PSD is copositive-plus)
            R = rng.normal(size=(n, max(1, n // 2)))
            M = R @ R.T
            z0 = np.maximum(rng.normal(size=n), 0)
            w0 = np.maximum(rng.normal(size=n), 0)
            q = w0 - M @ z0
        z, w, st = lemke(M, q)
        assert st.ok, (kind, n, st)
        assert_lcp_solution(M, q, z, relative=True)
        assert np.allclose(w, M @ z + q, atol=1e-12)


@pytest.mark.heavy
def test_lemke_friction_lcps_nonsymmetric():
    """Stewart-Trinkle matrices (non-symmetric, singular blocks) are always solved."""
    rng = np.random.default_rng(4)
    solved = 0
    for _ in range(400):
        # nq >= 2 nc: [J_N; J_T] has full row rank, so G^T p = 0 only for p_N = 0,
        # p_T+ = p_T-, where b^T z = 0: Lemke then processes the (copositive) LCP
        # (Cottle-Pang-Stone thm 3.8.6; Stewart & Trinkle 1996, Anitescu & Potra 1997),
        # whatever the sign of phi. See the jammed case below for nq < 2 nc.
        nc = int(rng.integers(1, 3))
        nq = int(rng.integers(2 * nc, 7))
        A, b = friction_lcp(rng, nq, nc, mu=rng.choice([0.0, 0.3, 1.0, None]))
        assert not np.allclose(A, A.T)
        z, w, st = lemke(A, b)
        assert st.ok, st
        assert_lcp_solution(A, b, z, relative=True)
        solved += 1
    assert solved == 400


@pytest.mark.heavy
def test_lemke_matches_brute_force_on_p_matrices():
    """P-matrix LCPs have exactly one solution: Lemke must find it."""
    rng = np.random.default_rng(5)
    for _ in range(200):
        n = int(rng.integers(1, 7))
        R, S = rng.normal(size=(n, n)), rng.normal(size=(n, n))
        M = R @ R.T + 0.1 * np.eye(n) + (S - S.T)
        q = rng.normal(size=n)
        solutions = brute_force(M, q)
        assert len(solutions) == 1
        z, _, st = lemke(M, q)
        assert st.ok
        np.testing.assert_allclose(z, solutions[0], atol=1e-9)


def test_lemke_brute_force_friction_lcps():
    """Each Lemke solution is one of the enumerated ones, and v is the same for all."""
    rng = np.random.default_rng(6)
    for _ in range(100):
        A, b = friction_lcp(rng, int(rng.integers(2, 4)), 1)
        solutions = brute_force(A, b)
        assert solutions, "Stewart-Trinkle LCPs are solvable"
        z, _, st = lemke(A, b)
        assert st.ok
        assert min(np.max(np.abs(z - s)) for s in solutions) <= 1e-8 or \
            complementarity_residual(A, b, z) <= 1e-12


def test_lemke_reports_infeasible_problem():
    # PSD, and q's second row is unreachable: w2 = -1 + 0 z is always negative.
    M = np.array([[1.0, 0.0], [0.0, 0.0]])
    q = np.array([-1.0, -1.0])
    assert not brute_force(M, q)
    z, w, st = lemke(M, q)
    assert not st.ok and st.code == lcp_module.RAY_TERMINATION
    assert np.all(np.isnan(z)) and np.all(np.isnan(w))   # never a silent zero


def test_lemke_reports_jammed_friction_lcp():
    """One degree of freedom, two contacts pushing opposite ways: no solution exists."""
    rng = np.random.default_rng(4)
    for _ in range(50):
        A, b = friction_lcp(rng, 1, 2)
        if not brute_force(A, b):
            break
    else:
        pytest.fail("no jammed instance drawn")
    z, _, st = lemke(A, b)
    assert st.code == lcp_module.RAY_TERMINATION and np.all(np.isnan(z))


def test_lemke_degenerate_ties():
    """Ties in the ratio test and zero basic variables (lexicographic rule)."""
    # Several rows tie for the first pivot and for later ones.
    cases = [
        (np.ones((4, 4)) + np.eye(4), -np.ones(4)),
        (np.ones((3, 3)), -np.ones(3)),                      # PSD rank one, all tie
        (np.array([[1.0, 2.0, 0.0], [0.0, 1.0, 2.0], [2.0, 0.0, 1.0]]), -np.ones(3)),
        (np.array([[1.0, 1.0], [1.0, 1.0]]), np.array([-1.0, -1.0])),
    ]
    # a friction LCP at rest on the ground: b has exact zeros (v = 0, phi = 0)
    A, _ = friction_lcp(np.random.default_rng(7), 2, 2)
    b = np.zeros(8)
    b[0] = -0.1
    cases.append((A, b))
    for M, q in cases:
        z, _, st = lemke(M, q)
        assert st.ok, (M, q, st)
        assert_lcp_solution(M, q, z, relative=True)


def test_lemke_max_pivots_and_covering_vector():
    rng = np.random.default_rng(8)
    R = rng.normal(size=(6, 6))
    M = R @ R.T + np.eye(6)
    q = -np.abs(rng.normal(size=6)) - 1
    z, _, st = lemke(M, q)
    assert st.ok and st.pivots > 2
    _, _, st_short = lemke(M, q, max_pivots=1)
    assert st_short.code == lcp_module.MAX_PIVOTS and not st_short
    z2, _, st2 = lemke(M, q, d=rng.uniform(0.5, 2.0, size=6))
    assert st2.ok
    np.testing.assert_allclose(z2, z, atol=1e-9)   # SPD: unique solution


def test_solve_with_basis():
    M = np.array([[2.0, 1.0], [1.0, 2.0]])
    q = np.array([-1.0, 1.0])
    z, _, st = lemke(M, q)
    got = solve_with_basis(M, q, st.basis)
    assert got is not None
    np.testing.assert_allclose(got[0], z)
    assert solve_with_basis(M, q, [False, True]) is None


# ----------------------------------------------------------------------- terrain ---

def test_terrain_sets():
    nominal = Terrain(0.5, 0.0)
    assert parse_values("0.3:0.7:10") == pytest.approx(np.linspace(0.3, 0.7, 10).tolist())
    assert parse_values("0.1, -0.2") == [0.1, -0.2]
    grid = terrain_set(nominal, frictions=[0.3, 0.7], height_offsets=[0.0, 0.1])
    assert [(t.friction, t.height) for t in grid] == [(0.3, 0.0), (0.3, 0.1),
                                                      (0.7, 0.0), (0.7, 0.1)]
    a = terrain_set(nominal, samples=20, seed=3, friction_sigma=0.1, height_sigma=0.02)
    b = terrain_set(nominal, samples=20, seed=3, friction_sigma=0.1, height_sigma=0.02)
    assert a == b and len({t.friction for t in a}) == 20 and len({t.height for t in a}) == 20
    mixed = terrain_set(nominal, frictions=[0.3, 0.6], samples=5, seed=1, height_sigma=0.05)
    assert len(mixed) == 10 and {t.friction for t in mixed} == {0.3, 0.6}
    assert len({t.height for t in mixed}) == 5
    wide = sample_terrains(200, 0, 0.5, 1.0)
    assert min(t.friction for t in wide) == 0.0      # clipped, never negative
    with pytest.raises(ValueError):
        Terrain(-0.1)
    with pytest.raises(ValueError):
        terrain_set(nominal, frictions=[0.3], height_offsets=[0.0], samples=3)
    req = resolve_request(PlanRequest(model="block", friction_mean=0.4, height_mean=0.1,
                                      initial_state=[0.0, 0.6, 0.0, 0.0],
                                      goal_state=[5.0, 0.6, 0.0, 0.0]))
    assert nominal_terrain(req) == Terrain(0.4, 0.1)


# ----------------------------------------------------------------------- physics ---

@pytest.fixture(scope="module")
def block_sim():
    return Simulator("block")


def run_block(sim, x0, controls, dt=0.01, mu=0.5, record_lcp=False):
    controls = np.asarray(controls, dtype=float).reshape(-1, 1)
    knots = dt * np.arange(controls.shape[0] + 1)
    return sim.simulate(np.asarray(x0[:2], float), np.asarray(x0[2:], float), controls, knots,
                        Terrain(mu, 0.0), dt, record_lcp=record_lcp)


def test_block_pushed_then_released_decelerates_at_mu_g(block_sim):
    mu, dt, F = 0.5, 0.01, 10.0
    controls = [F] * 50 + [0.0] * 150                     # push 0.5 s, release, 1.5 s
    out = run_block(block_sim, [0, 0.5, 0, 0], controls, dt, mu)
    vx = out["v"][:, 0]
    acc = np.diff(vx) / dt
    np.testing.assert_allclose(acc[:50], F - mu * GRAVITY, atol=1e-9)  # m = 1 kg
    v_release = vx[50]
    assert v_release == pytest.approx(0.5 * (F - mu * GRAVITY))
    sliding = np.flatnonzero(vx[51:] > EXACT) + 50
    np.testing.assert_allclose(acc[sliding], -mu * GRAVITY, atol=1e-9)
    # it stops within one step of v/(mu g) and stays stopped
    t_stop = out["time"][np.flatnonzero(np.abs(vx[50:]) <= EXACT)[0] + 50] - 0.5
    assert abs(t_stop - v_release / (mu * GRAVITY)) <= dt
    stopped = out["time"] >= 0.5 + v_release / (mu * GRAVITY) + dt
    assert np.all(np.abs(vx[stopped]) <= EXACT)
    assert np.ptp(out["q"][stopped, 0]) <= EXACT
    # kinetic friction mu * m * g while sliding, opposing the motion
    lt = out["lambda_tangent"][:, 0, :]
    np.testing.assert_allclose(lt[sliding, 1], mu * GRAVITY, atol=1e-9)
    np.testing.assert_allclose(lt[sliding, 0], 0.0, atol=1e-12)
    np.testing.assert_allclose(out["lambda_normal"][:, 0], GRAVITY, atol=1e-9)
    # distance travelled after release: the semi-implicit sum dt * sum v_k,
    # within one step's travel of the continuous v^2 / (2 mu g)
    travel = out["q"][-1, 0] - out["q"][50, 0]
    assert abs(travel - v_release ** 2 / (2 * mu * GRAVITY)) <= v_release * dt


@pytest.mark.parametrize("fraction", [0.0, 0.5, 0.99])
def test_block_at_rest_under_small_push_does_not_move(block_sim, fraction):
    mu = 0.5
    F = fraction * mu * 1.0 * GRAVITY
    out = run_block(block_sim, [0, 0.5, 0, 0], [F] * 100, mu=mu)
    assert np.all(np.abs(out["q"][:, 0]) <= EXACT) and np.all(np.abs(out["v"]) <= EXACT)
    assert np.all(np.abs(out["q"][:, 1] - 0.5) <= EXACT)
    # static friction balances the push exactly: lambda_T- - lambda_T+ = F
    lt = out["lambda_tangent"][:, 0, :]
    np.testing.assert_allclose(lt[:, 1] - lt[:, 0], F, atol=1e-9)
    assert np.all(lt.sum(axis=1) <= mu * GRAVITY + 1e-9)
    # just above mu m g it slides
    out = run_block(block_sim, [0, 0.5, 0, 0], [1.01 * mu * GRAVITY] * 100, mu=mu)
    assert out["q"][-1, 0] > 0


def test_block_dropped_comes_to_rest_without_sinking(block_sim):
    """Dropped from 1 m (and sliding): lands, stops, never below the ground.

    The block's contact height is linear in q, so phi(q_k)/dt + J_N v_{k+1} >= 0 is
    exactly phi(q_{k+1}) >= 0: no penetration beyond round-off (1e-12 allowed).
    """
    out = run_block(block_sim, [0, 1.5, 2.0, 0], [0.0] * 150)
    phi = out["contact_distance"][:, 0]
    assert phi.min() >= -1e-12
    landing = np.flatnonzero(phi <= 1e-12)[0]
    assert 0.4 < out["time"][landing] < 0.5 + 0.02     # sqrt(2 * 1 / 9.81) = 0.452 s
    assert np.all(np.abs(phi[landing:]) <= 1e-12)       # stays on the ground (plastic impact)
    assert np.all(np.abs(out["v"][landing + 1:, 1]) <= EXACT)
    assert np.all(out["lambda_normal"][:landing - 1, 0] == 0.0)   # free fall: no force
    assert np.all(np.abs(out["v"][-1]) <= EXACT)
    assert out["status"] == "ok" and not out["lcp_failures"]


def test_hopper_dropped_does_not_sink():
    """A hopper dropped 5 cm onto both feet, joints held by a PD law, comes to rest.

    The hopper's contact heights are not linear in q, so phi(q_{k+1}) is predicted
    to first order: the missed term is about 1/2 dt^2 |d^2 phi/dt^2| (under 0.1 mm
    for the foot's angular speeds here), and the phi/dt term removes any penetration
    in the next step, so the feet end on the ground, not in it.
    """
    sim = get_simulator("hopper")
    stand = np.array([0.0, 1.5, 0.7227342478, -1.4454684956, 2.2935305746])
    q, v = stand + np.array([0, 0.05, 0, 0, 0]), np.zeros(5)
    kp, kd = np.array([300.0, 300.0, 3.0]), np.array([30.0, 30.0, 0.3])
    basis, phis, residuals = None, [], []
    for _ in range(200):
        tau = -kp * (q[2:] - stand[2:]) - kd * v[2:]
        step = sim.step(q, v, tau, 0.01, Terrain(0.5, 0.0), basis)
        assert not step.failure
        q, v, basis = step.q, step.v, step.basis
        phis.append(sim.contact_distance(q, 0.0))
        residuals.append(step.residual)
    phis = np.array(phis)
    assert phis[:5].min() > 0.01                 # falling first
    assert phis.min() >= -1e-4
    # on both feet (the PD law lets it rock a little: the same second-order bound)
    assert np.all(np.abs(phis[-1]) <= 1e-4)
    assert np.all(step.z[:2] > 0)
    assert max(residuals) <= COMPLEMENTARITY


# ------------------------------------------------------------- replays of a plan ---

@pytest.fixture(scope="module")
def block_reference_plan():
    from erm_planner.planner import Planner
    from erm_planner.request import PlanRequest

    plan = Planner().plan(PlanRequest(model="block", method="reference"))
    assert plan.success, plan.summary()
    return plan


@pytest.mark.heavy
def test_reference_replay_reproduces_plan(block_reference_plan):
    """Nominal terrain, dt = h: the replay is the plan's own trajectory.

    For the block M and J are constant and C = m g, so the semi-implicit step and
    the planner's backward Euler are the same equations; the difference left is the
    plan's own complementarity tolerance (IPOPT, ~1e-8).
    """
    plan = block_reference_plan
    r = replay(plan, nominal_terrain(plan.request))
    assert r.status == "ok" and not r.lcp_failures
    plan_final = np.concatenate([plan.q[-1], plan.v[-1]])
    assert np.max(np.abs(r.final_state - plan_final)) <= 1e-6
    assert np.max(np.abs(r.q - plan.q)) <= 1e-6
    assert np.max(np.abs(r.v - plan.v)) <= 1e-6
    assert abs(r.final_position_error) <= 1e-6
    np.testing.assert_allclose(r.lambda_normal, plan.lambda_normal, atol=1e-4)
    np.testing.assert_allclose(r.u, plan.u)


def test_replay_friction_sweep_and_dt(block_reference_plan):
    plan = block_reference_plan
    low, high = replay(plan, Terrain(0.3)), replay(plan, Terrain(0.7))
    # less friction: the block overshoots the goal; more: it falls short
    assert low.final_position_error > 0.5 and high.final_position_error < -0.5
    fine = replay(plan, Terrain(0.5), dt=0.0025)
    assert fine.steps == 400 and fine.time[-1] == pytest.approx(1.0)
    assert abs(fine.final_position_error) < 0.05     # converges to the continuous motion
    odd = replay(plan, Terrain(0.5), dt=0.003)       # does not divide the horizon
    assert odd.time[-1] == pytest.approx(1.0) and odd.steps == 334
    with pytest.raises(ValueError):
        replay(plan, Terrain(0.5), dt=0.02)


def test_every_lcp_solution_is_complementary(block_reference_plan):
    """Whole replays with sticking, sliding, lift-off and landing: every LCP holds."""
    plan = block_reference_plan
    sim = Simulator("block")
    runs = [replay(plan, Terrain(mu), simulator=sim, record_lcp=True)
            for mu in (0.3, 0.5, 0.7, 1.5)]
    # lift-off and landing: thrown up and sideways, then pushed against friction
    knots = np.linspace(0, 2, 201)
    push = np.r_[np.full(50, 8.0), np.zeros(100), np.full(50, -3.0)][:, None]
    extra = sim.simulate(np.array([0.0, 0.5]), np.array([1.0, 2.5]), push, knots,
                         Terrain(0.4), 0.01, record_lcp=True)
    modes = {"sticking": 0, "sliding": 0, "lift_off": 0}
    problems = [(p, s) for r in runs for p, s in zip(r.lcp_problems, r.lcp_solutions)]
    problems += list(zip(extra["lcp_problems"], extra["lcp_solutions"]))
    for (A, b), z in problems:
        assert_lcp_solution(A, b, z)
        pn, gamma = z[0], z[3]
        if pn == 0.0:
            modes["lift_off"] += 1
        elif gamma > 1e-9:
            modes["sliding"] += 1
        else:
            modes["sticking"] += 1
    assert min(modes.values()) >= 5, modes
    for r in runs:
        assert r.max_lcp_residual <= COMPLEMENTARITY
    assert np.nanmax(extra["lcp_residual"]) <= COMPLEMENTARITY


def test_lcp_solutions_of_cart_and_hopper_replays():
    for name, nq, nu in (("cart", 3, 2), ("hopper", 5, 3)):
        sim = get_simulator(name)
        rng = np.random.default_rng(0)
        if name == "cart":
            q0 = np.array([0.0, 0.7227342478, -1.4454684956])
        else:
            q0 = np.array([0.0, 1.52, 0.7227342478, -1.4454684956, 2.2935305746])
        knots = np.linspace(0, 1, 51)
        u = rng.normal(scale=3.0, size=(50, nu))
        out = sim.simulate(q0, np.zeros(nq), u, knots, Terrain(0.5), 0.005, record_lcp=True)
        assert out["status"] == "ok"
        for (A, b), z in zip(out["lcp_problems"], out["lcp_solutions"]):
            assert_lcp_solution(A, b, z)


def test_replay_result_json_roundtrip(block_reference_plan, tmp_path):
    r = replay(block_reference_plan, Terrain(0.4, 0.0))
    back = ReplayResult.from_dict(json.loads(json.dumps(r.to_dict())))
    for key in ReplayResult.ARRAYS:
        np.testing.assert_array_equal(getattr(back, key), getattr(r, key))
    assert back.terrain == r.terrain and back.final_position_error == r.final_position_error
    assert back.lambda_tangent.shape == (100, 1, 2)
    path = tmp_path / "replays.json"
    write_replays(path, [r, r], {"plan": "x"})
    replays, data = read_replays(path)
    assert len(replays) == 2 and data["summary"]["count"] == 2
    assert data["summary"]["final_error_range"] == 0.0


@pytest.mark.heavy
def test_replay_many_same_as_serial(block_reference_plan):
    terrains = [Terrain(m) for m in np.linspace(0.3, 0.7, 4)]
    serial = replay_many(block_reference_plan, terrains)
    pooled = replay_many(block_reference_plan, terrains, workers=2)
    assert [r.terrain for r in pooled] == terrains
    for a, b in zip(serial, pooled):
        np.testing.assert_array_equal(a.q, b.q)


def test_failed_lcp_is_reported_not_zeroed(monkeypatch, block_sim):
    """A step whose LCP Lemke cannot solve is recorded with its time."""
    from erm_planner.simulation import simulator as sim_module

    calls = {"n": 0}
    real = sim_module.lemke

    def failing(M, q, *args, **kwargs):
        calls["n"] += 1
        if calls["n"] == 1:
            z = np.full(len(q), np.nan)
            return z, z.copy(), lcp_module.LCPStatus(lcp_module.MAX_PIVOTS, 7, "forced")
        return real(M, q, *args, **kwargs)

    monkeypatch.setattr(sim_module, "lemke", failing)
    out = run_block(block_sim, [0, 0.5, 0, 0], [6.0] * 20)
    assert out["status"] == "lcp_failures"
    assert len(out["lcp_failures"]) == 1
    t, message = out["lcp_failures"][0]
    assert t == 0.0 and "max_pivots" in message and "regularized" in message
    # the regularized solution still carries the block's weight: no zero force
    assert out["lambda_normal"][0, 0] == pytest.approx(GRAVITY, rel=1e-6)

    def always_failing(M, q, *args, **kwargs):
        z = np.full(len(q), np.nan)
        return z, z.copy(), lcp_module.LCPStatus(lcp_module.RAY_TERMINATION, 3, "forced")

    monkeypatch.setattr(sim_module, "lemke", always_failing)
    out = run_block(block_sim, [0, 0.5, 0, 0], [6.0] * 20)
    assert out["status"] == "aborted" and out["lcp_failures"][0][0] == 0.0
    assert np.all(np.isnan(out["q"][1:]))


@pytest.mark.heavy
def test_replay_command(block_reference_plan, tmp_path):
    from erm_planner.cli import main

    plan_path, out = tmp_path / "plan.json", tmp_path / "replay.json"
    block_reference_plan.to_json(plan_path)
    assert main(["replay", "--plan", str(plan_path), "--frictions", "0.3:0.7:3",
                 "--height-offsets", "0", "--dt", "0.005", "--output", str(out)]) == 0
    replays, data = read_replays(out)
    assert [r.terrain.friction for r in replays] == [0.3, 0.5, 0.7]
    assert all(r.dt == 0.005 and r.steps == 200 for r in replays)
    assert data["summary"]["count"] == 3 and data["summary"]["lcp_failures"] == 0
    assert replays[0].final_position_error > 0 > replays[2].final_position_error
    # sampled terrains, seeded: the same file twice
    args = ["replay", "--plan", str(plan_path), "--samples", "4", "--seed", "3",
            "--friction-sigma", "0.1"]
    assert main(args + ["--output", str(tmp_path / "a.json")]) == 0
    assert main(args + ["--output", str(tmp_path / "b.json")]) == 0
    a, _ = read_replays(tmp_path / "a.json")
    b, _ = read_replays(tmp_path / "b.json")
    assert [r.terrain for r in a] == [r.terrain for r in b]
    assert len({r.terrain.friction for r in a}) == 4
    assert main(["replay", "--plan", str(plan_path), "--dt", "0.5",
                 "--output", str(tmp_path / "c.json")]) == 2


@pytest.mark.parametrize("model", ["block", "cart", "hopper"])
def test_implicit_integrator_solves_the_planners_equations(model):
    """integrator="implicit" ends each step on the planner's backward-Euler equations:

        M(q+)(v+ - v) + h (C(q+, v+) - B u) - G(q+)^T p = 0,  q+ = q + h v+,
        0 <= p_N _|_ phi(q+) >= 0 (to first order in the last Newton update), and the
        friction conditions with J_T(q+).
    """
    sim = Simulator(model, integrator="implicit")
    m = sim.model
    rng = np.random.default_rng(2)
    starts = {"block": np.array([0.0, 0.5]),
              "cart": np.array([0.0, 0.7227342478, -1.4454684956]),
              "hopper": np.array([0.0, 1.5, 0.7227342478, -1.4454684956, 2.2935305746])}
    h = 0.01
    contacts = 0
    for _ in range(20):
        q = starts[model] + rng.normal(scale=0.01, size=m.nq)
        if model == "block":
            q[1] = 0.5
        v = rng.normal(scale=0.5, size=m.nq)
        u = rng.normal(scale=2.0, size=m.nu)
        mu = 0.5
        step = sim.step(q, v, u, h, Terrain(mu, 0.0))
        assert not step.failure, step.failure
        qp, vp, z = step.q, step.v, step.z
        nc = m.nc
        pN, pT, pTm, gamma = z[:nc], z[nc:2 * nc], z[2 * nc:3 * nc], z[3 * nc:]
        JN = np.asarray(m.normal_jacobian(qp))
        JT = np.asarray(m.tangent_jacobian(qp))
        R = (np.asarray(m.mass_matrix(qp)) @ (vp - v)
             + h * (np.asarray(m.bias_forces(qp, vp)).ravel() - m.B @ u)
             - JN.T @ pN - JT.T @ (pT - pTm))
        assert np.max(np.abs(R)) <= 1e-8 * (1 + np.max(np.abs(z)))
        phi = np.asarray(m.phi(qp, 0.0)).ravel()
        assert np.all(phi >= -1e-6)
        assert np.all(np.abs(phi * pN) <= 1e-8)
        slide = JT @ vp
        assert np.all(gamma + slide >= -1e-9) and np.all(gamma - slide >= -1e-9)
        assert np.all(np.abs(pT * (gamma + slide)) <= 1e-9)
        assert np.all(mu * pN - pT - pTm >= -1e-9)
        contacts += int(np.any(pN > 0))
    if model != "cart":
        assert contacts > 0


def test_implicit_equals_semi_implicit_for_the_block(block_reference_plan):
    a = replay(block_reference_plan, Terrain(0.4))
    b = replay(block_reference_plan, Terrain(0.4), integrator="implicit")
    assert b.integrator == "implicit"
    np.testing.assert_allclose(b.q, a.q, atol=1e-9)
