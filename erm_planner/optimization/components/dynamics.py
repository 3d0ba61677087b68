"""The dynamics forms of the defect (see :mod:`erm_planner.optimization.transcription`).

``velocity`` (the paper's): M(q_{k+1}) (v_{k+1} - v_k) + h (C(q_{k+1}, v_{k+1}) - B u_k)
- c J^T lambda_k. ``momentum``: Lagrange's equations as d/dt (M v) = dL/dq + B u +
J^T lambda, M(q_{k+1}) v_{k+1} - M(q_k) v_k - h (dL/dq(q_{k+1}, v_{k+1}) + B u_k) -
c J^T lambda_k, so the momentum of a coordinate the Lagrangian does not depend on
changes exactly by its contact impulse.
"""

from __future__ import annotations

import casadi as ca

from . import DynamicsForm, register_dynamics


@register_dynamics
class VelocityForm(DynamicsForm):
    name = "velocity"

    def defect(self, q, v, q_next, v_next, u, h, contact_impulse):
        model = self.model
        return (model.mass_matrix(q_next) @ (v_next - v)
                + h * (model.bias_forces(q_next, v_next) - model.B @ u)
                - contact_impulse)


@register_dynamics
class MomentumForm(DynamicsForm):
    name = "momentum"

    def __init__(self, model):
        super().__init__(model)
        self.lagrangian_dq = lagrangian_gradient(model)

    def defect(self, q, v, q_next, v_next, u, h, contact_impulse):
        model = self.model
        return (model.mass_matrix(q_next) @ v_next - model.mass_matrix(q) @ v
                - h * (self.lagrangian_dq(q_next, v_next) + model.B @ u)
                - contact_impulse)


def lagrangian_gradient(model) -> ca.Function:
    """(q, v) -> dL/dq = dT/dq - dV/dq of the model's energy (the momentum form's force)."""
    q, v = ca.SX.sym("q", model.nq), ca.SX.sym("v", model.nq)
    kinetic, potential = model.energy(q, v)
    return ca.Function(f"{model.name}_dL_dq", [q, v], [ca.gradient(kinetic - potential, q)])
