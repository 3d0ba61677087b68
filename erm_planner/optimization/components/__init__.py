"""Components of the transcription besides the contact treatments: how the dynamics
defect is written and what terrain the contacts meet.

Per interval k the transcription (:mod:`..transcription`) asks

* its :class:`TerrainModel` for the contact geometry at ``q_{k+1}``
  (:class:`ContactGeometry`: the generalized contact force of lambda, the signed
  distances phi, the tangent Jacobian, the friction mean and sigma, the height
  sigma), and
* its :class:`DynamicsForm` for the second row of the defect, given that contact force
  already scaled to an impulse (``c J^T lambda``).

A dynamics form is registered under the name a request's ``dynamics`` field gives
(``velocity``, ``momentum``); a terrain model under the name of the terrain kind
(``flat``: the scalar height and friction parameters; ``profile``: a terrain profile
sampled along x). Adding one is one module in this package that defines the class and
calls :func:`register_dynamics` or :func:`register_terrain`; every module of the
package is imported here.
"""

from __future__ import annotations

import importlib
import pkgutil
from dataclasses import dataclass
from typing import Any
from collections.abc import Mapping


@dataclass
class ContactGeometry:
    """The contacts at one knot, as the pairs and the dynamics read them (vectors over
    contacts; ``contact_force``: the generalized force J_N^T lambda_N + J_T^T
    (lambda_T+ - lambda_T-), in the units of lambda)."""

    contact_force: Any
    phi: Any
    tangent_jacobian: Any
    friction_mean: Any
    friction_sigma: Any
    height_sigma: Any


class TerrainModel:
    """What the contacts meet: the geometry at a configuration, from the NLP parameters."""

    name = ""

    def __init__(self, interpolation: str = ""):
        self.interpolation = interpolation

    def contacts(self, model, q, parameters: Mapping[str, Any], lam_n, lam_tp,
                 lam_tm) -> ContactGeometry:
        raise NotImplementedError


class DynamicsForm:
    """How the second row of the backward-Euler defect is written (the first is always
    q_{k+1} - q_k - h v_{k+1})."""

    name = ""

    def __init__(self, model):
        self.model = model

    def defect(self, q, v, q_next, v_next, u, h, contact_impulse):
        """The dynamics row of interval k; ``contact_impulse``: c J(q_{k+1})^T lambda_k."""
        raise NotImplementedError


DYNAMICS: dict[str, type[DynamicsForm]] = {}
TERRAINS: dict[str, type[TerrainModel]] = {}


def register_dynamics(cls: type[DynamicsForm]) -> type[DynamicsForm]:
    DYNAMICS[cls.name] = cls
    return cls


def register_terrain(cls: type[TerrainModel]) -> type[TerrainModel]:
    TERRAINS[cls.name] = cls
    return cls


def dynamics_form(name: str, model) -> DynamicsForm:
    """The dynamics form ``name`` for ``model``; ValueError naming the choices."""
    if name not in DYNAMICS:
        raise ValueError(f"dynamics: expected one of {tuple(DYNAMICS)}, got {name!r}")
    return DYNAMICS[name](model)


def terrain_model(name: str, interpolation: str = "") -> TerrainModel:
    """The terrain model ``name`` (``profile`` with its ``interpolation``)."""
    if name not in TERRAINS:
        raise ValueError(f"terrain: expected one of {tuple(TERRAINS)}, got {name!r}")
    return TERRAINS[name](interpolation)


for _info in pkgutil.iter_modules(__path__):
    importlib.import_module(f"{__name__}.{_info.name}")
