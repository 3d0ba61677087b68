"""erm-plan sub-commands of the ROS 2 side: ``request``, ``replay-mcap``, ``demo`` and
``launch``.

ROS 2 imports happen inside the commands, so ``erm-plan plan`` works without them.
"""

from __future__ import annotations

import os
import sys
import time
from pathlib import Path

from ..message_yaml import message_from_yaml, message_to_dict
from ..jsonio import write_json_atomic
from .launch import start_node, stop_node

# The README's example requests for the block, in the YAML form `ros2 topic pub` takes:
#   ros2 topic pub --once /erm_planner/goal erm_planner_msgs/msg/PlanRequest "<yaml>"
DEMO_REQUESTS = [
    "{request_id: block-reference, model: block, method: reference}",
    "{request_id: block-erm, model: block, method: erm, "
    "terrain: {friction_mean: 0.5, friction_sigma: 0.1}}",
]

EXIT_PLAN_ERROR = 3
EXIT_TIMEOUT = 4


def register(subparsers) -> None:
    """Add this package's sub-commands to the erm-plan parser."""
    p = subparsers.add_parser(
        "request", help="send a PlanRequest (YAML, as `ros2 topic pub` takes it) to a "
                        "running planner node and print the PlannedTrajectory")
    p.add_argument("--yaml", required=True, metavar="YAML",
                   help='the request, e.g. "{request_id: demo, model: block, method: erm, '
                        'terrain: {friction_mean: 0.5, friction_sigma: 0.1}}"')
    p.add_argument("--via", choices=("topic", "service", "action"), default="topic",
                   help="~/goal topic (answer on ~/trajectory), ~/plan service, or "
                        "~/plan_trajectory action (prints feedback)")
    p.add_argument("--timeout", type=float, default=300.0, help="seconds to wait (default 300)")
    p.add_argument("--planner", default="/erm_planner", help="planner node's namespace+name")
    p.add_argument("--output", default=None, help="write the PlannedTrajectory as JSON here")
    p.set_defaults(func=_request_command)

    p = subparsers.add_parser(
        "replay-mcap", help="replay every PlannedTrajectory recorded in an MCAP file under "
                            "the simulator's perturbations, writing new MCAP files")
    p.add_argument("mcap", help="an MCAP file (e.g. one the simulator node wrote)")
    p.add_argument("--params-file", default=None,
                   help="ROS 2 params file with an erm_simulator section (default: "
                        "config/simulator.yaml)")
    p.add_argument("--frictions", default=None, help="'START:STOP:COUNT', 'a,b,c' or ''")
    p.add_argument("--height-offsets", default=None, help="same forms, metres")
    p.add_argument("--samples", type=int, default=None)
    p.add_argument("--seed", type=int, default=None)
    p.add_argument("--dt", type=float, default=None, help="simulation step (s)")
    p.add_argument("--output-dir", default=None, help="where the new MCAP files go")
    p.add_argument("--replay-failed", action="store_true",
                   help="also replay plans whose error_code is not NONE")
    p.add_argument("--no-record", action="store_true", help="do not write MCAP files")
    p.add_argument("--controller", choices=("open-loop", "tvlqr", "both"), default=None,
                   help="replay open loop, under the plan's TVLQR, or both (side by side)")
    p.add_argument("--bag-folder", action="store_true",
                   help="record each plan into a rosbag2 bag folder (with metadata.yaml)")
    p.add_argument("--json", default=None, help="write the reports as JSON here")
    p.set_defaults(func=_replay_mcap_command)

    p = subparsers.add_parser(
        "demo", help="start planner_node and simulator_node, send the README's block "
                     "requests (reference and ERM), wait for plans and replays, summarize")
    p.add_argument("--output-dir", default="out", help="MCAP files, plot and logs (default out/)")
    p.add_argument("--timeout", type=float, default=600.0,
                   help="seconds to wait for all plans and replays (default 600)")
    p.add_argument("--request", action="append", default=None, metavar="YAML",
                   help="send this request instead of the README's (repeatable)")
    p.set_defaults(func=_demo_command)

    p = subparsers.add_parser(
        "launch", help="start planner_node and simulator_node with their parameter files, "
                       "as launch/erm_planner.launch.py does, without ROS's launch package; "
                       "Ctrl-C stops both")
    p.add_argument("--planner-params", default=None, metavar="FILE",
                   help="parameter file of the planner node (default: config/planner.yaml)")
    p.add_argument("--simulator-params", default=None, metavar="FILE",
                   help="parameter file of the simulator node (default: "
                        "config/simulator.yaml)")
    p.add_argument("--output-dir", default="out",
                   help="directory of the simulator's recordings (default out/); the "
                        "nodes' logs go to its logs/")
    p.add_argument("--controller", choices=("open-loop", "tvlqr", "both"),
                   default="open-loop", help="the simulator's replay controller")
    p.set_defaults(func=_launch_command)


