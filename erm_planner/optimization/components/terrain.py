"""The terrain models: ``flat`` (one height and one friction, mean and sigma, as NLP
parameters) and ``profile`` (height and friction sampled along x,
:mod:`erm_planner.terrain_profile`: phi to the local surface, J_N / J_T on its normal
and tangent, mu, sigma_mu and sigma_phi at each contact's x)."""

from __future__ import annotations

from ...terrain_profile import contact_frames
from . import ContactGeometry, TerrainModel, register_terrain


@register_terrain
class FlatTerrain(TerrainModel):
    name = "flat"

    def contacts(self, model, q, parameters, lam_n, lam_tp, lam_tm) -> ContactGeometry:
        return ContactGeometry(
            contact_force=model.contact_generalized_force(q, lam_n, lam_tp, lam_tm),
            phi=model.phi(q, parameters["height_mean"]),
            tangent_jacobian=model.tangent_jacobian(q),
            friction_mean=parameters["friction_mean"],
            friction_sigma=parameters["friction_sigma"],
            height_sigma=parameters["height_sigma"])


@register_terrain
class ProfileTerrain(TerrainModel):
    name = "profile"

    def contacts(self, model, q, parameters, lam_n, lam_tp, lam_tm) -> ContactGeometry:
        frames = contact_frames(model, q, parameters, self.interpolation)
        return ContactGeometry(
            contact_force=(frames.normal_jacobian.T @ lam_n
                           + frames.tangent_jacobian.T @ (lam_tp - lam_tm)),
            phi=frames.phi, tangent_jacobian=frames.tangent_jacobian,
            friction_mean=frames.friction_mean, friction_sigma=frames.friction_sigma,
            height_sigma=frames.height_sigma)
