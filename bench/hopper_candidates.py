"""Hopper speed candidates (issue 12): the reference's relaxation schedule and the combined
ERM's warm start, each against the shipped scenario, interleaved in one process.

    .venv/bin/python bench/hopper_candidates.py reference            # 10 candidates, ~5 min
    .venv/bin/python bench/hopper_candidates.py reference --knots 31 --only paper,tail-monotone
    .venv/bin/python bench/hopper_candidates.py erm                  # 2 x 3 sigmas, ~6 min
    .venv/bin/python bench/hopper_candidates.py erm --only paper \
        --contact-handling erm-combined-nonpenetrating
    .venv/bin/python bench/hopper_candidates.py reference --ipopt-log /tmp/hopper.log
    .venv/bin/python bench/hopper_candidates.py reference --family \
        --only paper,from-s1-multipliers,multipliers                # 10 requests, ~15 min
    .venv/bin/python bench/hopper_candidates.py erm --family --family-knots 31,51 \
        --reference primal-only --only paper,multipliers-warm-barrier --max-solve-time 300

``reference``: the hopper's reference solved from the scenario's zero guess with each
candidate (a replacement of config/hopper.yaml's ``reference`` section or of top-level
keys), printing per stage the IPOPT iterations, time and objective, and for the plan its
cost and the largest complementarity violation recomputed by the planner's diagnostics.
``erm``: the scenario's reference once, then each combined ERM (friction sigma 0.01,
sigma_phi 0.05 / 0.28 / 0.5) warm-started from it with the scenario's ERM section and with
the candidate, printing iterations, cost, the plan's foot clearance (mean and peak of the
lowest contact height) and base height relative to the reference, and the contact
diagnostics (largest penetration, the fraction of the normal impulse applied while phi >
1 cm, the largest phi under load). ``--ipopt-log FILE``: IPOPT's iteration log and timing
statistics (print_level 5, print_timing_statistics) of every stage into FILE, and a per
stage summary (iterations, those with a regularized Hessian, restoration iterations, the
time split) after each plan. ``--family``: every candidate on each request of FAMILY
(reference) or of ERM_FAMILY x SIGMAS (erm, from the reference of the ``--reference``
candidate), request by request in turn, then the table per request (iterations, cost,
ratio to the first candidate: lower / same / higher) and per candidate the decision rule
of docs/performance.md ("Hopper on a family of requests"). Only the public API is used;
no timing here is asserted.
"""

from __future__ import annotations

import argparse
import copy
import json
import os
import re
import sys
import time
from functools import partial
from pathlib import Path

import numpy as np
import yaml

from erm_planner.planner import Planner, PlanRequest
from erm_planner.scenario import Scenario

ROOT = Path(__file__).resolve().parent.parent
PAPER_SCHEDULE = [10.0, 1.0, 0.1, 0.01, 1e-3, 1e-4, 0.0]
WARM = {"bound_push": 1e-6, "bound_frac": 1e-6}
MONOTONE = {**WARM, "mu_strategy": "monotone", "mu_init": 1e-4}
# IPOPT's pushes of a warm-started point and its multipliers (default 1e-3)
WARM_PUSH = {"warm_start_bound_push": 1e-6, "warm_start_bound_frac": 1e-6,
             "warm_start_slack_bound_push": 1e-6, "warm_start_slack_bound_frac": 1e-6,
             "warm_start_mult_bound_push": 1e-6}


def _two_part(first: list, tail: list, options: dict) -> dict:
    """A reference pipeline: the first relaxation with the scenario's options, the rest
    (warm-started from it) with ``options``."""
    return {"reference": {"pipeline": [
        {"label": "first", "handling": "relaxed", "relaxation_schedule": first},
        {"label": "tail", "handling": "relaxed", "relaxation_schedule": tail,
         "solver": options}]}}


