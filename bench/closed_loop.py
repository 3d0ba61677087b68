"""Closed-loop measurements of docs/replay-and-study.md ("Closed loop"), reproducible.

    .venv/bin/python bench/closed_loop.py diagnose --model cart      # plan consistency
    .venv/bin/python bench/closed_loop.py track --model cart         # open loop vs TVLQR
    .venv/bin/python bench/closed_loop.py mpc-block                  # open / TVLQR / MPC

``diagnose``: the shipped reference's largest one-step mismatch of the simulator's step
(from the plan's own state, with the plan's own forces) against the plan's next velocity,
its speeds and per-knot angle changes, and the largest change of horizontal momentum
(row x of M(q) v) not explained by the contact impulse. ``track``: nominal terrain, open
loop and TVLQR, with the semi-implicit step at the plan's step and a tenth of it and the
implicit step. ``mpc-block``: the block reference and ERM plans on frictions
linspace(0.3, 0.7, 10). ``--plan PLAN.json`` replays a saved plan instead of solving.
"""

from __future__ import annotations

import argparse
import time

import casadi as ca
import numpy as np

from erm_planner.planner import Planner, PlanRequest
from erm_planner.result import PlanResult
from erm_planner.simulation.mpc import RecedingHorizon
from erm_planner.simulation.simulator import error_stats, replay
from erm_planner.simulation.terrain import Terrain, nominal_terrain


def _plan(args, planner: Planner) -> PlanResult:
    if args.plan:
        return PlanResult.from_json(args.plan)
    return planner.plan(PlanRequest(model=args.model, method="reference"))


def diagnose(args) -> None:
    planner = Planner()
    plan = _plan(args, planner)
    m = planner.model(plan.request.model)
    q, v, u = plan.q, plan.v, plan.u
    h = float(plan.time[1] - plan.time[0])
    scale = h if plan.force_units == "force" else 1.0
    errors, momentum = [], []
    def force(qc, k):
        """The contact impulse of interval k, generalized at the configuration qc."""
        return scale * np.asarray(m.contact_generalized_force(
            qc, plan.lambda_normal[k], plan.lambda_tangent_pos[k],
            plan.lambda_tangent_neg[k]), float).ravel()

    for k in range(len(plan.time) - 1):
        M = np.asarray(m.mass_matrix(q[k]), float)
        C = np.asarray(m.bias_forces(q[k], v[k]), float).ravel()
        v_next = v[k] + np.linalg.solve(M, h * (m.B @ u[k] - C) + force(q[k], k))
        errors.append(np.abs(v_next - v[k + 1]).max())
        p_x = M[0] @ v[k]
        p_x1 = np.asarray(m.mass_matrix(q[k + 1]), float)[0] @ v[k + 1]
        momentum.append(p_x1 - p_x - force(q[k + 1], k)[0])
    errors, momentum = np.array(errors), np.abs(momentum)
    # the plan's own equations, recomputed: backward Euler in the plan's form, and the
    # normal complementarity phi(q_{k+1}) _|_ lambda_N
    qs, vs = ca.SX.sym("q", m.nq), ca.SX.sym("v", m.nq)
    kinetic, potential = m.energy(qs, vs)
    dL = ca.Function("dL_dq", [qs, vs], [ca.gradient(kinetic - potential, qs)])
    defects, phis = [], []
    for k in range(len(plan.time) - 1):
        M1 = np.asarray(m.mass_matrix(q[k + 1]), float)
        if plan.request.dynamics == "momentum":
            M0 = np.asarray(m.mass_matrix(q[k]), float)
            row = (M1 @ v[k + 1] - M0 @ v[k]
                   - h * (np.asarray(dL(q[k + 1], v[k + 1]), float).ravel() + m.B @ u[k]))
        else:
            C1 = np.asarray(m.bias_forces(q[k + 1], v[k + 1]), float).ravel()
            row = M1 @ (v[k + 1] - v[k]) + h * (C1 - m.B @ u[k])
        defects.append(np.abs(row - force(q[k + 1], k)).max())
        phis.append(np.asarray(m.phi(q[k + 1], plan.request.height_mean), float).ravel())
    phis, lam = np.array(phis), np.asarray(plan.lambda_normal, float)
    loaded = lam > 1e-3 * max(float(lam.max()), 1e-12)
    print(f"dynamics defect (recomputed) {max(defects):.2g}; min phi {phis.min():.2g}; "
          f"max phi where lambda_N > 1e-3 of its peak "
          f"{phis[loaded].max() if loaded.any() else float('nan'):.2g}; "
          f"knots in contact {int(np.any(loaded, axis=1).sum())}")
    print(f"{plan.request.model} reference: {plan.status}, cost {plan.cost:.1f}, "
          f"dynamics {plan.request.dynamics}")
    print(f"simulator step with the plan's forces: max |v error| {errors.max():.3g} "
          f"(knot {errors.argmax()}), median {np.median(errors):.3g}")
    print(f"max |v| {np.abs(v).max(0).round(2).tolist()}, max per-knot |dq| "
          f"{np.abs(np.diff(q, axis=0)).max(0).round(3).tolist()}")
    print(f"largest horizontal momentum change not from contact: {momentum.max():.3g} "
          f"(knot {momentum.argmax()}; meaningful where x is unactuated: block, cart)")


