"""The cart's default formulation against its previous one, interleaved, with IPOPT's own split.

    .venv/bin/python bench/cart_speed.py                       # reference + the seven ERM sigmas
    .venv/bin/python bench/cart_speed.py --sigmas 0.01 0.1 --runs 3 \
        --output bench/results/cart-speed.json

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
tip-to-terrain distance over the plan. ``--runs`` > 1 repeats each solve on the
built solver and reports the median wall time. No timing here is asserted by a test.

``--reference-family`` instead compares the shipped reference chain with reference chains
that were measured and not shipped (``CANDIDATES``, ``--candidates``; default the
feasibility stage stopped at its first feasible point, the optimal stage with a monotone
barrier from mu = 1e-2) on the nominal request and four varied ones (goal 4 / 6 m,
51 knots, friction 0.3), request by request with the chains in turn in one process;
``--erm-sigmas`` adds the distance ERMs warm-started from each chain's own reference.
At the end, per candidate and request: iterations and the cost's relative difference to
the shipped chain's (lower / same / higher), for the reference and each ERM:

    .venv/bin/python bench/cart_speed.py --reference-family \
        --output bench/results/cart-reference-family.json
    .venv/bin/python bench/cart_speed.py --reference-family --candidates \
        first-feasible-mu3e-3 first-feasible-mu1e-3 --erm-sigmas 0.01 0.0316 0.1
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
from benchlib import load_average, machine_info, result_path, write_result

from erm_planner.optimization.transcription import Iterate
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


def _chain(feasible_solver=None, optimal_solver=None, proximal=1.0, handling="slack"):
    """The authors' two-stage chain with the given changes (feasibility stage ``handling``,
    ``proximal`` weight and IPOPT options; optimal stage IPOPT options)."""
    return (PipelineStage("feasible", handling, running_cost=False, proximal=proximal,
                          solver=dict(feasible_solver or {})),
            PipelineStage("optimal", "slack", solver=dict(optimal_solver or {})))


_FIRST_FEASIBLE = {"tol": 1e10, "dual_inf_tol": 1e10}
# Reference chains measured against the shipped one (docs/notebook/performance.md); none is
# shipped. "first-feasible-*": the feasibility stage stopped at its first feasible point,
# the optimal stage with a monotone barrier from mu_init (or IPOPT's adaptive default);
# "truncated-N": the full projection cut at max_iter N (the planner goes on from a stage
# that ends at max_iter; only the last stage must converge); the others change one setting
# of the feasibility stage.
CANDIDATES = {
    "first-feasible": _chain(_FIRST_FEASIBLE, {"mu_strategy": "monotone", "mu_init": 1e-2}),
    "first-feasible-mu3e-3": _chain(_FIRST_FEASIBLE,
                                    {"mu_strategy": "monotone", "mu_init": 3e-3}),
    "first-feasible-mu1e-3": _chain(_FIRST_FEASIBLE,
                                    {"mu_strategy": "monotone", "mu_init": 1e-3}),
    "first-feasible-adaptive": _chain(_FIRST_FEASIBLE),
    "truncated-1640": _chain({"max_iter": 1640}),
    "truncated-1590": _chain({"max_iter": 1590}),
    "truncated-1700": _chain({"max_iter": 1700}),
    "proximal-0.1": _chain(proximal=0.1),
    "proximal-10": _chain(proximal=10.0),
    "feasible-strict": _chain(handling="strict"),
    "feasible-obj-scaling-100": _chain({"obj_scaling_factor": 100.0}),
    "feasible-no-nlp-scaling": _chain({"nlp_scaling_method": "none"}),
    "feasible-mu-oracle-probing": _chain({"mu_oracle": "probing"}),
    "feasible-mu-oracle-loqo": _chain({"mu_oracle": "loqo"}),
    "optimal-mu-oracle-probing": _chain(optimal_solver={"mu_oracle": "probing"}),
    # the proximal weight decreased over two feasibility stages: 10 for at most 300
    # iterations, then 1 to convergence from there (the proximal point is each stage's start)
    "proximal-10-then-1": (PipelineStage("feasible-10", "slack", running_cost=False,
                                         proximal=10.0, solver={"max_iter": 300}),
                           *_chain()),
    "proximal-10-then-0.1": (PipelineStage("feasible-10", "slack", running_cost=False,
                                           proximal=10.0, solver={"max_iter": 300}),
                             *_chain(proximal=0.1)),
}


# Not a chain of one request: the shipped chain solved at (N + 1) / 2 knots, its plan
# interpolated to N knots (refined_iterate), then the optimal stage alone at N knots from it.
COARSE_TO_FINE = "coarse-to-fine"


def refined_iterate(iterate: Iterate, knots: int) -> Iterate:
    """``iterate``'s primal blocks linearly interpolated in time to ``knots`` knots (the
    per-knot blocks at the knots, the per-interval blocks at the intervals' midpoints)."""
    coarse = iterate.knots
    blocks = {}
    for name, value in iterate.blocks.items():
        value = np.asarray(value, dtype=float)
        if value.shape[1] == coarse:
            at, to = np.linspace(0.0, 1.0, coarse), np.linspace(0.0, 1.0, knots)
        else:
            n = value.shape[1]
            at, to = (np.arange(n) + 0.5) / n, (np.arange(knots - 1) + 0.5) / (knots - 1)
        blocks[name] = np.array([np.interp(to, at, row) for row in value]).reshape(
            value.shape[0], len(to))
    return Iterate(blocks)


