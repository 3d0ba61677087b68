"""The plan library on families of varied requests: cold starts against library starts.

    .venv/bin/python bench/plan_library.py                           # cart, hopper, leg
    .venv/bin/python bench/plan_library.py --models cart --via planner node \
        --output bench/results/plan-library.json
    .venv/bin/python bench/plan_library.py --models hopper --knots 31 --via planner \
        --cold-from bench/results/plan-library.json     # the cold rows of an earlier run
    .venv/bin/python bench/plan_library.py --erm-fallback \
        --output bench/results/hopper-erm-fallback.json
    .venv/bin/python bench/plan_library.py --hopper-101 \
        --output bench/results/plan-library-hopper-101.json
    .venv/bin/python bench/plan_library.py --models leg --candidates 2 \
        --cold-from bench/results/plan-library.json     # two starts, the cheaper kept

For each robot a family of 24 requests (goals, frictions, heights, sigmas, durations,
knots; reference and ERM, ``FAMILIES``) is solved in order, in one run:

* ``cold``: a Planner without a library (every request from the scenario's guess);
* ``planner``: one Planner with an empty in-memory library, the requests in order;
* ``node``: one planner node (real DDS, its solver worker keeping the library),
  the requests in order through its ``~/plan`` service.

Per request: status, IPOPT iterations, cost, where the solve started, the largest
violation of the strict complementarity conditions recomputed here from the plan's
arrays with the robot's contact kinematics (:func:`strict_violation`; an ERM plan
keeps only some pairs strict, so it is reported, not judged), and the contact
diagnostics. Per family: total iterations against the cold total, median cost against
the cold median, the requests more than 5 % costlier than cold, and the requests cold
solves that a library run failed. Iterations and costs do not depend on the host;
no time here is asserted by a test.

``--erm-fallback``: the hopper's combined ERM requests whose chain did not converge
before (ERM_FALLBACK_REQUESTS), each from its reference with the scenario's
``erm.fallback_solver``: the first try's stages and exit, the second try's, the cost.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import math
import os
import re
import statistics
import sys
import time

import numpy as np
from benchlib import machine_info

from erm_planner.library import PlanLibrary, family_of, request_features
from erm_planner.planner import Planner, PlanRequest
from erm_planner.request import resolve_request
from erm_planner.robots import get_robot
from erm_planner.scenario import load_scenario

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)
LEG = os.path.join(ROOT, "config", "robots", "leg.yaml")


def _with_x(state: list, x: float) -> list:
    out = list(state)
    out[0] = x
    return out


def cart_family() -> list[dict]:
    goal = load_scenario("cart").goal_state

    def g(x):
        return _with_x(goal, x)

    ref, erm = {"method": "reference"}, {"method": "erm"}
    return [
        {**ref}, {**ref, "goal_state": g(4.5)}, {**ref, "goal_state": g(4.0)},
        {**ref, "goal_state": g(3.5)}, {**ref, "goal_state": g(5.5)},
        {**ref, "goal_state": g(6.0)}, {**ref, "friction_mean": 0.4},
        {**ref, "friction_mean": 0.6}, {**ref, "friction_mean": 0.3},
        {**ref, "height_mean": -0.01}, {**ref, "duration": 0.9}, {**ref, "duration": 1.2},
        {**ref, "knots": 81}, {**ref, "knots": 121},
        {**erm, "height_sigma": 0.01}, {**erm, "height_sigma": 0.0316},
        {**erm, "height_sigma": 0.1}, {**erm, "height_sigma": 0.01, "goal_state": g(4.5)},
        {**erm, "height_sigma": 0.0316, "goal_state": g(4.0)},
        {**erm, "height_sigma": 0.1, "friction_mean": 0.4},
        {**ref, "goal_state": g(4.75), "friction_mean": 0.45},
        {**erm, "height_sigma": 0.0316, "duration": 1.1},
        {**ref, "goal_state": g(5.25), "knots": 91},
        {**erm, "height_sigma": 0.01, "height_mean": -0.01},
    ]


def hopper_family() -> list[dict]:
    goal = load_scenario("hopper").goal_state

    def g(x):
        return _with_x(goal, x)

    ref = {"method": "reference"}
    erm = {"method": "erm", "friction_sigma": 0.01}
    return [
        {**ref}, {**ref, "goal_state": g(3.5)}, {**ref, "goal_state": g(3.0)},
        {**ref, "goal_state": g(4.5)}, {**ref, "goal_state": g(5.0)},
        {**ref, "friction_mean": 0.4}, {**ref, "friction_mean": 0.6},
        {**ref, "friction_mean": 0.3}, {**ref, "height_mean": -0.02},
        {**ref, "duration": 2.5}, {**ref, "duration": 3.5}, {**ref, "knots": 81},
        {**ref, "knots": 121},
        {**erm, "height_sigma": 0.05}, {**erm, "height_sigma": 0.28},
        {**erm, "height_sigma": 0.5}, {**erm, "height_sigma": 0.05, "goal_state": g(3.5)},
        {**erm, "height_sigma": 0.28, "friction_mean": 0.4},
        {**ref, "goal_state": g(3.75), "friction_mean": 0.45},
        {**erm, "height_sigma": 0.05, "duration": 3.25},
        {**ref, "goal_state": g(4.25), "knots": 91},
        {**erm, "height_sigma": 0.28, "goal_state": g(4.5)},
        {**ref, "height_mean": -0.05, "goal_state": g(3.5)},
        {**erm, "height_sigma": 0.5, "knots": 81},
    ]


def leg_step(length: float, hip_height: float = 0.8) -> tuple[list, list]:
    """Initial and goal states of the leg stepping its foot from -length to +length
    under a hip at ``hip_height``, by Newton's method on the foot's position (the
    model's own contact kinematics)."""
    model = get_robot(get_robot(LEG).name).model()

    def solve(x_foot, guess):
        q = np.array([hip_height, *guess], dtype=float)
        for _ in range(50):
            p = np.asarray(model.contact_positions(q), dtype=float)[:, 0]
            r = p - np.array([x_foot, 0.0])
            if np.linalg.norm(r) < 1e-12:
                break
            J = np.zeros((2, 2))
            for j in range(2):
                dq = np.zeros(3)
                dq[1 + j] = 1e-7
                J[:, j] = (np.asarray(model.contact_positions(q + dq), dtype=float)[:, 0]
                           - p) / 1e-7
            q[1:] -= np.linalg.solve(J, r)
        return [float(x) for x in q] + [0.0, 0.0, 0.0]

    default = load_scenario(get_robot(LEG).name)
    x0 = solve(-length, default.initial_state[1:3])
    xf = solve(length, default.goal_state[1:3])
    return x0, xf


def leg_family() -> list[dict]:
    def step(length):
        x0, xf = leg_step(length)
        return {"initial_state": x0, "goal_state": xf}

    ref, erm = {"method": "reference"}, {"method": "erm"}
    return [
        {**ref}, {**ref, **step(0.13)}, {**ref, **step(0.11)}, {**ref, **step(0.17)},
        {**ref, **step(0.19)}, {**ref, "friction_mean": 0.8}, {**ref, "friction_mean": 1.2},
        {**ref, "height_mean": -0.01}, {**ref, "duration": 0.5}, {**ref, "duration": 0.7},
        {**ref, "knots": 13}, {**ref, "knots": 21},
        {**erm, "height_sigma": 1e-3}, {**erm, "height_sigma": 1e-2},
        {**erm, "height_sigma": 2e-2}, {**erm, "height_sigma": 1e-2, **step(0.13)},
        {**erm, "height_sigma": 1e-3, "friction_mean": 0.8},
        {**ref, **step(0.14), "friction_mean": 0.9}, {**erm, "height_sigma": 1e-2,
                                                      "duration": 0.65},
        {**ref, **step(0.16), "knots": 19}, {**erm, "height_sigma": 2e-2, **step(0.17)},
        {**ref, "height_mean": -0.02, **step(0.12)}, {**erm, "height_sigma": 5e-3},
        {**ref, **step(0.15), "duration": 0.55},
    ]


FAMILIES = {"cart": cart_family, "hopper": hopper_family, "leg": leg_family}

# The hopper's combined ERM requests whose shipped chain did not converge in its strict
# stage (from the shipped reference; docs/performance.md, "Hopper on a family of
# requests"): goal x, friction, duration, knots, sigma_phi.
ERM_FALLBACK_REQUESTS = [(3.0, 0.7, 2.5, 31, 0.5), (5.0, 0.7, 3.0, 51, 0.05),
                         (5.0, 0.7, 3.0, 51, 0.5)]


def run_hopper_101() -> dict:
    """The hopper's scenario request (101 knots): its reference, then its worst case
    through one Planner with a library (the worst case starts from the reference plan),
    and the worst case cold; IPOPT's time per iteration of each."""
    planner = Planner(library=PlanLibrary())
    rows = {}
    for name, request, who in (
            ("reference", PlanRequest(model="hopper", method="reference"), planner),
            ("worst-case", PlanRequest(model="hopper", method="worst-case"), planner),
            ("worst-case cold", PlanRequest(model="hopper", method="worst-case"), Planner())):
        t0 = time.monotonic()
        result = who.plan(request)
        rows[name] = out = row(result, time.monotonic() - t0)
        out["seconds_per_iteration"] = out["solve_time"] / max(out["answer_iterations"], 1)
        print(f"[hopper 101] {name}: {out['status']} {out['iterations']} it "
              f"{out['cost']:.8g} {out['seconds_per_iteration'] * 1e3:.1f} ms/it "
              f"start={result.start.describe()}", flush=True)
    return rows


def run_erm_fallback() -> list[dict]:
    """Each of ERM_FALLBACK_REQUESTS planned as a cold ERM plan plans it: its reference,
    then the ERM chain from it, with the scenario's erm.fallback_solver (its stages say
    whether the first try converged and what the second try did)."""
    goal = load_scenario("hopper").goal_state
    rows = []
    for x, mu, T, N, sigma in ERM_FALLBACK_REQUESTS:
        common = {"model": "hopper", "goal_state": _with_x(goal, x), "friction_mean": mu,
                  "duration": T, "knots": N}
        planner = Planner()
        reference = planner.plan(PlanRequest(method="reference", **common))
        t0 = time.monotonic()
        erm = planner.plan(PlanRequest(method="erm", height_sigma=sigma, friction_sigma=0.01,
                                       **common), warm_start=reference)
        out = {"request": {**common, "height_sigma": sigma, "friction_sigma": 0.01},
               "reference": row(reference, math.nan), "erm": row(erm, time.monotonic() - t0)}
        first = [st for st in out["erm"]["stages"] if not st[0].startswith("fallback")]
        out["first_try"] = {"status": first[-1][1], "iterations": sum(st[2] for st in first)}
        rows.append(out)
        print(f"[fallback] x={x} mu={mu} T={T} N={N} sigma={sigma}: reference "
              f"{reference.iterations} it {reference.cost:.6g}; erm {erm.status.value} "
              f"{erm.iterations} it {erm.cost:.6g}; stages {out['erm']['stages']}", flush=True)
    return rows


def model_name(robot: str) -> str:
    return get_robot(LEG).name if robot == "leg" else robot


def strict_violation(result) -> float:
    """The largest violation of the strict contact conditions of ``result``, recomputed
    from its arrays: max over the normal, sliding and friction-cone pairs of a*b, -a,
    -b, with phi and the tangent velocity from the robot's contact kinematics at the
    knot each force pairs with (q_{k+1}, v_{k+1}), in the plan's force units."""
    if result.q is None:
        return math.nan
    req = result.request
    model = get_robot(req.model).model()
    q, v = np.asarray(result.q[1:]), np.asarray(result.v[1:])
    n = q.shape[0]
    positions = np.asarray(model.contact_positions.map(n)(q.T))
    phi = positions[1].reshape(n, model.nc) - req.height_mean
    if req.profile is not None:
        phi = req.profile.distance(positions[0].reshape(n, model.nc),
                                   positions[1].reshape(n, model.nc))
    jt = np.asarray(model.tangent_jacobian.map(n)(q.T)).reshape(model.nc, n, model.nq)
    vt = np.einsum("ckq,kq->kc", jt, v)
    lam_n, gamma = np.asarray(result.lambda_normal), np.asarray(result.gamma)
    lp, lm = np.asarray(result.lambda_tangent_pos), np.asarray(result.lambda_tangent_neg)
    mu = req.friction_mean
    pairs = [(phi, lam_n), (gamma + vt, lp), (gamma - vt, lm), (mu * lam_n - lp - lm, gamma)]
    worst = 0.0
    for a, b in pairs:
        worst = max(worst, float(np.max(a * b)), float(np.max(-a)), float(np.max(-b)))
    return worst


def row(result, seconds: float) -> dict:
    """One answer; ``iterations`` counts the other start's solve too (a library start
    that fell back, or ``start: best``)."""
    other = result.start.alternative or {}
    return {"status": str(result.status.value), "solver_status": result.solver_status,
            "iterations": int(result.iterations) + int(other.get("iterations") or 0),
            "answer_iterations": int(result.iterations), "cost": float(result.cost),
            "solve_time": float(result.solve_time), "wall_time": seconds,
            "start": result.start.to_dict(),
            "stages": [[s.label, s.solver_status, int(s.iterations)] for s in result.stages],
            "strict_violation": strict_violation(result),
            "max_complementarity_violation": float(result.max_complementarity_violation),
            "contact": result.contact.to_dict() if hasattr(result.contact, "to_dict")
            else dict(vars(result.contact))}


def with_knots(family: list[dict], knots: int, default: int) -> list[dict]:
    """``family`` on ``knots`` knots where it uses the scenario's ``default``; a request
    that varies the knots keeps its ratio to the default."""
    return [{**f, "knots": max(3, round(f.get("knots", default) * knots / default))}
            for f in family]


def run_planner(robot: str, family: list[dict], planner: Planner, label: str) -> list[dict]:
    rows = []
    for i, fields in enumerate(family):
        request = PlanRequest(model=model_name(robot), request_id=f"{robot}-{i}", **fields)
        t0 = time.monotonic()
        result = planner.plan(request)
        out = row(result, time.monotonic() - t0)
        out["iterations"] = _iterations(out)
        rows.append(out)
        print(f"[{label}] {robot} {i:2d} {fields}: {out['status']} it={out['iterations']} "
              f"cost={out['cost']:.6g} start={result.start.describe()}", flush=True)
    return rows


def run_node(robot: str, family: list[dict]) -> list[dict]:
    """The family through a planner node's ~/plan service, in order (the node's solver
    worker keeps its in-memory library across the requests)."""
    import rclpy
    from rclpy.parameter import Parameter

    from erm_planner.ros import conversions as conv
    from erm_planner.tools.client import PlanClient, RosSession, isolate_ros_environment
    from erm_planner.ros.planner_node import PlannerNode

    isolate_ros_environment()
    rows = []
    with RosSession("plan_library_bench") as session:
        params = [Parameter("plan_library", value=True)]
        if robot == "leg":
            params.append(Parameter("robot_descriptions", value=[LEG]))
        node = PlannerNode(context=session.context, parameter_overrides=params)
        session.add_node(node)
        client = PlanClient(session.node)
        client.wait_for_planner("service", 60.0)
        for i, fields in enumerate(family):
            request = PlanRequest(model=model_name(robot), request_id=f"{robot}-node-{i}",
                                  **fields)
            msg = conv.request_to_msg(request)
            t0 = time.monotonic()
            answer = client.request(msg, via="service", timeout=1800.0)
            seconds = time.monotonic() - t0
            result = conv.result_from_trajectory(answer)
            out = row(result, seconds)
            out["iterations"] = _iterations(out)
            rows.append(out)
            print(f"[node] {robot} {i:2d}: {out['status']} it={out['iterations']} "
                  f"cost={out['cost']:.6g} start={answer.start_source} "
                  f"{answer.start_note}", flush=True)
    del rclpy
    return rows


OTHER_START_ITERATIONS = re.compile(r"\(other start: [^()]*, (\d+) iterations\)")
# Planner._plan_from_entries's note: "the cheapest of K library starts; the others:
# entry E status, cost C, N iterations; ..."
OTHER_LIBRARY_STARTS = re.compile(r"entry \S+ \S+, cost [^,;]+, (\d+) iterations")


def _iterations(r: dict) -> int:
    """A row's IPOPT iterations, the other start's (or tries') included. A node's answer
    names the other start's outcome only in its start note (ros.conversions.start_to_msg:
    "(other start: ..., N iterations)"), whence a node row's count of it."""
    if "candidates" in r:
        return int(r["iterations"])
    tries = OTHER_LIBRARY_STARTS.findall(r["start"].get("note") or "")
    if "library starts; the others:" in (r["start"].get("note") or ""):
        return int(r.get("answer_iterations", r["iterations"])) + sum(map(int, tries))
    other = r["start"].get("alternative") or {}
    named = OTHER_START_ITERATIONS.search(r["start"].get("note") or "")
    extra = other.get("iterations") or (named.group(1) if named and not other else 0)
    return int(r.get("answer_iterations", r["iterations"])) + int(extra)


def summary(cold: list[dict], other: list[dict]) -> dict:
    """One library run against the cold one, request by request."""
    ok = [i for i, c in enumerate(cold) if c["status"] == "success"]
    both = [i for i in ok if other[i]["status"] == "success"]
    ratios = [other[i]["cost"] / cold[i]["cost"] for i in both if cold[i]["cost"] > 0]
    cold_costs = [cold[i]["cost"] for i in both]
    other_costs = [other[i]["cost"] for i in both]
    return {
        "iterations": sum(_iterations(r) for r in other),
        "cold_iterations": sum(_iterations(r) for r in cold),
        "iteration_ratio": (sum(_iterations(r) for r in other)
                            / max(sum(_iterations(r) for r in cold), 1)),
        "median_cost": statistics.median(other_costs) if other_costs else math.nan,
        "cold_median_cost": statistics.median(cold_costs) if cold_costs else math.nan,
        "cost_ratio_geomean": (math.exp(statistics.fmean(math.log(r) for r in ratios))
                               if ratios else math.nan),
        "lower": sum(1 for r in ratios if r < 1 - 1e-6),
        "same": sum(1 for r in ratios if abs(r - 1) <= 1e-6),
        "higher": sum(1 for r in ratios if r > 1 + 1e-6),
        "over_5_percent": [i for i in both if other[i]["cost"] > 1.05 * cold[i]["cost"]],
        "failed_where_cold_solved": [i for i in ok if other[i]["status"] != "success"],
        "solved_where_cold_failed": [i for i, c in enumerate(cold) if c["status"] != "success"
                                     and other[i]["status"] == "success"],
        "library_starts": sum(1 for r in other if r["start"]["source"] == "library"),
        "fell_back": sum(1 for r in other if "solved cold" in r["start"]["note"]),
    }


def costlier_starts(robot: str, family: list[dict], cold: list[dict],
                    other: list[dict]) -> list[dict]:
    """The requests of ``other`` more than 5 % costlier than cold: which, its cost over
    cold's, the entry it started from (by its request's index in the family) and the
    distance."""
    requests = [resolve_request(PlanRequest(model=model_name(robot), **fields))
                for fields in family]
    index = {hashlib.sha256(json.dumps([family_of(r), request_features(r)], sort_keys=True)
                            .encode()).hexdigest()[:16]: i for i, r in enumerate(requests)}
    out = []
    for i, (c, r) in enumerate(zip(cold, other)):
        if c["status"] == r["status"] == "success" and r["cost"] > 1.05 * c["cost"]:
            start = r["start"]
            out.append({"request": i, "method": family[i].get("method"),
                        "cost_over_cold": r["cost"] / c["cost"],
                        "from_request": index.get(start["entry"]),
                        "distance": start["distance"]})
    return out


def _cold_rows(path: str | None, robot: str, family: list[dict]) -> list[dict] | None:
    """The cold rows of ``robot`` in results file ``path`` when they are of ``family``."""
    if not path:
        return None
    with open(path) as f:
        runs = json.load(f).get("robots", {}).get(robot, {})
    if runs.get("requests") != family or len(runs.get("cold", [])) != len(family):
        print(f"[cold] {robot}: {path} holds other requests; solving cold", flush=True)
        return None
    print(f"[cold] {robot}: the cold rows of {path}", flush=True)
    return runs["cold"]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--models", nargs="+", default=list(FAMILIES), choices=list(FAMILIES))
    ap.add_argument("--via", nargs="+", default=["planner", "node"],
                    choices=["planner", "node"])
    ap.add_argument("--requests", type=int, default=None,
                    help="only the first N requests of each family")
    ap.add_argument("--knots", type=int, default=None,
                    help="the families on this many knots instead of each scenario's "
                         "(the varied ones scaled alike)")
    ap.add_argument("--output", default=os.path.join(HERE, "results", "plan-library.json"))
    ap.add_argument("--cold-from", default=None, metavar="FILE",
                    help="take the cold rows from this results file where it holds the "
                         "same requests (a cold start reads no library, and its "
                         "iterations and costs do not depend on the host)")
    ap.add_argument("--candidates", type=int, default=None, metavar="K",
                    help="only the library run, with PlanLibrary(candidates=K): each "
                         "request from each of its K preferred entries, the cheapest "
                         "answered; added to the robot's results as candidates_K with "
                         "its summary")
    ap.add_argument("--summarize", nargs="+", default=None, metavar="FILE",
                    help="only print (and write back) the summaries of these results files")
    ap.add_argument("--erm-fallback", action="store_true",
                    help="only the hopper's ERM requests whose chain failed before "
                         "(ERM_FALLBACK_REQUESTS), with erm.fallback_solver; to --output")
    ap.add_argument("--hopper-101", action="store_true",
                    help="only the hopper's reference and worst case at 101 knots, the "
                         "worst case from the library and cold (run_hopper_101); to --output")
    args = ap.parse_args(argv)
    if args.hopper_101:
        _write(args.output, {"machine": machine_info(), "hopper_101": run_hopper_101()})
        return 0
    if args.erm_fallback:
        _write(args.output, {"machine": machine_info(),
                             "hopper_erm_fallback": run_erm_fallback()})
        return 0
    if args.summarize:
        for path in args.summarize:
            with open(path) as f:
                data = json.load(f)
            for robot, runs in data["robots"].items():
                for via in [k for k in list(runs) if k in ("planner", "node") or (
                        k.startswith("candidates_") and not k.endswith("_summary"))]:
                    if via in runs:
                        runs[f"{via}_summary"] = summary(runs["cold"], runs[via])
                        runs[f"{via}_summary"]["costlier"] = costlier_starts(
                            robot, runs["requests"], runs["cold"], runs[via])
                        print(robot, via, json.dumps(runs[f"{via}_summary"]))
            _write(path, data)
        return 0
    out: dict = {"machine": machine_info(), "robots": {}}
    if os.path.exists(args.output):
        with open(args.output) as f:
            out["robots"] = json.load(f).get("robots", {})
    get_robot(LEG)
    for robot in args.models:
        family = FAMILIES[robot]()[:args.requests]
        if args.knots:
            family = with_knots(family, args.knots,
                                load_scenario(model_name(robot)).knots)
        runs = {"requests": family, "cold": _cold_rows(args.cold_from, robot, family)
                or run_planner(robot, family, Planner(), "cold")}
        if args.candidates:
            key = f"candidates_{args.candidates}"
            kept = out["robots"].get(robot, {})
            runs = {**kept, **runs} if kept.get("requests") == family else runs
            runs[key] = run_planner(robot, family, Planner(
                library=PlanLibrary(candidates=args.candidates)), key)
            runs[f"{key}_summary"] = summary(runs["cold"], runs[key])
            print(json.dumps({robot: runs[f"{key}_summary"]}, indent=1), flush=True)
            args.via = []
        if "planner" in args.via:
            runs["planner"] = run_planner(robot, family, Planner(library=PlanLibrary()),
                                          "library")
            runs["planner_summary"] = summary(runs["cold"], runs["planner"])
            print(json.dumps({robot: runs["planner_summary"]}, indent=1), flush=True)
        if "node" in args.via:
            runs["node"] = run_node(robot, family)
            runs["node_summary"] = summary(runs["cold"], runs["node"])
            print(json.dumps({robot: runs["node_summary"]}, indent=1), flush=True)
        out["robots"][robot] = runs
        _write(args.output, out)
    return 0


def _write(path: str, data: dict) -> None:
    """The result JSON (NaN kept as NaN: --cold-from and --summarize read it back)."""
    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    with open(path, "w") as f:
        json.dump(data, f, indent=1, default=float)


if __name__ == "__main__":
    sys.exit(main())