# ---------------------------------------------------------------------- request
def _write_json(path: str, data) -> None:
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    write_json_atomic(path, data)


def _request_command(args) -> int:
    from erm_planner_msgs.msg import PlannedTrajectory, PlanRequest

    from .client import PlanClient, RosSession, isolate_ros_environment, summarize

    request = message_from_yaml(PlanRequest, args.yaml)   # ValueError -> exit 2
    isolate_ros_environment()
    last = {"t": 0.0}

    def on_feedback(fb):
        now = time.monotonic()
        if now - last["t"] >= 1.0:
            last["t"] = now
            print(f"  [{fb.elapsed_time:7.2f} s] stage {fb.relaxation_stage + 1}/"
                  f"{fb.relaxation_stages} {fb.stage_label}: iteration {fb.iteration}, "
                  f"objective {fb.objective:.6g}, primal inf {fb.primal_infeasibility:.2e}",
                  file=sys.stderr)

    with RosSession("erm_plan_request") as session:
        client = PlanClient(session.node, args.planner)
        try:
            answer = client.request(request, via=args.via, timeout=args.timeout,
                                    on_feedback=on_feedback)
        except TimeoutError as exc:
            print(f"erm-plan request: {exc}", file=sys.stderr)
            return EXIT_TIMEOUT
    print(summarize(answer))
    if args.output:
        _write_json(args.output, message_to_dict(answer))
        print(f"wrote {args.output}")
    return 0 if answer.error_code == PlannedTrajectory.NONE else EXIT_PLAN_ERROR


# ---------------------------------------------------------------------- replay-mcap
def _replay_settings(args):
    from ..ros.params import load_yaml_parameters, package_config
    from ..ros.simulator_node import NODE_NAME, PARAMETERS, settings_from

    values = {spec.name: spec.default for spec in PARAMETERS}
    values.update(load_yaml_parameters(NODE_NAME, package_config("simulator.yaml")))
    if args.params_file:
        if not Path(args.params_file).exists():
            raise ValueError(f"--params-file: no such file {args.params_file!r}")
        values.update(load_yaml_parameters(NODE_NAME, args.params_file))
    for name in ("frictions", "height_offsets", "samples", "seed", "dt", "output_dir",
                 "controller"):
        value = getattr(args, name)
        if value is not None:
            values[name] = value
    if args.replay_failed:
        values["replay_failed_plans"] = True
    if args.no_record:
        values["record_mcap"] = False
    if args.bag_folder:
        values["bag_folder"] = True
    settings = settings_from(values)
    settings.validate()
    return settings


def _replay_mcap_command(args) -> int:
    from ..replay.engine import ReplayEngine, SkipPlan, safe_name, spread_summary

    source = Path(args.mcap)
    if not source.is_file():
        raise ValueError(f"replay-mcap: no such file {args.mcap!r}")
    settings = _replay_settings(args)
    try:
        plans = ReplayEngine.plans_in_mcap(source)
    except Exception as exc:
        raise ValueError(f"replay-mcap: cannot read {args.mcap!r}: {exc}") from None
    if not plans:
        print(f"replay-mcap: {args.mcap} holds no erm_planner_msgs/msg/PlannedTrajectory",
              file=sys.stderr)
        return 1
    engine = ReplayEngine(settings)
    print(f"{source}: {len(plans)} planned trajectories; frictions {settings.frictions!r}, "
          f"height offsets {settings.height_offsets!r}, samples {settings.samples}")
    everything, replayed = [], 0
    for msg in plans:
        target = Path(settings.output_dir) / f"{safe_name(msg.request_id)}.mcap"
        if target.resolve() == source.resolve():
            target = target.with_name(f"{target.stem}-replayed.mcap")
        try:
            batch = engine.process(msg, mcap_path=target)
        except SkipPlan as exc:
            print(f"  skipped: {exc}")
            continue
        except ValueError as exc:
            print(f"  {msg.request_id}: cannot replay: {exc}")
            continue
        replayed += 1
        for error in batch.errors:
            print(f"  {msg.request_id}: {error}")
        if batch.recording_error:
            print(f"  {msg.request_id}: {batch.recording_error}", file=sys.stderr)
        for r in batch.reports:
            print(f"  {r.request_id} #{r.replay_index}: mu={r.friction:.4g} "
                  f"h={r.height_offset:+.4g}: {r.outcome}, final error "
                  f"{r.final_position_error:+.4f} m, "
                  f"{r.lcp_failures} LCP failures")
        s = spread_summary(batch.reports)
        if s.get("finite"):
            print(f"  {msg.request_id} ({msg.request.method}): {s['count']} replays, mean "
                  f"{s['mean']:+.4f} m, range [{s['min']:+.4f}, {s['max']:+.4f}], spread "
                  f"{s['spread']:.4f} m, {s['outcomes']}"
                  + (f"; MCAP {batch.mcap_path}" if batch.mcap_path else ""))
        everything += [message_to_dict(r) for r in batch.reports]
    if args.json:
        _write_json(args.json, everything)
        print(f"wrote {args.json}")
    return 0 if replayed else 1