def _warm_tail(first: list, tail: list, options: dict | None = None) -> dict:
    """The relaxation schedule ``first + tail``, each stage after the first started from
    the previous stage's primal point and IPOPT multipliers (the scenario's
    reference.warm_start_multipliers; IPOPT's default warm-start pushes), with
    ``options`` for those stages (reference.warm_start_solver)."""
    return {"reference": {"relaxation_schedule": first + tail,
                          "warm_start_multipliers": True,
                          **({"warm_start_solver": options} if options else {})}}


REFERENCE_CANDIDATES = {
    "paper": {},                                            # config/hopper.yaml as shipped
    # the schedule 10 .. 0, each stage from the previous primal point only (the default
    # before warm_start_multipliers)
    "primal-only": {"reference": {"relaxation_schedule": PAPER_SCHEDULE}},
    "from-s1": {"reference": {"relaxation_schedule": PAPER_SCHEDULE[1:]}},
    "from-s1-short": {"reference": {"relaxation_schedule": [1.0, 0.01, 1e-4, 0.0]}},
    "from-s1-fine": {"reference": {"relaxation_schedule":
                                   [1.0, 0.3, 0.1, 0.03, 0.01, 1e-3, 1e-4, 0.0]}},
    "tail-monotone": _two_part([10.0], PAPER_SCHEDULE[1:], MONOTONE),
    "from-s1-tail-monotone": _two_part([1.0], PAPER_SCHEDULE[2:], MONOTONE),
    "from-s1-tail-push": _two_part([1.0], PAPER_SCHEDULE[2:], WARM),
    "multipliers": _warm_tail([10.0], PAPER_SCHEDULE[1:]),
    "from-s1-multipliers": _warm_tail([1.0], PAPER_SCHEDULE[2:]),
    "linear-guess-from-s1": {"initial_guess": "linear",
                             "reference": {"relaxation_schedule": PAPER_SCHEDULE[1:]}},
    # reference.warm_start_solver: options of the stages after the first
    "from-s1-multipliers-short": _warm_tail([1.0], [0.01, 1e-4, 0.0]),
    "from-s1-multipliers-push": _warm_tail([1.0], PAPER_SCHEDULE[2:], WARM_PUSH),
    "from-s1-multipliers-mu": _warm_tail([1.0], PAPER_SCHEDULE[2:], {"mu_init": 1e-4}),
    "from-s1-multipliers-monotone": _warm_tail([1.0], PAPER_SCHEDULE[2:], MONOTONE),
    "from-s1-multipliers-monotone-push": _warm_tail([1.0], PAPER_SCHEDULE[2:],
                                                    {**MONOTONE, **WARM_PUSH}),
}
SMALL_BARRIER = {"mu_strategy": "monotone", "mu_init": 1e-6}    # the cart's warm-barrier
ERM_CANDIDATES = {
    "paper": {},
    "multipliers": {"erm": {"warm_start_multipliers": True, "warm_start_solver": WARM}},
    "warm-barrier": {"erm": {"warm_start_solver": SMALL_BARRIER}},
    "warm-barrier-4": {"erm": {"warm_start_solver": {**SMALL_BARRIER, "mu_init": 1e-4}}},
    "multipliers-warm-barrier": {"erm": {"warm_start_multipliers": True,
                                         "warm_start_solver": {**SMALL_BARRIER,
                                                               **WARM_PUSH}}},
    "short": {"erm": {"relaxation_schedule": [1e-2, 0.0]}},
    "long": {"erm": {"relaxation_schedule": [1e-1, 1e-2, 1e-3, 1e-4, 0.0]}},
    "multipliers-short": {"erm": {"warm_start_multipliers": True, "warm_start_solver": WARM,
                                  "relaxation_schedule": [1e-2, 0.0]}},
}
SIGMAS = (0.05, 0.28, 0.5)


def _scenario(changes: dict) -> Scenario:
    data = yaml.safe_load((ROOT / "config" / "hopper.yaml").read_text())
    data = copy.deepcopy(data)
    for key, value in changes.items():
        if key == "erm":
            data["erm"] = {**data["erm"], **value}
        else:
            data[key] = value
    return Scenario.from_mapping(data, source="hopper candidate")


