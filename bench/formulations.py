"""Formulation benchmark: every robot's shipped default against the paper's complementarity form.

    make bench-formulations                                       # block, cart, hopper
    .venv/bin/python bench/formulations.py --models block --runs 3 \
        --output bench/results/formulations-block.json
    .venv/bin/python bench/formulations.py --models cart hopper --max-sigmas 2 --skip-replay

One run reports, per robot and method, the scenario's default (whatever config/<robot>.yaml
ships now: its ERM formulation, handlings, solver options, pipelines) against the paper's
form, interleaved run by run so that load from other processes hits both alike:

* methods, read from the scenario and the robot's study defaults (nothing here names a
  robot's configuration): the reference; the ERM at every sigma of the scenario's
  ``erm.sigma_sweep`` on the robot's study sigma field (friction for the block, distance
  for the cart, combined for the hopper: the study's ``erm_scenario_fields`` add the
  scenario's fixed friction sigma), warm-started from that form's reference; the worst
  case; the robust LCP (``--robust-lcp-models``, default the block);
* the paper's form: ``formulation: complementarity`` for the ERM (every deterministic pair a
  constraint); for the other methods the strict counterpart of the default's handling
  when that is a penalty handling. A default that is the paper's form already (the same
  resolved request but for its ``formulation`` field) is solved once (the row says "same");
* per form: IPOPT iterations (all stages), the median time of ``Planner.plan`` over
  ``--runs`` solves after an untimed one that builds the solvers (so: on built solvers,
  the planner's own overhead included), the cost,
  the largest complementarity violation the planner recomputes, and the replay spread
  (range of the final position error of open-loop replays on the robot's study
  perturbations: the block's ten frictions 0.3-0.7, the cart's and hopper's five height
  offsets +-5 cm; ``--skip-replay`` leaves it out); the time ratio default / paper;
* Drake + SNOPT on the identical block NLP (bench/drake_baseline.py, run as a subprocess
  in the same run: it interleaves erm_planner and SNOPT run by run and scores both with
  erm_planner's diagnostics) for the block reference and one block ERM (``--drake-sigma``),
  when bench/.venv-drake exists (``bash bench/setup-drake.sh``); otherwise it says SKIP;
* a family of varied block ERM requests (goals 2/5/8 m, frictions 0.3/0.7, sigmas
  0.03/0.3, 51 and 201 knots), each warm-started from its own reference, counting how often
  the default lands at a lower, the same or a higher cost than the paper's form (relative
  difference 1e-6), or fails.

The cart and hopper rows take minutes (``--models``, ``--max-sigmas``, ``--runs``,
``--skip-replay``, ``--skip-family``, ``--skip-drake``). No timing here is asserted by a test.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from benchlib import load_average, machine_info, result_path, write_result

from erm_planner.optimization.treatments import get_contact_handling
from erm_planner.planner import Planner, PlanRequest
from erm_planner.request import resolve_request
from erm_planner.robots import get_robot
from erm_planner.scenario import load_scenario
from erm_planner.simulation.simulator import replay_many
from erm_planner.simulation.terrain import Terrain, terrain_set

ROOT = Path(__file__).resolve().parent.parent
MODELS = ("block", "cart", "hopper")
FORMS = ("default", "complementarity")
FAMILY = ([{"goal_state": [gx, 0.5, 0.0, 0.0], "friction_mean": mu, "friction_sigma": s}
           for gx in (2.0, 5.0, 8.0) for mu in (0.3, 0.7) for s in (0.03, 0.3)]
          + [{"knots": n, "friction_sigma": s} for n in (51, 201) for s in (0.03, 0.1)])
# the block's targets (seconds; a benchmark shows them, no test asserts them)
BLOCK_TARGETS = {"reference_s": 0.03, "erm_s": 0.2, "sweep_s": 1.5, "drake_speedup": 20.0,
                 "erm_stage_iterations": 200, "sweep_iterations": 1000}


def _subsample(values: list, count: int) -> list:
    """``count`` of ``values`` evenly spread, ends included (all when count is 0)."""
    if not count or count >= len(values):
        return list(values)
    index = np.unique(np.round(np.linspace(0, len(values) - 1, count)).astype(int))
    return [values[i] for i in index]


def cases_for(model: str, max_sigmas: int, robust_lcp: bool) -> list[tuple[str, str, dict]]:
    """(label, method, request fields) of every row of ``model``, from its scenario."""
    scenario = load_scenario(model)
    study = get_robot(model).study
    extra = {name: getattr(scenario.erm, name) for name in study.erm_scenario_fields
             if getattr(scenario.erm, name, None) is not None}
    cases = [("reference", "reference", {})]
    for sigma in _subsample(list(scenario.erm.sigma_sweep), max_sigmas):
        fields = {study.sigma_field: float(sigma), **extra}
        cases.append((f"erm {study.sigma_field}={sigma:g}", "erm", fields))
    cases.append(("worst case", "worst-case", {}))
    if robust_lcp:
        cases.append(("robust LCP", "worst-case", {"contact_handling": "robust-lcp"}))
    return cases


def paper_request(model: str, method: str, fields: dict) -> PlanRequest | None:
    """The paper's (complementarity) form of a request, or None when the default is it."""
    if method == "erm":
        paper = PlanRequest(model=model, method=method, formulation="complementarity", **fields)
        # the scenario's default may be the paper's form already (its handlings and
        # stages the same): then it is solved once
        mine = resolve_request(PlanRequest(model=model, method=method, **fields)).to_dict()
        theirs = resolve_request(paper).to_dict()
        mine.pop("formulation"), theirs.pop("formulation")
        return None if mine == theirs else paper
    resolved = resolve_request(PlanRequest(model=model, method=method, **fields))
    strict = get_contact_handling(resolved.contact_handling).strict_counterpart
    if fields.get("contact_handling") or not strict:
        return None
    return PlanRequest(model=model, method=method, **{**fields, "contact_handling": strict})


