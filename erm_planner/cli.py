"""The ``erm-plan`` command line.

Sub-commands are registered by the modules that implement them:
``plan`` here; ``replay`` in :mod:`erm_planner.simulation.commands`; ``study`` in
:mod:`erm_planner.study.commands`;
``request``, ``replay-mcap`` and ``demo`` in :mod:`erm_planner.tools.commands`.
"""

from __future__ import annotations

import argparse
import sys

from .request import METHODS, InvalidRequestError, PlanRequest
from .library import (DEFAULT_MAX_BYTES, START_MODES, LibrarySettings, PlanLibrary,
                      checked_candidates)
from .optimization.distributions import DISTRIBUTIONS
from .optimization.treatments import FORMULATIONS
from .robots import model_argument, robot_names
from .scenario import load_scenario


def _plan_command(args) -> int:
    from .planner import Planner

    scenario = load_scenario(args.scenario) if args.scenario else None
    model = args.model or (scenario.model if scenario else "block")
    profile = None
    if args.terrain_profile:
        import yaml
        with open(args.terrain_profile) as f:
            profile = yaml.safe_load(f)
        if isinstance(profile, dict) and "profile" in profile:   # a `terrain:` section
            profile = profile["profile"]
    request = PlanRequest(model=model, method=args.method,
                          contact_handling=args.contact_handling,
                          friction_mean=args.friction_mean, friction_sigma=args.friction_sigma,
                          height_mean=args.height_mean, height_sigma=args.height_sigma,
                          erm_weight=args.erm_weight, knots=args.knots, duration=args.duration,
                          max_solve_time=args.max_solve_time, request_id=args.request_id or "",
                          height_distribution=args.height_distribution,
                          friction_distribution=args.friction_distribution,
                          terrain_profile=profile, formulation=args.formulation,
                          initial_state=args.initial_state, goal_state=args.goal_state,
                          worst_case_frictions=args.worst_case_frictions,
                          control_limits=args.control_limits,
                          solver_options=dict(args.solver_option or []), start=args.start)
    result = Planner(library=library_argument(args)).plan(request, scenario=scenario)
    result.to_json(args.output)
    print(result.summary())
    print(f"wrote {args.output}")
    return 0 if result.success else 3


def _numbers(option: str):
    """An argparse type: 'a,b,c' (commas and / or spaces) -> a list of floats."""
    def parse(text: str) -> list[float]:
        parts = [p for p in text.replace(",", " ").split() if p]
        try:
            return [float(p) for p in parts]
        except ValueError:
            raise argparse.ArgumentTypeError(
                f"{option}: expected numbers separated by commas, e.g. 0,0.5,0,0; got "
                f"{text!r}") from None
    return parse


def _solver_option(text: str) -> tuple[str, float | int | str]:
    """An argparse type: NAME=VALUE -> (name, number or text)."""
    name, sep, value = text.partition("=")
    if not sep or not name.strip():
        raise argparse.ArgumentTypeError(f"--solver-option: expected NAME=VALUE, e.g. "
                                         f"max_iter=200; got {text!r}")
    for kind in (int, float):
        try:
            return name.strip(), kind(value)
        except ValueError:
            pass
    return name.strip(), value