_TIMING = {"iterations": r"Number of Iterations[.]*: (\d+)",
           "ipopt": r"w/o function evaluations.\s*=\s*([0-9.]+)",
           "barrier": r"UpdateBarrierParameter[.]*:\s*([0-9.]+)",
           "pd": r"PDSystemSolverTotal[.]*:\s*([0-9.]+)",
           "evaluations": r"NLP function evaluations\s*=\s*([0-9.]+)"}
_ITERATION_ROW = r"^\s*\d+(r?)\s+\S+\s+\S+\s+\S+\s+\S+\s+\S+\s+(\S+)\s+\S+\s+\S+\s+\d+"


def _ipopt_summary(text: str) -> list[str]:
    """Per IPOPT run in ``text``: iterations, regularized and restoration iterations,
    IPOPT's time split (s)."""
    rows = []
    for run in text.split("This is Ipopt version")[1:]:
        its = re.findall(_ITERATION_ROW, run, re.M)
        t = {}
        for key, pattern in _TIMING.items():
            m = re.search(pattern, run)
            t[key] = m.group(1) if m else "?"
        regularized = sum(1 for _, rg in its if rg != "-")
        restoration = sum(1 for r, _ in its if r)
        rows.append(f"iterations {t['iterations']}, regularized {regularized}, restoration "
                    f"{restoration}; IPOPT {t['ipopt']} s (barrier update {t['barrier']}, PD "
                    f"system {t['pd']}), function evaluations {t['evaluations']} s")
    return rows


class _IpoptLog:
    """IPOPT writes to the process's stdout (fd 1): redirect it into a file per plan."""

    def __init__(self, path: str | None):
        self.path = path

    def options(self) -> dict:
        return {"print_level": 5, "print_timing_statistics": "yes"} if self.path else {}

    def run(self, solve):
        if not self.path:
            return solve(), []
        sys.stdout.flush()
        saved = os.dup(1)
        with open(self.path, "a+") as log:
            start = log.seek(0, 2)
            os.dup2(log.fileno(), 1)
            try:
                result = solve()
            finally:
                sys.stdout.flush()
                os.dup2(saved, 1)
                os.close(saved)
            log.seek(start)
            return result, _ipopt_summary(log.read())


def _stages(plan, summaries: list[str]) -> None:
    for i, s in enumerate(plan.stages):
        extra = f"  [{summaries[i]}]" if i < len(summaries) else ""
        print(f"    {s.label:34s} {s.outcome} it={s.iterations:5d} t={s.solve_time:6.2f} s "
              f"obj={s.objective:.6f}{extra}", flush=True)


def reference(args, log: _IpoptLog) -> None:
    planner = Planner()
    names = args.only.split(",") if args.only else list(REFERENCE_CANDIDATES)
    for name in names:
        scenario = _scenario(REFERENCE_CANDIDATES[name])
        request = PlanRequest(model="hopper", method="reference", knots=args.knots,
                              solver_options=log.options())
        start = time.perf_counter()
        plan, summaries = log.run(partial(planner.plan, request, scenario=scenario))
        wall = time.perf_counter() - start
        print(f"{name}: {plan.status} cost={plan.cost:.6f} complementarity="
              f"{plan.max_complementarity_violation:.1e} iterations="
              f"{sum(s.iterations for s in plan.stages)} wall={wall:.2f} s", flush=True)
        _stages(plan, summaries)


