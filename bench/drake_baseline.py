"""Peer baseline: erm_planner against Drake + SNOPT and Drake + IPOPT on the identical NLP.

    make bench-drake                                   # sets up bench/.venv-drake once, then runs
    bash bench/setup-drake.sh              # only the set-up (pinned: requirements-drake.txt)
    .venv/bin/python bench/drake_baseline.py [--runs 5] [--output bench/results/drake.json]
    .venv/bin/python bench/drake_baseline.py --robots cart hopper [--knots 31] --output FILE

Drake is an optional *benchmark* dependency, never a runtime one. It lives in its own venv
(bench/.venv-drake, from bench/requirements-drake.txt), away from the ROS wheels of .venv.
Run with a Python that has no pydrake, this script re-executes itself with
bench/.venv-drake/bin/python when that venv exists, and otherwise prints a SKIP line and
exits 0. erm_planner itself is imported from this checkout in both cases; both venvs pin the
same casadi and numpy.

What "identical" means here. For each case (block reference; block ERM, friction sigma 0.1,
warm-started from the reference) the script takes erm_planner's own built NLP (the
transcription of the planner's stage, with the request's parameter vector p substituted) and
writes it into a Drake MathematicalProgram:

* the same decision vector w (same variables, same order) and the same bounds lbx/ubx
  (``Transcription.bounds``: fixed boundary states, lambda, gamma >= 0);
* every row of g, in the same order, with the same lbg/ubg. For the block every row is at
  most quadratic in w (the dynamics defects and the pair functions a are affine; the pair
  products a*b - s are quadratic), so each row is written *exactly* as a Drake linear or
  quadratic constraint: g_i(w) = c_i + b_i'w + 1/2 w'H_i w, with c_i, b_i, H_i read from
  CasADi (value, gradient and Hessian at w = 0). The product complementarity stays a product
  ``a*b <= s`` with a >= 0 and b >= 0 as bounds, exactly as erm_planner has it;
* the same cost: the quadratic running cost exactly (AddQuadraticCost), for a penalty
  handling (the block ERM's default, erm-friction-penalty) the penalty
  beta * penalty_ratio * sum a*b of its sliding pairs exactly (a, b affine: a quadratic,
  indefinite cost), plus, for the ERM,
  beta * sum_k E[min(gamma, F)^2] with F ~ N(mu lambda_N - lambda_T+ - lambda_T-,
  (sigma_mu lambda_N)^2), the same closed form and the same sigma floor as
  erm_planner.optimization.distributions.gaussian, in numpy with math.erf (pydrake has no
  erf; math.erf is the C library's, accurate to ~1 ulp, so no rational approximation is
  needed) and its exact analytic gradient, as one vectorized Drake cost;
* the same initial guess (Planner.initial_guess, packed and clipped to the bounds, as
  Planner.plan does; for the ERM, erm_planner's reference solution). For the block ERM
  erm_planner also starts from the reference's multipliers (the block scenario's
  ``erm.warm_start_multipliers``); Drake's Solve takes a primal initial guess only, so
  SNOPT and Drake's IPOPT start from the primal point (and Drake's IPOPT without
  ``warm_start_init_point``);
* the same tolerances where the solvers share them: IPOPT gets erm_planner's option set
  (tol, constr_viol_tol 1e-8, acceptable_iter 0, mu_strategy adaptive, MUMPS, and for the
  ERM the scenario's warm_start_solver options); SNOPT gets major feasibility and major
  optimality tolerances 1e-8.

Before timing, the script checks the reconstruction: g and f of the Drake program against
erm_planner's CasADi functions at the initial guess and at random points (relative error
<= 1e-9, else it stops). Each Drake solution is then re-scored with erm_planner's own
diagnostics (cost, max complementarity violation, max dynamics defect), so the objective
each solver reached is compared on one scale: a faster-but-worse optimum cannot pass as a
win.

Differences that remain, by the solvers' design: Drake's IPOPT interface provides no
second derivatives, so Drake + IPOPT runs with ``hessian_approximation=limited-memory``
(L-BFGS), while erm_planner gives IPOPT the exact Hessian; SNOPT is an SQP method with its
own quasi-Newton Hessian. Times are wall-clock seconds of one solve on a program built
beforehand (erm_planner: Planner.plan on its cached solver; Drake: Solver.Solve on the
built MathematicalProgram); the runs of the three solvers are interleaved, run by run, and
the ratio erm_planner / baseline is taken run by run, so load from other processes on the
machine hits all of them alike.

The cart and the hopper (``--robots cart hopper``). Their dynamics are trigonometric, so
their rows are not quadratic: bench/drake_export.py cuts each stage's NLP into local
pieces (blocks of rows, cost terms), writes the affine blocks and the quadratic cost
terms exactly and evaluates the others with CasADi Functions of their own variables, as
Drake costs and constraints (its docstring says how). erm_planner plans the robot's
reference (the cart: feasibility and optimal stages; the hopper: its seven relaxations
s = 10 .. 0) and one ERM from it (the cart's distance ERM at height_sigma 0.01 m; the
hopper's combined ERM at height_sigma 0.05 m, friction_sigma 0.01, three relaxations),
with every IPOPT solve recorded as it is made (the stage's transcription, parameters,
bounds and start point: ``recorded_stages``). Each stage's NLP is then checked in Drake
(g, f and grad f at the start and at three random points within the bounds, relative
error <= 1e-9, else the script stops) and solved by SNOPT from the same start point as
erm_planner's IPOPT had for that stage, with the authors' SNOPT settings
(``AUTHORS_SNOPT_OPTIONS``: tolerances 1e-6, the iteration limits and scaling of their
runs; erm_planner's IPOPT runs at 1e-8). A stage that erm_planner starts from the
previous stage's multipliers as well is marked (``start_with_multipliers``): Drake's
Solve takes a primal start only. Each solution is scored by erm_planner's measures on
the stage's NLP: cost, the largest constraint or bound violation, the strict
complementarity of the pairs the stage enforces (max of a*b, -a, -b, the relaxation s
not subtracted: at s > 0 it is s-sized by design) and the dynamics defect. SNOPT's
time contains the Python evaluation of the non-affine pieces, counted apart
(``python_evaluation_s``). One run per stage (minutes for the hopper), no repetition.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import re
import statistics
import subprocess
import sys
import tempfile
import time
from contextlib import contextmanager
from pathlib import Path

import numpy as np
from benchlib import load_average, machine_info, result_path, write_result

ROOT = Path(__file__).resolve().parent.parent
DRAKE_VENV_PYTHON = ROOT / "bench" / ".venv-drake" / "bin" / "python"
SETUP_HINT = "bash bench/setup-drake.sh   (or: make bench-drake)"



def _bench_module(name: str):
    """A sibling module of bench/ (bench is no package; this script is also loaded by path)."""
    import importlib.util
    spec = importlib.util.spec_from_file_location(f"bench_{name}",
                                                  Path(__file__).resolve().parent / f"{name}.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _erm_pairs(tr) -> tuple:
    """The pairs that the transcription's handling treats by expected residual."""
    from erm_planner.optimization.treatments.expected_residual import ExpectedResidual
    return tr.handling.pairs_with(ExpectedResidual)