def track(args) -> None:
    planner = Planner()
    plan = _plan(args, planner)
    terrain = nominal_terrain(plan.request)
    h = float(plan.time[1] - plan.time[0])
    for integrator, dt in (("semi-implicit", h), ("semi-implicit", h / 10), ("implicit", h)):
        for controller in ("open-loop", "tvlqr"):
            r = replay(plan, terrain, dt=dt, controller=controller, integrator=integrator)
            print(f"{integrator:13s} dt={dt:.4f} {controller:9s} {r.status:12s} "
                  f"final {r.final_position_error:+.4f} m, max |q - q_plan| "
                  f"{r.position_tracking_max:.4g}, max |x - x_plan| {r.tracking_max:.3g}, "
                  f"mode mismatch {r.mode_mismatch:.2f}, effort {r.control_effort:.0f}")


def mpc_block(args) -> None:
    planner = Planner()
    ref = planner.plan(PlanRequest(model="block", method="reference"))
    plans = {"reference": ref}
    for sigma in (0.1, 0.316):
        plans[f"ERM sigma_mu {sigma:g}"] = planner.plan(
            PlanRequest(model="block", method="erm", friction_sigma=sigma), warm_start=ref)
    terrains = [Terrain(friction=f, height=0.0) for f in np.linspace(0.3, 0.7, 10)]
    print("| plan | open loop | TVLQR | MPC |  (mean final error / range (m) / effort)")
    for name, plan in plans.items():
        cells, solve_time, failures = [], 0.0, 0
        start = time.monotonic()
        for controller in ("open-loop", "tvlqr", "mpc"):
            results = []
            for terrain in terrains:
                c = RecedingHorizon(plan, planner=planner, replan_every=args.replan_every) \
                    if controller == "mpc" else controller
                results.append(replay(plan, terrain, controller=c))
            for r in results if controller == "mpc" else []:
                solve_time += r.mpc["solve_time"]
                failures += r.mpc["failures"]
            st = error_stats([r.final_position_error for r in results])
            effort = np.mean([r.control_effort for r in results])
            cells.append(f"{st['mean']:+.3f} / {st['range']:.3f} / {effort:.0f}")
        print(f"| {name} | " + " | ".join(cells) + f" |  MPC re-solves {solve_time:.1f} s, "
              f"{failures} failed, {time.monotonic() - start:.1f} s in all")


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    sub = parser.add_subparsers(dest="command", required=True)
    for name, func in (("diagnose", diagnose), ("track", track)):
        p = sub.add_parser(name)
        p.add_argument("--model", default="cart", choices=("block", "cart", "hopper"))
        p.add_argument("--plan", default=None, help="a saved plan JSON instead of solving")
        p.set_defaults(func=func)
    p = sub.add_parser("mpc-block")
    p.add_argument("--replan-every", type=int, default=10)
    p.set_defaults(func=mpc_block)
    args = parser.parse_args(argv)
    args.func(args)


if __name__ == "__main__":
    main()
