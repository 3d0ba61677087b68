"""Robot models: factories returning symbolic dynamics (see :mod:`.base`)."""

from .base import GRAVITY, Body, RobotModel, build_model
from .robots import MODEL_DIMENSIONS, MODEL_FACTORIES, block, cart, cart_tip_state, hopper


def make_model(name: str) -> RobotModel:
    """Build the model called ``name`` (one of ``MODEL_FACTORIES``)."""
    try:
        factory = MODEL_FACTORIES[name]
    except KeyError:
        raise ValueError(f"model: unknown model {name!r}; expected one of "
                         f"{sorted(MODEL_FACTORIES)}") from None
    return factory()


__all__ = ["GRAVITY", "Body", "RobotModel", "build_model", "MODEL_DIMENSIONS", "MODEL_FACTORIES",
           "block", "cart", "cart_tip_state", "hopper", "make_model"]
