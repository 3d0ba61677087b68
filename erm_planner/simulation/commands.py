"""erm-plan sub-commands of this package: ``replay`` and ``study``.

``erm-plan replay --plan PLAN.json [--frictions 0.3:0.7:10] [--height-offsets a,b,...]
[--samples N --seed S] [--dt DT] --output REPLAY.json`` replays a plan's controls open
loop on perturbed terrains and writes the final states, final position errors,
per-step states and contact forces, and LCP failures.

``erm-plan study --model {block,cart,hopper} [--sigmas ...] [--frictions ...]
[--workers N] [--scheduler ADDRESS] --output DIR`` runs the paper's robustness study
(:mod:`erm_planner.study`).

Exit codes: 0 done; 2 invalid arguments; 3 a plan did not converge (replay: the
plan has no trajectory; study: the table is still written, with the plan's status);
4 a replay was aborted by an LCP that could not be solved.
"""

from __future__ import annotations

import math

import numpy as np

from .simulator import INTEGRATORS
from .terrain import nominal_terrain, parse_values, terrain_set


def _sigmas(text):
    """``a,b,c`` or ``START:STOP:COUNT`` (logarithmically spaced, as sigma sweeps are)."""
    if text is None:
        return None
    text = text.strip()
    if ":" in text:
        parts = text.split(":")
        if len(parts) != 3:
            raise ValueError(f"--sigmas: expected START:STOP:COUNT, got {text!r}")
        start, stop, count = float(parts[0]), float(parts[1]), int(parts[2])
        if start <= 0 or stop <= 0 or count < 1:
            raise ValueError("--sigmas: START and STOP must be > 0 and COUNT >= 1")
        return np.geomspace(start, stop, count).tolist()
    return [float(x) for x in text.split(",") if x.strip()]


def _replay_command(args) -> int:
    from ..result import PlanResult
    from .simulator import STATUS_ABORTED, replay_many, write_replays

    plan = PlanResult.from_json(args.plan)
    if plan.u is None or plan.q is None:
        print(f"erm-plan replay: {args.plan} holds no trajectory ({plan.status})")
        return 3
    if not plan.success:
        print(f"erm-plan replay: warning: the plan's status is {plan.status!r}; "
              "replaying its last iterate")
    req = plan.request
    nominal = nominal_terrain(req)
    friction_sigma = args.friction_sigma if args.friction_sigma is not None else \
        float(req.get("friction_sigma", 0.0))
    height_sigma = args.height_sigma if args.height_sigma is not None else \
        float(req.get("height_sigma", 0.0))
    terrains = terrain_set(nominal, parse_values(args.frictions),
                           parse_values(args.height_offsets), args.samples or 0, args.seed,
                           friction_sigma, height_sigma)
    results = replay_many(plan, terrains, dt=args.dt, workers=args.workers,
                          integrator=args.integrator)
    for r in results:
        print(r.summary())
        for t, message in r.lcp_failures:
            print(f"  LCP failure at t={t:.4f} s: {message}")
    write_replays(args.output, results, {
        "plan_file": str(args.plan), "plan": req, "plan_status": plan.status,
        "terrain_source": {"frictions": args.frictions, "height_offsets": args.height_offsets,
                           "samples": args.samples, "seed": args.seed,
                           "friction_sigma": friction_sigma, "height_sigma": height_sigma},
        "dt": args.dt, "integrator": args.integrator})
    errors = np.array([r.final_position_error for r in results], dtype=float)
    finite = errors[np.isfinite(errors)]
    if finite.size:
        print(f"final position error over {len(results)} terrains: mean {finite.mean():+.4f} m, "
              f"std {finite.std():.4f} m, range {np.ptp(finite):.4f} m "
              f"[{finite.min():+.4f}, {finite.max():+.4f}]")
    print(f"wrote {args.output}")
    return 4 if any(r.status == STATUS_ABORTED for r in results) else 0


def _study_command(args) -> int:
    from ..study import StudyConfig, format_table, run_study

    config = StudyConfig(
        model=args.model, sigmas=_sigmas(args.sigmas), frictions=parse_values(args.frictions),
        height_offsets=parse_values(args.height_offsets), samples=args.samples or 0,
        seed=args.seed, sample_friction_sigma=args.sample_friction_sigma,
        sample_height_sigma=args.sample_height_sigma, dt=args.dt,
        integrator=args.integrator, workers=args.workers,
        scheduler=args.scheduler, knots=args.knots, duration=args.duration,
        worst_case=not args.no_worst_case, figures=not args.no_figures,
        max_solve_time=args.max_solve_time, erm_weight=args.erm_weight)
    result = run_study(config, args.output)
    print(format_table(result.table))
    failed = [r["label"] for r in result.table if r["plan_status"] != "success"]
    if failed:
        print(f"erm-plan study: plans that did not converge: {', '.join(failed)}")
    aborted = [lab for lab, reps in result.replays.items()
               if any(r.status == "aborted" for r in reps)]
    if aborted:
        print(f"erm-plan study: replays aborted by unsolved LCPs: {', '.join(aborted)}")
        return 4
    return 3 if failed else 0


