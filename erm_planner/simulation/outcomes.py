"""The outcome of one replay: did the robot get there, fall, or leave the simulator's model?

A final position error alone cannot tell a robot that ended 0.25 m short on its feet
from one that folded up through the floor. :func:`judge` looks at the whole simulated
trajectory and gives one :class:`~erm_planner.outcome.ReplayOutcome`, the first of these
to happen (ties in this order):

* ``fell``: a body point of the robot (:attr:`RobotModel.body_points`: link frame
  origins and link ends that are not contacts; the simulator's LCP keeps only the
  contacts out of the ground) is more than ``GROUND_TOLERANCE`` inside the terrain, or
  the base (the first body point) is lower above the terrain than ``BASE_HEIGHT_FRACTION``
  of its lowest height above the plan's terrain along the plan;
* ``joint_limit``: a coordinate is more than ``JOINT_LIMIT_TOLERANCE`` beyond its bound
  (the model's ``q_lower`` / ``q_upper``). The simulator does not model the stops, so
  from then on the replay is no longer the robot's motion;
* ``diverged`` / ``lcp_failed``: the simulator stopped the replay (the state grew past
  :data:`.simulator.DIVERGENCE` or became NaN; a step's LCP could not be solved, even
  regularized);

and otherwise ``reached`` when every point of the robot (contacts and body points) ends
within ``goal_tolerance`` (m) of where it is at the goal configuration, ``missed`` when
not. Distances to the terrain are the simulator's: ``z - height`` on flat ground, the
distance to the profile's tangent line at the point's x on a terrain profile.
"""

from __future__ import annotations

import math
from collections.abc import Iterable

import casadi as ca
import numpy as np

from ..outcome import ReplayOutcome

# m: every point of the robot within this of its place at the goal configuration
GOAL_TOLERANCE = 0.05
# m: a body point deeper than this inside the terrain is on the ground (well beyond the
# contacts' penetration the simulator's step leaves, ~1e-4 m)
GROUND_TOLERANCE = 0.01
# the base sinking below this fraction of its lowest planned height above the terrain
BASE_HEIGHT_FRACTION = 0.5
# rad (or m, a prismatic joint) beyond a joint limit
JOINT_LIMIT_TOLERANCE = 0.02

OUTCOMES = tuple(o.value for o in ReplayOutcome)
# the outcomes of a robot that ended on its feet, within its joint limits
UPRIGHT = (ReplayOutcome.REACHED.value, ReplayOutcome.MISSED.value)

# why the simulator stopped a replay (Simulator.simulate's "stop_reason")
STOP_DIVERGED = "diverged"
STOP_LCP = "lcp_failed"


def _points(function, q: np.ndarray) -> np.ndarray:
    """(T, 2, P) points of ``function`` ((q) -> 2 x P) at each row of q (NaN rows stay NaN)."""
    q = np.atleast_2d(np.asarray(q, dtype=float))
    if function is None or q.shape[0] == 0:
        return np.zeros((q.shape[0], 2, 0))
    mapped = function.map(q.shape[0])
    out = np.asarray(mapped(ca.DM(q.T)), dtype=float)        # 2 x (T P)
    P = out.shape[1] // q.shape[0]
    return out.reshape(2, q.shape[0], P).transpose(1, 0, 2)


def robot_points(model, q) -> np.ndarray:
    """(T, 2, nc + P): the contact points then the body points of ``model`` at each q."""
    return np.concatenate([_points(model.contact_positions, q),
                           _points(model.body_points, q)], axis=2)


def body_clearance(model, q, terrain) -> np.ndarray:
    """(T, P): each body point's distance to ``terrain`` (negative: inside it) at each q."""
    pts = _points(model.body_points, q)
    if terrain.profile is not None:
        return np.asarray(terrain.profile.distance(pts[:, 0, :], pts[:, 1, :]), dtype=float)
    return pts[:, 1, :] - terrain.height


def _first_time(times: np.ndarray, flags: np.ndarray) -> float:
    hits = np.flatnonzero(flags)
    return float(times[hits[0]]) if hits.size else float("nan")


