"""Terrain-profile studies: what the ERM does with local uncertainty.

* :func:`friction_patch_study`: the block pushed 5 m across a friction patch (x in
  [2, 3] m: mean 0.3, sigma 0.2; elsewhere mean 0.5, sigma 0.05, correlation length
  0.5 m). The reference (strict, on the mean profile), the ERM plan on the profile, and
  the ERM plan on the same profile without the patch; how each pushes over the patch,
  and the spread of their final errors over terrains sampled from the patch profile.
* :func:`hopper_step_study`: the hopper crossing a raised step (x in [1.8, 2.4] m,
  5 cm high, ramps of 10 cm) whose height is uncertain (sigma only on the step); the
  distance ERM at each step sigma, warm-started from the reference. Foot clearance (the
  lower contact's phi to the mean surface) over the step and elsewhere.

``erm-plan terrain-demo --case block-patch|hopper-step`` runs them and writes a JSON.
"""

from __future__ import annotations

import time

import numpy as np

from ..planner import Planner, PlanRequest
from ..simulation.simulator import error_stats, replay_many
from ..simulation.terrain import profile_terrains
from ..terrain_profile import TerrainProfile

PATCH = (2.0, 3.0)            # m, the block's friction patch
STEP = (1.8, 2.4)             # m, the hopper's raised step (its top)


def friction_patch_profile(with_patch: bool = True, patch_mean: float = 0.3,
                           patch_sigma: float = 0.2, mean: float = 0.5, sigma: float = 0.05,
                           correlation_length: float = 0.5) -> TerrainProfile:
    """Flat ground at 0 with friction ``mean``, ``sigma``, and a patch on PATCH of
    ``patch_mean``, ``patch_sigma`` (ramps of 0.25 m to it); ``with_patch=False``: the
    same samples without the patch."""
    x = np.array([-1.0, PATCH[0] - 0.25, PATCH[0], PATCH[1], PATCH[1] + 0.25, 6.0])
    inside = (x >= PATCH[0]) & (x <= PATCH[1]) & with_patch
    return TerrainProfile(x=tuple(x), height_mean=(0.0,) * x.size,
                          height_sigma=(0.0,) * x.size,
                          friction_mean=tuple(np.where(inside, patch_mean, mean)),
                          friction_sigma=tuple(np.where(inside, patch_sigma, sigma)),
                          correlation_length=correlation_length)


def hopper_step_profile(step_sigma: float, step_height: float = 0.05) -> TerrainProfile:
    """Flat ground at 0 with a step of ``step_height`` on STEP (ramps of 0.1 m), its
    height uncertain with ``step_sigma`` on the step only; friction 0.5, known."""
    x = np.array([-2.0, STEP[0] - 0.1, STEP[0], STEP[1], STEP[1] + 0.1, 6.0])
    on = (x >= STEP[0]) & (x <= STEP[1])
    return TerrainProfile(x=tuple(x), height_mean=tuple(np.where(on, step_height, 0.0)),
                          height_sigma=tuple(np.where(on, step_sigma, 0.0)),
                          friction_mean=(0.5,) * x.size, friction_sigma=(0.0,) * x.size)


def _push_over(plan, region) -> dict:
    """The plan's push and forces at the knots where the block is over ``region``."""
    x = plan.q[1:, 0]                                    # u_k, lambda_k pair with x_{k+1}
    over = (x >= region[0]) & (x <= region[1])
    friction = plan.lambda_tangent_pos[:, 0] - plan.lambda_tangent_neg[:, 0]
    return {"knots_over_patch": int(over.sum()),
            "push_over_patch": float(np.mean(plan.u[over, 0])) if over.any() else float("nan"),
            "push_elsewhere": float(np.mean(plan.u[~over, 0])),
            "friction_force_over_patch": float(np.mean(friction[over])) if over.any()
            else float("nan"),
            "time_over_patch": float(over.sum() * (plan.time[1] - plan.time[0]))}


