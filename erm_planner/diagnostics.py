"""Contact-physics diagnostics of a plan: what its contact forces do where the contacts are.

Computed from the returned trajectories and the robot's own contact geometry (numpy, not
the solver's internals), at the terrain the planner assumed (flat, at the request's mean
height, with its mean friction; or its terrain profile's mean surface and friction). The
distance ERM replaces the normal-distance complementarity by a cost, so a plan may push
from a distance or penetrate a little; these numbers say how much:

* ``min_phi`` (m): the largest penetration, min over knots and contacts of phi(q_{k+1}).
* ``distance_impulse_fraction``: the fraction of the planned normal impulse applied while
  the contact is more than ``DISTANCE_THRESHOLD`` (1 cm) above the ground.
* ``max_phi_under_load`` (m): the largest phi at which lambda_N exceeds ``LOAD_FRACTION``
  (1 %) of the robot's weight (for impulse units, of the weight times the knot step);
  ``nan`` when no contact is ever loaded that much.
* ``friction_cone_excess``: the largest ``lambda_T+ + lambda_T- - mu lambda_N`` at the mean
  friction (> 0: outside the cone; in the plan's force units), and ``friction_cone_excess_
  ratio``, the same divided by the weight threshold's force scale (the robot's weight, or
  weight x h for impulses).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

from .robots import GRAVITY

DISTANCE_THRESHOLD = 0.01      # m
LOAD_FRACTION = 0.01           # of the robot's weight


@dataclass(frozen=True)
class ContactDiagnostics:
    min_phi: float = math.nan
    distance_impulse_fraction: float = math.nan
    max_phi_under_load: float = math.nan
    friction_cone_excess: float = math.nan
    friction_cone_excess_ratio: float = math.nan

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, data: dict | None) -> ContactDiagnostics:
        data = data or {}
        return cls(**{k: math.nan if data.get(k) is None else float(data[k])
                      for k in cls.__dataclass_fields__})

    def summary(self) -> str:
        return (f"min phi {self.min_phi:+.4f} m, {100 * self.distance_impulse_fraction:.1f} % "
                f"of the normal impulse at phi > {100 * DISTANCE_THRESHOLD:g} cm, loaded up "
                f"to phi {self.max_phi_under_load:.4f} m, cone excess "
                f"{self.friction_cone_excess:+.3g}")


def weight_scale(model, force_units: str, step: float) -> float:
    """The robot's weight in the plan's force units (N, or N*s per knot for impulses)."""
    weight = model.total_mass * GRAVITY
    return weight * step if force_units == "impulse" else weight


def contact_diagnostics(model, plan) -> ContactDiagnostics:
    """The diagnostics of ``plan`` (a PlanResult with trajectories) for ``model``."""
    if plan.q is None or plan.lambda_normal is None or len(plan.q) < 2:
        return ContactDiagnostics()
    req = plan.request
    q_next = np.asarray(plan.q[1:], dtype=float)          # lambda_k pairs with q_{k+1}
    n = q_next.shape[0]
    positions = np.asarray(model.contact_positions.map(n)(q_next.T))
    z = positions[1].reshape(n, model.nc)
    phi = z - req.height_mean
    mu = req.friction_mean
    profile = getattr(req, "profile", None)
    if profile is not None:     # a terrain profile: phi to its mean surface, mu at the x
        px = positions[0].reshape(n, model.nc)
        phi = profile.distance(px, z)
        mu = profile.evaluate("friction_mean", px)
    lam_n = np.asarray(plan.lambda_normal, dtype=float)
    lam_t = (np.asarray(plan.lambda_tangent_pos, dtype=float)
             + np.asarray(plan.lambda_tangent_neg, dtype=float))
    total = float(np.sum(lam_n))
    far = phi > DISTANCE_THRESHOLD
    scale = weight_scale(model, plan.force_units, req.duration / (req.knots - 1))
    loaded = lam_n > LOAD_FRACTION * scale
    excess = float(np.max(lam_t - mu * lam_n))
    return ContactDiagnostics(
        min_phi=float(np.min(phi)),
        distance_impulse_fraction=float(np.sum(lam_n[far]) / total) if total > 0 else 0.0,
        max_phi_under_load=float(np.max(phi[loaded])) if np.any(loaded) else math.nan,
        friction_cone_excess=excess,
        friction_cone_excess_ratio=excess / scale)