def _positive(text):
    value = float(text)
    if not (value > 0 and math.isfinite(value)):
        raise ValueError(f"expected a positive number, got {text!r}")
    return value


def register(subparsers) -> None:
    """Add this package's sub-commands to the erm-plan parser."""
    from ..scenario import MODELS

    p = subparsers.add_parser(
        "replay", help="replay a plan's controls open loop on perturbed terrain")
    p.add_argument("--plan", required=True, help="plan JSON (erm-plan plan --output)")
    p.add_argument("--frictions", default=None,
                   help="friction coefficients: START:STOP:COUNT (linspace) or a,b,c")
    p.add_argument("--height-offsets", default=None,
                   help="terrain height offsets from the plan's mean height (m): a,b,c or "
                        "START:STOP:COUNT; a leading minus needs '=': "
                        "--height-offsets=-0.05:0.05:5")
    p.add_argument("--samples", type=int, default=0,
                   help="draw N terrains from the plan's distributions (the quantities "
                        "not given as lists)")
    p.add_argument("--seed", type=int, default=0, help="seed of --samples")
    p.add_argument("--friction-sigma", type=float, default=None,
                   help="sampling sigma of the friction (default: the plan's friction_sigma)")
    p.add_argument("--height-sigma", type=float, default=None,
                   help="sampling sigma of the height (default: the plan's height_sigma)")
    p.add_argument("--dt", type=_positive, default=None,
                   help="simulation step (s); default the plan's knot step, at most that")
    p.add_argument("--integrator", choices=INTEGRATORS, default="semi-implicit",
                   help="semi-implicit (the paper's replay, default) or implicit (the "
                        "planner's backward Euler)")
    p.add_argument("--workers", type=int, default=1, help="processes (default 1)")
    p.add_argument("--output", required=True, help="replay JSON path")
    p.set_defaults(func=_replay_command)

    s = subparsers.add_parser(
        "study", help="the paper's robustness study: plan, replay on perturbed terrain, "
                      "tables and figures")
    s.add_argument("--model", choices=MODELS, default="block")
    s.add_argument("--sigmas", default=None,
                   help="ERM sigmas: a,b,c or START:STOP:COUNT (log-spaced); default the "
                        "scenario's erm.sigma_sweep (friction sigma for the block, height "
                        "sigma in m for the cart and the hopper)")
    s.add_argument("--frictions", default=None,
                   help="replay frictions: START:STOP:COUNT or a,b,c "
                        "(block default 0.3:0.7:10)")
    s.add_argument("--height-offsets", default=None,
                   help="replay terrain height offsets (m); cart/hopper default "
                        "-0.05:0.05:5 (a leading minus needs '=': --height-offsets=-0.1,0)")
    s.add_argument("--samples", type=int, default=0,
                   help="sample N terrains for the quantities not listed")
    s.add_argument("--seed", type=int, default=0)
    s.add_argument("--sample-friction-sigma", type=float, default=0.0,
                   help="sigma of the sampled friction")
    s.add_argument("--sample-height-sigma", type=float, default=0.0,
                   help="sigma of the sampled height (m)")
    s.add_argument("--dt", type=_positive, default=None, help="replay step (s)")
    s.add_argument("--integrator", choices=INTEGRATORS, default="semi-implicit",
                   help="replay integrator (see erm-plan replay --help)")
    s.add_argument("--workers", type=int, default=None,
                   help="local worker processes (default: one per core; 1: no pool)")
    s.add_argument("--scheduler", default=None,
                   help="address of an existing Dask distributed scheduler "
                        "(tcp://HOST:PORT) to run the tasks on instead of a local pool")
    s.add_argument("--knots", type=int, default=None, help="override the scenario's knots")
    s.add_argument("--duration", type=float, default=None, help="override the horizon (s)")
    s.add_argument("--max-solve-time", type=float, default=None,
                   help="wall-clock limit of each plan (s)")
    s.add_argument("--erm-weight", type=float, default=None,
                   help="beta of the ERM plans (default: the scenario's erm_weight; the "
                        "block's 1e4 as in the paper, 1e6 for more robust, slower plans)")
    s.add_argument("--no-worst-case", action="store_true", help="skip the worst-case plan")
    s.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    s.add_argument("--output", required=True, help="output directory")
    s.set_defaults(func=_study_command)
