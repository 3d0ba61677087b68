"""Replay throughput: ``.venv/bin/python bench/replay_throughput.py [--plan PLAN.json]``.

Replays a plan (default: a freshly solved block reference) on a friction sweep
several times and prints LCP steps per second, the share of steps solved by the
warm-started basis (no pivoting) and the Lemke pivots of the others.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from benchlib import timed

from erm_planner.planner import Planner
from erm_planner.request import PlanRequest
from erm_planner.result import PlanResult
from erm_planner.simulation.simulator import get_simulator, replay
from erm_planner.simulation.terrain import Terrain


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--plan", default=None, help="plan JSON (default: plan the block)")
    parser.add_argument("--model", default="block", help="model to plan when no --plan")
    parser.add_argument("--replays", type=int, default=200)
    parser.add_argument("--dt", type=float, default=None)
    parser.add_argument("--integrator", default="semi-implicit")
    args = parser.parse_args(argv)
    if args.plan:
        plan = PlanResult.from_json(args.plan)
    else:
        plan = Planner().plan(PlanRequest(model=args.model, method="reference"))
    model = plan.request.model
    sim, build = timed(get_simulator, model, args.integrator)
    frictions = np.linspace(0.3, 0.7, args.replays)
    steps = pivoting = pivots = 0
    start = time.perf_counter()
    for mu in frictions:
        r = replay(plan, Terrain(float(mu), float(plan.request.height_mean)),
                   args.dt, simulator=sim)
        steps += r.steps
        pivoting += int(np.count_nonzero(r.lcp_pivots))
        pivots += int(r.lcp_pivots.sum())
    wall = time.perf_counter() - start
    print(f"{model} ({args.integrator}): simulator built in {build:.3f} s; "
          f"{args.replays} replays, {steps} LCP steps in {wall:.3f} s: "
          f"{steps / wall:,.0f} steps/s ({wall / args.replays * 1e3:.2f} ms per replay); "
          f"warm-start basis held on {100 * (1 - pivoting / steps):.1f}% of steps, "
          f"Lemke on {pivoting} steps ({pivots} pivots)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