def judge(model, time, q, terrain, goal_q, plan_q, plan_height: float,
          stop_reason: str = "", stop_time: float = float("nan"),
          goal_tolerance: float = GOAL_TOLERANCE) -> dict:
    """The outcome of a replay (module docstring) and the numbers it rests on.

    ``time`` / ``q``: the replay's time points and configurations (rows after a stop are
    NaN); ``goal_q``: the goal configuration; ``plan_q`` and ``plan_height``: the plan's
    configurations and the terrain height it was made for (the base's planned height);
    ``stop_reason``: ``""``, :data:`STOP_DIVERGED` or :data:`STOP_LCP`, at ``stop_time``.

    Returns ``outcome`` (a ReplayOutcome value), ``goal_tolerance``, ``goal_distance``
    (m, the largest distance of a point of the robot at the last simulated state from
    its place at the goal), ``min_body_clearance`` (m), ``fall_time`` and
    ``joint_limit_time`` (s, NaN if never).
    """
    if not (goal_tolerance > 0 and math.isfinite(goal_tolerance)):
        raise ValueError(f"goal_tolerance: must be a positive number of metres, "
                         f"got {goal_tolerance}")
    time = np.asarray(time, dtype=float)
    q = np.atleast_2d(np.asarray(q, dtype=float))
    valid = np.all(np.isfinite(q), axis=1)
    qv, tv = q[valid], time[valid]
    nan = float("nan")
    # falls: a body point in the ground, or the base sunk
    clearance = body_clearance(model, qv, terrain)
    down = np.any(clearance < -GROUND_TOLERANCE, axis=1) if clearance.size else \
        np.zeros(qv.shape[0], dtype=bool)
    if clearance.size:
        planned = body_clearance(model, plan_q, _flat(plan_height))[:, 0]
        lowest = float(np.min(planned))
        if lowest > 0:
            down |= clearance[:, 0] < BASE_HEIGHT_FRACTION * lowest
    fall_time = _first_time(tv, down)
    # joint limits
    excess = np.maximum(model.q_lower - qv, qv - model.q_upper)
    excess = np.where(np.isfinite(excess), excess, -np.inf)
    worst = np.max(excess, axis=1, initial=-np.inf) if qv.size else np.zeros(0)
    limit_time = _first_time(tv, worst > JOINT_LIMIT_TOLERANCE)
    # the goal
    goal_distance = nan
    if qv.shape[0]:
        end = robot_points(model, qv[-1:])[0]
        goal = robot_points(model, np.asarray(goal_q, dtype=float)[None, :])[0]
        goal_distance = float(np.max(np.linalg.norm(end - goal, axis=0), initial=0.0))
    events = [(fall_time, 0, ReplayOutcome.FELL), (limit_time, 1, ReplayOutcome.JOINT_LIMIT)]
    if stop_reason:
        stopped = ReplayOutcome.DIVERGED if stop_reason == STOP_DIVERGED \
            else ReplayOutcome.LCP_FAILED
        events.append((stop_time if math.isfinite(stop_time) else math.inf, 2, stopped))
    happened = sorted((t, rank, o) for t, rank, o in events if not math.isnan(t))
    if happened:
        outcome = happened[0][2]
    elif goal_distance <= goal_tolerance:
        outcome = ReplayOutcome.REACHED
    else:
        outcome = ReplayOutcome.MISSED
    return {"outcome": outcome.value, "goal_tolerance": float(goal_tolerance),
            "goal_distance": goal_distance,
            "min_body_clearance": float(np.min(clearance)) if clearance.size else nan,
            "fall_time": fall_time, "joint_limit_time": limit_time}


def _flat(height: float):
    from .terrain import Terrain
    return Terrain(friction=0.0, height=float(height))


def outcome_counts(outcomes: Iterable[str]) -> dict[str, int]:
    """{outcome: count} over every ReplayOutcome (zeros included), in the enum's order;
    an empty or unknown outcome (a replay recorded before outcomes) counts as nothing."""
    counts = dict.fromkeys(OUTCOMES, 0)
    for o in outcomes:
        if o in counts:
            counts[o] += 1
    return counts


def success_rate(outcomes: Iterable[str]) -> float:
    """The fraction of ``outcomes`` that are ``reached`` (NaN for none)."""
    values = [o for o in outcomes if o in OUTCOMES]
    return sum(o == ReplayOutcome.REACHED for o in values) / len(values) if values \
        else float("nan")


def outcome_summary(outcomes: Iterable[str]) -> str:
    """``"3/10 reached; fell 5, joint_limit 2"``: the counts that are not zero."""
    values = list(outcomes)
    counts = outcome_counts(values)
    total = sum(counts.values())
    rest = ", ".join(f"{k} {v}" for k, v in counts.items()
                     if v and k != ReplayOutcome.REACHED)
    return f"{counts[ReplayOutcome.REACHED]}/{total} reached" + (f"; {rest}" if rest else "")