def _reexec_in_drake_venv(argv) -> int | None:
    """Without pydrake here, run this script again with bench/.venv-drake's Python."""
    if os.environ.get("ERM_BENCH_DRAKE_REEXEC") or not DRAKE_VENV_PYTHON.exists():
        return None
    env = dict(os.environ)
    env["ERM_BENCH_DRAKE_REEXEC"] = "1"
    env["PYTHONPATH"] = str(ROOT) + (os.pathsep + env["PYTHONPATH"]
                                     if env.get("PYTHONPATH") else "")
    # The ROS wheels' bootstrapper of .venv puts .venv/lib first on LD_LIBRARY_PATH; libdrake
    # must not pick up ROS's copies of shared libraries from there.
    venv_lib = str(ROOT / ".venv" / "lib")
    paths = [p for p in env.get("LD_LIBRARY_PATH", "").split(os.pathsep)
             if p and not p.startswith(venv_lib)]
    if paths:
        env["LD_LIBRARY_PATH"] = os.pathsep.join(paths)
    else:
        env.pop("LD_LIBRARY_PATH", None)
    env.pop("_ROS_WHEELS_BOOTSTRAP_COMPLETE", None)
    return subprocess.call([str(DRAKE_VENV_PYTHON), str(Path(__file__).resolve()), *argv],
                           env=env)


try:
    import pydrake  # noqa: F401
    HAVE_DRAKE = True
except ImportError:
    HAVE_DRAKE = False


# ---------------------------------------------------------------------------- the NLP
class Case:
    """One erm_planner stage: its built solver, parameters, bounds and initial guess."""

    def __init__(self, planner, request, warm_start=None):
        from erm_planner.optimization.treatments import get_contact_handling
        from erm_planner.request import resolve_request
        from erm_planner.solve_plan import Start

        self.planner, self.request, self.warm_start = planner, request, warm_start
        req = resolve_request(request)
        self.req = req
        model = planner.model(req.model)
        start = Start.given(warm_start, req.knots) if warm_start is not None \
            else Start.cold()
        stages = req.plan.stages_for(start, req.method)
        if len(stages) != 1:
            raise SystemExit(f"drake_baseline: {request.model} {request.method} has "
                             f"{len(stages)} stages; only single-stage cases are mirrored")
        stage = stages[0]
        self.warm_stage = get_contact_handling(stage.handling).starts_from_plan
        options = stage.ipopt_options(have_multipliers=False)
        self.ipopt_options = {k: v for k, v in options.items()
                              if k not in ("print_level", "sb", "print_time")}
        cached = planner._solver(model, req, stage, options)
        tr = cached.transcription
        self.tr = tr
        self.p = planner._parameters(tr, req, stage)
        self.lbx, self.ubx = tr.bounds(req.initial_state, req.goal_state)
        if warm_start is not None:
            blocks = warm_start.iterate().blocks
        else:
            blocks = planner.initial_guess(model, req)
        self.w0 = np.clip(tr.variables.pack(blocks), self.lbx, self.ubx)
        self.label = f"{req.model} {req.method}" + (
            f" sigma_mu={req.friction_sigma:g}" if "friction" in _erm_pairs(tr) else "")

    # erm_planner's own evaluation of a point: cost, complementarity, dynamics
    def score(self, w) -> dict:
        import casadi as ca
        tr = self.tr
        f = float(ca.Function("f", [tr.nlp["x"], tr.nlp["p"]], [tr.nlp["f"]])(w, self.p))
        values = tr.diagnostic_values(w, self.p)
        from erm_planner.planner import complementarity_violation
        violation = complementarity_violation(values, tr.handling.enforced_pairs(),
                                              tr.handling.penalized_pairs())
        bound_violation = float(np.max(np.concatenate([self.lbx - w, w - self.ubx,
                                                       [0.0]])))
        return {"cost": f, "max_complementarity_violation": violation,
                "max_dynamics_residual": float(np.max(np.abs(values["defects"]))),
                "max_bound_violation": bound_violation}


def _quadratic_rows(tr, p):
    """Each row of g(w; p) as (c, b, H): g_i = c_i + b_i'w + 1/2 w'H_i w (exact if <= quadratic).

    H is None for rows whose Jacobian does not depend on w (affine rows).
    """
    import casadi as ca
    w, g = tr.nlp["x"], ca.substitute(tr.nlp["g"], tr.nlp["p"], ca.DM(p))
    ng, nw = g.shape[0], w.shape[0]
    jac = ca.jacobian(g, w)
    # which Jacobian nonzeros depend on w: their rows are the nonlinear rows
    jac_rows = np.asarray(jac.sparsity().get_triplet()[0], dtype=int)
    depends = ca.jacobian(ca.vertcat(*jac.nonzeros()), w).sparsity().get_triplet()[0]
    nonlinear = set(jac_rows[np.unique(np.asarray(depends, dtype=int))].tolist()) \
        if len(depends) else set()
    # g_i's Hessian: the Jacobian of row i of the Jacobian (constant for quadratic rows)
    zero = np.zeros(nw)
    c0, J0 = ca.Function("rows", [w], [g, jac])(zero)
    c0, J0 = np.asarray(c0).ravel(), ca.DM(J0)
    jac_rows_ = {}
    rows_, cols_ = J0.sparsity().get_triplet()
    values = np.asarray(J0.nonzeros())
    for r, c, v in zip(rows_, cols_, values):
        jac_rows_.setdefault(r, {})[c] = v
    out = []
    for i in range(ng):
        b = dict(jac_rows_.get(i, {}))
        H = None
        if i in nonlinear:
            Hi = ca.DM(ca.Function("row_hessian", [w], [ca.hessian(g[i], w)[0]])(zero))
            hr, hc = Hi.sparsity().get_triplet()
            H = {(r, c): v for r, c, v in zip(hr, hc, np.asarray(Hi.nonzeros()))}
        out.append((float(c0[i]), b, H))
    return out


