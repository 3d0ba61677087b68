#!/usr/bin/env python
"""The figures of docs/reliability.md: run the robustness tests, count, measure the GIL.

    .venv/bin/python scripts/reliability_figures.py                 # print the figures
    .venv/bin/python scripts/reliability_figures.py --write docs/reliability.md

1. Runs the robustness tests (``ROBUSTNESS_TESTS``: hostile input, overload, worker
   faults, recording crash safety, the NLP at extremes, the broker; slow ones included) with
   $ERM_RELIABILITY_FIGURES pointing at a JSON file the tests add their counts to
   (cases tried, requests sent and answered, crashes and kills survived, ...).
2. Measures whether CasADi releases the GIL during an IPOPT solve: a Python thread
   counts while a block ERM solve (101 knots) runs in another thread; for contrast,
   while the main thread sleeps (GIL free) and while it sorts 3 M floats (a C call
   that holds the GIL). The longest pause of the counting thread tells.
3. Prints a Markdown block; ``--write FILE`` puts it between the
   ``<!-- figures:begin -->`` and ``<!-- figures:end -->`` lines of FILE.

Timings depend on the machine and its load (they are reported, never asserted).
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import random
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
BEGIN, END = "<!-- figures:begin -->", "<!-- figures:end -->"


def gil_probe(solve_seconds: float = 3.0) -> list[dict]:
    import casadi

    from erm_planner.planner import Planner, PlanRequest

    planner = Planner()

    def erm(limit):
        return PlanRequest(knots=101, method="erm", friction_sigma=0.1, max_solve_time=limit)

    planner.plan(erm(0.3))                      # build the NLPs first
    data = [random.random() for _ in range(3_000_000)]
    cases = [
        ("main thread sleeps (GIL free)", lambda: time.sleep(solve_seconds)),
        ("main thread sorts 3 M floats (C call holding the GIL)",
         lambda: [sorted(data) for _ in range(2)]),
        (f"main thread solves (IPOPT via CasADi {casadi.__version__}, block ERM 101 knots)",
         lambda: planner.plan(erm(solve_seconds))),
    ]
    rows = []
    for label, work in cases:
        stop, res = threading.Event(), {}

        def count(stop=stop, res=res):
            n, last, gap, cpu0 = 0, time.perf_counter(), 0.0, time.thread_time()
            while not stop.is_set():
                n += 1
                now = time.perf_counter()
                gap = max(gap, now - last)
                last = now
            res.update(n=n, gap=gap, cpu=time.thread_time() - cpu0)

        thread = threading.Thread(target=count)
        thread.start()
        t0 = time.perf_counter()
        work()
        wall = time.perf_counter() - t0
        stop.set()
        thread.join()
        rows.append({"case": label, "wall_s": wall, "counter_cpu_share": res["cpu"] / wall,
                     "longest_pause_ms": res["gap"] * 1e3})
    return rows


# the tests that add their counts to $ERM_RELIABILITY_FIGURES (support/figures.py)
ROBUSTNESS_TESTS = ("test/ros/test_hostile_input.py", "test/ros/test_overload.py",
                    "test/ros/test_worker_faults.py", "test/ros/test_recording_crash_safety.py",
                    "test/optimization/test_nlp_stays_finite.py", "test/service/test_broker.py")


def run_tests(figures: Path, extra: list[str]) -> tuple[int, float, str]:
    env = dict(os.environ, ERM_RELIABILITY_FIGURES=str(figures))
    env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    env.setdefault("ROS_DOMAIN_ID", str(random.SystemRandom().randint(1, 101)))
    tests = list(ROBUSTNESS_TESTS)
    t0 = time.monotonic()
    done = subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider",
                           *tests, *extra], cwd=ROOT, env=env, capture_output=True, text=True)
    summary = [line for line in done.stdout.splitlines() if " passed" in line
               or " failed" in line or " error" in line]
    return done.returncode, time.monotonic() - t0, (summary[-1] if summary else
                                                    done.stdout[-2000:] + done.stderr[-2000:])


def markdown(fig: dict, gil: list[dict], rc: int, seconds: float, outcome: str) -> str:
    g = fig.get
    lines = [f"Produced by `.venv/bin/python scripts/reliability_figures.py --write "
             f"docs/reliability.md` "
             f"({platform.machine()}, {os.cpu_count()} cores; the machine was shared, so "
             f"timings are indicative). Test run: `{outcome}` in {seconds:.0f} s "
             f"(exit {rc}).", ""]
    lines += ["| what | figure |", "|---|---|"]
    inputs = [g(f"input_{via}", {}) for via in ("topic", "service", "action")]
    if all(inputs):
        cases = inputs[0]["cases"]
        sent = sum(i["requests_sent"] for i in inputs)
        answered = sum(i["answered"] for i in inputs)
        lines.append(f"| hostile-request corpus | {cases} cases x 3 channels (topic, service, "
                     f"action): {sent} requests sent, {answered} answered, each with its "
                     f"expected error code |")
        codes = {}
        for i in inputs:
            for k, v in i["codes"].items():
                codes[k] = codes.get(k, 0) + v
        lines.append("| answers by code (corpus) | " + ", ".join(
            f"{k} {v}" for k, v in sorted(codes.items(), key=lambda kv: -kv[1])) + " |")
    o = g("overload")
    if o:
        lines.append(f"| overload | {o['goal_messages']} goal messages + {o['service_calls']} "
                     f"concurrent service calls during a long solve (queue_depth "
                     f"{o['queue_depth']}): {o['requests_sent']} requests, {o['answered']} "
                     f"answered, {o['answers_on_topic']} answers on ~/trajectory, "
                     f"{o['answered_twice']} answered twice; codes "
                     + ", ".join(f"{k} {v}" for k, v in o["codes"].items()) + " |")
    c = g("cancel")
    if c:
        lines.append(f"| action cancel | solve stopped {c['iterations_after_cancel']} IPOPT "
                     f"iterations after the node passed the cancel on "
                     f"({c['iterations_after_cancel_seen_by_client']} after the client's "
                     f"last feedback) |")
    k = g("crashes")
    if k:
        lines.append(f"| worker crashes survived | {k['worker_crashes_survived']} "
                     f"({', '.join(k['crash_kinds'])}), + {k['python_errors_survived']} "
                     f"Python error in the planner; each crashed request SOLVER_FAILED, the "
                     f"queued one and all later ones solved |")
    s = g("stuck")
    if s:
        lines.append(f"| stuck workers killed | {s['stuck_workers_killed']} (one after a cancel, "
                     f"one after its max_solve_time), both requests answered, next solved |")
    n = g("nan")
    if n:
        lines.append(f"| NaN solves refused | {n['nan_solves_refused']} (NaN met by IPOPT; NaN in "
                     f"a 'converged' result): NUMERICAL_ERROR, no trajectory, no "
                     f"JointTrajectory |")
    orphan = g("orphans")
    if orphan:
        lines.append(f"| planner_node SIGKILLed mid-solve | {orphan['node_sigkills']}: its "
                     f"worker exited by itself ({orphan['orphaned_workers_left']} left) |")
    m = g("mcap_sigkill")
    if m:
        lines.append(f"| simulator_node SIGKILLed mid-recording | {m['kills_survived_total']}: "
                     f"{m['messages_recovered']} messages ({m['replays_recovered']} whole "
                     f"replays) read back with mcap's StreamReader, gap-free; torn tail "
                     f"{m['torn_tail_bytes']} bytes (chunk size {m['chunk_size']}) |")
    i = g("mcap_sigint")
    if i:
        lines.append(f"| simulator_node SIGINTed mid-recording | {i['sigint_finalized_total']}: "
                     f"exit 0, file finalized (summary, indexes, status interrupted) with "
                     f"{i['replays_in_file']} replays, {i['messages']} messages |")
    d = g("mcap_output_dir")
    if d:
        lines.append(f"| unwritable / full output_dir | replays published anyway "
                     f"({d['unwritable_dir_replays_published']} / "
                     f"{d['full_disk_replays_published']} reports, mcap_path empty), error "
                     f"on the log and ~/status; recording resumes when there is room |")
    num = g("numerics")
    if num:
        pts = sum(v for key, v in num.items() if key.startswith("nlp_points_"))
        combos = sum(1 for key in num if key.startswith("nlp_points_"))
        lines.append(f"| NLP finite at extremes | {pts} (point, parameter) pairs over {combos} "
                     f"model/ERM-handling combinations: objective, gradient, constraints, "
                     f"Jacobian, Lagrangian Hessian all finite; ERM function grid "
                     f"{num.get('erm_grid_points', 0)} points to second derivatives |")
    lines += ["", "GIL during a solve (a Python thread counting while the main thread works):",
              "", "| main thread | wall (s) | counter's CPU share | counter's longest pause "
                  "(ms) |", "|---|---|---|---|"]
    for row in gil:
        lines.append(f"| {row['case']} | {row['wall_s']:.2f} | {row['counter_cpu_share']:.2f} "
                     f"| {row['longest_pause_ms']:.1f} |")
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--write", metavar="FILE", help="update the figures block of FILE")
    parser.add_argument("--no-tests", action="store_true", help="only the GIL probe")
    parser.add_argument("pytest_args", nargs="*", help="extra pytest arguments")
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        figures = Path(tmp) / "figures.json"
        rc, seconds, outcome = (0, 0.0, "skipped") if args.no_tests else \
            run_tests(figures, args.pytest_args)
        fig = json.loads(figures.read_text()) if figures.exists() else {}
    gil = gil_probe()
    text = markdown(fig, gil, rc, seconds, outcome)
    print(text)
    if args.write:
        path = Path(args.write)
        doc = path.read_text()
        if BEGIN not in doc or END not in doc:
            print(f"{path}: no {BEGIN} ... {END} block", file=sys.stderr)
            return 2
        head, rest = doc.split(BEGIN, 1)
        _, tail = rest.split(END, 1)
        path.write_text(f"{head}{BEGIN}\n{text}{END}{tail}")
        print(f"wrote {path}")
    return rc


if __name__ == "__main__":
    sys.exit(main())
