"""Logistic against Gaussian ERM: close but different plans, and a 2 x 2 robustness table.

    .venv/bin/python bench/distributions.py --sigma 0.2 --samples 400 --seed 0

Plans the block's friction ERM (the scenario's defaults otherwise) with the friction
following a Gaussian and a logistic law of the same mean and standard deviation, both
warm-started from the same reference, and replays each plan open loop on ``--samples``
terrains whose friction is drawn (seeded, the same seed for both sets) from each law:
a table of plan's law x terrain's law with the final position error's mean, standard
deviation and RMS (sqrt(mean^2 + std^2): what a squared-error criterion such as the
ERM's rewards). It also prints how far apart the two plans are (controls, positions,
friction forces) and what each plan's expected residual is under the other law.
``--json PATH`` writes everything measured.
"""

from __future__ import annotations

import argparse
import math
import time

import numpy as np
from benchlib import machine_info, write_result

from erm_planner.optimization.distributions import get_distribution
from erm_planner.planner import Planner, PlanRequest
from erm_planner.simulation.simulator import error_stats, replay_many
from erm_planner.simulation.terrain import nominal_terrain, sample_terrains

LAWS = ("gaussian", "logistic")


def expected_residual_under(plan, law: str) -> float:
    """The plan's friction expected residual sum_k E[min(gamma, F)^2] with F of ``law``
    (mean mu lambda_N - lambda_T+ - lambda_T-, standard deviation sigma_mu lambda_N)."""
    req = plan.request
    lam_n = np.asarray(plan.lambda_normal)
    cone = req.friction_mean * lam_n - np.asarray(plan.lambda_tangent_pos) \
        - np.asarray(plan.lambda_tangent_neg)
    value = get_distribution(law).expected_residual(np.asarray(plan.gamma).ravel(),
                                                    cone.ravel(),
                                                    req.friction_sigma * lam_n.ravel())
    return float(np.sum(np.asarray(value)))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--sigma", type=float, default=0.2, help="friction sigma (sigma_mu)")
    ap.add_argument("--samples", type=int, default=400)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--json", default=None, help="write the measurements here")
    args = ap.parse_args(argv)

    start = time.monotonic()
    planner = Planner()
    reference = planner.plan(PlanRequest(model="block", method="reference"))
    plans = {law: planner.plan(PlanRequest(model="block", method="erm",
                                           friction_sigma=args.sigma,
                                           friction_distribution=law),
                               warm_start=reference)
             for law in LAWS}
    for law, plan in plans.items():
        print(f"{law:9s} {plan.summary()}")
        if not plan.success:
            print(f"the {law} plan did not converge")
            return 3
    g, lo = plans["gaussian"], plans["logistic"]
    du = np.asarray(lo.u) - np.asarray(g.u)
    dq = np.asarray(lo.q) - np.asarray(g.q)
    dlam = np.asarray(lo.lambda_tangent_pos) - np.asarray(g.lambda_tangent_pos)
    difference = {
        "u_max_abs_diff": float(np.max(np.abs(du))),
        "u_relative_l2_diff": float(np.linalg.norm(du) / np.linalg.norm(np.asarray(g.u))),
        "x_max_abs_diff": float(np.max(np.abs(dq[:, 0]))),
        "lambda_tangent_pos_relative_l2_diff": float(
            np.linalg.norm(dlam) / max(np.linalg.norm(np.asarray(g.lambda_tangent_pos)),
                                       1e-300)),
        "expected_residual": {plan_law: {law: expected_residual_under(plans[plan_law], law)
                                         for law in LAWS} for plan_law in LAWS},
    }
    print(f"plans differ: max |du| {difference['u_max_abs_diff']:.4g} N "
          f"(relative L2 {difference['u_relative_l2_diff']:.3g}), max |dx| "
          f"{difference['x_max_abs_diff']:.4g} m")
    for plan_law in LAWS:
        er = difference["expected_residual"][plan_law]
        print(f"  {plan_law} plan's friction expected residual: "
              + ", ".join(f"under {law} {er[law]:.5g}" for law in LAWS))

    nominal = nominal_terrain(g.request)
    terrains = {law: sample_terrains(args.samples, args.seed, nominal.friction, args.sigma,
                                     nominal.height, 0.0, friction_distribution=law)
                for law in LAWS}
    table = {}
    print(f"\nfinal position error (m) over {args.samples} sampled terrains "
          f"(friction mean {nominal.friction:g}, sigma {args.sigma:g}, seed {args.seed}):")
    print("| plan \\ terrains | " + " | ".join(f"{law}: mean / std / RMS" for law in LAWS)
          + " |")
    print("| --- | --- | --- |")
    for plan_law in ["reference", *LAWS]:
        plan = reference if plan_law == "reference" else plans[plan_law]
        row = {}
        for law in LAWS:
            results = replay_many(plan, terrains[law], workers=args.workers)
            stats = error_stats([r.final_position_error for r in results])
            stats["rms"] = math.hypot(stats["mean"], stats["std"])
            stats["aborted"] = sum(r.status == "aborted" for r in results)
            row[law] = stats
        table[plan_law] = row
        print(f"| {plan_law} | " + " | ".join(
            f"{row[law]['mean']:+.4f} / {row[law]['std']:.4f} / {row[law]['rms']:.4f}"
            for law in LAWS) + " |")
    own = {law: table[law][law]["rms"] < table[other][law]["rms"]
           for law, other in (("gaussian", "logistic"), ("logistic", "gaussian"))}
    print("\neach plan has the lower RMS on its own law's terrains: "
          + ", ".join(f"{law}: {'yes' if ok else 'no'}" for law, ok in own.items()))
    wall = time.monotonic() - start
    print(f"({wall:.0f} s)")
    if args.json:
        write_result(args.json, {"machine": machine_info(), "args": vars(args),
                                 "difference": difference, "table": table,
                                 "own_law_lowest_rms": own, "wall_s": wall})
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