def erm(args, log: _IpoptLog) -> None:
    planner = Planner()
    model = planner.model("hopper")

    def clearance(plan) -> np.ndarray:      # the lowest contact's height, per knot
        h = float(plan.request.height_mean)
        return np.array([float(np.min(np.asarray(model.phi(q, h)))) for q in plan.q])

    start = time.perf_counter()
    ref = planner.plan(PlanRequest(model="hopper", method="reference", knots=args.knots))
    rd = ref.contact
    print(f"reference: {ref.status} cost={ref.cost:.6f} "
          f"wall={time.perf_counter() - start:.2f} s; min phi {rd.min_phi:.4f} m, impulse "
          f"above 1 cm {100 * rd.distance_impulse_fraction:.0f} %, largest phi under load "
          f"{rd.max_phi_under_load:.3f} m, friction-cone excess "
          f"{rd.friction_cone_excess:.1e}", flush=True)
    c0, base0 = clearance(ref), ref.q[:, 1].mean()
    names = args.only.split(",") if args.only else list(ERM_CANDIDATES)
    for sigma in SIGMAS:
        for name in names:
            scenario = _scenario(ERM_CANDIDATES[name])
            request = PlanRequest(model="hopper", method="erm", knots=args.knots,
                                  friction_sigma=0.01, height_sigma=sigma,
                                  contact_handling=args.contact_handling,
                                  solver_options=log.options())
            start = time.perf_counter()
            plan, summaries = log.run(partial(planner.plan, request, scenario=scenario,
                                              warm_start=ref))
            wall = time.perf_counter() - start
            c, cd = clearance(plan), plan.contact
            print(f"sigma_phi {sigma} {name} ({plan.request.contact_handling}): {plan.status} "
                  f"cost={plan.cost:.4f} complementarity={plan.max_complementarity_violation:.1e}"
                  f" iterations={sum(s.iterations for s in plan.stages)} wall={wall:.2f} s; "
                  f"foot clearance mean {100 * (c.mean() / c0.mean() - 1):+.1f} % peak "
                  f"{100 * (c.max() / c0.max() - 1):+.1f} %, base "
                  f"{100 * (plan.q[:, 1].mean() / base0 - 1):+.2f} %; min phi "
                  f"{cd.min_phi:.4f} m, impulse above 1 cm {100 * cd.distance_impulse_fraction:.0f}"
                  f" %, largest phi under load {cd.max_phi_under_load:.3f} m, friction-cone "
                  f"excess {cd.friction_cone_excess:.1e}", flush=True)
            _stages(plan, summaries)


# --family: varied requests (goal x, friction, duration, knots); the scenario's start and
# goal pose, the goal moved along x. Chosen so the shipped reference takes a few minutes
# over the family on the 2-core machine (31 / 51 knots most, two at 101).
FAMILY = (
    (4.0, 0.5, 3.0, 101),   # the scenario's request
    (3.0, 0.3, 3.0, 101),
    (4.0, 0.5, 3.0, 51),
    (3.0, 0.3, 3.0, 51),
    (5.0, 0.7, 3.0, 51),
    (4.0, 0.7, 2.5, 51),
    (4.0, 0.5, 3.0, 31),
    (3.0, 0.7, 2.5, 31),
    (5.0, 0.3, 2.5, 31),
    (5.0, 0.5, 3.0, 31),
)
# ERM family: these references (a subset of FAMILY) x SIGMAS; the 101 knots last (the
# slowest: the rows so far are written to --json after each reference)
ERM_FAMILY = ((4.0, 0.5, 3.0, 31), (3.0, 0.7, 2.5, 31), (4.0, 0.5, 3.0, 51),
              (5.0, 0.7, 3.0, 51), (4.0, 0.5, 3.0, 101))
SAME = 1e-6          # |cost ratio - 1| below this: the same optimum
GEOMEAN_TOLERANCE = 1.005
WORST_TOLERANCE = 1.05


def _family_request(entry, **fields) -> PlanRequest:
    goal_x, friction, duration, knots = entry
    goal = list(_scenario({}).goal_state)
    goal[0] = goal_x
    return PlanRequest(model="hopper", knots=knots, friction_mean=friction,
                       duration=duration, goal_state=goal, **fields)


def _label(entry) -> str:
    goal_x, friction, duration, knots = entry
    return f"x_f {goal_x:g} mu {friction:g} T {duration:g} N {knots}"


