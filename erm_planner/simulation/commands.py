"""erm-plan sub-command of this package: ``replay``.

``erm-plan replay --plan PLAN.json [--frictions 0.3:0.7:10] [--height-offsets a,b,...]
[--samples N --seed S] [--dt DT] --output REPLAY.json`` replays a plan's controls open
loop on perturbed terrains and writes the final states, final position errors, the
outcome of each replay (reached, missed, fell, joint_limit, diverged, lcp_failed:
:mod:`.outcomes`), per-step states and contact forces, and LCP failures.

``erm-plan study`` is :mod:`erm_planner.study.commands`.

Exit codes: 0 done; 2 invalid arguments; 3 the plan has no trajectory; 4 a replay was
aborted by an LCP that could not be solved.
"""

from __future__ import annotations

import math

from ..optimization.distributions import DISTRIBUTIONS
from .mpc import TERRAINS
from .outcomes import GOAL_TOLERANCE, outcome_summary
from .simulator import INTEGRATORS, error_stats
from .terrain import nominal_terrain, parse_values, profile_terrain_set, terrain_set


def _replay_command(args) -> int:
    from ..result import PlanResult
    from .simulator import STATUS_ABORTED, replay_many, write_replays

    if args.joint_stops and args.integrator != "semi-implicit":
        print(f"erm-plan replay: --joint-stops: the stops are rows of the semi-implicit "
              f"step's LCP; use --integrator semi-implicit, not {args.integrator!r}")
        return 2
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
        req.friction_sigma
    height_sigma = args.height_sigma if args.height_sigma is not None else \
        req.height_sigma
    friction_law = args.distribution or req.friction_distribution
    height_law = args.distribution or req.height_distribution
    if req.profile is not None:     # whole profiles sampled from the plan's, or lists
        terrains = profile_terrain_set(req.profile, parse_values(args.frictions),
                                       parse_values(args.height_offsets), args.samples or 0,
                                       args.seed, height_distribution=height_law,
                                       friction_distribution=friction_law)
    else:
        terrains = terrain_set(nominal, parse_values(args.frictions),
                               parse_values(args.height_offsets), args.samples or 0, args.seed,
                               friction_sigma, height_sigma, friction_distribution=friction_law,
                               height_distribution=height_law)
    controller = args.closed_loop
    if args.mpc_window is not None or args.mpc_terrain is not None:
        if args.closed_loop != "mpc":
            flag = "--mpc-window" if args.mpc_window is not None else "--mpc-terrain"
            print(f"erm-plan replay: {flag}: a setting of the MPC's re-solves; use it "
                  "with --closed-loop mpc")
            return 2
        import functools

        from .mpc import RecedingHorizon, checked_settings
        try:
            every, window = checked_settings(args.replan_every, args.mpc_window,
                                             ("--replan-every", "--mpc-window"))
        except ValueError as exc:
            print(f"erm-plan replay: {exc}")
            return 2
        controller = functools.partial(RecedingHorizon, replan_every=every, window=window,
                                       terrain=args.mpc_terrain or "plan")
    results = replay_many(plan, terrains, dt=args.dt, workers=args.workers,
                          integrator=args.integrator, controller=controller,
                          replan_every=args.replan_every, goal_tolerance=args.goal_tolerance,
                          joint_stops=args.joint_stops,
                          start_on_terrain=args.start_on_terrain)
    for r in results:
        print(r.summary())
        for solve in r.mpc.get("per_solve", []):
            print(f"  re-solve at knot {solve['knot']}: {solve['status']}, "
                  f"{solve['iterations']} iterations, {solve['solve_time']:.3f} s, "
                  f"real-time factor {solve['real_time_factor']:.3g}"
                  + (f": {solve['message']}" if solve.get("message") else ""))
        for t, message in r.lcp_failures:
            print(f"  LCP failure at t={t:.4f} s: {message}")
    extra: dict = {}
    if args.closed_loop:
        open_loop = replay_many(plan, terrains, dt=args.dt, workers=args.workers,
                                integrator=args.integrator, goal_tolerance=args.goal_tolerance,
                                joint_stops=args.joint_stops,
                                start_on_terrain=args.start_on_terrain)
        print(loop_comparison(open_loop, results))
        extra = {"controller": args.closed_loop,
                 "open_loop_replays": [r.to_dict() for r in open_loop]}
    write_replays(args.output, results, extra | {
        "plan_file": str(args.plan), "plan": req, "plan_status": plan.status,
        "terrain_source": {"frictions": args.frictions, "height_offsets": args.height_offsets,
                           "samples": args.samples, "seed": args.seed,
                           "friction_sigma": friction_sigma, "height_sigma": height_sigma,
                           "friction_distribution": friction_law,
                           "height_distribution": height_law},
        "dt": args.dt, "integrator": args.integrator,
        "start_on_terrain": args.start_on_terrain})
    print(f"outcomes over {len(results)} terrains (goal tolerance {args.goal_tolerance:g} m): "
          f"{outcome_summary(r.outcome for r in results)}")
    stats = error_stats([r.final_position_error for r in results])
    if stats["count"]:
        print(f"final position error over {len(results)} terrains: mean {stats['mean']:+.4f} m, "
              f"std {stats['std']:.4f} m, range {stats['range']:.4f} m "
              f"[{stats['min']:+.4f}, {stats['max']:+.4f}]")
    print(f"wrote {args.output}")
    return 4 if any(r.status == STATUS_ABORTED for r in results) else 0