def add_plan_parser(subparsers) -> None:
    p = subparsers.add_parser("plan", help="solve one trajectory optimization and write JSON")
    p.add_argument("--model", type=model_argument, default=None, metavar="MODEL",
                   help=f"robot model: one of {', '.join(robot_names())}, or a robot "
                        f"description file (*.yaml, docs/robots.md) (default: the "
                        f"scenario's, else block)")
    p.add_argument("--method", choices=METHODS, default="reference")
    p.add_argument("--contact-handling", default=None,
                   help="override: strict, relaxed, erm-friction, erm-distance, erm-combined, "
                        "robust-lcp")
    p.add_argument("--friction-mean", type=float, default=None, help="mean friction coefficient")
    p.add_argument("--friction-sigma", type=float, default=None,
                   help="standard deviation of the friction coefficient (sigma_mu)")
    p.add_argument("--height-mean", type=float, default=None, help="terrain height (m)")
    p.add_argument("--height-sigma", type=float, default=None,
                   help="standard deviation of the contact distance (sigma_phi, m)")
    p.add_argument("--height-distribution", choices=sorted(DISTRIBUTIONS), default=None,
                   help="law of the uncertain height (default: the scenario's, gaussian)")
    p.add_argument("--friction-distribution", choices=sorted(DISTRIBUTIONS), default=None,
                   help="law of the uncertain friction (default: the scenario's, gaussian)")
    p.add_argument("--erm-weight", type=float, default=None, help="ERM weight beta")
    p.add_argument("--formulation", choices=FORMULATIONS, default=None,
                   help="ERM plans: penalty (the sliding pairs as an exact penalty), "
                        "complementarity (the paper's constraints) or warm-barrier (the "
                        "complementarity NLP along the IPOPT path the scenario gives that "
                        "name, the cart's; else as complementarity); default: the "
                        "scenario's erm.formulation")
    p.add_argument("--initial-state", type=_numbers("--initial-state"), default=None,
                   metavar="Q,V", help="start state [q; v] (2 nq numbers, e.g. 0,0.5,0,0 "
                                       "for the block; default: the scenario's)")
    p.add_argument("--goal-state", type=_numbers("--goal-state"), default=None,
                   metavar="Q,V", help="goal state [q; v] (2 nq numbers, e.g. 3,0.5,0,0)")
    p.add_argument("--worst-case-frictions", type=_numbers("--worst-case-frictions"),
                   default=None, metavar="MU,...",
                   help="frictions of the worst-case method (e.g. 0.3,0.7)")
    p.add_argument("--control-limits", type=_numbers("--control-limits"), default=None,
                   metavar="U,...", help="|u| bound per control (nu numbers)")
    p.add_argument("--solver-option", type=_solver_option, action="append", default=None,
                   metavar="NAME=VALUE", help="an IPOPT option, e.g. max_iter=200 "
                                              "(repeatable)")
    p.add_argument("--knots", type=int, default=None)
    p.add_argument("--duration", type=float, default=None, help="horizon (s)")
    p.add_argument("--max-solve-time", type=float, default=None, help="wall-clock limit (s)")
    p.add_argument("--scenario", default=None, help="scenario YAML (default config/<model>.yaml)")
    p.add_argument("--terrain-profile", default=None,
                   help="YAML/JSON file of a terrain profile (x, height_mean, height_sigma, "
                        "friction_mean, friction_sigma, ...; or a mapping with 'profile:')")
    p.add_argument("--request-id", default=None)
    add_library_arguments(p)
    p.add_argument("--start", choices=START_MODES, default=None,
                   help="where the solve starts: library (the nearest plan of --library, "
                        "the default), cold (the scenario's initial guess) or best (both, "
                        "the cheaper plan answered)")
    p.add_argument("--output", required=True, help="result JSON path")
    p.set_defaults(func=_plan_command)


def _candidates(text: str) -> int:
    """An argparse type: the number of library entries each request is solved from."""
    try:
        return checked_candidates(int(text), "--library-candidates")
    except ValueError as exc:
        message = str(exc) if "--library-candidates" in str(exc) else \
            f"--library-candidates: expected a whole number, got {text!r}"
        raise argparse.ArgumentTypeError(message) from None


def add_library_arguments(p) -> None:
    """``--library DIR``, ``--library-mb`` and ``--library-candidates``
    (erm_planner.library)."""
    p.add_argument("--library", default=None, metavar="DIR",
                   help="plan library directory: requests start from its nearest plan of "
                        "the same robot and scenario, and converged plans are added to it "
                        "(default: none, every request starts cold)")
    p.add_argument("--library-mb", type=float, default=DEFAULT_MAX_BYTES / 1e6,
                   help="budget (MB) of the library's stored plans; the least recently "
                        "used are evicted beyond it")
    p.add_argument("--library-candidates", type=_candidates, default=1, metavar="K",
                   help="solve each request from its K nearest library plans and answer "
                        "the cheapest converged one (default 1: the nearest only)")


def library_settings(args) -> LibrarySettings | None:
    """The plan library a command's ``--library`` names (None: no library)."""
    if not getattr(args, "library", None):
        return None
    return LibrarySettings(args.library, int(args.library_mb * 1e6),
                           args.library_candidates)


def library_argument(args) -> PlanLibrary | None:
    settings = library_settings(args)
    return settings.open() if settings is not None else None


def build_parser() -> argparse.ArgumentParser:
    from .tools import commands as ros_commands
    from .simulation import commands as simulation_commands
    from .study import commands as study_commands

    parser = argparse.ArgumentParser(prog="erm-plan", description=__doc__.splitlines()[0])
    subparsers = parser.add_subparsers(dest="command", required=True)
    add_plan_parser(subparsers)
    simulation_commands.register(subparsers)
    study_commands.register(subparsers)
    ros_commands.register(subparsers)
    return parser


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return args.func(args)
    except InvalidRequestError as exc:
        print(f"erm-plan: invalid request: {exc}", file=sys.stderr)
        return 2
    except ValueError as exc:
        print(f"erm-plan: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