def _judge(rows: dict, names: list[str], keys: list) -> None:
    """The family table and the decision rule: per request each candidate's iterations,
    cost, cost ratio to the shipped (first) candidate and lower / same / higher; then per
    candidate: all its plans strict, total iterations and wall, and over the requests where
    both it and the shipped candidate are strict, the geometric mean and largest ratio."""
    base = names[0]
    print("\n| request | " + " | ".join(names) + " |")
    print("|---|" + "---|" * len(names))
    for key in keys:
        cells = []
        b = rows[key][base]
        for name in names:
            r = rows[key][name]
            if not r["strict"]:
                cells.append(f"{r['iterations']} / **{r['status']}**")
                continue
            if name == base or not b["strict"]:
                cells.append(f"{r['iterations']} / {r['cost']:.4f}")
                continue
            ratio = r["cost"] / b["cost"]
            word = ("same" if abs(ratio - 1) < SAME else "lower" if ratio < 1 else "higher")
            cells.append(f"{r['iterations']} / {r['cost']:.4f} ({100 * (ratio - 1):+.2f} %, "
                         f"{word})")
        print(f"| {key} | " + " | ".join(cells) + " |")
    print("\n| candidate | all strict | iterations | wall s | compared | geomean cost ratio | "
          "largest ratio | lower / same / higher | meets the rule |")
    print("|---|---|---:|---:|---:|---:|---:|---|---|")
    base_its = sum(rows[k][base]["iterations"] for k in keys)
    for name in names:
        rs = [rows[k][name] for k in keys]
        strict = all(r["strict"] for r in rs)
        its = sum(r["iterations"] for r in rs)
        wall = sum(r["wall"] for r in rs)
        both = [k for k in keys if rows[k][name]["strict"] and rows[k][base]["strict"]]
        ratios = np.array([rows[k][name]["cost"] / rows[k][base]["cost"] for k in both])
        geo = float(np.exp(np.mean(np.log(ratios)))) if both else float("nan")
        worst = float(ratios.max()) if both else float("nan")
        counts = (int(np.sum(ratios < 1 - SAME)), int(np.sum(abs(ratios - 1) < SAME)),
                  int(np.sum(ratios > 1 + SAME)))
        ok = (strict and geo <= GEOMEAN_TOLERANCE and worst <= WORST_TOLERANCE
              and its < base_its)
        failed = sum(not r["strict"] for r in rs)
        print(f"| {name} | {'yes' if strict else f'NO ({failed} not strict)'} | {its} "
              f"({its / base_its:.2f}) | {wall:.1f} | {len(both)} | {geo:.4f} | {worst:.4f} | "
              f"{counts[0]} / {counts[1]} / {counts[2]} | "
              f"{'yes' if ok else '-' if name == base else 'no'} |", flush=True)


def _row(plan, wall: float) -> dict:
    return {"status": str(plan.status.value if hasattr(plan.status, "value") else plan.status),
            "strict": bool(plan.success) and plan.max_complementarity_violation <= 1e-6,
            "iterations": sum(s.iterations for s in plan.stages), "cost": float(plan.cost),
            "complementarity": float(plan.max_complementarity_violation), "wall": wall}


def reference_family(args, log: _IpoptLog) -> None:
    """Every candidate on every FAMILY request, request by request in turn."""
    planner = Planner()
    names = args.only.split(",") if args.only else ["paper", "from-s1-multipliers"]
    scenarios = {name: _scenario(REFERENCE_CANDIDATES[name]) for name in names}
    rows: dict = {}
    knots = [int(k) for k in args.family_knots.split(",")] if args.family_knots else None
    for entry in FAMILY:
        if knots is not None and entry[3] not in knots:
            continue
        key = _label(entry)
        rows[key] = {}
        for name in names:
            request = _family_request(entry, method="reference",
                                      solver_options=log.options())
            start = time.perf_counter()
            plan, _ = log.run(partial(planner.plan, request, scenario=scenarios[name]))
            rows[key][name] = r = _row(plan, time.perf_counter() - start)
            print(f"{key} {name}: {r['status']} cost={r['cost']:.6f} complementarity="
                  f"{r['complementarity']:.1e} iterations={r['iterations']} "
                  f"wall={r['wall']:.2f} s", flush=True)
    _judge(rows, names, list(rows))
    if args.json:
        Path(args.json).write_text(json.dumps(rows, indent=1))