def _running_cost_quadratic(tr, p_running):
    """The running cost (ERM weight 0) as 1/2 w'Qw + b'w + c, exactly (it is quadratic)."""
    import casadi as ca
    w = tr.nlp["x"]
    f = ca.substitute(tr.nlp["f"], tr.nlp["p"], ca.DM(p_running))
    H, grad = ca.hessian(f, w)
    fun = ca.Function("fq", [w], [f, grad, H])
    f0, b0, Q = fun(np.zeros(w.shape[0]))
    return float(f0), np.asarray(b0).ravel(), np.asarray(ca.DM(Q).full())


def _penalty_cost_quadratic(tr, p):
    """beta * penalty_ratio * sum a*b over the handling's penalized pairs (the exact
    penalty of treatments/penalty.py, the block ERM default's sliding pairs) as
    1/2 w'Qw + b'w + c, exactly: a and b are affine in w for the block. None when the
    handling penalizes no pair."""
    import casadi as ca
    pairs = tr.handling.penalized_pairs()
    if not pairs:
        return None
    w = tr.nlp["x"]
    values = dict(zip(tr.diagnostics.name_out(), tr.diagnostics(w, ca.DM(p))))
    P = tr.parameters.split(p)
    rho = float(P["erm_weight"]) * float(P["penalty_ratio"])
    f = rho * sum(ca.sum1(ca.sum2(values[f"a_{n}"] * values[f"b_{n}"])) for n in pairs)
    H, grad = ca.hessian(f, w)
    f0, b0, Q = ca.Function("pq", [w], [f, grad, H])(np.zeros(w.shape[0]))
    return float(f0), np.asarray(b0).ravel(), np.asarray(ca.DM(Q).full())


_SQRT2 = math.sqrt(2.0)
_INV_SQRT_2PI = 1.0 / math.sqrt(2.0 * math.pi)
_erf = np.vectorize(math.erf, otypes=[float])


def gaussian_erm_value_grad(z, m, sigma, floor):
    """E[min(z, F)^2], F ~ N(m, sigma^2), and d/dz, d/dm, d/dsigma (erm_planner's closed form).

    s = sqrt(sigma^2 + floor^2); E = z^2 (1 - Phi) + (m^2 + s^2) Phi - s (z + m) phi at
    x = (z - m)/s. Exact derivatives: dE/dz = 2 z (1 - Phi), dE/dm = 2 m Phi - 2 s phi,
    dE/ds = 2 s Phi - 2 z phi, ds/dsigma = sigma / s.
    """
    s = np.sqrt(sigma ** 2 + floor ** 2)
    x = (z - m) / s
    cdf = 0.5 * (1.0 + _erf(x / _SQRT2))
    pdf = _INV_SQRT_2PI * np.exp(-0.5 * x ** 2)
    value = z ** 2 * (1.0 - cdf) + (m ** 2 + s ** 2) * cdf - s * (z + m) * pdf
    dz = 2.0 * z * (1.0 - cdf)
    dm = 2.0 * m * cdf - 2.0 * s * pdf
    dsigma = (2.0 * s * cdf - 2.0 * z * pdf) * sigma / s
    return value, dz, dm, dsigma


class FrictionErmCost:
    """beta * sum_k E[min(gamma_k, F_k)^2] over the block's knots, for Drake (float or AutoDiff)."""

    def __init__(self, tr, p):
        from erm_planner.optimization.distributions.gaussian import SIGMA_FLOOR
        P = tr.parameters.split(p)
        self.mu, self.sigma_mu = float(P["friction_mean"]), float(P["friction_sigma"])
        self.beta, self.floor = float(P["erm_weight"]), SIGMA_FLOOR
        sl = tr.variables.slices
        n = sl["gamma"][0].stop - sl["gamma"][0].start
        self.n = n
        # the variables this cost reads, in the order [gamma, lam_N, lam_T+, lam_T-]
        self.index = np.concatenate([np.arange(sl[name][0].start, sl[name][0].stop)
                                     for name in ("gamma", "lambda_normal",
                                                  "lambda_tangent_pos", "lambda_tangent_neg")])

    def value_grad(self, y):
        n = self.n
        gamma, lam_n, lam_tp, lam_tm = y[:n], y[n:2 * n], y[2 * n:3 * n], y[3 * n:]
        m = self.mu * lam_n - lam_tp - lam_tm
        value, dz, dm, dsig = gaussian_erm_value_grad(gamma, m, self.sigma_mu * lam_n,
                                                      self.floor)
        grad = np.concatenate([dz, self.mu * dm + self.sigma_mu * dsig, -dm, -dm])
        return self.beta * float(np.sum(value)), self.beta * grad

    def __call__(self, y):
        from pydrake.autodiffutils import AutoDiffXd, ExtractGradient, ExtractValue
        if y.dtype == object:
            values = ExtractValue(y).ravel()
            dy = ExtractGradient(y)
            f, grad = self.value_grad(values)
            return AutoDiffXd(f, grad @ dy)
        return self.value_grad(np.asarray(y, dtype=float))[0]


