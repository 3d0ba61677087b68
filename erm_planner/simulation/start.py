"""Where a replay starts: the plan's first state, or that state standing on the replayed ground.

A plan starts from its request's initial state, made for the terrain the planner was
told of (the mapped ground). A robot standing on other ground starts where it stands:
replayed on ground raised by h, a plan's first state would have its standing feet h
inside the ground (the simulator throws them out: a kick no robot on that ground
gets), on ground lowered by h it would drop from h. With ``start_on_terrain`` a replay
starts from the plan's first state moved vertically so that its contacts that touch
the planned ground (gap within :data:`TOUCH_TOLERANCE`) touch the replayed ground:
:func:`terrain_start`. The same move of the goal configuration is what the replay is
judged against (the goal stands on the replayed ground too).

The move is along the robot's vertical base coordinate (:func:`vertical_coordinate`:
the coordinate that translates every point of the robot along the terrain normal at
unit rate, e.g. the block's z, the hopper's y, a URDF planar base's z, the leg's
slider). A robot without one (the cart), or with no contact touching the planned
ground, is not moved, and :class:`TerrainStart` says why.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .terrain import Terrain

# m: a contact this close to the planned ground (or inside it) stands on it
TOUCH_TOLERANCE = 1e-3
# the finite-difference step (in the coordinate's units) and the tolerance of the test
# that a coordinate translates the whole robot: a translation is linear in it, so the
# difference quotient is exact up to round-off
_PROBE_STEP = 1e-3
_TRANSLATION_TOLERANCE = 1e-7


@dataclass(frozen=True)
class TerrainStart:
    """A vertical move of a configuration onto the replayed ground.

    ``shift`` (m) along coordinate ``coordinate`` (its name, "" when there is none);
    ``contacts``: the contacts that touch the planned ground and decide the shift;
    ``note``: why the configuration is not moved ("" when it is, or need not be).
    """

    shift: float = 0.0
    coordinate: str = ""
    contacts: tuple[str, ...] = ()
    note: str = ""

    def apply(self, model, q) -> np.ndarray:
        """``q`` moved by :attr:`shift` along :attr:`coordinate`."""
        out = np.array(q, dtype=float)
        if self.coordinate:
            out[list(model.coordinate_names).index(self.coordinate)] += self.shift
        return out

    def to_dict(self) -> dict:
        return {"shift": float(self.shift), "coordinate": self.coordinate,
                "contacts": list(self.contacts), "note": self.note}


def _all_points(model, q) -> np.ndarray:
    """Every point the model knows (contacts, drawing, body points) as columns."""
    parts = [np.asarray(model.contact_positions(q), dtype=float)]
    for function in (model.keypoints, model.body_points):
        if function is not None:
            parts.append(np.asarray(function(q), dtype=float))
    return np.hstack(parts)


def vertical_coordinate(model, q) -> int | None:
    """The index of the coordinate that moves the whole robot along the terrain normal.

    The first coordinate i with a unit column of the contacts' normal Jacobian J_N, a
    zero column of their tangent Jacobian J_T (at ``q``), and under which every point of
    the robot (contacts, drawing points, body points) moves alike: a translation of the
    robot, not a joint. None when the model has no such coordinate.
    """
    q = np.asarray(q, dtype=float)
    if model.nc == 0:
        return None
    J_N = np.asarray(model.normal_jacobian(q), dtype=float).reshape(model.nc, model.nq)
    J_T = np.asarray(model.tangent_jacobian(q), dtype=float).reshape(model.nc, model.nq)
    base = _all_points(model, q)
    for i in range(model.nq):
        if not (np.allclose(J_N[:, i], 1.0, rtol=0.0, atol=_TRANSLATION_TOLERANCE)
                and np.allclose(J_T[:, i], 0.0, rtol=0.0, atol=_TRANSLATION_TOLERANCE)):
            continue
        step = np.zeros(model.nq)
        step[i] = _PROBE_STEP
        moved = (_all_points(model, q + step) - base) / _PROBE_STEP
        if np.allclose(moved, moved[:, :1], rtol=0.0, atol=_TRANSLATION_TOLERANCE):
            return i
    return None


def ground_height(terrain: Terrain, x) -> np.ndarray:
    """The height of ``terrain``'s surface at each horizontal position ``x``."""
    x = np.atleast_1d(np.asarray(x, dtype=float))
    if terrain.profile is None:
        return np.full(x.shape, terrain.height)
    return np.asarray(terrain.profile.evaluate("height_mean", x), dtype=float).reshape(x.shape)


def terrain_start(model, q, gap, planned: Terrain, replayed: Terrain) -> TerrainStart:
    """The vertical move that puts configuration ``q`` on ``replayed`` ground.

    ``gap``: each contact's distance to the ``planned`` ground at ``q`` (the
    simulator's :meth:`~.simulator.Simulator.contact_distance`). The contacts within
    :data:`TOUCH_TOLERANCE` of it stand on it; the move is the largest height
    difference of the replayed ground over the planned one under them (so that none
    starts inside the replayed ground), along :func:`vertical_coordinate`. For ground
    offset uniformly by h that is h.
    """
    gap = np.asarray(gap, dtype=float).ravel()
    touching = np.flatnonzero(gap <= TOUCH_TOLERANCE)
    names = tuple(model.contact_names[i] for i in touching)
    if not touching.size:
        return TerrainStart(note=f"no contact within {TOUCH_TOLERANCE:g} m of the planned "
                                 f"ground (gaps {np.round(gap, 4).tolist()} m): not moved")
    index = vertical_coordinate(model, q)
    if index is None:
        return TerrainStart(contacts=names, note=f"{model.name} has no vertical base "
                                                 "coordinate: not moved")
    x = np.asarray(model.contact_positions(q), dtype=float)[0, touching]
    rise = ground_height(replayed, x) - ground_height(planned, x)
    return TerrainStart(shift=float(np.max(rise)), coordinate=model.coordinate_names[index],
                        contacts=names)