def perturbed_terrains(model: str, plan) -> list[Terrain]:
    """The robot's study perturbations around the plan's nominal terrain."""
    study = get_robot(model).study
    nominal = Terrain(plan.request.friction_mean, plan.request.height_mean)
    return terrain_set(nominal, study.frictions, study.height_offsets)


def replay_spread(model: str, plan) -> float | None:
    if not plan.success:
        return None
    errors = [r.final_position_error for r in replay_many(plan, perturbed_terrains(model, plan))]
    return float(np.ptp(errors))


def _entry(result, times: list[float], spread) -> dict:
    return {"handling": result.request.contact_handling, "status": str(result.status),
            "stages": [s.label for s in result.stages],
            "iterations": result.iterations,
            "stage_iterations": [s.iterations for s in result.stages],
            "median_s": statistics.median(times),
            "times_s": times, "cost": result.cost,
            "max_complementarity_violation": result.max_complementarity_violation,
            "replay_range_m": spread}


def bench_model(model: str, runs: int, max_sigmas: int, robust_lcp: bool,
                skip_replay: bool) -> list[dict]:
    planners = {form: Planner() for form in FORMS}
    cases = cases_for(model, max_sigmas, robust_lcp)
    ref_paper = paper_request(model, "reference", {})
    references = {"default": planners["default"].plan(PlanRequest(model=model))}
    # the paper's form of the reference: the same request (and plan) unless the default's
    # reference handling is a penalty one
    references["complementarity"] = (planners["complementarity"].plan(ref_paper)
                                     if ref_paper is not None else references["default"])
    rows = []
    for label, method, fields in cases:
        requests = {"default": PlanRequest(model=model, method=method, **fields),
                    "complementarity": paper_request(model, method, fields)}
        forms = [f for f in FORMS if requests[f] is not None]
        times: dict = {form: [] for form in forms}
        results: dict = {}
        for form in forms:       # untimed: builds each form's solvers (the references did)
            if method != "reference":
                planners[form].plan(requests[form],
                                    warm_start=references[form] if method == "erm" else None)
        for _ in range(runs):
            for form in forms:
                warm = references[form] if method == "erm" else None
                start = time.perf_counter()
                results[form] = planners[form].plan(requests[form], warm_start=warm)
                times[form].append(time.perf_counter() - start)
        row = {"model": model, "case": label, "method": method, "fields": fields,
               "same_formulation": len(forms) == 1}
        for form in forms:
            spread = None if skip_replay else replay_spread(model, results[form])
            row[form] = _entry(results[form], times[form], spread)
        if len(forms) == 2:
            d, c = row["default"], row["complementarity"]
            row["time_ratio"] = d["median_s"] / c["median_s"]
            row["cost_rel_diff"] = d["cost"] / c["cost"] - 1 if c["cost"] else None
        rows.append(row)
        print_row(row)
    return rows