class DrakeProgram:
    """The case's NLP in a Drake MathematicalProgram (see the module docstring)."""

    def __init__(self, case: Case):
        from pydrake.solvers import MathematicalProgram
        start = time.perf_counter()
        tr, p = case.tr, case.p
        prog = MathematicalProgram()
        w = prog.NewContinuousVariables(tr.variables.size, "w")
        self.prog, self.w = prog, w
        prog.AddBoundingBoxConstraint(case.lbx, case.ubx, w)
        self.constraints = []
        for (c, b, H), lo, hi in zip(_quadratic_rows(tr, p), tr.lbg, tr.ubg):
            support = sorted(set(b) | ({j for pair in H for j in pair} if H else set()))
            position = {j: k for k, j in enumerate(support)}
            bvec = np.array([b.get(j, 0.0) for j in support])
            lo_c, hi_c = lo - c, hi - c
            if H is None:
                binding = prog.AddLinearConstraint(bvec[None, :], [lo_c], [hi_c], w[support])
            else:
                from pydrake.solvers import QuadraticConstraint
                Hmat = np.zeros((len(support), len(support)))
                for (r, col), v in H.items():
                    Hmat[position[r], position[col]] = v
                binding = prog.AddQuadraticConstraint(
                    Hmat, bvec, lo_c, hi_c, w[support],
                    QuadraticConstraint.HessianType.kIndefinite)
            self.constraints.append((binding, c))
        P = tr.parameters.split(p)
        p_running = np.array(p, dtype=float)
        p_running[tr.parameters.slices["erm_weight"]] = 0.0
        f0, b0, Q = _running_cost_quadratic(tr, p_running)
        support = np.flatnonzero((b0 != 0) | (Q != 0).any(axis=0))
        prog.AddQuadraticCost(Q[np.ix_(support, support)], b0[support], f0, w[support],
                              is_convex=True)
        penalty = self.penalty = _penalty_cost_quadratic(tr, p)
        if penalty is not None:          # indefinite: a*b of two non-negative factors
            f0, b0, Q = penalty
            support = np.flatnonzero((b0 != 0) | (Q != 0).any(axis=0))
            prog.AddQuadraticCost(Q[np.ix_(support, support)], b0[support], f0, w[support],
                                  is_convex=False)
        self.erm = None
        if _erm_pairs(tr):
            if "normal" in _erm_pairs(tr) or float(P["erm_weight"]) == 0.0:
                raise SystemExit("drake_baseline: only the friction ERM (block) is mirrored")
            self.erm = FrictionErmCost(tr, p)
            prog.AddCost(self.erm, w[self.erm.index])
        self.build_time = time.perf_counter() - start

    def eval_g(self, x):
        return np.array([float(np.asarray(self.prog.EvalBinding(binding, x)).ravel()[0]) + c
                         for binding, c in self.constraints])

    def eval_f(self, x):
        return float(sum(np.asarray(self.prog.EvalBinding(b, x)).ravel()[0]
                         for b in self.prog.GetAllCosts()))


def check_identical(case: Case, dp: DrakeProgram, rng) -> dict:
    """g and f of the Drake program against erm_planner's CasADi functions."""
    import casadi as ca
    tr = case.tr
    gf = ca.Function("gf", [tr.nlp["x"], tr.nlp["p"]], [tr.nlp["g"], tr.nlp["f"]])
    worst_g = worst_f = 0.0
    points = [case.w0] + [case.w0 + rng.normal(scale=1.0, size=case.w0.size) * np.where(
        np.isfinite(case.lbx) & (case.lbx == case.ubx), 0.0, 1.0) for _ in range(3)]
    for x in points:
        if dp.erm is not None:   # keep lambda_N > 0 for a meaningful sigma_F
            x = x.copy()
            x[dp.erm.index] = np.abs(x[dp.erm.index])
        g_ref, f_ref = gf(x, case.p)
        g_ref, f_ref = np.asarray(g_ref).ravel(), float(f_ref)
        g_d, f_d = dp.eval_g(x), dp.eval_f(x)
        worst_g = max(worst_g, float(np.max(np.abs(g_d - g_ref) / (1.0 + np.abs(g_ref)))))
        worst_f = max(worst_f, abs(f_d - f_ref) / (1.0 + abs(f_ref)))
    if dp.erm is not None:   # the analytic ERM gradient against CasADi's
        x = np.abs(points[1])
        grad = ca.Function("gr", [tr.nlp["x"], tr.nlp["p"]],
                           [ca.gradient(tr.nlp["f"], tr.nlp["x"])])(x, case.p)
        grad = np.asarray(grad).ravel()
        p0 = np.array(case.p, dtype=float)
        p0[tr.parameters.slices["erm_weight"]] = 0.0
        grad0 = np.asarray(ca.Function("gr0", [tr.nlp["x"], tr.nlp["p"]],
                                       [ca.gradient(tr.nlp["f"], tr.nlp["x"])])(x, p0)).ravel()
        mine = np.zeros_like(grad)
        mine[dp.erm.index] = dp.erm.value_grad(x[dp.erm.index])[1]
        if dp.penalty is not None:       # the penalty's gradient Q x + b (beta in it too)
            mine += dp.penalty[2] @ x + dp.penalty[1]
        worst_f = max(worst_f, float(np.max(np.abs(grad0 + mine - grad)
                                            / (1.0 + np.abs(grad)))))
    if worst_g > 1e-9 or worst_f > 1e-9:
        raise SystemExit(f"drake_baseline: the Drake program differs from erm_planner's NLP "
                         f"(g rel. err. {worst_g:.2e}, f/grad rel. err. {worst_f:.2e})")
    return {"max_rel_error_g": worst_g, "max_rel_error_f": worst_f,
            "variables": int(case.w0.size), "constraints": len(dp.constraints)}


# ---------------------------------------------------------------------------- solvers
SNOPT_OPTIONS = {"Major feasibility tolerance": 1e-8, "Major optimality tolerance": 1e-8,
                 "Major iterations limit": 10000, "Iterations limit": 1000000,
                 "Superbasics limit": 5000}


def _solver_options(solver_id, options: dict, print_file: str | None = None):
    from pydrake.solvers import SolverOptions
    so = SolverOptions()
    for key, value in options.items():
        so.SetOption(solver_id, key, value)
    if print_file:
        if solver_id.name() == "SNOPT":
            so.SetOption(solver_id, "Print file", print_file)
        else:
            so.SetOption(solver_id, "output_file", print_file)
            so.SetOption(solver_id, "file_print_level", 5)
    return so


def ipopt_options_for(case: Case) -> dict:
    opts = {}
    for key, value in case.ipopt_options.items():
        if (key in ("hessian_approximation", "linear_solver", "warm_start_init_point")
                or key.startswith("mumps_")):
            # Drake provides no Hessian: its IPOPT runs limited-memory (L-BFGS); the
            # wheel's IPOPT is built with SPRAL only (linear_solver=mumps is refused); and
            # Drake's Solve takes a primal initial guess only, no multipliers to warm-start
            continue
        opts[key] = float(value) if isinstance(value, float) else value
    opts["print_level"] = 0
    return opts


