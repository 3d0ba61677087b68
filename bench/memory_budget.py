"""The solver worker's resident memory through many problem shapes under a small budget.

    .venv/bin/python bench/memory_budget.py --label after --output bench/results/memory-budget.json
    PYTHONPATH=<a checkout of the earlier code> .venv/bin/python bench/memory_budget.py \
        --label before --output bench/results/memory-budget.json

The sequence of the test ``ros/test_worker_memory.py::test_many_shapes_...``: 150 block
reference shapes (knots 10..159), after the hundredth three hopper references (knots
11, 16, 21, each ended by ``max_solve_time 3``), one request at a time, solved by the
planner node's worker process (:class:`erm_planner.service.solver_worker.ProcessSolver`,
forkserver, as the node runs it) with ``--budget-mb`` as the node's ``solver_cache_mb``.
After each answer the worker's RSS is read here from ``/proc/<pid>/statm`` (never the
cache's own count), beside the cache's count and, where the code reports them, the
worker's measured baseline and recycles. The run is stored under ``--label`` in the
output JSON (other labels in it are kept), so the same script measures the code before
and after a change (run it with the earlier checkout first on PYTHONPATH). Nothing
here is asserted by a test.
"""

from __future__ import annotations

import argparse
import inspect
import json
import os
import subprocess
import sys
import time
from pathlib import Path

from benchlib import machine_info, result_path

from erm_planner.request import PlanRequest, resolve_request
from erm_planner.service.solver_worker import ProcessSolver

PAGE = os.sysconf("SC_PAGE_SIZE")


def rss_bytes(pid: int) -> int:
    with open(f"/proc/{pid}/statm") as f:
        return int(f.read().split()[1]) * PAGE


def sequence(first: int, last: int, hoppers: list[int], hoppers_after: int) -> list[dict]:
    blocks = [dict(model="block", method="reference", knots=k) for k in range(first, last + 1)]
    hops = [dict(model="hopper", method="reference", knots=k, max_solve_time=3.0)
            for k in hoppers]
    return blocks[:hoppers_after] + hops + blocks[hoppers_after:]


def code_revision() -> str:
    import erm_planner

    root = Path(erm_planner.__file__).resolve().parents[1]
    try:
        return subprocess.run(["git", "-C", str(root), "rev-parse", "--short", "HEAD"],
                              capture_output=True, text=True, check=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return f"(no git: {root})"


def dumps(data: dict) -> str:
    """``data`` as indented JSON with each timeline row on one line."""
    rows = {label: run.get("timeline", []) for label, run in data.items()}
    shown = {label: {**run, "timeline": f"@{label}@"} for label, run in data.items()}
    text = json.dumps(shown, indent=1)
    for label, timeline in rows.items():
        lines = ",\n   ".join(json.dumps(r) for r in timeline)
        text = text.replace(f'"@{label}@"', f"[\n   {lines}\n  ]")
    return text


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--label", required=True, help="key of this run in the output JSON")
    ap.add_argument("--output", default=str(result_path("memory-budget.json")))
    ap.add_argument("--budget-mb", type=float, default=60.0)
    ap.add_argument("--first", type=int, default=10)
    ap.add_argument("--last", type=int, default=159)
    ap.add_argument("--hoppers", type=int, nargs="*", default=[11, 16, 21])
    ap.add_argument("--hoppers-after", type=int, default=100)
    args = ap.parse_args(argv)

    budget = int(args.budget_mb * 1e6)
    kwargs: dict = {"cache_bytes": budget}
    measured_rule = "memory_budget" in inspect.signature(ProcessSolver).parameters
    if measured_rule:
        kwargs["memory_budget"] = budget
    logs: list[str] = []
    solver = ProcessSolver("forkserver", log=lambda level, text: logs.append(text), **kwargs)
    solver.start()
    start_rss = rss_bytes(solver.pid)
    rows = []
    t0 = time.monotonic()
    requests = sequence(args.first, args.last, args.hoppers, args.hoppers_after)
    try:
        for n, fields in enumerate(requests, 1):
            answer = solver.solve(resolve_request(PlanRequest(**fields)))
            status = solver.status()
            outcome = answer.result.status if answer.result is not None else \
                str(answer.error[0].value)
            memory = status.get("memory") or {}
            rows.append({"n": n, "model": fields["model"], "knots": fields["knots"],
                         "outcome": outcome, "pid": status["pid"],
                         "rss_mb": round(rss_bytes(status["pid"]) / 1e6, 1),
                         "cache_entries": status["cache"].get("entries"),
                         "cache_counted_mb": round(status["cache"].get("bytes", 0) / 1e6, 1),
                         "worker_baseline_mb": round(memory["baseline_bytes"] / 1e6, 1)
                         if memory.get("baseline_bytes") else None,
                         "recycles": status.get("recycles"),
                         "seconds": round(time.monotonic() - t0, 1)})
            r = rows[-1]
            print(f"{n:4d} {fields['model']:6s} {fields['knots']:4d} {outcome:16s} "
                  f"rss {r['rss_mb']:7.1f} MB  cache {r['cache_entries']} entries "
                  f"{r['cache_counted_mb']:6.1f} MB  recycles {r['recycles']}", flush=True)
    finally:
        solver.close()
    rss = [r["rss_mb"] for r in rows]
    base = round(start_rss / 1e6, 1)
    run = {"code": code_revision(), "measured_rule": measured_rule,
           "budget_mb": args.budget_mb, "requests": len(rows),
           "seconds": round(time.monotonic() - t0, 1),
           "worker_rss_at_start_mb": base, "peak_rss_mb": max(rss), "final_rss_mb": rss[-1],
           "peak_above_start_mb": round(max(rss) - base, 1),
           "answers_above_start_plus_budget": sum(x > base + args.budget_mb for x in rss),
           "outcomes": {o: sum(r["outcome"] == o for r in rows)
                        for o in sorted({r["outcome"] for r in rows})},
           "recycles": rows[-1]["recycles"],
           "log_recycled": sum("recycled" in line for line in logs),
           "host": machine_info(),
           "timeline": rows}
    out = Path(args.output)
    data = json.loads(out.read_text()) if out.exists() else {}
    data[args.label] = run
    out.write_text(dumps(data) + "\n")
    print(json.dumps({k: v for k, v in run.items() if k != "timeline"}, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