# ---------------------------------------------------------------------- demo
def _tail(path: Path, lines: int = 15) -> str:
    try:
        return "\n".join(path.read_text().splitlines()[-lines:])
    except OSError:
        return ""


def _replay_count() -> int:
    """How many replays the simulator node makes per plan with config/simulator.yaml."""
    from ..simulation.terrain import Terrain, parse_values, terrain_set
    from ..ros.params import load_yaml_parameters, package_config
    from ..ros.simulator_node import NODE_NAME, PARAMETERS, settings_from

    values = {spec.name: spec.default for spec in PARAMETERS}
    values.update(load_yaml_parameters(NODE_NAME, package_config("simulator.yaml")))
    s = settings_from(values)
    return len(terrain_set(Terrain(), parse_values(s.frictions), parse_values(s.height_offsets),
                           samples=s.samples, seed=s.seed, friction_sigma=0.1,
                           height_sigma=0.1))


def _plot(path: Path, rows) -> bool:
    try:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        return False
    fig, ax = plt.subplots(figsize=(6, 4))
    for label, reports in rows:
        pts = sorted((r.friction, r.final_position_error) for r in reports)
        if pts:
            ax.plot([p[0] for p in pts], [p[1] for p in pts], "o-", label=label)
    ax.axhline(0.0, color="k", lw=0.5)
    ax.set_xlabel("friction coefficient of the replay")
    ax.set_ylabel("final x - goal x (m)")
    ax.set_title("Open-loop replays of the block plans")
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return True


class _DemoNodes:
    """The demo's planner and simulator node processes, their logs and the deadline
    of the whole run."""

    def __init__(self, out: Path, env: dict, timeout: float):
        self.logs = out / "logs"
        self.procs = {
            "planner_node": start_node("planner_node", [], self.logs / "planner_node.log",
                                       env),
            "simulator_node": start_node(
                "simulator_node",
                ["-p", f"output_dir:={out}", "-p", "replay_failed_plans:=true"],
                self.logs / "simulator_node.log", env),
        }
        self.start = time.monotonic()
        self.deadline = self.start + timeout

    def alive(self) -> bool:
        return all(p.poll() is None for p in self.procs.values())

    def wait_alive(self, step) -> bool:
        """Repeat ``step()`` (a wait of at most 0.5 s that returns whether it is
        done) until the deadline; give up if a node process died."""
        while not step():
            if not self.alive():
                dead = [n for n, p in self.procs.items() if p.poll() is not None]
                raise RuntimeError(f"{', '.join(dead)} exited early; see "
                                   f"{self.logs}:\n" + "\n".join(
                                       _tail(self.logs / f"{n}.log") for n in dead))
            if time.monotonic() > self.deadline:
                return False
        return True

    def wait_up(self, session, client) -> None:
        """Until the planner takes goals and the simulator listens to its plans."""
        def simulator_listening() -> bool:
            infos = session.node.get_subscriptions_info_by_topic("/erm_planner/trajectory")
            return any(i.node_name == "erm_simulator" for i in infos)

        from .client import wait_until
        ready = wait_until(lambda: (client.wait_for_planner("topic", 0.0)
                                    and simulator_listening()) or not self.alive(), 60.0)
        if not ready or not self.alive():
            for name, proc in self.procs.items():
                print(f"{name} (exit {proc.poll()}):\n{_tail(self.logs / f'{name}.log')}",
                      file=sys.stderr)
            raise RuntimeError("planner_node / simulator_node did not come up")

    def stop(self) -> dict:
        """SIGINT to each node; their exit codes."""
        return {name: stop_node(proc) for name, proc in self.procs.items()}