def solve_drake(kind: str, case: Case, dp: DrakeProgram):
    """One timed Drake solve; the solver writes its print file (for the iteration count)."""
    from pydrake.solvers import IpoptSolver, SnoptSolver
    solver = SnoptSolver() if kind == "snopt" else IpoptSolver()
    options = SNOPT_OPTIONS if kind == "snopt" else ipopt_options_for(case)
    with tempfile.TemporaryDirectory() as tmp:
        path = os.path.join(tmp, "solver.out")
        so = _solver_options(solver.solver_id(), options, path)
        start = time.perf_counter()
        result = solver.Solve(dp.prog, case.w0, so)
        elapsed = time.perf_counter() - start
        try:
            text = Path(path).read_text(errors="replace")
        except OSError:
            text = ""
    pattern = (r"No\. of major iterations\s+(\d+)" if kind == "snopt"
               else r"Number of Iterations\.*:\s*(\d+)")
    found = re.findall(pattern, text)
    details = result.get_solver_details()
    status = (f"SNOPT info {details.info}" if kind == "snopt"
              else details.ConvertStatusToString())
    return elapsed, result, status, (int(found[-1]) if found else None)


# ---------------------------------------------------------------------------- cart, hopper
# The authors' SNOPT settings for the cart and the hopper (GTLIDAR/RobustContactERM, the
# "SNOPT Settings" of each run's report.txt, the same in examples/ContactDrivenCart/
# Revisions/Timed/Optimal/report.txt and examples/FootedHopper/PaperResults/
# Feasible_Slack_Duration/Duration3/Slack_0E+00/report.txt): tolerances 1e-6, at most
# 5000 major and 50000 minor iterations in all, SNOPT's scaling of the linear rows.
AUTHORS_SNOPT_OPTIONS = {"Major feasibility tolerance": 1e-6,
                         "Major optimality tolerance": 1e-6,
                         "Minor feasibility tolerance": 1e-6,
                         "Major iterations limit": 5000, "Iterations limit": 50000,
                         "Minor iterations limit": 500, "Superbasics limit": 1500,
                         "Scale option": 1, "Elastic weight": 1e4}


@contextmanager
def recorded_stages():
    """Every IPOPT solve that erm_planner makes inside the block, as it makes it: the
    stage's transcription, parameters, bounds, start point and outcome (CachedSolver.solve
    wrapped, its behaviour unchanged)."""
    from erm_planner.optimization.solver import CachedSolver
    records: list[dict] = []
    original = CachedSolver.solve

    def solve(self, w0, p, lbx, ubx, **kwargs):
        outcome = original(self, w0, p, lbx, ubx, **kwargs)
        records.append({"tr": self.transcription, "w0": np.array(w0, float),
                        "p": np.array(p, float), "lbx": np.array(lbx, float),
                        "ubx": np.array(ubx, float),
                        "multipliers": kwargs.get("lam_g0") is not None,
                        "outcome": outcome})
        return outcome

    CachedSolver.solve = solve          # type: ignore[method-assign]
    try:
        yield records
    finally:
        CachedSolver.solve = original   # type: ignore[method-assign]


class StageNLP:
    """One recorded stage's NLP with its parameters substituted: w, f(w), g(w), bounds."""

    def __init__(self, record: dict, label: str):
        import casadi as ca
        tr = record["tr"]
        self.tr, self.label = tr, label
        self.p, self.w0 = record["p"], record["w0"]
        self.lbx, self.ubx = record["lbx"], record["ubx"]
        self.lbg, self.ubg = np.asarray(tr.lbg, float), np.asarray(tr.ubg, float)
        p = ca.SX(ca.DM(self.p))
        self.w = tr.nlp["x"]
        self.f = ca.substitute(tr.nlp["f"], tr.nlp["p"], p)
        self.g = ca.substitute(tr.nlp["g"], tr.nlp["p"], p)
        self.fg = ca.Function("fg", [self.w], [self.f, self.g])
        self.outcome = record["outcome"]
        self.multipliers = record["multipliers"]

    def check_points(self, rng, count: int = 3) -> list:
        """The start point and random points around it within the bounds."""
        free = np.where(self.lbx == self.ubx, 0.0, 1.0)
        scale = 0.1 * (1.0 + np.abs(self.w0))
        return [self.w0] + [np.clip(self.w0 + free * scale * rng.normal(size=self.w0.size),
                                    self.lbx, self.ubx) for _ in range(count)]

    def score(self, x) -> dict:
        """erm_planner's measures of a point of this NLP: cost, the largest violation of
        its constraints and bounds, the strict complementarity of the pairs it enforces
        (a*b, -a, -b recomputed from the diagnostics: the relaxation s not subtracted),
        the largest dynamics defect."""
        from erm_planner.planner import complementarity_violation
        x = np.asarray(x, float)
        f, g = (np.asarray(v, float).ravel() for v in self.fg(x))
        values = self.tr.diagnostic_values(x, self.p)
        handling = self.tr.handling
        violation = float(np.max(np.concatenate([self.lbg - g, g - self.ubg,
                                                 self.lbx - x, x - self.ubx, [0.0]])))
        return {"cost": float(f[0]), "max_constraint_violation": violation,
                "strict_complementarity_violation": complementarity_violation(
                    values, handling.enforced_pairs(), handling.penalized_pairs()),
                "max_dynamics_residual": float(np.max(np.abs(values["defects"]),
                                                      initial=0.0))}


def _iterations_from_print_file(kind: str, text: str) -> dict:
    if kind == "snopt":
        major = re.findall(r"No\. of major iterations\s+(\d+)", text)
        minor = re.findall(r"No\. of iterations\s+(\d+)", text)
        return {"iterations": int(major[-1]) if major else None,
                "minor_iterations": int(minor[-1]) if minor else None}
    found = re.findall(r"Number of Iterations\.*:\s*(\d+)", text)
    return {"iterations": int(found[-1]) if found else None}


