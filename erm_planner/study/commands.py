"""erm-plan sub-commands of the study: ``study``, ``terrain-demo``.

``erm-plan study --model {block,cart,hopper} [--sigmas ...] [--frictions ...]
[--workers N] [--scheduler ADDRESS] --output DIR`` runs the paper's robustness study
(:mod:`erm_planner.study`).

Exit codes: 0 done; 2 invalid arguments; 3 a plan did not converge (the table is
still written, with the plan's status); 4 a replay was aborted by an LCP that could
not be solved.
"""

from __future__ import annotations

import numpy as np

from ..cli import add_library_arguments
from ..library import START_MODES
from ..optimization.distributions import DISTRIBUTIONS
from ..optimization.treatments import FORMULATIONS
from ..robots import model_argument, robot_names
from ..simulation.commands import positive_number
from ..simulation.simulator import INTEGRATORS
from ..simulation.terrain import parse_values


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


def _study_command(args) -> int:
    from .core import StudyConfig, format_table, run_study
    from .paper import format_paper_table, paper_comparison, write_paper_table

    config = StudyConfig(
        model=args.model, sigmas=_sigmas(args.sigmas), frictions=parse_values(args.frictions),
        height_offsets=parse_values(args.height_offsets), samples=args.samples or 0,
        seed=args.seed, sample_friction_sigma=args.sample_friction_sigma,
        sample_height_sigma=args.sample_height_sigma, dt=args.dt,
        integrator=args.integrator, workers=args.workers,
        scheduler=args.scheduler, knots=args.knots, duration=args.duration,
        worst_case=not args.no_worst_case, figures=not args.no_figures,
        max_solve_time=args.max_solve_time, erm_weight=args.erm_weight,
        contact_handling=args.contact_handling, formulation=args.formulation,
        closed_loop=args.closed_loop, joint_stops=args.joint_stops,
        start_on_terrain=args.start_on_terrain,
        distribution=args.distribution,
        sample_distribution=args.sample_distribution, library=args.library,
        library_mb=args.library_mb, library_candidates=args.library_candidates,
        start=args.start,
        worker_memory_mb=args.worker_memory_mb or None)
    result = run_study(config, args.output)
    print(format_table(result.table))
    comparison = paper_comparison(result)
    if comparison:
        print("\nthe paper's text numbers beside ours:")
        print(format_paper_table(comparison))
        write_paper_table(comparison, args.output)
    failed = [r["label"] for r in result.table if r["plan_status"] != "success"]
    if failed:
        print(f"erm-plan study: plans that did not converge: {', '.join(failed)}")
    aborted = [lab for lab, reps in result.replays.items()
               if any(r.status == "aborted" for r in reps)]
    if aborted:
        print(f"erm-plan study: replays aborted by unsolved LCPs: {', '.join(aborted)}")
        return 4
    return 3 if failed else 0


def _terrain_demo_command(args) -> int:
    from ..jsonio import write_json_atomic
    from .terrain import format_report, friction_patch_study, hopper_step_study

    if args.case == "block-patch":
        result = friction_patch_study(samples=args.samples, seed=args.seed)
    else:
        result = hopper_step_study(sigmas=_sigmas(args.sigmas) or (0.01, 0.05),
                                   knots=args.knots or 31,
                                   contact_handling=args.contact_handling)
    print(format_report(result))
    print(f"solves: {result['solve_time']:.1f} s")
    if args.output:
        write_json_atomic(args.output, result)
        print(f"wrote {args.output}")
    rows = result["plans"].values() if isinstance(result["plans"], dict) else result["plans"]
    return 0 if all(r["status"] == "success" for r in rows) else 3


def register(subparsers) -> None:
    """Add ``erm-plan study`` and ``erm-plan terrain-demo`` to the erm-plan parser."""
    t = subparsers.add_parser(
        "terrain-demo", help="terrain profiles: the block across a friction patch, the "
                             "hopper over a step of uncertain height (study/terrain.py)")
    t.add_argument("--case", choices=("block-patch", "hopper-step"), required=True)
    t.add_argument("--samples", type=int, default=30,
                   help="block-patch: terrains sampled from the patch profile")
    t.add_argument("--seed", type=int, default=1)
    t.add_argument("--sigmas", default=None,
                   help="hopper-step: step height sigmas (m), a,b,c (default 0.01,0.05)")
    t.add_argument("--knots", type=int, default=None, help="hopper-step: knots (default 31)")
    t.add_argument("--contact-handling", default=None,
                   help="hopper-step: the ERM plans' handling (default erm-distance)")
    t.add_argument("--output", default=None, help="result JSON path")
    t.set_defaults(func=_terrain_demo_command)

    s = subparsers.add_parser(
        "study", help="the paper's robustness study: plan, replay on perturbed terrain, "
                      "tables and figures")
    s.add_argument("--model", type=model_argument, default="block", metavar="MODEL",
                   help=f"one of {', '.join(robot_names())}, or a robot description file "
                        f"(*.yaml, docs/robots.md)")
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
    s.add_argument("--dt", type=positive_number, default=None, help="replay step (s)")
    s.add_argument("--integrator", choices=INTEGRATORS, default="semi-implicit",
                   help="replay integrator (see erm-plan replay --help)")
    s.add_argument("--workers", type=int, default=None,
                   help="local worker processes (default: one per core; 1: no pool)")
    s.add_argument("--worker-memory-mb", type=float, default=1024.0,
                   help="MB each local worker may hold above its start-up RSS (measured "
                        "after each task; beyond it solvers are dropped, then the worker "
                        "is recycled; 0: no budget). On Dask: the workers' memory_limit")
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
    s.add_argument("--contact-handling", default=None,
                   help="contact handling of the ERM plans (default: the request default "
                        "for the sigmas; e.g. erm-distance-nonpenetrating, "
                        "erm-combined-nonpenetrating: phi >= 0 kept hard)")
    s.add_argument("--formulation", choices=FORMULATIONS, default=None,
                   help="formulation of the ERM plans, as for erm-plan plan (default: the "
                        "scenario's erm.formulation; complementarity: the paper's)")
    s.add_argument("--closed-loop", action="store_true",
                   help="also replay every plan under its time-varying LQR "
                        "(simulation/tracking.py): closed-loop columns in the table, "
                        "replays/*_closed_loop.json, fig6_closed_loop.png")
    s.add_argument("--joint-stops", action="store_true",
                   help="the robot's joint limits as stops in the replays' simulator "
                        "(see erm-plan replay --help)")
    s.add_argument("--start-on-terrain", action="store_true",
                   help="start every replay on the ground it replays (see erm-plan "
                        "replay --help)")
    s.add_argument("--distribution", choices=sorted(DISTRIBUTIONS), default=None,
                   help="law of the uncertain height and friction: of every plan's ERM "
                        "terms and of the --samples terrains (default: the scenario's, "
                        "gaussian)")
    s.add_argument("--sample-distribution", choices=sorted(DISTRIBUTIONS), default=None,
                   help="law of the --samples terrains only (default: --distribution), "
                        "to replay plans on terrains of another law")
    add_library_arguments(s)
    s.add_argument("--start", choices=START_MODES, default=None,
                   help="every plan's start: library (default), cold (reproduces a study "
                        "without --library) or best; the ERM plans start from the study's "
                        "reference either way")
    s.add_argument("--no-worst-case", action="store_true", help="skip the worst-case plan")
    s.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    s.add_argument("--output", required=True, help="output directory")
    s.set_defaults(func=_study_command)
