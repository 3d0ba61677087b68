"""Model checks independent of the optimizer: mass matrices, energy, Jacobians."""

import numpy as np
import pytest

from erm_planner.robots import get_robot, robot_names
from erm_planner.robots.cart import cart_tip_state

MODELS = list(robot_names())


def random_configurations(model, rng, count=20):
    lo = np.where(np.isfinite(model.q_lower), model.q_lower, -3.0)
    hi = np.where(np.isfinite(model.q_upper), model.q_upper, 3.0)
    return rng.uniform(lo, hi, size=(count, model.nq))


@pytest.mark.parametrize("name", MODELS)
def test_mass_matrix_symmetric_positive_definite(name):
    model = get_robot(name).build()
    rng = np.random.default_rng(1)
    for q in random_configurations(model, rng):
        M = np.asarray(model.mass_matrix(q))
        np.testing.assert_allclose(M, M.T, atol=1e-12)
        assert np.linalg.eigvalsh(M).min() > 1e-6


def _acceleration(model, q, v):
    M = np.asarray(model.mass_matrix(q))
    C = np.asarray(model.bias_forces(q, v)).ravel()
    return np.linalg.solve(M, -C)


def _total_energy(model, q, v):
    kinetic, potential = model.energy(q, v)
    return float(kinetic) + float(potential)


@pytest.mark.parametrize("name", MODELS)
@pytest.mark.heavy
def test_passive_rollout_conserves_energy(name):
    """No contact, no control: RK4 with a small step keeps T + V constant."""
    model = get_robot(name).build()
    rng = np.random.default_rng(2)
    q = random_configurations(model, rng, 1)[0]
    v = rng.normal(0.0, 1.0, model.nq)
    dt, steps = 1e-3, 1000
    e0 = _total_energy(model, q, v)

    def f(state):
        qq, vv = state[:model.nq], state[model.nq:]
        return np.concatenate([vv, _acceleration(model, qq, vv)])

    x = np.concatenate([q, v])
    for _ in range(steps):
        k1 = f(x)
        k2 = f(x + 0.5 * dt * k1)
        k3 = f(x + 0.5 * dt * k2)
        k4 = f(x + dt * k3)
        x = x + dt / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
    e1 = _total_energy(model, x[:model.nq], x[model.nq:])
    scale = max(1.0, abs(e0))
    assert abs(e1 - e0) / scale < 1e-8, (e0, e1)


@pytest.mark.parametrize("name", MODELS)
def test_contact_jacobians_match_finite_differences(name):
    model = get_robot(name).build()
    rng = np.random.default_rng(3)
    eps = 1e-6
    for q in random_configurations(model, rng, 5):
        J_N = np.asarray(model.normal_jacobian(q))
        J_T = np.asarray(model.tangent_jacobian(q))
        fd_N = np.zeros_like(J_N)
        fd_T = np.zeros_like(J_T)
        for j in range(model.nq):
            dq = np.zeros(model.nq)
            dq[j] = eps
            plus = np.asarray(model.contact_positions(q + dq))
            minus = np.asarray(model.contact_positions(q - dq))
            fd_T[:, j] = (plus[0] - minus[0]) / (2 * eps)
            fd_N[:, j] = (plus[1] - minus[1]) / (2 * eps)
        np.testing.assert_allclose(J_N, fd_N, atol=1e-7)
        np.testing.assert_allclose(J_T, fd_T, atol=1e-7)


def test_gravity_term_is_weight_at_rest():
    """C(q, 0) = dV/dq: for the block, (0, m g)."""
    model = get_robot("block").build()
    C = np.asarray(model.bias_forces([0.3, 2.0], [0.0, 0.0])).ravel()
    np.testing.assert_allclose(C, [0.0, 9.81], atol=1e-12)


def test_boundary_poses_touch_the_ground():
    cart = get_robot("cart").build()
    q = cart_tip_state(2.0)
    np.testing.assert_allclose(np.asarray(cart.contact_positions(q)).ravel(), [2.0, 0.0],
                               atol=1e-12)
    hopper = get_robot("hopper").build()
    hip = np.arccos(0.75)
    q = np.array([0.0, 1.5, hip, -2 * hip, np.pi / 2 + hip])
    np.testing.assert_allclose(np.asarray(hopper.phi(q)).ravel(), [0.0, 0.0], atol=1e-12)
    assert np.all(q >= hopper.q_lower) and np.all(q <= hopper.q_upper)
