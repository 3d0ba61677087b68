"""Deprecated alias of :mod:`erm_planner.robots` (import from there).

Kept so that old imports (``from erm_planner.models import RobotModel``, ``make_model``,
``MODEL_FACTORIES``, ``MODEL_DIMENSIONS``) keep working; every name comes from the
robot registry.
"""

from ..robots import GRAVITY, Body, RobotModel, build_model, get_robot, robot_names
from ..robots.block import block
from ..robots.cart import cart, cart_tip_state
from ..robots.hopper import hopper


def make_model(name: str) -> RobotModel:
    """Deprecated: ``get_robot(name).build()``."""
    return get_robot(name).build()


def __getattr__(name):
    if name == "MODEL_FACTORIES":
        return {n: get_robot(n).factory for n in robot_names()}
    if name == "MODEL_DIMENSIONS":
        return {n: get_robot(n).dimensions for n in robot_names()}
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


__all__ = ["GRAVITY", "Body", "RobotModel", "build_model", "MODEL_DIMENSIONS", "MODEL_FACTORIES",
           "block", "cart", "cart_tip_state", "hopper", "make_model"]
