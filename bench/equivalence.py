"""Plan equivalence across a code change: the same family of requests, the same plans.

    .venv/bin/python bench/equivalence.py --record /tmp/before      # on the old code
    .venv/bin/python bench/equivalence.py --compare /tmp/before     # on the new code

A refactor that keeps behaviour must give the same plans. ``--record`` solves a family of
requests (every robot and method, ERM stages warm-started from that request's reference,
varied goals, frictions, knots and handlings) and writes each plan's status, IPOPT
iterations, cost and arrays to DIR/<name>.json. ``--compare`` solves the same family on
the current code and reports, per request, the largest absolute difference of any array
and of the cost, and whether the status and iteration counts agree; it exits 1 when any
request differs by more than ``--tol`` (default 1e-9) or changed status or iterations.
Only the public API (``Planner``, ``PlanRequest``, ``PlanResult`` attributes) is used, so
the script runs unchanged on both sides of a change.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

import numpy as np

from erm_planner.planner import Planner, PlanRequest

ARRAYS = ("time", "q", "v", "u", "lambda_normal", "lambda_tangent_pos",
          "lambda_tangent_neg", "gamma")

# name -> (request fields, warm-started from the reference of the same model?)
FAMILY = {
    **{f"block_ref_x{gx:g}_mu{mu:g}": ({"model": "block", "method": "reference",
                                        "goal_state": [gx, 0.5, 0.0, 0.0],
                                        "friction_mean": mu}, False)
       for gx in (2.0, 5.0) for mu in (0.3, 0.7)},
    "block_ref_51": ({"model": "block", "method": "reference", "knots": 51}, False),
    "block_relaxed": ({"model": "block", "method": "reference",
                       "contact_handling": "relaxed"}, False),
    "block_worst": ({"model": "block", "method": "worst-case"}, False),
    "block_robust_lcp": ({"model": "block", "method": "worst-case", "knots": 31,
                          "contact_handling": "robust-lcp",
                          "worst_case_frictions": [0.3, 0.5, 0.7]}, False),
    **{f"block_erm_{s:g}": ({"model": "block", "method": "erm", "friction_sigma": s}, True)
       for s in (1e-3, 0.01, 0.0316, 0.316, 1.0)},
    "block_erm_beta1e6": ({"model": "block", "method": "erm", "friction_sigma": 0.01,
                           "erm_weight": 1e6}, True),
    "block_erm_distance": ({"model": "block", "method": "erm", "height_sigma": 0.01,
                            "knots": 31}, False),
    "block_erm_combined": ({"model": "block", "method": "erm", "height_sigma": 0.01,
                            "friction_sigma": 0.1, "knots": 31}, False),
    "cart_ref": ({"model": "cart", "method": "reference"}, False),
    "cart_erm_0.001": ({"model": "cart", "method": "erm", "height_sigma": 0.001}, True),
    "hopper_ref_31": ({"model": "hopper", "method": "reference", "knots": 31}, False),
    "hopper_combined_31": ({"model": "hopper", "method": "erm", "knots": 31,
                            "height_sigma": 0.05, "friction_sigma": 0.01}, True),
    # the terrain-profile geometry (a bump, linear and smoothed interpolation)
    **{f"block_profile_{interp}": ({"model": "block", "method": "erm", "knots": 31,
                                    "terrain_profile": {
                                        "x": [0.0, 1.0, 2.0], "height_mean": [0.0, 0.1, 0.0],
                                        "height_sigma": [0.0, 0.01, 0.0],
                                        "friction_mean": 0.5, "friction_sigma": 0.1,
                                        "interpolation": interp}}, False)
       for interp in ("linear", "smooth")},
}


def _solve_family(names):
    planner = Planner()
    references: dict = {}
    out = {}
    for name in names:
        fields, warm = FAMILY[name]
        warm_start = None
        if warm:
            key = (fields["model"], fields.get("knots"))
            if key not in references:
                ref_fields = {"model": fields["model"], "method": "reference"}
                if fields.get("knots"):
                    ref_fields["knots"] = fields["knots"]
                references[key] = planner.plan(PlanRequest(**ref_fields))
            warm_start = references[key]
        start = time.perf_counter()
        result = planner.plan(PlanRequest(**fields, request_id=name), warm_start=warm_start)
        elapsed = time.perf_counter() - start
        record = {"status": str(getattr(result.status, "value", result.status)),
                  "iterations": int(result.iterations),
                  "stage_iterations": [int(s.iterations) for s in result.stages],
                  "cost": float(result.cost),
                  "arrays": {a: np.asarray(getattr(result, a)).tolist() for a in ARRAYS}}
        print(f"{name:24s} {record['status']:14s} it={record['iterations']:5d} "
              f"cost={record['cost']:.12g} t={elapsed:.2f}s", flush=True)
        out[name] = record
    return out


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    mode = parser.add_mutually_exclusive_group(required=True)
    mode.add_argument("--record", metavar="DIR", help="solve the family and write DIR/*.json")
    mode.add_argument("--compare", metavar="DIR", help="solve the family and compare to DIR")
    parser.add_argument("--only", nargs="*", default=None, help="names of the family to run")
    parser.add_argument("--tol", type=float, default=1e-9)
    parser.add_argument("--json", metavar="PATH", default=None,
                        help="with --compare: also write the comparison to PATH")
    args = parser.parse_args(argv)
    names = args.only or list(FAMILY)

    records = _solve_family(names)
    if args.record:
        out = Path(args.record)
        out.mkdir(parents=True, exist_ok=True)
        for name, record in records.items():
            (out / f"{name}.json").write_text(json.dumps(record))
        print(f"recorded {len(records)} plans in {out}")
        return 0

    worst = 0.0
    bad = []
    rows = {}
    print(f"\n{'request':24s} {'status':>8s} {'iters':>6s} {'max |d array|':>14s} "
          f"{'|d cost|':>10s}")
    for name, new in records.items():
        old = json.loads((Path(args.compare) / f"{name}.json").read_text())
        diff = 0.0
        for a in ARRAYS:
            x, y = np.asarray(old["arrays"][a], float), np.asarray(new["arrays"][a], float)
            diff = max(diff, math.inf if x.shape != y.shape else float(np.max(np.abs(x - y))))
        dcost = abs(old["cost"] - new["cost"])
        same_status = old["status"] == new["status"]
        same_iters = old["stage_iterations"] == new["stage_iterations"]
        worst = max(worst, diff, dcost)
        if not (same_status and same_iters and diff <= args.tol and dcost <= args.tol):
            bad.append(name)
        rows[name] = {"status": new["status"], "same_status": same_status,
                      "same_iterations": same_iters, "iterations": new["iterations"],
                      "max_array_difference": diff, "cost_difference": dcost}
        print(f"{name:24s} {'same' if same_status else 'DIFF':>8s} "
              f"{'same' if same_iters else 'DIFF':>6s} {diff:14.3g} {dcost:10.3g}")
    print(f"\nlargest difference {worst:.3g} (tolerance {args.tol:g}); "
          f"{len(records) - len(bad)} of {len(records)} requests equal")
    if args.json:
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        Path(args.json).write_text(json.dumps(
            {"command": "bench/equivalence.py --compare DIR --json " + args.json,
             "tolerance": args.tol, "largest_difference": worst,
             "equal": len(records) - len(bad), "requests": len(records),
             "differ": bad, "plans": rows}, indent=1) + "\n")
    if bad:
        print("differ: " + ", ".join(bad))
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