def print_row(row: dict) -> None:
    d = row["default"]
    spread = "" if d["replay_range_m"] is None else f" range {d['replay_range_m']:.3f} m"
    text = (f"{row['model']:6s} {row['case']:24s} default {d['handling']:>22s} "
            f"it {d['iterations']:5d} {d['median_s']:7.3f} s cost {d['cost']:.8g} "
            f"compl {d['max_complementarity_violation']:.0e}{spread} {d['status']}")
    if row["same_formulation"]:
        print(text + " | paper's form: the same request", flush=True)
        return
    c = row["complementarity"]
    spread = "" if c["replay_range_m"] is None else f" range {c['replay_range_m']:.3f} m"
    print(text + f" | paper {c['handling']:>13s} it {c['iterations']:5d} "
          f"{c['median_s']:7.3f} s{spread} {c['status']} | time x{row['time_ratio']:.2f} "
          f"cost {row['cost_rel_diff']:+.1e}", flush=True)


def bench_family() -> dict:
    planner = Planner()
    counts = {"lower": 0, "same": 0, "higher": 0, "failed": 0}
    iterations = {form: 0 for form in FORMS}
    rows = []
    for fields in FAMILY:
        ref_fields = {k: v for k, v in fields.items() if k != "friction_sigma"}
        ref = planner.plan(PlanRequest(model="block", **ref_fields))
        out = {}
        for form in FORMS:
            extra = {} if form == "default" else {"formulation": form}
            out[form] = planner.plan(PlanRequest(model="block", method="erm", **fields, **extra),
                                     warm_start=ref)
            iterations[form] += out[form].iterations
        d, c = out["default"], out["complementarity"]
        if not (d.success and c.success):
            counts["failed"] += 1
            kind = "failed"
        else:
            rel = d.cost / c.cost - 1
            kind = "lower" if rel < -1e-6 else "higher" if rel > 1e-6 else "same"
            counts[kind] += 1
        rows.append({"fields": fields, "kind": kind, "reference_iterations": ref.iterations,
                     **{form: {"status": str(out[form].status), "cost": out[form].cost,
                               "iterations": out[form].iterations} for form in FORMS}})
        print(f"family {json.dumps(fields):70s} default it {d.iterations:5d} "
              f"cost {d.cost:.8g} | complementarity it {c.iterations:5d} "
              f"cost {c.cost:.8g} -> {kind}", flush=True)
    print(f"family of {len(FAMILY)} block ERM requests: {counts}; IPOPT iterations "
          f"default {iterations['default']}, complementarity {iterations['complementarity']}")
    return {"counts": counts, "iterations": iterations, "rows": rows}


def run_drake(runs: int, sigma: float) -> dict:
    """bench/drake_baseline.py as a subprocess (it re-executes itself in bench/.venv-drake,
    or prints SKIP): the block reference (``runs`` interleaved runs) and the block ERM at
    ``sigma`` (one run: SNOPT takes minutes there)."""
    with tempfile.TemporaryDirectory() as tmp:
        out = os.path.join(tmp, "drake.json")
        cmd = [sys.executable, str(ROOT / "bench" / "drake_baseline.py"), "--runs", str(runs),
               "--erm-runs", "1", "--sigma", repr(sigma), "--solvers", "snopt",
               "--output", out]
        proc = subprocess.run(cmd, capture_output=True, text=True)
        print(proc.stdout.rstrip(), flush=True)
        if proc.returncode != 0:
            print(proc.stderr.rstrip()[-2000:], flush=True)
            return {"status": f"failed (exit {proc.returncode})"}
        if not os.path.exists(out):
            return {"status": "skipped", "message": proc.stdout.strip()}
        with open(out) as f:
            data = json.load(f)
    summary = []
    for case in data["cases"]:
        snopt = case["solvers"]["snopt"]
        summary.append({"case": case["case"],
                        "erm_planner_median_s": case["solvers"]["erm_planner"]["median_s"],
                        "snopt_median_s": snopt["median_s"],
                        "speedup_vs_snopt": snopt["erm_planner_over_this"]["speedup_median"],
                        "snopt_objective_rel_diff": snopt["objective_rel_diff_vs_erm_planner"],
                        "snopt_status": snopt["status"]})
    return {"status": "ran", "summary": summary, "baseline": data}


