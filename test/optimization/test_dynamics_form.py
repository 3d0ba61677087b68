"""The dynamics defect's momentum form (transcription ``dynamics: momentum``, the cart's).

Checked against independent computations from the model's energy and mass matrix, not
against the transcription's own functions: the x row of the cart's defect is the change
of its horizontal momentum minus the contact impulse, and for the block (constant M,
C = gravity) both forms are the same equations.
"""

import numpy as np
import pytest

from erm_planner.optimization.transcription import build_transcription
from erm_planner.optimization.treatments import get_contact_handling
from erm_planner.robots import get_robot
from erm_planner.scenario import Scenario, load_scenario

KNOTS = 4


def _defects(model_name: str, dynamics: str, seed: int = 0):
    model = get_robot(model_name).build()
    tr = build_transcription(model, KNOTS, get_contact_handling("strict"), dynamics=dynamics)
    rng = np.random.default_rng(seed)
    w = rng.normal(size=tr.variables.size)
    values = {name: 0.0 for name in tr.parameters.SCALARS}
    values.update(h=0.01, friction_mean=0.5, distance_scale=1.0,
                  goal_state=np.zeros(model.nx), state_weights=np.ones(model.nx),
                  control_weights=np.ones(model.nu), frictions=np.zeros(0))
    p = tr.parameters.pack(**values)
    defects = np.asarray(tr.diagnostics(w, p)[0], dtype=float)
    return model, tr.variables.unpack(w), defects


def test_cart_momentum_form_x_row_is_the_momentum_balance():
    model, blocks, defects = _defects("cart", "momentum")
    X, nq, h = blocks["x"], model.nq, 0.01
    for k in range(KNOTS - 1):
        q, v, q1, v1 = X[:nq, k], X[nq:, k], X[:nq, k + 1], X[nq:, k + 1]
        p_x = np.asarray(model.mass_matrix(q), dtype=float)[0] @ v
        p_x1 = np.asarray(model.mass_matrix(q1), dtype=float)[0] @ v1
        force = np.asarray(model.contact_generalized_force(
            q1, blocks["lambda_normal"][:, k], blocks["lambda_tangent_pos"][:, k],
            blocks["lambda_tangent_neg"][:, k]), dtype=float).ravel()
        # the x row (after the nq kinematic rows): no gravity, no control, no dL/dx
        assert defects[nq, k] == pytest.approx(p_x1 - p_x - h * force[0], abs=1e-10)
    # and it is not the velocity form's row (which creates momentum at high speeds)
    _, _, velocity = _defects("cart", "velocity")
    assert np.max(np.abs(velocity[nq] - defects[nq])) > 1e-3
    np.testing.assert_array_equal(velocity[:nq], defects[:nq])    # the kinematics rows


def test_block_both_forms_are_the_same_equations():
    _, _, momentum = _defects("block", "momentum", seed=3)
    _, _, velocity = _defects("block", "velocity", seed=3)
    np.testing.assert_allclose(momentum, velocity, rtol=0, atol=1e-12)


def test_unknown_dynamics_form_and_bad_velocity_limits_name_the_item():
    model = get_robot("block").build()
    with pytest.raises(ValueError, match="dynamics"):
        build_transcription(model, KNOTS, get_contact_handling("strict"), dynamics="midpoint")
    raw = {k: v for k, v in load_scenario("block").__dict__.items() if k != "source"}
    assert Scenario.from_mapping(_plain(raw), source="test").dynamics == "velocity"
    for key, value in (("dynamics", "midpoint"), ("velocity_limits", [1.0]),
                       ("tracking_state_weights", [1.0, -1.0, 1.0, 1.0])):
        with pytest.raises(ValueError, match=key):
            Scenario.from_mapping(_plain(raw) | {key: value}, source="test")


def _plain(raw: dict) -> dict:
    """A scenario's fields as the YAML mapping from_mapping reads."""
    from dataclasses import asdict, is_dataclass
    return {k: asdict(v) if is_dataclass(v) else v for k, v in raw.items()}


def test_cart_scenario_ships_the_momentum_form_and_speed_limits():
    cart = load_scenario("cart")
    assert cart.dynamics == "momentum" and cart.velocity_limits == [100.0, 10.0, 10.0]
    for name in ("block", "hopper"):
        scenario = load_scenario(name)
        assert scenario.dynamics == "velocity" and scenario.velocity_limits == []
        assert scenario.tracking_state_weights == []


def test_a_dynamics_form_is_a_registered_component():
    """The transcription writes the defect's dynamics row with the form registered under
    the request's name (erm_planner/optimization/components): a form registered here
    (the velocity form's row doubled) is used as it is, the kinematics row unchanged."""
    from erm_planner.optimization.components import (DYNAMICS, TERRAINS, DynamicsForm,
                                                     register_dynamics)

    assert {"velocity", "momentum"} <= set(DYNAMICS) and {"flat", "profile"} <= set(TERRAINS)

    @register_dynamics
    class Doubled(DynamicsForm):
        name = "test-doubled"

        def defect(self, q, v, q_next, v_next, u, h, contact_impulse):
            velocity = DYNAMICS["velocity"](self.model)
            return 2 * velocity.defect(q, v, q_next, v_next, u, h, contact_impulse)

    try:
        model, _, velocity = _defects("cart", "velocity")
        _, _, doubled = _defects("cart", "test-doubled")
    finally:
        DYNAMICS.pop("test-doubled")
    nq = model.nq
    np.testing.assert_array_equal(doubled[:nq], velocity[:nq])
    np.testing.assert_allclose(doubled[nq:], 2 * velocity[nq:], rtol=1e-12, atol=1e-12)
