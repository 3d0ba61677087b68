"""Option sweep: IPOPT option sets over a family of requests, against a baseline set.

    .venv/bin/python bench/option_sweep.py                       # block: library vs scenario
    .venv/bin/python bench/option_sweep.py --model block \\
        --set none='{}' candidate='{"mumps_scaling": 8, "bound_push": 1e-8, "bound_frac": 1e-8}'
    .venv/bin/python bench/option_sweep.py --model cart --output bench/results/sweep-cart.json

A scenario's options are a choice that must hold for every request a user may send, not
only for the one a benchmark times, so this script solves a family of requests (the
block: goals x_f in {2, 5, 8} m x friction {0.3, 0.5, 0.7}, 51 and 201 knots, worst
case, ERM at sigma_mu 1e-3, 1e-2 and 1, warm-started from that request's reference) once
per option set and prints, for each request and set: status, IPOPT iterations, cost and
wall time; and per set the sums, the number of failures, and how many requests ended at
a different cost from the first set (relative difference > 1e-6: another local optimum).

Each option set *replaces* the scenario's ``solver`` and ``erm.warm_start_solver`` blocks
(``{}`` = the library defaults alone; ``scenario`` = the scenario file as shipped), so a
set is measured on its own. The sets run request by request in turn (request 1 with set
A, then set B, ...), so load from other processes hits all sets alike; the ratios printed
are set time / first set time over the same requests.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import sys
import time

from erm_planner.planner import Planner, PlanRequest
from erm_planner.scenario import load_scenario

FAMILIES = {
    "block": (
        [{"method": "reference", "goal_state": [gx, 0.5, 0.0, 0.0], "friction_mean": mu}
         for gx in (2.0, 5.0, 8.0) for mu in (0.3, 0.5, 0.7)]
        + [{"method": "reference", "knots": 51}, {"method": "reference", "knots": 201},
           {"method": "worst-case"}]
        + [{"method": "erm", "friction_sigma": s} for s in (1e-3, 1e-2, 1.0)]),
    "cart": [{"method": "reference"}, {"method": "erm", "height_sigma": 0.01},
             {"method": "erm", "height_sigma": 0.1}, {"method": "worst-case"}],
    "hopper": [{"method": "reference"},
               {"method": "erm", "friction_sigma": 0.01, "height_sigma": 0.05}],
}


def scenario_with(base, spec: str):
    """The scenario with its solver blocks replaced by ``spec`` (JSON, or 'scenario')."""
    if spec == "scenario":
        return base
    options = json.loads(spec)
    return dataclasses.replace(base, solver=options,
                               erm=dataclasses.replace(base.erm, warm_start_solver={}))


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--model", default="block", choices=sorted(FAMILIES))
    parser.add_argument("--set", nargs="+", default=["library={}", "scenario=scenario"],
                        metavar="NAME=JSON",
                        help="option sets: NAME=JSON (replaces the scenario's solver blocks) "
                             "or NAME=scenario (the shipped scenario); the first is the baseline")
    parser.add_argument("--output", default=None, help="JSON file for all rows")
    args = parser.parse_args(argv)

    base = load_scenario(args.model)
    sets = []
    for item in args.set:
        name, _, spec = item.partition("=")
        sets.append((name, scenario_with(base, spec), spec))
    print(f"model {args.model}, {len(FAMILIES[args.model])} requests, sets: "
          + "; ".join(f"{n} = {s}" for n, _, s in sets), flush=True)
    try:
        print(f"load average {os.getloadavg()}", flush=True)
    except OSError:
        pass

    planners = {name: Planner() for name, _, _ in sets}
    rows = []
    for index, fields in enumerate(FAMILIES[args.model]):
        for name, scenario, _ in sets:
            planner = planners[name]
            warm = None
            if fields["method"] == "erm":
                warm = planner.plan(PlanRequest(model=args.model), scenario=scenario)
            request = PlanRequest(model=args.model, **fields)
            planner.plan(request, scenario=scenario, warm_start=warm)   # builds the solver
            start = time.perf_counter()
            result = planner.plan(request, scenario=scenario, warm_start=warm)
            elapsed = time.perf_counter() - start
            rows.append({"request": index, "fields": fields, "set": name,
                         "status": result.status, "iterations": result.iterations,
                         "cost": result.cost, "time_s": elapsed})
            print(f"{index:2d} {json.dumps(fields):70s} {name:10s} {result.status:14s} "
                  f"it={result.iterations:5d} cost={result.cost:.9g} t={elapsed:.3f}s",
                  flush=True)

    first = sets[0][0]
    by = {(r["request"], r["set"]): r for r in rows}
    n = len(FAMILIES[args.model])
    base_time = sum(by[(i, first)]["time_s"] for i in range(n))
    print()
    print(f"{'set':10s} {'iterations':>10s} {'time s':>8s} {'x ' + first:>10s} "
          f"{'failures':>8s} {'other optimum':>13s}")
    summary = {}
    for name, _, spec in sets:
        its = sum(by[(i, name)]["iterations"] for i in range(n))
        secs = sum(by[(i, name)]["time_s"] for i in range(n))
        fails = sum(by[(i, name)]["status"] != "success" for i in range(n))
        other = sum(abs(by[(i, name)]["cost"] - by[(i, first)]["cost"])
                    > 1e-6 * abs(by[(i, first)]["cost"]) for i in range(n))
        summary[name] = {"spec": spec, "iterations": its, "time_s": secs, "failures": fails,
                         "other_optimum": other, "time_ratio": secs / base_time}
        print(f"{name:10s} {its:10d} {secs:8.2f} {secs / base_time:10.3f} {fails:8d} "
              f"{other:13d}")
    if args.output:
        with open(args.output, "w") as f:
            json.dump({"model": args.model, "rows": rows, "summary": summary}, f, indent=1)
        print(f"wrote {args.output}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