def solve_exported(kind: str, stage: StageNLP, exported, options: dict,
                   budget_s: float | None = None, start_point=None) -> dict:
    """One timed Drake solve of the stage from ``start_point`` (default erm_planner's start
    point of it), ended after ``budget_s`` seconds (then no solution is scored). Drake's
    SNOPT writes no iteration log to its print file, so SNOPT's effort is given as its
    evaluations of the NLP (each with its gradient), at least one per major iteration."""
    from pydrake.solvers import IpoptSolver, SnoptSolver
    solver = SnoptSolver() if kind == "snopt" else IpoptSolver()
    timer = exported.timer
    with tempfile.TemporaryDirectory() as tmp:
        path = os.path.join(tmp, "solver.out")
        so = _solver_options(solver.solver_id(), options, path)
        start = time.perf_counter()
        timer.update(calls=0, seconds=0.0, evaluations=0,
                     deadline=start + budget_s if budget_s else None)
        try:
            result = solver.Solve(exported.prog,
                                  stage.w0 if start_point is None else start_point, so)
        except RuntimeError as exc:
            if "TimeBudgetReached" not in str(exc) and "time budget" not in str(exc):
                raise
            result = None
        finally:
            timer["deadline"] = None
        elapsed = time.perf_counter() - start
        try:
            text = Path(path).read_text(errors="replace")
        except OSError:
            text = ""
    effort = {**_iterations_from_print_file(kind, text), "evaluations": timer["evaluations"],
              "solve_s": elapsed, "python_evaluation_s": timer["seconds"],
              "python_calls": timer["calls"]}
    if result is None:
        return {"status": f"stopped: time budget {budget_s:g} s reached", **effort,
                "cost": None, "max_constraint_violation": None,
                "strict_complementarity_violation": None, "max_dynamics_residual": None,
                "w": None}
    details = result.get_solver_details()
    status = (f"SNOPT info {details.info}" if kind == "snopt"
              else details.ConvertStatusToString())
    x = result.GetSolution(exported.z)
    return {"status": ("success" if result.is_success() else "failed") + f" ({status})",
            **effort, **stage.score(x), "w": x}


def robot_ipopt_options() -> dict:
    """Drake's IPOPT on a cart or hopper stage: erm_planner's tolerances; limited-memory
    Hessian and SPRAL, as Drake's IPOPT has them (see ipopt_options_for)."""
    from erm_planner.solve_plan import DEFAULT_SOLVER_OPTIONS
    keep = ("tol", "constr_viol_tol", "acceptable_iter", "max_iter", "mu_strategy")
    return {**{k: DEFAULT_SOLVER_OPTIONS[k] for k in keep}, "print_level": 0}


def run_planner_case(planner, name: str, request, kinds, warm_start=None,
                     snopt_options=None, ipopt_options=None, rng=None,
                     check_only: bool = False, budget_s: float | None = None,
                     chain: bool = False) -> tuple[dict, object]:
    """erm_planner plans ``request`` (every stage recorded), then each stage's NLP goes to
    Drake: checked against erm_planner's, then solved by each of ``kinds`` from the point
    erm_planner's IPOPT started that stage from; with ``chain``, every stage after the
    first from the Drake solver's own previous solution instead (clipped to the stage's
    bounds; erm_planner's start where that solve was stopped or the variables differ),
    as the authors' pipelines warm-start each stage from the previous one."""
    drake_export = _bench_module("drake_export")
    rng = np.random.default_rng(0) if rng is None else rng
    with recorded_stages() as records:
        result = planner.plan(request, warm_start=warm_start)
    if len(records) != len(result.stages):
        raise SystemExit(f"drake_baseline: {name}: {len(records)} solves recorded for "
                         f"{len(result.stages)} stages")
    stages = []
    previous: dict = {}        # the Drake solver's last solution (chain)
    for record, report in zip(records, result.stages):
        stage = StageNLP(record, report.label)
        exported = drake_export.ExportedProgram(stage.w, stage.f, stage.g, stage.lbg,
                                                stage.ubg, stage.lbx, stage.ubx)
        check = drake_export.check(exported, stage.w, stage.f, stage.g,
                                   stage.check_points(rng))
        worst = max(check["max_rel_error_g"], check["max_rel_error_f"],
                    check["max_rel_error_grad_f"])
        if worst > 1e-9:
            raise SystemExit(f"drake_baseline: {name}, stage {report.label}: the Drake "
                             f"program differs from erm_planner's NLP ({check})")
        entry = {"stage": report.label, "nlp": exported.describe(), "identical_check": check,
                 "start_with_multipliers": stage.multipliers, "solvers": {}}
        ours = stage.score(stage.outcome.w)
        entry["solvers"]["erm_planner"] = {
            "solver": "erm_planner (CasADi + IPOPT + MUMPS, exact Hessian)",
            "status": f"{report.outcome.value} ({report.solver_status})",
            "iterations": report.iterations, "solve_s": report.solve_time, **ours}
        if not check_only:
            for kind in kinds:
                options = snopt_options if kind == "snopt" else ipopt_options
                own = previous.get(kind)
                start_point = (np.clip(own, stage.lbx, stage.ubx)
                               if chain and own is not None and own.size == stage.w0.size
                               else None)
                out = solve_exported(kind, stage, exported, options, budget_s, start_point)
                out["start"] = ("erm_planner's start of the stage" if start_point is None
                                else f"{kind}'s previous stage")
                previous[kind] = out.pop("w")
                entry["solvers"][kind] = out
                print(f"  {report.label}: {kind} {out['status']}, {out['solve_s']:.1f} s",
                      flush=True)
        stages.append(entry)
        print_stage(name, entry)
    totals = {}
    for key in ("erm_planner", *([] if check_only else kinds)):
        rows = [s["solvers"][key] for s in stages]
        totals[key] = {"iterations": (sum(r["iterations"] for r in rows)
                                      if all(r["iterations"] is not None for r in rows)
                                      else None),
                       "solve_s": sum(r["solve_s"] for r in rows),
                       "final_stage": {k: rows[-1][k] for k in
                                       ("status", "cost", "max_constraint_violation",
                                        "strict_complementarity_violation")}}
        if key != "erm_planner":
            ours = stages[-1]["solvers"]["erm_planner"]["cost"]
            totals[key].update(
                evaluations=sum(r["evaluations"] for r in rows),
                python_evaluation_s=sum(r["python_evaluation_s"] for r in rows),
                erm_planner_time_over_this=totals["erm_planner"]["solve_s"]
                / totals[key]["solve_s"],
                stopped_by_budget=sum(r["cost"] is None for r in rows),
                final_cost_rel_diff_vs_erm_planner=(
                    None if rows[-1]["cost"] is None
                    else (rows[-1]["cost"] - ours) / max(1.0, abs(ours))))
    return {"case": name, "request": result.request.to_dict(), "knots": result.request.knots,
            "plan_status": result.status.value, "chain": chain, "stages": stages,
            "totals": totals}, result


