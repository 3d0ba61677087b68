"""Replay outcomes open loop, under the TVLQR and under MPC (docs/closed-loop.md).

    .venv/bin/python bench/closed_loop_outcomes.py --output bench/results/closed-loop-outcomes.json

For each robot (default: the leg and the hopper; ``--robot MODEL:SIGMAS:HEIGHTS`` adds
or replaces one, e.g. a legged robot from a description,
``--robot config/robots/<name>.yaml:0.01:-0.02,0,0.02``) the study's plans (its
reference and its ERM plans at the given sigmas, made as ``erm-plan study`` makes
them, or read from ``--plans DIR`` where a study wrote them) are replayed on ground
offset by each height: open loop, under the TVLQR on the planned mode schedule
(``tvlqr-schedule``), under the TVLQR that follows the simulator's contact state
(``tvlqr``, the default controller) and, for the robots in ``--mpc``, under MPC
re-solving every ``--replan-every`` knots, its controls open loop between re-solves
(``mpc``, the default) or tracked by each solution's TVLQR, with the plan's TVLQR after
a failed re-solve (``mpc-tvlqr``). Each replay's outcome (reached within the
goal tolerance, missed, fell, joint_limit, diverged, lcp_failed:
erm_planner/simulation/outcomes.py) is counted per plan and controller; the JSON holds
the counts, success rates, final errors and, for MPC, its re-solves (count, failures,
IPOPT iterations, solve time), and per plan its ``step_defect`` (one simulator step
from each knot against the plan's next knot, :func:`~erm_planner.simulation.simulator.
step_defects`: where plan and simulation part). With ``--start-on-terrain`` every replay
starts on the ground it replays (the plan's first state moved vertically so that its
standing contacts stand on it, the goal alike: erm_planner/simulation/start.py) instead
of at the plan's first state; each plan's row then records the moves per terrain
(``start_shift``, ``start_note``). MPC cells list every re-solve (``per_solve``: knot,
status, iterations, solve time, real-time factor, the planner's message on a failure).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np
from benchlib import machine_info, result_path, write_result

from erm_planner.result import PlanResult
from erm_planner.simulation.mpc import RecedingHorizon
from erm_planner.simulation.outcomes import GOAL_TOLERANCE, outcome_counts, success_rate
from erm_planner.simulation.simulator import error_stats, replay, step_defects
from erm_planner.simulation.terrain import Terrain
from erm_planner.simulation.tracking import tvlqr
from erm_planner.study.core import StudyConfig, run_study

# model: (ERM sigmas, height offsets (m), integrator, simulation step as a fraction of
# the knot step). The hopper needs the planner's own integrator to be trackable at all
# (docs/closed-loop.md); the leg is replayed at a quarter of its knot step, so that a
# touchdown can fall between knots.
ROBOTS = {
    "config/robots/leg.yaml": ((0.01, 0.1), (-0.03, -0.02, -0.01, 0.0, 0.01, 0.02, 0.03),
                               "semi-implicit", 0.25),
    "hopper": ((0.05,), (-0.01, -0.005, -0.002, 0.0, 0.002, 0.005, 0.01), "implicit", 1.0),
}
CONTROLLERS = ("open-loop", "tvlqr-schedule", "tvlqr", "mpc", "mpc-tvlqr")


def _plans(model: str, sigmas, integrator: str, plans_dir: str | None) -> dict:
    if plans_dir:
        out = {}
        for path in sorted(Path(plans_dir).glob("*.json")):
            plan = PlanResult.from_json(path)
            if plan.request.model in (model, Path(model).stem):
                out[path.stem] = plan
        if out:
            return out
    study = run_study(StudyConfig(model=model, sigmas=list(sigmas), height_offsets=[0.0],
                                  worst_case=False, figures=False, workers=1,
                                  integrator=integrator))
    return dict(study.plans)


def _replays(plan, controller: str, terrains, integrator, dt, replan_every,
             start_on_terrain=False, mpc_terrain="plan"):
    results = []
    gains = {"tvlqr": lambda: tvlqr(plan), "tvlqr-schedule": lambda: tvlqr(plan, switching=False)}
    made = gains[controller]() if controller in gains else None
    for terrain in terrains:
        c = made if made is not None else \
            RecedingHorizon(plan, replan_every=replan_every,
                            terrain=mpc_terrain) if controller == "mpc" else \
            RecedingHorizon(plan, replan_every=replan_every, between="tvlqr",
                            fallback="tvlqr", terrain=mpc_terrain) \
            if controller == "mpc-tvlqr" else None
        results.append(replay(plan, terrain, dt=dt, integrator=integrator, controller=c,
                              start_on_terrain=start_on_terrain))
    return results


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--robot", action="append", default=None,
                        help="MODEL:SIGMAS:HEIGHTS[:INTEGRATOR[:DT_FRACTION]] (comma lists); "
                             "default the leg and the hopper")
    parser.add_argument("--mpc", default="config/robots/leg.yaml",
                        help="comma list of the robots also replayed under MPC")
    parser.add_argument("--replan-every", type=int, default=4)
    parser.add_argument("--controllers", default=",".join(CONTROLLERS),
                        help=f"comma list of the controllers replayed (default all: "
                             f"{','.join(CONTROLLERS)})")
    parser.add_argument("--plans", default=None, help="a study's plans/ folder to reuse")
    parser.add_argument("--save-plans", default=None,
                        help="write the plans made here to this folder (for --plans)")
    parser.add_argument("--start-on-terrain", action="store_true",
                        help="start each replay on the ground it replays, not at the "
                             "plan's first state")
    parser.add_argument("--mpc-terrain", choices=("plan", "contacts"), default="plan",
                        help="the MPC's terrain model: the plan's, or the plan's moved to "
                             "the ground its landed contacts measure")
    parser.add_argument("--output", default=str(result_path("closed-loop-outcomes.json")))
    argv = sys.argv[1:] if argv is None else list(argv)
    args = parser.parse_args(argv)
    robots = dict(ROBOTS)
    if args.robot:
        robots = {}
        for item in args.robot:
            parts = item.split(":")
            model = parts[0]
            base = ROBOTS.get(model, ((), (0.0,), "semi-implicit", 1.0))
            sigmas = tuple(float(s) for s in parts[1].split(",")) if len(parts) > 1 else base[0]
            heights = tuple(float(h) for h in parts[2].split(",")) if len(parts) > 2 \
                else base[1]
            integrator = parts[3] if len(parts) > 3 else base[2]
            fraction = float(parts[4]) if len(parts) > 4 else base[3]
            robots[model] = (sigmas, heights, integrator, fraction)
    mpc_robots = {m for m in args.mpc.split(",") if m}
    controllers = [c for c in args.controllers.split(",") if c]
    unknown = sorted(set(controllers) - set(CONTROLLERS))
    if unknown:
        parser.error(f"--controllers: unknown {unknown}; expected some of {list(CONTROLLERS)}")
    data: dict = {"command": " ".join(["bench/closed_loop_outcomes.py", *argv]),
                  "host": machine_info(), "goal_tolerance": GOAL_TOLERANCE,
                  "start_on_terrain": args.start_on_terrain, "mpc_terrain": args.mpc_terrain,
                  "replan_every": args.replan_every, "robots": {}}
    for model, (sigmas, heights, integrator, fraction) in robots.items():
        start = time.monotonic()
        plans = _plans(model, sigmas, integrator, args.plans)
        if args.save_plans:
            Path(args.save_plans).mkdir(parents=True, exist_ok=True)
            for label, plan in plans.items():
                stem = f"{Path(model).stem}-{label}".replace(" ", "_").replace("=", "")
                plan.to_json(Path(args.save_plans) / f"{stem}.json")
        entry: dict = {"sigmas": list(sigmas), "height_offsets": list(heights),
                       "integrator": integrator, "dt_fraction": fraction, "plans": {}}
        for label, plan in plans.items():
            if not plan.success:
                entry["plans"][label] = {"plan_status": str(plan.status)}
                continue
            h = float(plan.time[1] - plan.time[0])
            terrains = [Terrain(friction=float(plan.request.friction_mean),
                                height=float(plan.request.height_mean) + z) for z in heights]
            defects = step_defects(plan, integrator)
            row: dict = {"plan_status": str(plan.status),
                         # one simulator step from each knot against the plan's next knot
                         "step_defect": {"max": defects["max"], "knot": defects["knot"],
                                         "median": defects["median"],
                                         "failures": len(defects["failures"])}}
            for controller in controllers:
                if controller.startswith("mpc") and model not in mpc_robots:
                    continue
                t0 = time.monotonic()
                results = _replays(plan, controller, terrains, integrator, h * fraction,
                                   args.replan_every, args.start_on_terrain,
                                   args.mpc_terrain)
                if args.start_on_terrain and "start_shift" not in row:
                    moves = [r.terrain_start["start"] for r in results]
                    row["start_shift"] = [m["shift"] for m in moves]
                    row["start_note"] = [m["note"] for m in moves]
                outcomes = [r.outcome for r in results]
                err = error_stats([r.final_position_error for r in results])
                cell = {"outcomes": outcome_counts(outcomes),
                        "per_terrain": outcomes,
                        "success_rate": success_rate(outcomes),
                        "goal_distance": [float(r.goal_distance) for r in results],
                        "final_error_mean": err["mean"], "final_error_range": err["range"],
                        "wall_time": time.monotonic() - t0}
                if controller.startswith("mpc"):
                    cell["mpc"] = {k: int(np.sum([r.mpc[k] for r in results]))
                                   for k in ("solves", "failures", "iterations")}
                    cell["mpc"]["solve_time"] = float(np.sum([r.mpc["solve_time"]
                                                              for r in results]))
                    cell["mpc"]["per_solve"] = [r.mpc["per_solve"] for r in results]
                row[controller] = cell
                print(f"{model} {label} {controller}: {cell['outcomes']} "
                      f"({cell['wall_time']:.1f} s)", flush=True)
            entry["plans"][label] = row
            data["robots"][model] = entry       # written after each plan: a partial run
            write_result(args.output, data)     # keeps what it measured
        entry["wall_time"] = time.monotonic() - start
        data["robots"][model] = entry
        write_result(args.output, data)


if __name__ == "__main__":
    main()
