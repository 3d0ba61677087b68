"""The published legged robots (config/robots/solo12.yaml, bolt.yaml): their reference
and ERM plans, the figures of README.md ("Your robot from URDF") and docs/robots.md.

    .venv/bin/python bench/published_robots.py      # a few minutes on 2 free cores

Each robot's scenario step, planned as ``erm-plan plan --model config/robots/X.yaml``
does (the reference, then the distance ERM at sigma_phi = 5 mm warm-started from it):
IPOPT iterations, cost, solve time, the contact diagnostics of the plan
(erm_planner.diagnostics) and, per foot, its peak clearance and the knots it is off the
ground (phi > 1 mm), from the plan's q through the model's contact positions. Written to
bench/published-robots.json.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from erm_planner.planner import Planner, PlanRequest
from erm_planner.robots import get_robot

ROOT = Path(__file__).resolve().parent.parent
ROBOTS = {"solo12": ROOT / "config" / "robots" / "solo12.yaml",
          "bolt": ROOT / "config" / "robots" / "bolt.yaml"}
ERM_SIGMA = 0.005          # sigma_phi (m) of the ERM plans
AIRBORNE = 0.001           # a foot more than 1 mm above the ground is off it


def feet(model, result) -> dict:
    phi = np.array([np.asarray(model.phi(q), dtype=float).ravel() for q in result.q])
    out = {}
    for i, name in enumerate(model.contact_names):
        off = np.flatnonzero(phi[:, i] > AIRBORNE)
        out[name] = {"peak_clearance_m": float(phi[:, i].max()),
                     "off_ground_knots": off.tolist(),
                     "x_start": float(np.asarray(model.contact_positions(result.q[0]))[0, i]),
                     "x_end": float(np.asarray(model.contact_positions(result.q[-1]))[0, i])}
    return out


def main() -> None:
    planner = Planner()
    rows = []
    for name, path in ROBOTS.items():
        model = get_robot(str(path)).model()
        for method, fields in (("reference", {}), ("erm", {"height_sigma": ERM_SIGMA})):
            result = planner.plan(PlanRequest(model=str(path), method=method, **fields))
            row = {"robot": name, "method": method, **fields,
                   "knots": result.request.knots, "duration": result.request.duration,
                   "status": str(result.status.value), "iterations": result.iterations,
                   "cost": result.cost, "erm_cost": result.erm_cost,
                   "solve_time_s": result.solve_time,
                   "max_complementarity_violation": result.max_complementarity_violation,
                   "contact": result.contact.to_dict(), "feet": feet(model, result)}
            rows.append(row)
            print(f"{name:7s} {method:9s} {row['status']:8s} iterations {result.iterations:4d}"
                  f" cost {result.cost:.4f} ({result.solve_time:.0f} s); min phi "
                  f"{row['contact']['min_phi']:.2e} m; peak clearance (mm) " + ", ".join(
                      f"{f} {v['peak_clearance_m'] * 1e3:.1f}" for f, v in row["feet"].items()))
    out = ROOT / "bench" / "published-robots.json"
    out.write_text(json.dumps({"erm_sigma_phi": ERM_SIGMA, "airborne_phi": AIRBORNE,
                               "plans": rows}, indent=1) + "\n")
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