def print_stage(name: str, entry: dict):
    nlp, check = entry["nlp"], entry["identical_check"]
    err = max(check["max_rel_error_g"], check["max_rel_error_f"], check["max_rel_error_grad_f"])
    print(f"\n== {name} / {entry['stage']}  (NLP {nlp['variables']} variables, "
          f"{nlp['constraint_rows']} rows; Drake = erm_planner NLP to {err:.1e} at "
          f"{check['points']} points)")
    print(f"{'solver':12s} {'status':34s} {'iter':>6s} {'s':>8s} {'cost':>16s} "
          f"{'constr.viol':>11s} {'compl.viol':>10s}")
    for key, r in entry["solvers"].items():
        it = (str(r["iterations"]) if r["iterations"] is not None
              else f"{r.get('evaluations', '-')}ev")
        if r["cost"] is None:
            print(f"{key:12s} {r['status'][:34]:34s} {it:>6s} {r['solve_s']:8.2f}")
            continue
        print(f"{key:12s} {r['status'][:34]:34s} {it:>6s} {r['solve_s']:8.2f} "
              f"{r['cost']:16.8g} {r['max_constraint_violation']:11.1e} "
              f"{r['strict_complementarity_violation']:10.1e}", flush=True)


ROBOT_CASES = {
    # robot: (ERM request fields); the ERM starts from the robot's reference plan
    "cart": {"method": "erm", "height_sigma": 0.01},
    "hopper": {"method": "erm", "height_sigma": 0.05, "friction_sigma": 0.01},
}


def run_robot(planner, robot: str, kinds, knots=None, snopt_options=None,
              ipopt_options=None, rng=None, check_only=False, cases=("reference", "erm"),
              budget_s=None, chain=False):
    from erm_planner.planner import PlanRequest
    entries = []
    ref_request = PlanRequest(model=robot, method="reference", knots=knots)
    entry, reference = run_planner_case(planner, f"{robot} reference", ref_request, kinds,
                                        snopt_options=snopt_options,
                                        ipopt_options=ipopt_options, rng=rng,
                                        check_only=check_only, budget_s=budget_s,
                                        chain=chain)
    if "reference" in cases:
        entries.append(entry)
    if "erm" in cases:
        if not reference.success:
            raise SystemExit(f"drake_baseline: erm_planner's {robot} reference failed: "
                             f"{reference.message}")
        fields = ROBOT_CASES[robot]
        erm_request = PlanRequest(model=robot, knots=knots, **fields)
        label = f"{robot} ERM " + ", ".join(f"{k} {v:g}" for k, v in fields.items()
                                              if k != "method")
        entry, _ = run_planner_case(planner, label, erm_request, kinds,
                                    warm_start=reference, snopt_options=snopt_options,
                                    ipopt_options=ipopt_options, rng=rng,
                                    check_only=check_only, budget_s=budget_s,
                                    chain=chain)
        entries.append(entry)
    return entries


# ---------------------------------------------------------------------------- the run
def run_case(case: Case, runs: int, rng, kinds=("snopt", "ipopt")) -> dict:
    dp = DrakeProgram(case)
    check = check_identical(case, dp, rng)
    planner = case.planner

    def plan():
        return planner.plan(case.request, warm_start=case.warm_start)

    first = plan()           # builds (or reuses) the cached solver; not timed
    times: dict = {"erm_planner": [], **{kind: [] for kind in kinds}}
    last = {}
    for _ in range(runs):    # interleaved: erm_planner, SNOPT, IPOPT, erm_planner, ...
        start = time.perf_counter()
        res = plan()
        times["erm_planner"].append(time.perf_counter() - start)
        last["erm_planner"] = res
        for kind in kinds:
            elapsed, result, status, iterations = solve_drake(kind, case, dp)
            times[kind].append(elapsed)
            last[kind] = (result, status, iterations)
    res = last["erm_planner"]
    rows = {"erm_planner": {
        "solver": "erm_planner (CasADi + IPOPT, exact Hessian)", "status": res.status,
        "iterations": res.iterations, "objective_reported": res.cost,
        **case.score(case.tr.variables.pack(_result_blocks(res))),
    }}
    names = {"snopt": "Drake + SNOPT", "ipopt": "Drake + IPOPT (L-BFGS, SPRAL)"}
    for kind in kinds:
        name = names[kind]
        result, status, iterations = last[kind]
        x = result.GetSolution(dp.w)
        rows[kind] = {"solver": name,
                      "status": ("success" if result.is_success() else "failed") + f" ({status})",
                      "iterations": iterations,
                      "objective_reported": float(result.get_optimal_cost()), **case.score(x)}
    for key, row in rows.items():
        row["times_s"] = times[key]
        row["median_s"] = statistics.median(times[key])
        row["min_s"], row["max_s"] = min(times[key]), max(times[key])
    for kind in kinds:
        ratios = [a / b for a, b in zip(times["erm_planner"], times[kind])]
        rows[kind]["erm_planner_over_this"] = {
            "median": statistics.median(ratios), "min": min(ratios), "max": max(ratios),
            "speedup_median": statistics.median(1.0 / r for r in ratios)}
        rows[kind]["objective_rel_diff_vs_erm_planner"] = (
            (rows[kind]["cost"] - rows["erm_planner"]["cost"])
            / max(1.0, abs(rows["erm_planner"]["cost"])))
    return {"case": case.label, "runs": runs, "identical_check": check,
            "drake_build_s": dp.build_time, "erm_planner_first_call_s": first.solve_time,
            "solvers": rows}


def _result_blocks(result):
    return result.iterate().blocks