def candidate_scenario(name: str | float):
    """The cart scenario with reference chain ``name`` of CANDIDATES (a number: the
    first-feasible chain with that mu_init, as before; COARSE_TO_FINE: the optimal stage
    alone, for the fine solve)."""
    scenario = load_scenario("cart")
    if name == COARSE_TO_FINE:
        chain: tuple = (PipelineStage("optimal", "slack"),)
    elif not isinstance(name, str):
        chain = _chain(_FIRST_FEASIBLE, {"mu_strategy": "monotone", "mu_init": float(name)})
    else:
        chain = CANDIDATES[name]
    return replace(scenario, reference=replace(scenario.reference, pipeline=chain))


def _plan_row(planner, request, scenario=None, warm_start=None):
    start = time.perf_counter()
    plan = planner.plan(request, scenario=scenario, warm_start=warm_start)
    return plan, {"status": plan.status.value, "time_s": time.perf_counter() - start,
                  "stage_iterations": [s.iterations for s in plan.stages],
                  "stage_status": [s.outcome.value for s in plan.stages],
                  "iterations": plan.iterations,
                  "cost": plan.cost, "mean_tip_distance_m": mean_tip_distance(planner, plan),
                  "max_complementarity_violation": plan.max_complementarity_violation}


def reference_family(candidates, erm_sigmas=(), requests=None) -> list[dict]:
    """Per request of the family (``requests``: indices into REFERENCE_FAMILY, default
    all), the shipped chain and each candidate in turn (interleaved, one process), each
    followed by the distance ERMs at ``erm_sigmas`` warm-started from its own reference."""
    planner = Planner()
    scenarios = {"shipped": None, **{str(c): candidate_scenario(c) for c in candidates}}
    rows = []
    for index in (range(len(REFERENCE_FAMILY)) if requests is None else requests):
        fields = REFERENCE_FAMILY[index]
        row: dict = {"fields": fields}
        for name, scenario in scenarios.items():
            request = PlanRequest(model="cart", method="reference", **fields)
            if name == COARSE_TO_FINE:
                knots = fields.get("knots", load_scenario("cart").knots)
                coarse, c = _plan_row(planner, replace(request, knots=(knots + 1) // 2))
                plan, r = _plan_row(planner, request, scenario,
                                    refined_iterate(coarse.iterate(), knots)
                                    if coarse.success else None)
                r.update(time_s=c["time_s"] + r["time_s"],
                         iterations=c["iterations"] + r["iterations"],
                         stage_iterations=c["stage_iterations"] + r["stage_iterations"],
                         coarse=c)
            else:
                plan, r = _plan_row(planner, request, scenario)
            print(f"{json.dumps(fields):58s} {name:26s} {r['status']:10s} it "
                  f"{r['stage_iterations']} {r['time_s']:6.1f} s cost {r['cost']:10.6g} tip "
                  f"{r['mean_tip_distance_m']:.3f} m", flush=True)
            r["erm"] = {}
            for sigma in erm_sigmas if plan.success else ():
                _, e = _plan_row(planner, PlanRequest(model="cart", method="erm",
                                                      height_sigma=sigma, **fields),
                                 scenario, warm_start=plan)
                r["erm"][str(sigma)] = e
                print(f"{'':58s}   ERM sigma_phi {sigma:<8g} {e['status']:10s} it "
                      f"{e['iterations']:5d} {e['time_s']:6.1f} s cost {e['cost']:10.6g} "
                      f"tip {e['mean_tip_distance_m']:.3f} m", flush=True)
            row[name] = r
        rows.append(row)
    _family_summary(rows, list(scenarios)[1:], erm_sigmas)
    return rows


def _verdict(cost: float, base: float) -> str:
    rel = (cost - base) / abs(base)
    if abs(rel) < 1e-6:
        return f"{rel:+.0e} same"
    return f"{rel:+.1%} " + ("lower" if rel < 0 else "higher")


def _family_summary(rows, candidates, erm_sigmas) -> None:
    """Per candidate and request: iterations and cost against the shipped chain's."""
    for name in candidates:
        its = base_its = 0
        print(f"-- {name} against shipped")
        for row in rows:
            s, c = row["shipped"], row[name]
            its, base_its = its + c["iterations"], base_its + s["iterations"]
            line = (f"   {json.dumps(row['fields']):58s} it {c['iterations']:5d} / "
                    f"{s['iterations']:5d}  reference {_verdict(c['cost'], s['cost'])}"
                    f" ({c['status']})")
            for sigma in erm_sigmas:
                key = str(sigma)
                if key in c["erm"] and key in s["erm"]:
                    e, b = c["erm"][key], s["erm"][key]
                    line += f"  ERM {sigma:g}: {_verdict(e['cost'], b['cost'])}"
                    if e["status"] != "success" or b["status"] != "success":
                        line += f" ({e['status']} / {b['status']})"
            print(line)
        print(f"   reference iterations over the family: {its} / {base_its} "
              f"(x{its / max(base_its, 1):.2f})", flush=True)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sigmas", type=float, nargs="*",
                        default=list(load_scenario("cart").erm.sigma_sweep))
    parser.add_argument("--runs", type=int, default=1)
    parser.add_argument("--output", default=str(result_path("cart-speed.json")))
    parser.add_argument("--reference-family", action="store_true",
                        help="the shipped reference chain against the faster candidate")
    parser.add_argument("--candidates", nargs="*", default=["first-feasible"],
                        choices=sorted([*CANDIDATES, COARSE_TO_FINE]),
                        help="reference chains compared with the shipped one on the family")
    parser.add_argument("--erm-sigmas", type=float, nargs="*", default=[],
                        help="with --reference-family: the distance ERMs (sigma_phi, m) "
                             "warm-started from each chain's reference")
    parser.add_argument("--requests", type=int, nargs="*", default=None,
                        help="with --reference-family: indices into the family (0: nominal, "
                             "1: goal 4 m, 2: goal 6 m, 3: 51 knots, 4: friction 0.3)")
    args = parser.parse_args(argv)
    machine = machine_info()
    print(f"load average {machine.get('loadavg_start')}", flush=True)
    if args.reference_family:
        family = reference_family(args.candidates, args.erm_sigmas, args.requests)
        machine["loadavg_end"] = load_average()
        write_result(args.output, {"machine": machine, "reference_family": family})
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
    machine["loadavg_end"] = load_average()
    write_result(args.output, {"machine": machine, "rows": rows})
    return 0


if __name__ == "__main__":
    sys.exit(main())
