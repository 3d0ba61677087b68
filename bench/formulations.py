"""Formulation benchmark: the shipped default against the paper's complementarity form.

    .venv/bin/python bench/formulations.py                        # block, cart, hopper
    .venv/bin/python bench/formulations.py --models block --runs 5 --output bench/formulations.json

For each robot and method (the reference; ERM at the paper's sigmas, warm-started from the
reference; worst case) it solves the request with the scenario's default formulation and
with ``formulation: complementarity`` (the paper's: every deterministic pair a
constraint), interleaved run by run so that load from other processes hits both alike,
and prints per row: IPOPT iterations, the median time over ``--runs`` solves on a built
solver, the cost, the largest complementarity violation recomputed by the planner's
diagnostics, and for the block the final-error spread (range) of the plan's open-loop
replays over the paper's frictions linspace(0.3, 0.7, 10). Then a family of varied block
requests (goals, frictions, knots, sigmas) counts how often the default lands at a lower,
the same or a higher cost than the paper's form (relative difference 1e-6).

Ratios are default time / complementarity time measured in the same run. No timing here
is asserted by a test.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import time

import numpy as np

from erm_planner.planner import Planner, PlanRequest
from erm_planner.simulation.simulator import replay_many
from erm_planner.simulation.terrain import Terrain

BLOCK_SIGMAS = [1e-4, 3.1623e-4, 1e-3, 3.1623e-3, 1e-2, 3.1623e-2, 1e-1, 3.1623e-1, 1.0]
CASES = {
    "block": [("reference", {})] + [("erm", {"friction_sigma": s}) for s in BLOCK_SIGMAS]
    + [("worst-case", {})],
    "cart": [("reference", {}), ("erm", {"height_sigma": 0.001}),
             ("erm", {"height_sigma": 0.01})],
    "hopper": [("reference", {}), ("erm", {"friction_sigma": 0.01, "height_sigma": 0.05})],
}
FAMILY = ([{"goal_state": [gx, 0.5, 0.0, 0.0], "friction_mean": mu, "friction_sigma": s}
           for gx in (2.0, 5.0, 8.0) for mu in (0.3, 0.7) for s in (0.03, 0.3)]
          + [{"knots": n, "friction_sigma": s} for n in (51, 201) for s in (0.03, 0.1)])
FORMS = ("default", "complementarity")
PAPER_FRICTIONS = np.linspace(0.3, 0.7, 10)


def _request(model, method, fields, form):
    extra = {} if form == "default" else {"formulation": form}
    if method == "reference" or method == "worst-case":
        # the reference stages' handling is the scenario's either way
        extra = {}
    return PlanRequest(model=model, method=method, **fields, **extra)


def _spread(plan) -> float:
    terrains = [Terrain(float(mu), plan.request.height_mean) for mu in PAPER_FRICTIONS]
    errors = [r.final_position_error for r in replay_many(plan, terrains)]
    return float(np.ptp(errors))


def bench_model(model: str, runs: int) -> list[dict]:
    planners = {form: Planner() for form in FORMS}
    refs = {form: planners[form].plan(PlanRequest(model=model)) for form in FORMS}
    rows = []
    for method, fields in CASES[model]:
        times = {form: [] for form in FORMS}
        results = {}
        for _ in range(runs):
            for form in FORMS:
                warm = refs[form] if method == "erm" else None
                req = _request(model, method, fields, form)
                start = time.perf_counter()
                results[form] = planners[form].plan(req, warm_start=warm)
                times[form].append(time.perf_counter() - start)
        row = {"model": model, "method": method, "fields": fields}
        for form in FORMS:
            r = results[form]
            row[form] = {"handling": r.request.contact_handling, "status": str(r.status),
                         "iterations": r.iterations,
                         "stage_iterations": [s.iterations for s in r.stages],
                         "median_s": statistics.median(times[form][1:] or times[form]),
                         "first_s": times[form][0], "cost": r.cost,
                         "max_complementarity_violation": r.max_complementarity_violation,
                         "replay_range_m": _spread(r) if model == "block" else None}
        row["time_ratio"] = row["default"]["median_s"] / row["complementarity"]["median_s"]
        rows.append(row)
        d, c = row["default"], row["complementarity"]
        spread = (f" range {d['replay_range_m']:.3f} / {c['replay_range_m']:.3f} m"
                  if d["replay_range_m"] is not None else "")
        print(f"{model:6s} {method:10s} {json.dumps(fields):28s} "
              f"{d['handling']:>20s} it {d['iterations']:5d} {d['median_s']:7.3f} s | "
              f"{c['handling']:>13s} it {c['iterations']:5d} {c['median_s']:7.3f} s | "
              f"x{row['time_ratio']:.2f} cost {d['cost'] / c['cost'] - 1:+.1e} "
              f"compl {d['max_complementarity_violation']:.0e}{spread}", flush=True)
    return rows


def bench_family() -> dict:
    planner = Planner()
    counts = {"lower": 0, "same": 0, "higher": 0, "failed": 0}
    iterations = {form: 0 for form in FORMS}
    rows = []
    for fields in FAMILY:
        ref_fields = {k: v for k, v in fields.items() if k != "friction_sigma"}
        ref = planner.plan(PlanRequest(model="block", **ref_fields))
        out = {}
        for form in FORMS:
            extra = {} if form == "default" else {"formulation": form}
            out[form] = planner.plan(PlanRequest(model="block", method="erm", **fields, **extra),
                                     warm_start=ref)
            iterations[form] += out[form].iterations
        d, c = out["default"], out["complementarity"]
        if not (d.success and c.success):
            counts["failed"] += 1
            kind = "failed"
        else:
            rel = d.cost / c.cost - 1
            kind = "lower" if rel < -1e-6 else "higher" if rel > 1e-6 else "same"
            counts[kind] += 1
        rows.append({"fields": fields, "kind": kind,
                     **{form: {"status": str(out[form].status), "cost": out[form].cost,
                               "iterations": out[form].iterations} for form in FORMS}})
        print(f"family {json.dumps(fields):70s} default it {d.iterations:5d} "
              f"cost {d.cost:.8g} | complementarity it {c.iterations:5d} "
              f"cost {c.cost:.8g} -> {kind}", flush=True)
    print(f"family of {len(FAMILY)} block ERM requests: {counts}; IPOPT iterations "
          f"default {iterations['default']}, complementarity {iterations['complementarity']}")
    return {"counts": counts, "iterations": iterations, "rows": rows}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--models", nargs="+", default=list(CASES), choices=list(CASES))
    parser.add_argument("--runs", type=int, default=3)
    parser.add_argument("--skip-family", action="store_true")
    parser.add_argument("--output", default="bench/formulations.json")
    args = parser.parse_args(argv)
    try:
        print(f"load average {os.getloadavg()}", flush=True)
    except OSError:
        pass
    out: dict = {"rows": []}
    for model in args.models:
        runs = args.runs if model == "block" else 1
        out["rows"] += bench_model(model, runs)
    block_rows = [r for r in out["rows"] if r["model"] == "block" and r["method"] == "erm"]
    if block_rows:
        for form in FORMS:
            its = sum(r[form]["iterations"] for r in block_rows)
            secs = sum(r[form]["median_s"] for r in block_rows)
            print(f"block nine-sigma ERM sweep, {form}: {its} iterations, {secs:.2f} s "
                  f"(largest stage {max(max(r[form]['stage_iterations']) for r in block_rows)})")
    if not args.skip_family and "block" in args.models:
        out["family"] = bench_family()
    with open(args.output, "w") as f:
        json.dump(out, f, indent=1)
    print(f"wrote {args.output}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
