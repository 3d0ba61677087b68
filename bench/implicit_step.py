"""The implicit step against the plans it should reproduce (docs/robots.md, "Plan against
simulation").

    .venv/bin/python bench/implicit_step.py --label after --output bench/results/implicit-step.json

For the hopper's and Solo 12's reference plans (made here, or read from ``--plans DIR``
as ``hopper-reference.json`` and ``solo12-reference.json``): the step defects (one
implicit step from each knot against the plan's next knot,
:func:`erm_planner.simulation.simulator.step_defects`): median, maximum and its knot,
the defects at the knots named in ``KNOTS``, the steps that failed and those a fallback
solved; and the hopper's open-loop replay on its nominal ground with the implicit
integrator (its outcome, where it stopped, its LCP failures and fallbacks). The result
file holds one entry per ``--label`` (run the script on the code before a change with
another label to compare; entries of other labels are kept).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from benchlib import machine_info, result_path, write_result

from erm_planner.jsonio import read_json
from erm_planner.result import PlanResult
from erm_planner.simulation.simulator import replay, step_defects
from erm_planner.simulation.terrain import nominal_terrain

PLANS = {"hopper": "hopper", "solo12": "config/robots/solo12.yaml"}
# knots where plan and simulation parted: the hopper's toe at the friction cone's edge
# (19), its flat foot (95-98); Solo 12's front-right foot sliding under load (5-9)
KNOTS = {"hopper": (19, 41, 50, 62, 95, 96, 97, 98), "solo12": (5, 6, 7, 8, 9)}


def _plan(name: str, plans_dir: str | None) -> PlanResult:
    if plans_dir and (Path(plans_dir) / f"{name}-reference.json").exists():
        return PlanResult.from_json(Path(plans_dir) / f"{name}-reference.json")
    from erm_planner.planner import Planner, PlanRequest
    plan = Planner().plan(PlanRequest(model=PLANS[name], method="reference",
                                      request_id=f"{name}-reference"))
    if plans_dir:
        Path(plans_dir).mkdir(parents=True, exist_ok=True)
        plan.to_json(Path(plans_dir) / f"{name}-reference.json")
    return plan


def _defects(plan: PlanResult, name: str) -> dict:
    d = step_defects(plan, "implicit")
    return {"median": d["median"], "max": d["max"], "knot": d["knot"],
            "at": {str(k): float(d["defect"][k]) for k in KNOTS[name]
                   if k < len(d["defect"])},
            "failures": [[k, msg] for k, msg in d["failures"]],
            "fallbacks": d.get("fallbacks", {})}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--label", default="after")
    parser.add_argument("--plans", default=None,
                        help="folder of the plans (read if there, else made and written)")
    parser.add_argument("--output", default=str(result_path("implicit-step.json")))
    argv = sys.argv[1:] if argv is None else list(argv)
    args = parser.parse_args(argv)
    entry: dict = {"command": " ".join(["bench/implicit_step.py", *argv]),
                   "host": machine_info(), "plans": {}}
    for name in PLANS:
        plan = _plan(name, args.plans)
        row: dict = {"plan_status": str(plan.status), "knots": len(plan.time),
                     "step_defects": _defects(plan, name)}
        if name == "hopper":
            r = replay(plan, nominal_terrain(plan.request), integrator="implicit")
            row["open_loop_nominal"] = {
                "outcome": r.outcome, "status": r.status, "stop_reason": r.stop_reason,
                "stop_time": r.stop_time, "goal_distance": r.goal_distance,
                "joint_limit_time": r.joint_limit_time, "lcp_failures": len(r.lcp_failures),
                "step_fallbacks": getattr(r, "step_fallbacks", {})}
        entry["plans"][name] = row
        d = row["step_defects"]
        print(f"{args.label} {name}: median {d['median']:.2e}, max {d['max']:.2e} (knot "
              f"{d['knot']}), {len(d['failures'])} failures, fallbacks {d['fallbacks']}",
              flush=True)
    out = Path(args.output)
    data = read_json(out) if out.exists() else {}
    data.setdefault("runs", {})[args.label] = entry
    write_result(out, data)
    return 0


if __name__ == "__main__":
    sys.exit(main())
