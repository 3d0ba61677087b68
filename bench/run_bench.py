"""Solve-time benchmark: each robot's reference, ERM and worst-case solves; replay and node.

    make bench                       # or: .venv/bin/python bench/run_bench.py [--runs 5]
    .venv/bin/python bench/run_bench.py --models block --runs 7 --output bench/results/out.json
    .venv/bin/python bench/run_bench.py --models block --skip-replay --skip-node
    make bench-drake                 # the Drake + SNOPT / IPOPT peer baseline (drake_baseline.py)

Sections (each printed as a table and written to one JSON file, default
bench/results/run-bench.json):

* solves: for each robot and method (reference; ERM at the paper's sigmas, warm-started
  from the reference, as the paper's Table I; worst case) the median and spread of the
  wall-clock time of Planner.plan on an already-built (cached) solver over --runs runs
  (--hopper-runs for the hopper), the first, building call separately, IPOPT iterations,
  the cost and the max complementarity violation; each row's ratio to the block
  reference measured in the same run.
* replay: LCP steps per second of the open-loop replay of each robot's reference plan
  (erm_planner.simulation.simulator), over a friction sweep; skipped when that module is
  missing.
* node: planner-node overhead, from publishing a request on ~/goal to receiving its
  PlannedTrajectory, minus the solve time the answer reports, over --node-requests block
  reference requests to an in-process PlannerNode (erm_planner.ros.planner_node); skipped
  when rclpy or the node is missing.

Targets (medians on the 2-core benchmark machine) are printed next to each row
(met / MISSED by how much).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import time
import traceback

from benchlib import load_average, machine_info, result_path, write_result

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

# targets: (model, method) -> seconds (median); ERM rows are warm-started
TARGETS_S = {("block", "reference"): 0.15, ("block", "erm"): 0.3, ("cart", "erm"): 3.0,
             ("hopper", "reference"): 60.0, ("hopper", "erm"): 120.0}
TARGET_REPLAY_STEPS_PER_S = {"block": 20000.0}
TARGET_NODE_OVERHEAD_S = 0.020


def _target_note(value: float, target: float | None, higher_is_better: bool = False) -> str:
    if target is None:
        return ""
    met = value >= target if higher_is_better else value <= target
    if met:
        return f"target {target:g}: met"
    factor = target / value if higher_is_better else value / target
    return f"target {target:g}: MISSED (x{factor:.1f})"


# ---------------------------------------------------------------------------- solves
SOLVER_OPTIONS: dict = {}   # --solver-options: IPOPT options added to every request


def time_case(planner, model, method, fields, warm, runs):
    request = PlanRequest(model=model, method=method, solver_options=dict(SOLVER_OPTIONS),
                          **fields)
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
        "model": model, "method": method, "handling": result.request.contact_handling,
        "parameters": fields, "status": result.status, "iterations": result.iterations,
        "stages": [[s.label, s.iterations] for s in result.stages],
        "warm_started": warm is not None,
        "first_call_s": first_time, "build_s": result.build_time,
        "median_s": statistics.median(times), "min_s": min(times), "max_s": max(times),
        "times_s": times, "runs": runs, "cost": result.cost,
        "max_complementarity_violation": result.max_complementarity_violation,
        "max_dynamics_residual": result.max_dynamics_residual,
    }, result


def bench_solves(planner, models, runs, hopper_runs, methods=("reference", "erm", "worst-case")):
    rows, references = [], {}
    baseline, baseline_result = time_case(planner, "block", "reference", {}, None, runs)
    for model in models:
        n = hopper_runs if model == "hopper" else runs
        reference = None
        for method, fields in CASES[model]:
            if method not in methods and method != "reference":
                continue
            if model == "block" and method == "reference":
                row, reference = baseline, baseline_result
            else:
                row, result = time_case(planner, model, method, fields,
                                        reference if method == "erm" else None, n)
                if method == "reference":
                    reference = result
            row["ratio_to_block_reference"] = row["median_s"] / baseline["median_s"]
            row["target_s"] = TARGETS_S.get((model, method))
            row["target_met"] = (None if row["target_s"] is None
                                 else row["median_s"] <= row["target_s"])
            rows.append(row)
            print(f"{model:7s} {method:10s} {json.dumps(fields):42s} {row['status']:15s} "
                  f"it={row['iterations']:5d} median={row['median_s']:8.3f}s "
                  f"[{row['min_s']:.3f}, {row['max_s']:.3f}] first={row['first_call_s']:.3f}s "
                  f"cost={row['cost']:.8g} compl={row['max_complementarity_violation']:.1e} "
                  f"x{row['ratio_to_block_reference']:.1f} of block ref  "
                  f"{_target_note(row['median_s'], row['target_s'])}", flush=True)
        references[model] = reference
    return rows, references


# ---------------------------------------------------------------------------- replay
def bench_replay(references, replays: int) -> list[dict]:
    try:
        import numpy as np

        from erm_planner.simulation.simulator import get_simulator, replay
        from erm_planner.simulation.terrain import Terrain
    except ImportError as exc:
        print(f"replay: SKIP (erm_planner.simulation.simulator not available: {exc})")
        return []
    rows = []
    for model, plan in references.items():
        if plan is None or not plan.success:
            print(f"replay  {model:7s}: SKIP (no converged reference plan)")
            continue
        try:
            sim = get_simulator(model)
            height = float(plan.request.height_mean)
            replay(plan, Terrain(0.5, height), simulator=sim)         # warm-up, not timed
            steps = 0
            start = time.perf_counter()
            for mu in np.linspace(0.3, 0.7, replays):
                steps += replay(plan, Terrain(float(mu), height), simulator=sim).steps
            wall = time.perf_counter() - start
        except Exception as exc:
            print(f"replay  {model:7s}: FAILED ({exc!r})")
            traceback.print_exc()
            continue
        target = TARGET_REPLAY_STEPS_PER_S.get(model)
        row = {"model": model, "replays": replays, "steps": steps, "wall_s": wall,
               "steps_per_s": steps / wall, "ms_per_replay": wall / replays * 1e3,
               "target_steps_per_s": target,
               "target_met": None if target is None else steps / wall >= target}
        rows.append(row)
        print(f"replay  {model:7s}: {replays} replays (friction 0.3..0.7), {steps} LCP steps "
              f"in {wall:.3f} s: {row['steps_per_s']:,.0f} steps/s "
              f"({row['ms_per_replay']:.2f} ms per replay)  "
              f"{_target_note(row['steps_per_s'], target, higher_is_better=True)}", flush=True)
    return rows


# ---------------------------------------------------------------------------- node
def bench_node(requests: int) -> dict | None:
    try:
        from erm_planner.ros import conversions as conv
        from erm_planner.tools.client import PlanClient, RosSession, isolate_ros_environment
        from erm_planner.ros.planner_node import PlannerNode
    except Exception as exc:
        print(f"node: SKIP (planner node not available: {exc!r})")
        return None
    isolate_ros_environment(os.environ)
    overheads, solves, rounds = [], [], []
    try:
        with RosSession("erm_bench_client",
                        domain_id=int(os.environ.get("ROS_DOMAIN_ID", "0"))) as session:
            node = session.add_node(PlannerNode(context=session.context))
            client = PlanClient(session.node)
            request = {"model": "block", "method": "reference"}
            client.request(conv.request_to_msg(request), timeout=120.0)     # builds the solver
            for i in range(requests):
                msg = conv.request_to_msg(dict(request, request_id=f"bench-{i}"))
                start = time.perf_counter()
                answer = client.request(msg, timeout=120.0)
                wall = time.perf_counter() - start
                rounds.append(wall)
                solves.append(float(answer.solve_time))
                overheads.append(wall - float(answer.solve_time))
            del node
    except Exception as exc:
        print(f"node: FAILED ({exc!r})")
        traceback.print_exc()
        return None
    row = {"requests": requests, "via": "topic", "case": "block reference",
           "median_overhead_s": statistics.median(overheads), "min_overhead_s": min(overheads),
           "max_overhead_s": max(overheads), "median_round_trip_s": statistics.median(rounds),
           "median_solve_s": statistics.median(solves), "overheads_s": overheads,
           "target_s": TARGET_NODE_OVERHEAD_S,
           "target_met": statistics.median(overheads) <= TARGET_NODE_OVERHEAD_S}
    print(f"node    block reference over ~/goal -> ~/trajectory, {requests} requests: overhead "
          f"median {row['median_overhead_s'] * 1e3:.1f} ms [{row['min_overhead_s'] * 1e3:.1f}, "
          f"{row['max_overhead_s'] * 1e3:.1f}] (round trip {row['median_round_trip_s']:.3f} s, "
          f"solve {row['median_solve_s']:.3f} s)  "
          f"{_target_note(row['median_overhead_s'], TARGET_NODE_OVERHEAD_S)}", flush=True)
    return row


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--models", nargs="+", default=["block", "cart", "hopper"],
                        choices=sorted(CASES))
    parser.add_argument("--methods", nargs="+", default=["reference", "erm", "worst-case"],
                        choices=["reference", "erm", "worst-case"],
                        help="methods to time (the reference always runs: ERM starts from it)")
    parser.add_argument("--runs", type=int, default=5, help="timed runs per case (block, cart)")
    parser.add_argument("--hopper-runs", type=int, default=1)
    parser.add_argument("--replays", type=int, default=100, help="replays per robot")
    parser.add_argument("--node-requests", type=int, default=30)
    parser.add_argument("--skip-replay", action="store_true")
    parser.add_argument("--skip-node", action="store_true")
    parser.add_argument("--solver-options", default="{}",
                        help='JSON IPOPT options for every request, e.g. \'{"mumps_scaling": 8}\' '
                             "(to measure a candidate option set; default: the library's)")
    parser.add_argument("--output", default=str(result_path("run-bench.json")))
    args = parser.parse_args(argv)
    SOLVER_OPTIONS.update(json.loads(args.solver_options))

    machine = machine_info()
    print(f"machine: {machine['cpus']} CPUs, {machine['cpu_model']}, load average "
          f"{machine.get('loadavg_start')}; casadi {machine.get('casadi')}"
          + (f"; solver options {SOLVER_OPTIONS}" if SOLVER_OPTIONS else ""), flush=True)
    planner = Planner()
    rows, references = bench_solves(planner, args.models, args.runs, args.hopper_runs,
                                     args.methods)
    replay_rows = [] if args.skip_replay else bench_replay(references, args.replays)
    node_row = None if args.skip_node else bench_node(args.node_requests)
    machine["loadavg_end"] = load_average()
    write_result(args.output, {"machine": machine, "solver_options": SOLVER_OPTIONS,
                               "rows": rows, "replay": replay_rows, "node": node_row})
    return 0


if __name__ == "__main__":
    sys.exit(main())
