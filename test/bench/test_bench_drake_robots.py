"""The Drake peer baseline's cart and hopper programs (bench/drake_export.py through
bench/drake_baseline.py) are erm_planner's NLPs.

Without Drake (here and in CI): how the exporter cuts an NLP, on the cart's real
reference and ERM stages: the cost's terms add up to f, the ERM's erf terms are the
non-quadratic ones, the row blocks cover g once, in order, within their variables.
With bench/.venv-drake (the optional Drake venv, `bash bench/setup-drake.sh`; skipped
where it does not exist, so CI never installs Drake): every stage of a tiny cart and
hopper reference and ERM, rebuilt in Drake's MathematicalProgram, gives the same g, f
and gradient of f as the CasADi NLP at its start point and at random points (relative
1e-9). No Drake solver runs."""

import json
import os
import subprocess
from pathlib import Path

import casadi as ca
import numpy as np
import pytest
from support.bench_scripts import load_bench_script

from erm_planner.planner import Planner, PlanRequest

ROOT = Path(__file__).resolve().parents[2]
DRAKE_PYTHON = ROOT / "bench" / ".venv-drake" / "bin" / "python"


drake_baseline = load_bench_script("drake_baseline")
drake_export = load_bench_script("drake_export")


@pytest.fixture(scope="module")
def cart_stages():
    """The cart's reference (feasible, optimal) and distance-ERM stages at 6 knots."""
    planner = Planner()
    with drake_baseline.recorded_stages() as records:
        reference = planner.plan(PlanRequest(model="cart", method="reference", knots=6))
        erm = planner.plan(PlanRequest(model="cart", method="erm", knots=6,
                                       height_sigma=0.01), warm_start=reference)
    assert reference.success and erm.success
    labels = [s.label for s in reference.stages] + [s.label for s in erm.stages]
    assert len(records) == len(labels) == 3
    return [drake_baseline.StageNLP(r, label) for r, label in zip(records, labels)]


@pytest.mark.heavy
def test_cost_terms_add_up_to_the_cost(cart_stages):
    rng = np.random.default_rng(1)
    for stage in cart_stages:
        terms = drake_export.cost_terms(stage.f)
        assert len(terms) > 1
        total = ca.Function("t", [stage.w], [stage.f, ca.sum1(ca.vertcat(*terms))])
        for x in stage.check_points(rng):
            f, f_terms = (float(v) for v in total(x))
            assert abs(f_terms - f) <= 1e-12 * (1 + abs(f))
        nonquadratic = [t for t in terms
                        if drake_export._depends_on(ca.hessian(t, stage.w)[0], stage.w)]
        erm = "erm" in stage.tr.handling.name
        # the reference's costs are quadratic; the distance ERM's erf terms are not
        assert bool(nonquadratic) == erm, stage.label


@pytest.mark.heavy
def test_row_blocks_cover_g_once_in_order(cart_stages):
    stage = cart_stages[-1]
    supports = drake_export._jacobian_rows(ca.jacobian(stage.g, stage.w))
    blocks = drake_export.row_blocks(supports, max_rows=8, max_support=20)
    rows = np.concatenate([r for r, _ in blocks])
    assert rows.tolist() == list(range(stage.g.shape[0]))
    for r, support in blocks:
        assert len(r) <= 8
        needed = set().union(*(set(supports[i].tolist()) for i in r))
        assert needed == set(support.tolist())
        # a block exceeds the variable limit only when one row alone does
        assert len(support) <= 20 or len(r) == 1


@pytest.mark.skipif(not DRAKE_PYTHON.exists(),
                    reason="bench/.venv-drake missing (bash bench/setup-drake.sh)")
def test_cart_and_hopper_drake_programs_equal_the_nlps(tmp_path):
    out = tmp_path / "drake.json"
    env = {k: v for k, v in os.environ.items()
           if k not in ("LD_LIBRARY_PATH", "_ROS_WHEELS_BOOTSTRAP_COMPLETE")}
    env["PYTHONPATH"] = str(ROOT)
    env["ERM_BENCH_DRAKE_REEXEC"] = "1"
    proc = subprocess.run([str(DRAKE_PYTHON), str(ROOT / "bench" / "drake_baseline.py"),
                           "--robots", "cart", "hopper", "--knots", "6", "--check-only",
                           "--output", str(out)],
                          capture_output=True, text=True, env=env, timeout=600)
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]
    data = json.loads(out.read_text())
    cases = {case["case"]: case for case in data["robots"]}
    assert sorted(cases) == ["cart ERM height_sigma 0.01", "cart reference",
                             "hopper ERM height_sigma 0.05, friction_sigma 0.01",
                             "hopper reference"]
    # the cart's two reference stages, the hopper's seven relaxations, and each ERM
    stages = {name: [s["stage"] for s in case["stages"]] for name, case in cases.items()}
    assert len(stages["cart reference"]) == 2
    assert len(stages["hopper reference"]) == 7
    assert len(stages["hopper ERM height_sigma 0.05, friction_sigma 0.01"]) == 3
    for case in cases.values():
        for stage in case["stages"]:
            check = stage["identical_check"]
            assert check["points"] == 4
            for key in ("max_rel_error_g", "max_rel_error_f", "max_rel_error_grad_f"):
                assert check[key] <= 1e-9, (case["case"], stage["stage"], check)
            nlp = stage["nlp"]
            # the trigonometric dynamics are Python-evaluated blocks, the rest exact
            assert nlp["nonlinear_constraint_blocks"] >= 1
            assert nlp["variables"] > 0 and nlp["constraint_rows"] > 0
    # the hopper's combined ERM has erf terms: costs evaluated piece by piece
    hopper_erm = next(c for n, c in cases.items() if n.startswith("hopper ERM"))
    assert all(s["nlp"]["nonlinear_cost_blocks"] >= 1 for s in hopper_erm["stages"])