def _demo_plans(nodes: _DemoNodes, client, requests: list[str], messages: list,
                timeout: float, answers: dict) -> None:
    """Publish each request on /erm_planner/goal (printing the command that does it)
    and wait for its plan; each plan into ``answers`` by request id as it arrives."""
    from ..ros import conversions as conv

    waiters = []
    for text, msg in zip(requests, messages):
        client.prepare(msg)
        waiters.append((msg, client.expect(msg)))
        print(f"  ros2 topic pub --once /erm_planner/goal "
              f"erm_planner_msgs/msg/PlanRequest \"{text}\"")
        client.goal_pub.publish(msg)
    for msg, waiter in waiters:
        if not nodes.wait_alive(lambda waiter=waiter: waiter[0].wait(0.5)):
            raise TimeoutError(f"no plan for {msg.request_id!r} in {timeout:g} s")
        answer = waiter[1]
        answers[msg.request_id] = answer
        print(f"  plan {msg.request_id}: {conv.answer_label(answer.error_code)} "
              f"({answer.solver_status}, {answer.iterations} iterations, "
              f"{answer.solve_time:.2f} s)"
              + (f" - {answer.error_msg}" if answer.error_msg else ""))


def _demo_replays(nodes: _DemoNodes, collector, answers: dict, count: int,
                  reports: dict) -> bool:
    """Collect into ``reports`` the ``count`` replay reports of each plan with a
    trajectory; False when some did not arrive by the deadline."""
    complete = True
    for request_id, answer in answers.items():
        expected = count if answer.num_knots else 0
        nodes.wait_alive(lambda rid=request_id, n=expected: len(collector.wait(rid, n, 0.5)) >= n)
        got = collector.wait(request_id, expected, 0.0)
        reports[request_id] = got
        if len(got) < expected:
            print(f"  replays of {request_id}: only {len(got)} of {expected} "
                  f"arrived", file=sys.stderr)
            complete = False
    return complete


def _demo_summary(answers: dict, reports: dict, count: int, out: Path, status: int) -> int:
    """Print the table of final position errors, the MCAP files and the plot; the exit
    status (``status``, else EXIT_PLAN_ERROR when a plan has an error code)."""
    from erm_planner_msgs.msg import PlannedTrajectory

    from ..replay.engine import spread_summary
    from ..ros import conversions as conv

    print("\nFinal position error (final x - goal x, m) of the open-loop replays on "
          f"{count} terrains:")
    print(f"  {'method':<11} {'request':<17} {'plan':<16} {'n':>3} {'mean':>8} {'min':>8} "
          f"{'max':>8} {'spread':>7}")
    mcaps, rows = [], []
    for request_id, answer in answers.items():
        got = reports.get(request_id, [])
        s = spread_summary(got)
        plan = conv.answer_label(answer.error_code)
        if s.get("finite"):
            print(f"  {answer.request.method:<11} {request_id:<17} {plan:<16} {s['count']:>3} "
                  f"{s['mean']:>+8.3f} {s['min']:>+8.3f} {s['max']:>+8.3f} "
                  f"{s['spread']:>7.3f}")
        else:
            print(f"  {answer.request.method:<11} {request_id:<17} {plan:<16} {len(got):>3}   "
                  f"(no replay)")
        if answer.error_code != PlannedTrajectory.NONE:
            status = status or EXIT_PLAN_ERROR
        rows.append((f"{answer.request.method} ({request_id})", got))
        mcaps += sorted({r.mcap_path for r in got if r.mcap_path})
    if any(a.error_code != PlannedTrajectory.NONE for a in answers.values()):
        print("  (a plan with an error code other than NONE was replayed anyway: "
              "replay_failed_plans:=true)")
    print("\nMCAP files (Foxglove: open the file, 3D panel with fixed frame 'world'; "
          "`ros2 bag info FILE` on a ROS 2 install):")
    for path in mcaps:
        print(f"  {path}")
    plot = out / "demo_final_error.png"
    if _plot(plot, rows):
        print(f"plot: {plot}")
    return status


