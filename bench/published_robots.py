"""The published legged robots (config/robots/solo12.yaml, bolt.yaml): their reference
and ERM plans, the figures of docs/robots.md.

    .venv/bin/python bench/published_robots.py      # a few minutes on 2 free cores

Each robot's scenario step, planned as ``erm-plan plan --model config/robots/X.yaml``
does (the reference, then the distance ERM at sigma_phi = 5 mm warm-started from it):
IPOPT iterations, cost, solve time, the contact diagnostics of the plan
(erm_planner.diagnostics) and, per foot, its peak clearance and the knots it is off the
ground (phi > 1 mm), from the plan's q through the model's contact positions; then
open-loop replays of each plan (erm_planner.simulation: the plan's controls held between
knots) on flat ground at the heights of the description's study (-1, 0, +1 cm) with the
plan's friction: the final base error (x, z, pitch against the goal), the lowest base
height, the largest joint-limit violation and the LCP failures. Written to
bench/results/published-robots.json.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from benchlib import machine_info, result_path, write_result

from erm_planner.planner import Planner, PlanRequest
from erm_planner.robots import get_robot
from erm_planner.simulation.simulator import replay
from erm_planner.simulation.terrain import Terrain

ROOT = Path(__file__).resolve().parent.parent
ROBOTS = {"solo12": ROOT / "config" / "robots" / "solo12.yaml",
          "bolt": ROOT / "config" / "robots" / "bolt.yaml"}
ERM_SIGMA = 0.005          # sigma_phi (m) of the ERM plans
AIRBORNE = 0.001           # a foot more than 1 mm above the ground is off it
HEIGHT_OFFSETS = (-0.01, 0.0, 0.01)     # the descriptions' study height_offsets (m)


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


def replays(result) -> list[dict]:
    out = []
    goal = np.asarray(result.request.goal_state, dtype=float)
    for offset in HEIGHT_OFFSETS:
        terrain = Terrain(friction=float(result.request.friction_mean),
                          height=float(result.request.height_mean) + offset)
        run = replay(result, terrain)
        final = np.asarray(run.final_state, dtype=float)
        out.append({"height_offset": offset, "status": run.status,
                    "final_x_error_m": float(final[0] - goal[0]),
                    "final_z_error_m": float(final[1] - goal[1]),
                    "final_pitch_error_rad": float(final[2] - goal[2]),
                    "lowest_base_z_m": float(np.min(run.q[:, 1])),
                    "joint_limit_violation": float(run.joint_limit_violation),
                    "lcp_failures": len(run.lcp_failures)})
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
                   "contact": result.contact.to_dict(), "feet": feet(model, result),
                   "replays": replays(result)}
            rows.append(row)
            print(f"{name:7s} {method:9s} {row['status']:8s} iterations {result.iterations:4d}"
                  f" cost {result.cost:.4f} ({result.solve_time:.0f} s); min phi "
                  f"{row['contact']['min_phi']:.2e} m; peak clearance (mm) " + ", ".join(
                      f"{f} {v['peak_clearance_m'] * 1e3:.1f}" for f, v in row["feet"].items()))
            for r in row["replays"]:
                print(f"    replay at {r['height_offset']:+.2f} m: {r['status']}, final error x "
                      f"{r['final_x_error_m']:+.3f} z {r['final_z_error_m']:+.3f} m pitch "
                      f"{r['final_pitch_error_rad']:+.3f}; lowest base {r['lowest_base_z_m']:.3f}"
                      f" m; joint limits exceeded by {r['joint_limit_violation']:.3f}; "
                      f"{r['lcp_failures']} LCP failures")
    write_result(result_path("published-robots.json"),
                 {"machine": machine_info(), "erm_sigma_phi": ERM_SIGMA, "airborne_phi": AIRBORNE,
                  "plans": rows})


if __name__ == "__main__":
    main()