def block_targets(rows: list[dict], drake: dict | None) -> list[str]:
    lines = []
    blk = [r for r in rows if r["model"] == "block"]
    ref = next((r for r in blk if r["method"] == "reference"), None)
    erm = [r for r in blk if r["method"] == "erm"]
    t = BLOCK_TARGETS

    def verdict(value, target, smaller=True):
        ok = value <= target if smaller else value >= target
        return "met" if ok else (f"MISSED x{value / target:.2f}" if smaller
                                 else f"MISSED ({value:.1f} < {target:g})")

    if ref:
        s = ref["default"]["median_s"]
        lines.append(f"block reference {s:.4f} s (target {t['reference_s']} s): "
                     f"{verdict(s, t['reference_s'])}")
    if erm:
        worst = max(erm, key=lambda r: r["default"]["median_s"])
        slowest = worst["default"]["median_s"]
        lines.append(f"block ERM slowest {worst['case']} {slowest:.3f} s "
                     f"(target {t['erm_s']} s each): {verdict(slowest, t['erm_s'])}; "
                     f"over {t['erm_s']} s: "
                     + (", ".join(f"{r['case']} {r['default']['median_s']:.3f}"
                                  for r in erm if r["default"]["median_s"] > t["erm_s"])
                        or "none"))
        secs = sum(r["default"]["median_s"] for r in erm)
        its = sum(r["default"]["iterations"] for r in erm)
        stage = max(max(r["default"]["stage_iterations"]) for r in erm)
        lines.append(f"block sweep {secs:.3f} s (target {t['sweep_s']} s): "
                     f"{verdict(secs, t['sweep_s'])}; {its} iterations (target "
                     f"{t['sweep_iterations']}): {verdict(its, t['sweep_iterations'])}; largest "
                     f"stage {stage} (target {t['erm_stage_iterations']}): "
                     f"{verdict(stage, t['erm_stage_iterations'])}")
    if drake and drake.get("status") == "ran":
        for entry in drake["summary"]:
            lines.append(f"Drake + SNOPT, {entry['case']}: x{entry['speedup_vs_snopt']:.1f} "
                         f"(target x{t['drake_speedup']:g}): "
                         f"{verdict(entry['speedup_vs_snopt'], t['drake_speedup'], False)}")
    return lines


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--models", nargs="+", default=list(MODELS), choices=list(MODELS))
    parser.add_argument("--runs", type=int, default=3, help="timed runs per row (block)")
    parser.add_argument("--slow-runs", type=int, default=1,
                        help="timed runs per row (cart, hopper)")
    parser.add_argument("--max-sigmas", type=int, default=0,
                        help="at most this many sigmas of each sweep, evenly spread (0: all)")
    parser.add_argument("--robust-lcp-models", nargs="*", default=["block"])
    parser.add_argument("--skip-replay", action="store_true")
    parser.add_argument("--skip-family", action="store_true")
    parser.add_argument("--skip-drake", action="store_true")
    parser.add_argument("--drake-runs", type=int, default=3)
    parser.add_argument("--drake-sigma", type=float, default=0.1)
    parser.add_argument("--output", default=str(result_path("formulations.json")))
    args = parser.parse_args(argv)
    machine = machine_info()
    print(f"load average {machine.get('loadavg_start')}", flush=True)
    out: dict = {"machine": machine, "args": vars(args), "rows": []}
    drake = None
    for model in args.models:
        runs = args.runs if model == "block" else args.slow_runs
        out["rows"] += bench_model(model, runs, args.max_sigmas,
                                   model in args.robust_lcp_models, args.skip_replay)
        if model == "block" and not args.skip_drake:
            drake = out["drake"] = run_drake(args.drake_runs, args.drake_sigma)
    for model in args.models:
        erm = [r for r in out["rows"] if r["model"] == model and r["method"] == "erm"]
        for form in FORMS:
            done = [r for r in erm if form in r]
            if done:
                print(f"{model} ERM sweep ({len(done)} sigmas), {form}: "
                      f"{sum(r[form]['iterations'] for r in done)} iterations, "
                      f"{sum(r[form]['median_s'] for r in done):.2f} s (largest stage "
                      f"{max(max(r[form]['stage_iterations']) for r in done)})")
    if "block" in args.models:
        out["block_targets"] = block_targets(out["rows"], drake)
        print("\n".join(out["block_targets"]))
        if not args.skip_family:
            out["family"] = bench_family()
    machine["loadavg_end"] = load_average()
    print(f"load average {machine['loadavg_end']}")
    write_result(args.output, out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
