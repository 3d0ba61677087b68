"""The cart's default formulation against its previous one, interleaved, with IPOPT's own split.

    .venv/bin/python bench/cart_speed.py                       # reference + the seven ERM sigmas
    .venv/bin/python bench/cart_speed.py --sigmas 0.01 0.1 --runs 3 --output bench/cart-speed.json

For each form (the scenario's default, ``formulation: warm-barrier``, and ``formulation:
complementarity``, the authors' chain with IPOPT's default path) it solves the cart
reference and each distance ERM of ``--sigmas`` warm-started from that form's reference,
the two forms in turn row by row (a row's ``--runs`` repeats back to back) so that load
from other processes hits both alike. Each
stage is solved with IPOPT's ``print_timing_statistics``; IPOPT's output is read back per
stage: iterations, how many of them regularized the KKT matrix (an ``lg(rg)`` entry, i.e.
an inertia correction), restoration iterations, IPOPT's CPU seconds in all, in the linear
solves (PDSystemSolverTotal) and in function evaluations. Per plan: cost, the largest
complementarity violation recomputed by the planner's diagnostics and the mean
tip-to-terrain distance over the plan (issue 10). ``--runs`` > 1 repeats each solve on the
built solver and reports the median wall time. No timing here is asserted by a test.

``--reference-family`` instead compares the shipped reference chain with a faster chain
that was measured and not shipped (the feasibility stage stopped at its first feasible
point, the optimal stage with a monotone barrier from ``--candidate-mu-init``) on the
nominal request and four varied ones (goal 4 / 6 m, 51 knots, friction 0.3):

    .venv/bin/python bench/cart_speed.py --reference-family \
        --output bench/cart-reference-family.json
"""

from __future__ import annotations

import argparse
import ctypes
import json
import os
import re
import statistics
import sys
import tempfile
import time

import numpy as np

from erm_planner.planner import Planner, PlanRequest
from dataclasses import replace

from erm_planner.scenario import PipelineStage, load_scenario

FORMS = ("default", "complementarity")
_ITERATION = re.compile(r"^\s*(\d+)(r?)\s+(\S+\s+){5}(\S+)\s+\S+\s+\S+\s+\S+\s*$")


def _captured(solve):
    """``solve()`` with file descriptor 1 (where IPOPT prints) sent to a file; (value, text)."""
    sys.stdout.flush()
    fd, path = tempfile.mkstemp()
    saved = os.dup(1)
    os.dup2(fd, 1)
    try:
        value = solve()
    finally:
        sys.stdout.flush()               # what reached Python's buffer, then C's
        ctypes.CDLL(None).fflush(None)
        os.dup2(saved, 1)
        os.close(saved)
        os.close(fd)
    with open(path) as f:
        text = f.read()
    os.unlink(path)
    return value, text


def _timing(chunk: str, key: str) -> float:
    match = re.search(re.escape(key) + r"[ .]*:\s*([\d.]+)", chunk)
    return float(match.group(1)) if match else float("nan")


def ipopt_stages(text: str) -> list[dict]:
    """Per IPOPT run in ``text`` (print_level 5, print_timing_statistics yes): iterations,
    regularized iterations, restoration iterations, CPU seconds (all, linear solves,
    function evaluations)."""
    out = []
    for chunk in text.split("Total number of variables")[1:]:
        regularized = restoration = 0
        for line in chunk.splitlines():
            match = _ITERATION.match(line)
            if match:
                restoration += match.group(2) == "r"
                regularized += match.group(4) != "-"
        out.append({"regularized": regularized, "restoration": restoration,
                    "ipopt_cpu_s": _timing(chunk, "OverallAlgorithm"),
                    "linear_solves_cpu_s": _timing(chunk, "PDSystemSolverTotal"),
                    "evaluations_cpu_s": _timing(chunk, "Function Evaluations")})
    return out


def mean_tip_distance(planner: Planner, plan) -> float:
    model = planner.model("cart")
    return float(np.mean([float(np.min(np.asarray(model.phi(q, 0.0)))) for q in plan.q]))


