"""Receding-horizon re-solves from the shifted previous plan against cold re-solves.

    .venv/bin/python bench/mpc_starts.py                     # block, leg, hopper (31 knots)
    .venv/bin/python bench/mpc_starts.py --robots leg --output bench/results/mpc-starts.json
    .venv/bin/python bench/mpc_starts.py --robots hopper --between tvlqr \
        --output bench/results/mpc-starts-hopper-tvlqr.json

For each robot its reference plan is replayed under MPC (simulation/mpc.py) on perturbed
terrains, once with every re-solve started from the previous solution shifted to its
knot (``start="shifted"``, the default, through the planner's start from a stored plan)
and once with every re-solve started cold (the scenario's initial guess and the whole
chain), in the same run, after a first pass of both that builds every re-solve's NLP (so no
build is timed). Per re-solve: status, IPOPT iterations, solve time and the
real-time factor (solve time over the duration of the motion it plans); per robot and
start: the medians over the re-solves that ran (the first one, from the plan's own start,
is the plan itself with the shifted start and is not counted), the failed re-solves and
the replays' outcomes. ``--between tvlqr`` tracks the latest solution with its TVLQR
between re-solves instead of applying its controls open loop (the hopper, open-loop
unstable, leaves its joint limits within one interval of open-loop controls). Iterations do not
depend on the host; times and real-time factors do (the machine's load is recorded).

``--window H [H ...]`` compares instead, in one run, the shrinking horizon (each re-solve to the
plan's goal over the plan's remaining knots) with a fixed window of H knots to the plan's
state at the window's last knot (``RecedingHorizon(window=H)``), both started from the
shifted previous solution, re-solving at the same knots (the robot's interval, at most
H - 1): per horizon, the solvers its first pass built (each on a planner of its own) and
the medians and ratios over the timed pass (``later``: over the re-solves after the first,
at the knots both re-solve at; the shrinking horizon's first is the plan itself); written
to ``mpc-window-<robot>.json``::

    .venv/bin/python bench/mpc_starts.py --robots block --window 11 21
    .venv/bin/python bench/mpc_starts.py --robots leg --window 5 8
    .venv/bin/python bench/mpc_starts.py --robots solo12 --window 8

``--terrain plan contacts`` compares instead, in one run, the terrains the re-solves plan on
(``RecedingHorizon(terrain=...)``): the plan's terrain model against the plan's moved to the
ground the contacts in contact measure, both shrinking horizons from the shifted previous
solution on the robot's terrains: per terrain model the refused re-solves (the start
check's ``invalid_state``), the failed ones, the measured offsets and the replays'
outcomes; written to ``mpc-terrain-<robot>.json``::

    .venv/bin/python bench/mpc_starts.py --robots leg --terrain plan contacts \
        --heights -0.02 -0.01 0.0 0.01 0.02

(``--heights``: the ground at these heights, with the plan's friction, instead of the
robot's terrains.)
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys

from benchlib import machine_info, result_path, write_result

from erm_planner.planner import Planner, PlanRequest
from erm_planner.robots import get_robot
from erm_planner.simulation.mpc import RecedingHorizon
from erm_planner.simulation.simulator import replay
from erm_planner.simulation.terrain import Terrain

HERE = os.path.dirname(os.path.abspath(__file__))
ROBOTS_DIR = os.path.join(os.path.dirname(HERE), "config", "robots")
LEG = os.path.join(ROBOTS_DIR, "leg.yaml")
# robots from a description: robot -> its description
DESCRIPTIONS = {"leg": LEG, "solo12": os.path.join(ROBOTS_DIR, "solo12.yaml")}

# robot -> (request fields, re-solve interval in knots, terrains as (friction, height))
CASES = {
    "block": ({}, 10, [(0.3, 0.0), (0.7, 0.0)]),
    "leg": ({}, 3, [(1.0, -0.01), (0.8, 0.0)]),
    "hopper": ({"knots": 31}, 5, [(0.4, 0.0), (0.5, -0.01)]),
    # the ground at most 4 mm low: the re-solves' start check accepts a contact up to
    # 5 mm inside the terrain the controller believes in
    "solo12": ({}, 5, [(0.7, 0.0), (1.0, -0.004)]),
}


def run(robot: str, start: str, planner: Planner, between: str = "open-loop",
        window: int | None = None, every: int | None = None, plan=None,
        terrain: str = "plan", terrains: list | None = None) -> dict:
    fields, case_every, case_terrains = CASES[robot]
    terrains = terrains or case_terrains
    every = every or case_every
    plan = plan or reference_plan(robot, planner)
    replays = []
    for friction, height in terrains:
        horizon = RecedingHorizon(plan, planner=planner, replan_every=every, start=start,
                                   between=between, window=window, terrain=terrain)
        result = replay(plan, Terrain(friction=friction, height=height), controller=horizon)
        summary = horizon.summary()
        replays.append({"friction": friction, "height": height,
                        "outcome": getattr(result, "outcome", ""),
                        "final_position_error": result.final_position_error,
                        "per_solve": summary["per_solve"]})
        print(f"{robot} {start} window={window} terrain={terrain} mu={friction} h={height} "
              f"{replays[-1]['outcome']}: "
              + ", ".join(f"k{s['knot']} {s['status']} {s['iterations']} it "
                          f"rtf {s['real_time_factor']:.2g}" for s in summary["per_solve"]),
              flush=True)
    # a re-solve from the solution's own start is that solution (0 iterations, not solved)
    solves = [s for r in replays for s in r["per_solve"]
              if not (s["status"] == "success" and s["iterations"] == 0)]
    good = [s for s in solves if s["status"] == "success"]
    return {"replan_every": every, "between": between, "window": window,
            "terrain": terrain, "replays": replays,
            "outcomes": [r["outcome"] for r in replays],
            "median_solve_time": statistics.median(s["solve_time"] for s in good)
            if good else None,
            # a re-solve keeps up when it takes less than the motion between re-solves
            "median_solve_over_interval": statistics.median(s["solve_time"] for s in good)
            / (every * float(plan.time[1] - plan.time[0])) if good else None,
            # the re-solves after the first (knot 0: the plan itself for the shrinking
            # horizon, a solve for a window): the knots both horizons re-solve at
            "later": _medians([s for s in good if s["knot"] > 0]),
            "resolves": len(solves), "failed": len(solves) - len(good),
            # re-solves the planner's start check refused
            "refused": sum(1 for s in solves if s["status"] == "invalid_state"),
            "failed_statuses": sorted({s["status"] for s in solves} - {"success"}),
            "median_iterations": statistics.median(s["iterations"] for s in good)
            if good else None,
            "total_iterations": sum(s["iterations"] for s in solves),
            "median_real_time_factor": statistics.median(s["real_time_factor"] for s in good)
            if good else None}


def _medians(solves: list) -> dict:
    keys = ("iterations", "solve_time", "real_time_factor")
    return {"resolves": len(solves)} | {
        f"median_{key}": statistics.median(s[key] for s in solves) if solves else None
        for key in keys}


def reference_plan(robot: str, planner: Planner):
    fields = CASES[robot][0]
    model = get_robot(DESCRIPTIONS[robot]).name if robot in DESCRIPTIONS else robot
    plan = planner.plan(PlanRequest(model=model, method="reference", start="cold", **fields))
    assert plan.success, plan.message
    return plan


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--robots", nargs="+", default=["block", "leg", "hopper"],
                    choices=list(CASES))
    ap.add_argument("--between", default="open-loop", choices=["open-loop", "tvlqr"],
                    help="between re-solves: the latest solution's controls open loop, "
                         "or tracked with its TVLQR")
    ap.add_argument("--window", type=int, nargs="+", default=None,
                    help="compare the shrinking horizon with fixed windows of these many "
                         "knots (writes mpc-window-<robot>.json unless --output)")
    ap.add_argument("--terrain", nargs="+", default=None, choices=["plan", "contacts"],
                    help="compare the terrains the re-solves plan on: the plan's, or the "
                         "plan's moved to the ground the contacts measure (writes "
                         "mpc-terrain-<robot>.json unless --output)")
    ap.add_argument("--heights", type=float, nargs="+", default=None,
                    help="with --terrain: replay on the ground at these heights (m), with "
                         "the plan's friction, instead of the robot's terrains")
    ap.add_argument("--output", default=None)
    args = ap.parse_args(argv)
    for description in DESCRIPTIONS.values():
        get_robot(description)
    if args.window is not None:
        for robot in args.robots:
            out = {"machine": machine_info(), "robot": robot,
                   "window": compare_window(robot, args.window, args.between)}
            write_result(args.output or str(result_path(f"mpc-window-{robot}.json")), out)
        return 0
    if args.terrain is not None:
        for robot in args.robots:
            out = {"machine": machine_info(), "robot": robot,
                   "terrain": compare_terrain(robot, args.terrain, args.between,
                                              args.heights)}
            write_result(args.output or str(result_path(f"mpc-terrain-{robot}.json")), out)
        return 0
    out: dict = {"machine": machine_info(), "robots": {}}
    for robot in args.robots:
        planner = Planner()
        # every re-solve's NLP built before anything is timed (both starts use the same)
        run(robot, "shifted", planner, args.between)
        run(robot, "cold", planner, args.between)
        out["robots"][robot] = {start: run(robot, start, planner, args.between)
                                for start in ("shifted", "cold")}
        for start, r in out["robots"][robot].items():
            print(f"{robot} {start}: {r['resolves']} re-solves, {r['failed']} failed, "
                  f"median {r['median_iterations']} iterations, median real-time factor "
                  f"{r['median_real_time_factor']}", flush=True)
    write_result(args.output or str(result_path("mpc-starts.json")), out)
    return 0


def compare_window(robot: str, windows: list[int], between: str) -> dict:
    """The shrinking horizon and windows of ``windows`` knots on ``robot``'s terrains,
    re-solving at the same knots; the first pass builds, the second is timed."""
    every = min([CASES[robot][1]] + [w - 1 for w in windows])
    horizons: dict = {"shrinking": None} | {f"window-{w}": w for w in windows}
    plan = reference_plan(robot, Planner())
    planners = {name: Planner() for name in horizons}
    builds = {}
    for name, w in horizons.items():
        run(robot, "shifted", planners[name], between, w, every, plan)
        builds[name] = planners[name].solvers.builds
    out: dict = {"replan_every": every, "between": between}
    for name, w in horizons.items():
        before = planners[name].solvers.builds
        out[name] = run(robot, "shifted", planners[name], between, w, every, plan)
        out[name]["solvers_built"] = builds[name]
        out[name]["solvers_built_timed_pass"] = planners[name].solvers.builds - before
        r = out[name]
        print(f"{robot} {name}: {r['resolves']} re-solves, {r['failed']} failed, built "
              f"{builds[name]} solvers, median {r['median_iterations']} iterations, "
              f"median solve {r['median_solve_time']} s, median real-time factor "
              f"{r['median_real_time_factor']}, outcomes {r['outcomes']}", flush=True)
    s = out["shrinking"]
    out["ratios_over_shrinking"] = {}
    for name in list(horizons)[1:]:
        w = out[name]
        out["ratios_over_shrinking"][name] = ratios = {
            key: (w[key] / s[key] if w[key] is not None and s[key] else None)
            for key in ("median_iterations", "median_solve_time", "median_real_time_factor",
                        "median_solve_over_interval", "total_iterations", "solvers_built")}
        ratios["later"] = {
            key: (w["later"][key] / s["later"][key]
                  if w["later"][key] is not None and s["later"][key] else None)
            for key in ("median_iterations", "median_solve_time", "median_real_time_factor")}
        print(f"{robot} {name} / shrinking: {ratios}", flush=True)
    return out


def compare_terrain(robot: str, terrains: list[str], between: str,
                    heights: list[float] | None = None) -> dict:
    """The shrinking horizon on ``robot``'s terrains (or the ground at ``heights``, with
    the plan's friction) with each of ``terrains`` as the re-solves' terrain model, one
    planner each (iterations are compared, not times)."""
    plan = reference_plan(robot, Planner())
    grounds = None if heights is None else \
        [(plan.request.friction_mean, float(h)) for h in heights]
    out: dict = {"replan_every": CASES[robot][1], "between": between}
    for name in terrains:
        out[name] = r = run(robot, "shifted", Planner(), between, plan=plan, terrain=name,
                            terrains=grounds)
        r["terrain_offsets"] = [[s["terrain_offset"] for s in rep["per_solve"]]
                                for rep in r["replays"]]
        print(f"{robot} terrain={name}: {r['resolves']} re-solves, {r['refused']} refused, "
              f"{r['failed']} failed ({r['failed_statuses']}), median "
              f"{r['median_iterations']} iterations, outcomes {r['outcomes']}", flush=True)
    return out


if __name__ == "__main__":
    sys.exit(main())
