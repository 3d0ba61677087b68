"""Linear against smooth interpolation of a terrain profile: the block's reference on
the friction-patch profile (erm_planner/study/terrain.py) at a few knot counts and
smoothing widths; prints status, IPOPT iterations and solve time per case.

    .venv/bin/python bench/terrain_interpolation.py
"""

from __future__ import annotations

import dataclasses

from erm_planner.planner import Planner, PlanRequest
from erm_planner.study.terrain import friction_patch_profile

CASES = [(101, "linear", 0.0), (101, "smooth", 0.0), (31, "linear", 0.0),
         (31, "smooth", 0.0), (31, "smooth", 0.01)]


def main() -> None:
    planner = Planner()
    base = friction_patch_profile(True)
    print(f"{'knots':>5} {'interpolation':>13} {'smoothing':>9} {'status':>16} "
          f"{'iterations':>10} {'time':>7}")
    for knots, interpolation, smoothing in CASES:
        profile = dataclasses.replace(base, interpolation=interpolation,
                                      smoothing=smoothing)
        result = planner.plan(PlanRequest(model="block", knots=knots,
                                          terrain_profile=profile))
        print(f"{knots:>5} {interpolation:>13} {profile.smoothing:>9.3g} "
              f"{result.solver_status:>16.16} {result.iterations:>10} "
              f"{result.solve_time:>6.1f}s")


if __name__ == "__main__":
    main()