def _solve(planner, form, fields, warm_start, runs):
    options = {"print_timing_statistics": "yes", "print_level": 5}
    extra = {} if form == "default" else {"formulation": form}
    request = PlanRequest(model="cart", solver_options=options, **fields, **extra)
    times = []
    for _ in range(runs):
        start = time.perf_counter()
        plan, text = _captured(lambda: planner.plan(request, warm_start=warm_start))
        times.append(time.perf_counter() - start)
    stages = [{"label": s.label, "status": s.outcome.value, "iterations": s.iterations,
               "solve_s": s.solve_time, **ipopt}
              for s, ipopt in zip(plan.stages, ipopt_stages(text))]
    row = {"form": form, "formulation": plan.request.formulation, "fields": fields,
           "status": plan.status.value, "iterations": plan.iterations,
           "median_s": statistics.median(times), "cost": plan.cost,
           "max_complementarity_violation": plan.max_complementarity_violation,
           "mean_tip_distance_m": mean_tip_distance(planner, plan), "stages": stages}
    print(f"{form:16s} {json.dumps(fields):42s} {row['status']:8s} it {plan.iterations:5d} "
          f"{row['median_s']:7.2f} s  cost {plan.cost:13.6g}  compl "
          f"{plan.max_complementarity_violation:.0e}  tip {row['mean_tip_distance_m']:.3f} m",
          flush=True)
    for s in stages:
        print(f"    {s['label']:24s} it {s['iterations']:5d} (regularized {s['regularized']:5d}, "
              f"restoration {s['restoration']:3d})  IPOPT cpu {s['ipopt_cpu_s']:6.2f} s "
              f"[linear solves {s['linear_solves_cpu_s']:.2f}, evaluations "
              f"{s['evaluations_cpu_s']:.2f}]", flush=True)
    return plan, row


_ANGLES = [0.7227342478, -1.4454684956]
REFERENCE_FAMILY = [{}, {"goal_state": [4.0, *_ANGLES, 0.0, 0.0, 0.0]},
                    {"goal_state": [6.0, *_ANGLES, 0.0, 0.0, 0.0]}, {"knots": 51},
                    {"friction_mean": 0.3}]


def candidate_scenario(mu_init: float):
    """The cart scenario with the measured, not shipped, faster reference chain."""
    scenario = load_scenario("cart")
    chain = (PipelineStage("feasible", "slack", running_cost=False, proximal=1.0,
                           solver={"tol": 1e10, "dual_inf_tol": 1e10}),
             PipelineStage("optimal", "slack",
                           solver={"mu_strategy": "monotone", "mu_init": mu_init}))
    return replace(scenario, reference=replace(scenario.reference, pipeline=chain))


def reference_family(mu_init: float) -> list[dict]:
    planner, candidate = Planner(), candidate_scenario(mu_init)
    rows = []
    for fields in REFERENCE_FAMILY:
        row: dict = {"fields": fields}
        for name, scenario in (("shipped", None), ("candidate", candidate)):
            start = time.perf_counter()
            plan = planner.plan(PlanRequest(model="cart", method="reference", **fields),
                                scenario=scenario)
            row[name] = {"status": plan.status.value, "time_s": time.perf_counter() - start,
                         "stage_iterations": [s.iterations for s in plan.stages],
                         "cost": plan.cost, "mean_tip_distance_m": mean_tip_distance(planner, plan),
                         "max_complementarity_violation": plan.max_complementarity_violation}
            r = row[name]
            print(f"{json.dumps(fields):58s} {name:9s} {r['status']:10s} it "
                  f"{r['stage_iterations']} {r['time_s']:6.1f} s cost {r['cost']:10.6g} tip "
                  f"{r['mean_tip_distance_m']:.3f} m", flush=True)
        rows.append(row)
    return rows


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sigmas", type=float, nargs="*",
                        default=list(load_scenario("cart").erm.sigma_sweep))
    parser.add_argument("--runs", type=int, default=1)
    parser.add_argument("--output", default="bench/cart-speed.json")
    parser.add_argument("--reference-family", action="store_true",
                        help="the shipped reference chain against the faster candidate")
    parser.add_argument("--candidate-mu-init", type=float, default=1e-2)
    args = parser.parse_args(argv)
    print(f"load average {os.getloadavg()}", flush=True)
    if args.reference_family:
        family = reference_family(args.candidate_mu_init)
        print(f"load average {os.getloadavg()}", flush=True)
        with open(args.output, "w") as f:
            json.dump({"reference_family": family}, f, indent=1)
        print(f"wrote {args.output}")
        return 0
    planners = {form: Planner() for form in FORMS}
    rows, references = [], {}
    for form in FORMS:
        references[form], row = _solve(planners[form], form, {"method": "reference"}, None,
                                       args.runs)
        rows.append(row)
    for sigma in args.sigmas:
        for form in FORMS:
            rows.append(_solve(planners[form], form, {"method": "erm", "height_sigma": sigma},
                               references[form], args.runs)[1])
    for form in FORMS:
        mine = [r for r in rows if r["form"] == form]
        print(f"{form}: {sum(r['iterations'] for r in mine)} IPOPT iterations, "
              f"{sum(r['median_s'] for r in mine):.2f} s over the reference and "
              f"{len(args.sigmas)} ERMs")
    print(f"load average {os.getloadavg()}", flush=True)
    with open(args.output, "w") as f:
        json.dump({"rows": rows}, f, indent=1)
    print(f"wrote {args.output}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