def friction_patch_study(planner: Planner | None = None, samples: int = 30, seed: int = 1,
                         knots: int | None = None) -> dict:
    """The block across the friction patch (see the module doc): plans, pushes over the
    patch, and final-error statistics over ``samples`` terrains sampled from the patch
    profile (seeded)."""
    planner = planner or Planner()
    patch, uniform = friction_patch_profile(True), friction_patch_profile(False)
    start = time.monotonic()
    plans = {}
    plans["reference"] = planner.plan(PlanRequest(model="block", knots=knots,
                                                  terrain_profile=patch))
    plans["erm"] = planner.plan(PlanRequest(model="block", method="erm", knots=knots,
                                            terrain_profile=patch),
                                warm_start=plans["reference"])
    reference_uniform = planner.plan(PlanRequest(model="block", knots=knots,
                                                 terrain_profile=uniform))
    plans["erm_without_patch"] = planner.plan(
        PlanRequest(model="block", method="erm", knots=knots, terrain_profile=uniform),
        warm_start=reference_uniform)
    solve_time = time.monotonic() - start
    terrains = profile_terrains(patch, samples, seed)
    out: dict = {"case": "block-patch", "profile": patch.to_dict(),
                 "profile_without_patch": uniform.to_dict(), "samples": samples,
                 "seed": seed, "solve_time": solve_time, "plans": {}}
    for name, plan in plans.items():
        replays = replay_many(plan, terrains) if plan.success else []
        out["plans"][name] = {
            "status": str(plan.status), "cost": plan.cost, "iterations": plan.iterations,
            **_push_over(plan, PATCH),
            "final_error": error_stats([r.final_position_error for r in replays])}
    return out


def foot_clearance(model, plan, profile: TerrainProfile, region=STEP) -> dict:
    """Foot clearance of a hopper plan: at each knot the lower contact's phi to the mean
    surface of ``profile``; its mean over the knots where a contact is over ``region``
    (x within it) and over the others."""
    q = np.asarray(plan.q[1:], dtype=float)
    n = q.shape[0]
    positions = np.asarray(model.contact_positions.map(n)(q.T))
    px = positions[0].reshape(n, model.nc)
    pz = positions[1].reshape(n, model.nc)
    clearance = np.min(profile.distance(px, pz), axis=1)
    over = (px.max(axis=1) >= region[0]) & (px.min(axis=1) <= region[1])
    return {"over_step_mean": float(np.mean(clearance[over])) if over.any() else float("nan"),
            "over_step_max": float(np.max(clearance[over])) if over.any() else float("nan"),
            "elsewhere_mean": float(np.mean(clearance[~over])),
            "elsewhere_max": float(np.max(clearance[~over])),
            "knots_over_step": int(over.sum()), "clearance": clearance.tolist()}


def hopper_step_study(planner: Planner | None = None, sigmas=(0.01, 0.05), knots: int = 31,
                      step_height: float = 0.05, contact_handling: str | None = None) -> dict:
    """The hopper over the step (see the module doc): the reference on the mean profile,
    then the distance ERM at each step sigma warm-started from it; foot clearance over
    the step and elsewhere for each."""
    planner = planner or Planner()
    model = planner.model("hopper")
    mean_profile = hopper_step_profile(0.0, step_height)
    start = time.monotonic()
    reference = planner.plan(PlanRequest(model="hopper", knots=knots,
                                         terrain_profile=mean_profile))
    rows = [{"label": "reference", "step_sigma": 0.0, "status": str(reference.status),
             "cost": reference.cost, "iterations": reference.iterations,
             "contact": reference.contact.to_dict(),
             **foot_clearance(model, reference, mean_profile)}]
    for sigma in sigmas:
        plan = planner.plan(PlanRequest(model="hopper", method="erm", knots=knots,
                                        contact_handling=contact_handling,
                                        terrain_profile=hopper_step_profile(sigma,
                                                                            step_height)),
                            warm_start=reference)
        rows.append({"label": f"erm step sigma {sigma:g}", "step_sigma": float(sigma),
                     "status": str(plan.status), "cost": plan.cost,
                     "iterations": plan.iterations, "contact": plan.contact.to_dict(),
                     "handling": plan.request.contact_handling,
                     **foot_clearance(model, plan, mean_profile)})
    return {"case": "hopper-step", "profile": mean_profile.to_dict(), "knots": knots,
            "solve_time": time.monotonic() - start, "plans": rows}


def format_report(result: dict) -> str:
    """A short table of a study's result."""
    lines = []
    if result["case"] == "block-patch":
        lines.append(f"{'plan':<20} {'push over patch':>16} {'elsewhere':>10} "
                     f"{'time on patch':>14} {'final err std':>14} {'range':>8} {'mean':>8}")
        for name, row in result["plans"].items():
            fe = row["final_error"]
            lines.append(f"{name:<20} {row['push_over_patch']:>16.2f} "
                         f"{row['push_elsewhere']:>10.2f} {row['time_over_patch']:>14.2f} "
                         f"{fe['std']:>14.4f} {fe['range']:>8.4f} {fe['mean']:>+8.4f}")
    else:
        lines.append(f"{'plan':<24} {'clearance over step':>20} {'elsewhere':>10} "
                     f"{'peak over step':>15} {'status':>8}")
        for row in result["plans"]:
            lines.append(f"{row['label']:<24} {row['over_step_mean']:>20.4f} "
                         f"{row['elsewhere_mean']:>10.4f} {row['over_step_max']:>15.4f} "
                         f"{row['status']:>8}")
    return "\n".join(lines)