def erm_family(args, log: _IpoptLog) -> None:
    """Every ERM candidate on ERM_FAMILY x SIGMAS, each from the reference that the
    reference candidate ``--reference`` gives (default: the shipped one)."""
    planner = Planner()
    names = args.only.split(",") if args.only else list(ERM_CANDIDATES)
    ref_scenario = _scenario(REFERENCE_CANDIDATES[args.reference])
    scenarios = {name: _scenario({**REFERENCE_CANDIDATES[args.reference],
                                  **ERM_CANDIDATES[name]}) for name in names}
    rows: dict = {}
    knots = [int(k) for k in args.family_knots.split(",")] if args.family_knots else None
    for entry in ERM_FAMILY:
        if knots is not None and entry[3] not in knots:
            continue
        start = time.perf_counter()
        ref = planner.plan(_family_request(entry, method="reference"), scenario=ref_scenario)
        r = _row(ref, time.perf_counter() - start)
        print(f"reference {_label(entry)} ({args.reference}): {r['status']} cost="
              f"{r['cost']:.6f} iterations={r['iterations']} wall={r['wall']:.2f} s",
              flush=True)
        for sigma in SIGMAS:
            key = f"{_label(entry)} sigma_phi {sigma:g}"
            rows[key] = {}
            for name in names:
                request = _family_request(entry, method="erm", friction_sigma=0.01,
                                          height_sigma=sigma, solver_options=log.options(),
                                          max_solve_time=args.max_solve_time)
                start = time.perf_counter()
                plan, _ = log.run(partial(planner.plan, request, scenario=scenarios[name],
                                          warm_start=ref))
                rows[key][name] = r = _row(plan, time.perf_counter() - start)
                print(f"{key} {name}: {r['status']} cost={r['cost']:.4f} complementarity="
                      f"{r['complementarity']:.1e} iterations={r['iterations']} "
                      f"({', '.join(str(s.iterations) for s in plan.stages)}) "
                      f"wall={r['wall']:.2f} s", flush=True)
        if args.json:
            Path(args.json).write_text(json.dumps(rows, indent=1))
    _judge(rows, names, list(rows))


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("what", choices=("reference", "erm"))
    parser.add_argument("--knots", type=int, default=None, help="default: the scenario's")
    parser.add_argument("--only", default="", help="comma-separated candidate names")
    parser.add_argument("--contact-handling", default=None,
                        help="erm: e.g. erm-combined-nonpenetrating (default: the scenario's)")
    parser.add_argument("--ipopt-log", default=None, help="file for IPOPT's logs")
    parser.add_argument("--family", action="store_true",
                        help="the candidates on the family of varied requests (FAMILY, "
                             "ERM_FAMILY x sigmas), with the decision rule's table")
    parser.add_argument("--family-knots", default="",
                        help="--family: only the requests with these knots, e.g. 31,51")
    parser.add_argument("--reference", default="paper",
                        help="erm --family: the reference candidate the ERMs start from")
    parser.add_argument("--json", default=None, help="--family: the rows into this file")
    parser.add_argument("--max-solve-time", type=float, default=0.0,
                        help="erm --family: wall limit (s) of each ERM plan (0: none); a "
                             "plan stopped by it counts as not strict")
    args = parser.parse_args(argv)
    log = _IpoptLog(args.ipopt_log)
    if args.family:
        (reference_family if args.what == "reference" else erm_family)(args, log)
    else:
        (reference if args.what == "reference" else erm)(args, log)
    return 0


if __name__ == "__main__":
    sys.exit(main())