COMPARISON_KEYS = (("final_position_error", "final err (m)", "+.4f"),
                   ("tracking_rms", "track RMS", ".4f"), ("tracking_max", "track max", ".4f"),
                   ("control_effort", "effort", ".1f"), ("mode_mismatch", "mode mism", ".3f"))


def loop_comparison(open_loop, closed_loop) -> str:
    """Open and closed loop side by side, one row per terrain (a printable table)."""
    head = ["terrain", "outcome open", "outcome closed"] + [
        f"{label} {side}" for _, label, _ in COMPARISON_KEYS for side in ("open", "closed")]
    lines = [" | ".join(head)]
    for o, c in zip(open_loop, closed_loop):
        cells = [o.terrain.label(), o.outcome, c.outcome]
        for key, _, fmt in COMPARISON_KEYS:
            cells += [format(getattr(r, key), fmt) for r in (o, c)]
        lines.append(" | ".join(cells))
    return "\n".join(lines)


def positive_number(text):
    value = float(text)
    if not (value > 0 and math.isfinite(value)):
        raise ValueError(f"expected a positive number, got {text!r}")
    return value


def positive_integer(text):
    value = int(text)
    if value < 1:
        raise ValueError(f"expected a positive integer, got {text!r}")
    return value


def register(subparsers) -> None:
    """Add this package's sub-command to the erm-plan parser."""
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
    p.add_argument("--distribution", choices=sorted(DISTRIBUTIONS), default=None,
                   help="law of the sampled friction and height (default: the plan's "
                        "friction_distribution / height_distribution)")
    p.add_argument("--dt", type=positive_number, default=None,
                   help="simulation step (s); default the plan's knot step, at most that")
    p.add_argument("--integrator", choices=INTEGRATORS, default="semi-implicit",
                   help="semi-implicit (the paper's replay, default) or implicit (the "
                        "planner's backward Euler)")
    p.add_argument("--workers", type=int, default=1, help="processes (default 1)")
    p.add_argument("--closed-loop", nargs="?", const="tvlqr", default=None,
                   choices=("tvlqr", "mpc"),
                   help="replay under a controller and print open and closed loop side by "
                        "side: tvlqr (the default; the plan's time-varying LQR, "
                        "simulation/tracking.py) or mpc (re-solving the plan's problem from "
                        "the simulated state every --replan-every knots, "
                        "simulation/mpc.py); the JSON's replays are the closed-loop ones, "
                        "open_loop_replays the others")
    p.add_argument("--replan-every", type=positive_integer, default=None,
                   help="with --closed-loop mpc: knots between re-solves (default 10)")
    p.add_argument("--mpc-window", type=int, default=None,
                   help="with --closed-loop mpc: knots of every re-solve (at least 3; "
                        "default: the plan's whole remaining horizon); --replan-every "
                        "defaults to the window's length - 1, at most 10")
    p.add_argument("--mpc-terrain", choices=TERRAINS, default=None,
                   help="with --closed-loop mpc: the terrain each re-solve plans on: plan "
                        "(the plan's terrain model, the default) or contacts (the plan's "
                        "moved to the ground height the contacts in contact measure)")
    p.add_argument("--goal-tolerance", type=positive_number, default=GOAL_TOLERANCE,
                   help="a replay has reached its goal when every point of the robot "
                        "(contacts, link origins and ends) ends within this many metres "
                        f"of its place at the goal (default {GOAL_TOLERANCE:g})")
    p.add_argument("--joint-stops", action="store_true",
                   help="the robot's joint limits as stops in the simulator's LCP "
                        "(semi-implicit integrator); default: a joint passes its limit "
                        "and the replay is reported joint_limit")
    p.add_argument("--start-on-terrain", action="store_true",
                   help="start every replay on the ground it replays: the plan's first state "
                        "moved vertically so that its contacts on the planned ground stand "
                        "on the replayed ground, its goal alike (default: the plan's first "
                        "state, feet inside raised ground, above lowered ground)")
    p.add_argument("--output", required=True, help="replay JSON path")
    p.set_defaults(func=_replay_command)