def _demo_command(args) -> int:
    from erm_planner_msgs.msg import PlannedTrajectory, PlanRequest

    from .client import PlanClient, ReplayCollector, RosSession, isolate_ros_environment

    requests = args.request or DEMO_REQUESTS
    messages = [message_from_yaml(PlanRequest, text) for text in requests]
    env = isolate_ros_environment(os.environ)
    out = Path(args.output_dir).resolve()
    print(f"erm-plan demo: ROS_DOMAIN_ID={env['ROS_DOMAIN_ID']} "
          f"ROS_AUTOMATIC_DISCOVERY_RANGE={env['ROS_AUTOMATIC_DISCOVERY_RANGE']}; "
          f"output in {out}")
    count = _replay_count()
    nodes = _DemoNodes(out, env, args.timeout)
    answers: dict[str, PlannedTrajectory] = {}
    reports: dict[str, list] = {}
    status = 0
    try:
        with RosSession("erm_plan_demo") as session:
            client = PlanClient(session.node)
            collector = ReplayCollector(session.node)
            nodes.wait_up(session, client)
            print(f"nodes up in {time.monotonic() - nodes.start:.1f} s; sending "
                  f"{len(messages)} requests on /erm_planner/goal")
            _demo_plans(nodes, client, requests, messages, args.timeout, answers)
            if not _demo_replays(nodes, collector, answers, count, reports):
                status = EXIT_TIMEOUT
    except (TimeoutError, RuntimeError) as exc:
        print(f"erm-plan demo: {exc}", file=sys.stderr)
        status = EXIT_TIMEOUT
    finally:
        codes = nodes.stop()
    print(f"nodes stopped with SIGINT (exit codes {codes}); logs in {nodes.logs}")
    if not answers:
        return status or EXIT_TIMEOUT
    return _demo_summary(answers, reports, count, out, status)


# ---------------------------------------------------------------------- launch
def _launch_command(args) -> int:
    """Both nodes as launch/erm_planner.launch.py starts them (same arguments), until
    Ctrl-C / SIGTERM or until one of them exits."""
    import signal

    from ..ros.params import package_config

    files = {}
    for name, given, default in (("planner", args.planner_params, "planner.yaml"),
                                 ("simulator", args.simulator_params, "simulator.yaml")):
        path = Path(given) if given else package_config(default)
        if not path.is_file():
            raise ValueError(f"--{name}-params: no such file {str(path)!r}")
        files[name] = str(path.resolve())
    out = Path(args.output_dir).resolve()
    logs = out / "logs"
    # Ctrl-C stops both even where SIGINT came ignored (a background job of a script,
    # nohup): Python then never installs its KeyboardInterrupt handler by itself
    previous_sigint = signal.signal(signal.SIGINT, signal.default_int_handler)
    procs = {
        "planner_node": start_node("planner_node", ["--params-file", files["planner"]],
                                   logs / "planner_node.log"),
        "simulator_node": start_node(
            "simulator_node", ["--params-file", files["simulator"], "-p",
                               f"output_dir:={out}", "-p", f"controller:={args.controller}"],
            logs / "simulator_node.log"),
    }
    print(f"erm-plan launch: planner_node ({files['planner']}) and simulator_node "
          f"({files['simulator']}, output_dir {out}, controller {args.controller}); logs "
          f"in {logs}; Ctrl-C stops both", flush=True)
    stop = {"signal": False}

    def on_signal(signum, frame):
        stop["signal"] = True

    previous = signal.signal(signal.SIGTERM, on_signal)
    try:
        while not stop["signal"] and all(p.poll() is None for p in procs.values()):
            time.sleep(0.2)
    except KeyboardInterrupt:       # Ctrl-C (the nodes may have taken it already)
        stop["signal"] = True
    finally:
        signal.signal(signal.SIGTERM, previous)
        signal.signal(signal.SIGINT, previous_sigint)
        early = [name for name, proc in procs.items() if proc.poll() is not None]
        codes = {name: stop_node(proc) for name, proc in procs.items()}
    print(f"erm-plan launch: nodes stopped (exit codes {codes})", flush=True)
    if early and not stop["signal"]:
        for name in early:
            print(f"{name} exited early (exit {codes[name]}):\n{_tail(logs / f'{name}.log')}",
                  file=sys.stderr)
        return 1
    return 0 if all(code == 0 for code in codes.values()) else 1