def print_case(entry: dict):
    check = entry["identical_check"]
    print(f"\n== {entry['case']}  ({entry['runs']} interleaved runs; NLP: "
          f"{entry['identical_check']['variables']} variables, "
          f"{entry['identical_check']['constraints']} constraints; Drake program = "
          f"erm_planner NLP to {max(check['max_rel_error_g'], check['max_rel_error_f']):.1e})")
    print(f"{'solver':42s} {'status':28s} {'iter':>5s} {'median s':>9s} {'[min, max]':>17s} "
          f"{'objective':>14s} {'compl.viol':>10s} {'dyn.res':>8s}  erm_planner time / this")
    for key in entry["solvers"]:
        r = entry["solvers"][key]
        ratio = ""
        if "erm_planner_over_this" in r:
            q = r["erm_planner_over_this"]
            ratio = (f"{q['median']:.3f} [{q['min']:.3f}, {q['max']:.3f}]  "
                     f"(x{q['speedup_median']:.1f} faster; objective "
                     f"{r['objective_rel_diff_vs_erm_planner']:+.2e} rel.)")
        it = "-" if r["iterations"] is None else str(r["iterations"])
        print(f"{r['solver']:42s} {r['status'][:28]:28s} {it:>5s} {r['median_s']:9.3f} "
              f"[{r['min_s']:7.3f}, {r['max_s']:7.3f}] {r['cost']:14.6f} "
              f"{r['max_complementarity_violation']:10.1e} "
              f"{r['max_dynamics_residual']:8.1e}  {ratio}")


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=5,
                        help="interleaved timed runs of the block reference")
    parser.add_argument("--erm-runs", type=int, default=1,
                        help="interleaved timed runs of the block ERM (Drake + SNOPT takes "
                             "minutes there)")
    parser.add_argument("--erm-planner-options", default="{}",
                        help="JSON IPOPT options for erm_planner's requests (to compare a "
                             "candidate option set with the same baselines); Drake's IPOPT "
                             "gets the same ones except MUMPS options (it has SPRAL only)")
    parser.add_argument("--cases", nargs="+", default=["reference", "erm"],
                        choices=["reference", "erm"])
    parser.add_argument("--sigma", type=float, default=0.1, help="block ERM friction sigma")
    parser.add_argument("--solvers", nargs="+", default=["snopt", "ipopt"],
                        choices=["snopt", "ipopt"],
                        help="the Drake solvers to run (Drake's IPOPT takes ~6 min on the ERM)")
    parser.add_argument("--robots", nargs="+", default=["block"],
                        choices=["block", "cart", "hopper"],
                        help="block: the block's quadratic NLP (--runs, --erm-runs, "
                             "--sigma); cart, hopper: each stage of the reference and of one "
                             "ERM (cart height_sigma 0.01 m, hopper combined, height_sigma "
                             "0.05 m), one run, the authors' SNOPT settings")
    parser.add_argument("--robot-solvers", nargs="+", default=["snopt"],
                        choices=["snopt", "ipopt"],
                        help="the Drake solvers for the cart and hopper stages (Drake's "
                             "IPOPT has no exact Hessian: L-BFGS)")
    parser.add_argument("--stage-budget", type=float, default=600.0,
                        help="cart and hopper: seconds a Drake solve of one stage may take "
                             "(then it is stopped and reported so, unscored; 0: no limit)")
    parser.add_argument("--chain", action="store_true",
                        help="cart and hopper: each Drake stage after a case's first starts "
                             "from that solver's own previous solution (default: from "
                             "erm_planner's start of the stage)")
    parser.add_argument("--knots", type=int, default=None,
                        help="cart and hopper knots (default: the scenario's, 101)")
    parser.add_argument("--check-only", action="store_true",
                        help="cart and hopper: build and check each stage's Drake program "
                             "against erm_planner's NLP, solve nothing with Drake")
    parser.add_argument("--output", default=str(result_path("drake.json")))
    args = parser.parse_args(argv)
    if not HAVE_DRAKE:
        rc = _reexec_in_drake_venv(argv)
        if rc is not None:
            return rc
        print(f"SKIP drake_baseline: pydrake is not installed (optional benchmark dependency); "
              f"set it up with: {SETUP_HINT}")
        return 0
    from importlib.metadata import version

    import casadi

    from erm_planner.planner import Planner
    drake_version = version("drake")

    rng = np.random.default_rng(0)
    machine = machine_info()
    print(f"machine: {machine['cpus']} CPUs, {machine['cpu_model']}; drake "
          f"{drake_version}, casadi {casadi.__version__}")
    planner = Planner()
    options = json.loads(args.erm_planner_options)
    if options:
        print(f"erm_planner solver options: {options}")
    robots = []
    for robot in (r for r in args.robots if r != "block"):
        robots += run_robot(planner, robot, args.robot_solvers, knots=args.knots,
                            snopt_options=AUTHORS_SNOPT_OPTIONS,
                            ipopt_options=robot_ipopt_options(), rng=rng,
                            check_only=args.check_only, cases=args.cases,
                            budget_s=args.stage_budget, chain=args.chain)
    entries = []
    if "block" in args.robots:
        entries = run_block(planner, args, options, rng)
    machine["loadavg_end"] = load_average()
    write_result(args.output, {"machine": machine, "drake": drake_version,
                               "casadi": casadi.__version__,
                               "snopt_options": SNOPT_OPTIONS, "erm_planner_options": options,
                               "cases": entries,
                               "robot_snopt_options": AUTHORS_SNOPT_OPTIONS, "robots": robots})
    return 0


def run_block(planner, args, options, rng) -> list:
    from erm_planner.planner import PlanRequest
    ref_request = PlanRequest(model="block", method="reference", solver_options=options)
    reference = planner.plan(ref_request)
    if not reference.success:
        raise SystemExit("drake_baseline: erm_planner's block reference failed: "
                         f"{reference.message}")
    entries = []
    if "reference" in args.cases:
        entries.append(run_case(Case(planner, ref_request), args.runs, rng, args.solvers))
        print_case(entries[-1])
    if "erm" in args.cases:
        erm_request = PlanRequest(model="block", method="erm", friction_sigma=args.sigma,
                                  solver_options=options)
        entries.append(run_case(Case(planner, erm_request, warm_start=reference),
                                args.erm_runs, rng, args.solvers))
        print_case(entries[-1])
    return entries


if __name__ == "__main__":
    sys.exit(main())
