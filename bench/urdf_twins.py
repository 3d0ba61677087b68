"""The URDF twins of the block, the cart and the hopper (config/robots/) against the
built-in, hand-derived robots: the figures of docs/robots.md.

    .venv/bin/python bench/urdf_twins.py          # about 1 minute

1. Model functions at 200 random states: the largest |twin - hand| of M, C, g, phi,
   J_N, J_T, energy and keypoints, and the time to load each description.
2. Plans of the same request: block reference and ERM (sigma_mu 0.316); the cart's ERM
   (sigma_phi 1 mm, 41 knots) warm-started from one reference; and the cart (41 knots)
   and hopper (31 knots) references each solved from the linear / zero guess.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from erm_planner.planner import Planner, PlanRequest
from erm_planner.robots import get_robot

ROBOTS = Path(__file__).resolve().parent.parent / "config" / "robots"
ARRAYS = ("q", "v", "u", "lambda_normal", "lambda_tangent_pos", "lambda_tangent_neg")


def model_agreement(rng) -> None:
    print("model functions, max |twin - hand| over 200 random states")
    for name in ("block", "cart", "hopper"):
        start = time.perf_counter()
        twin = get_robot(str(ROBOTS / f"{name}.yaml")).model()
        load = time.perf_counter() - start
        hand = get_robot(name).model()
        worst: dict[str, float] = {}
        lo = np.where(np.isfinite(hand.q_lower), hand.q_lower, -3.0)
        hi = np.where(np.isfinite(hand.q_upper), hand.q_upper, 3.0)
        for _ in range(200):
            q, v = rng.uniform(lo, hi), rng.uniform(-4, 4, hand.nq)
            z = np.zeros(hand.nq)
            for key, a, b in (
                    ("M", twin.mass_matrix(q), hand.mass_matrix(q)),
                    ("C", twin.bias_forces(q, v), hand.bias_forces(q, v)),
                    ("g", twin.bias_forces(q, z), hand.bias_forces(q, z)),
                    ("phi", twin.phi(q), hand.phi(q)),
                    ("J_N", twin.normal_jacobian(q), hand.normal_jacobian(q)),
                    ("J_T", twin.tangent_jacobian(q), hand.tangent_jacobian(q)),
                    ("energy", np.hstack([float(e) for e in twin.energy(q, v)]),
                     np.hstack([float(e) for e in hand.energy(q, v)])),
                    ("keypoints", twin.keypoints(q), hand.keypoints(q))):
                diff = float(np.max(np.abs(np.asarray(a, float) - np.asarray(b, float))))
                worst[key] = max(worst.get(key, 0.0), diff)
        print(f"  {name:7s} loaded in {load:.2f} s; "
              + ", ".join(f"{k} {e:.1e}" for k, e in worst.items()))


def compare(label: str, built_in, twin) -> None:
    diff = max(float(np.max(np.abs(getattr(built_in, a) - getattr(twin, a)))) for a in ARRAYS)
    print(f"  {label:34s} iterations {built_in.iterations:5d} / {twin.iterations:5d}, "
          f"cost {built_in.cost:.6f} / {twin.cost:.6f}, max |diff| of q v u lambda {diff:.1e}")


def plans() -> None:
    print("plans, built-in / twin")
    planner = Planner()
    block = str(ROBOTS / "block.yaml")
    for fields in ({"method": "reference"}, {"method": "erm", "friction_sigma": 0.316}):
        compare(f"block {fields['method']}", planner.plan(PlanRequest(model="block", **fields)),
                planner.plan(PlanRequest(model=block, **fields)))
    reference = planner.plan(PlanRequest(model="cart", method="reference", knots=41))
    erm = {"method": "erm", "height_sigma": 0.001, "knots": 41}
    compare("cart erm 41 knots (one reference)",
            planner.plan(PlanRequest(model="cart", **erm), warm_start=reference),
            planner.plan(PlanRequest(model=str(ROBOTS / "cart.yaml"), **erm),
                         warm_start=reference))
    twin_reference = planner.plan(PlanRequest(model=str(ROBOTS / "cart.yaml"),
                                              method="reference", knots=41))
    compare("cart reference 41 knots", reference, twin_reference)
    fields = {"method": "reference", "knots": 31}
    compare("hopper reference 31 knots", planner.plan(PlanRequest(model="hopper", **fields)),
            planner.plan(PlanRequest(model=str(ROBOTS / "hopper.yaml"), **fields)))


if __name__ == "__main__":
    model_agreement(np.random.default_rng(0))
    plans()
