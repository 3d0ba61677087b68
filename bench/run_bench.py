"""Solve-time benchmark: each robot's reference and ERM solves, median of several runs.

    make bench                       # or: .venv/bin/python bench/run_bench.py [--runs 5]
    .venv/bin/python bench/run_bench.py --models block --runs 7 --output bench/out.json

Times are wall-clock seconds of Planner.plan on an already-built (cached) solver;
the first, building call is reported separately. Every row also prints its ratio
to the block reference measured in the same run (the baseline), like the paper's
Table I reports ERM times relative to the reference.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import sys
import time

from erm_planner.planner import Planner, PlanRequest

CASES = {
    "block": [("reference", {}), ("erm", {"friction_sigma": 1e-3}),
              ("erm", {"friction_sigma": 0.1}), ("erm", {"friction_sigma": 1.0}),
              ("worst-case", {})],
    "cart": [("reference", {}), ("erm", {"height_sigma": 0.01}),
             ("erm", {"height_sigma": 0.1})],
    "hopper": [("reference", {}), ("erm", {"friction_sigma": 0.01, "height_sigma": 0.05}),
               ("erm", {"friction_sigma": 0.01, "height_sigma": 0.5})],
}


def time_case(planner, model, method, fields, warm, runs):
    request = PlanRequest(model=model, method=method, **fields)
    start = time.perf_counter()
    first = planner.plan(request, warm_start=warm)
    first_time = time.perf_counter() - start
    times = []
    result = first
    for _ in range(runs):
        start = time.perf_counter()
        result = planner.plan(request, warm_start=warm)
        times.append(time.perf_counter() - start)
    return {
        "model": model, "method": method, "handling": result.request["contact_handling"],
        "parameters": fields, "status": result.status, "iterations": result.iterations,
        "first_call_s": first_time, "median_s": statistics.median(times),
        "min_s": min(times), "max_s": max(times), "runs": runs, "cost": result.cost,
        "max_complementarity_violation": result.max_complementarity_violation,
    }, result


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--models", nargs="+", default=["block", "cart", "hopper"],
                        choices=sorted(CASES))
    parser.add_argument("--runs", type=int, default=5, help="timed runs per case (block, cart)")
    parser.add_argument("--hopper-runs", type=int, default=1)
    parser.add_argument("--output", default="bench/results.json")
    args = parser.parse_args(argv)

    planner = Planner()
    rows = []
    baseline, baseline_result = time_case(planner, "block", "reference", {}, None, args.runs)
    for model in args.models:
        runs = args.hopper_runs if model == "hopper" else args.runs
        reference = None
        for method, fields in CASES[model]:
            if model == "block" and method == "reference":
                row, reference = baseline, baseline_result
            else:
                row, result = time_case(planner, model, method, fields,
                                        reference if method == "erm" else None, runs)
                if method == "reference":
                    reference = result
            row["ratio_to_block_reference"] = row["median_s"] / baseline["median_s"]
            rows.append(row)
            print(f"{model:7s} {method:10s} {json.dumps(fields):42s} {row['status']:15s} "
                  f"it={row['iterations']:5d} median={row['median_s']:8.3f}s "
                  f"[{row['min_s']:.3f}, {row['max_s']:.3f}] first={row['first_call_s']:.3f}s "
                  f"x{row['ratio_to_block_reference']:.1f} of block reference", flush=True)
    machine = {"platform": platform.platform(), "python": sys.version.split()[0],
               "cpus": os.cpu_count()}
    with open(args.output, "w") as f:
        json.dump({"machine": machine, "rows": rows}, f, indent=1)
    print(f"wrote {args.output}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
