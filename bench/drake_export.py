"""Any erm_planner NLP (one stage: CasADi SX, parameters substituted) as a Drake
MathematicalProgram, term by term, for the Drake + SNOPT peer baseline of the cart and
the hopper (bench/drake_baseline.py).

The block's rows are at most quadratic and are written as Drake linear and quadratic
constraints (drake_baseline.DrakeProgram). The cart's and the hopper's dynamics are
trigonometric, so here the NLP is cut into the local pieces a hand-written Drake
transcription has too (the authors' own Drake code, pycito, adds one constraint per
knot and evaluates it in Python):

* the decision vector w and its bounds lbx/ubx as they are (same variables, same order);
* the rows of g, in order, cut into consecutive blocks of at most ``MAX_BLOCK_ROWS``
  rows whose variables (the Jacobian's sparsity) number at most ``MAX_BLOCK_SUPPORT``
  (a knot's defect rows, its complementarity rows, ...). A block whose Jacobian does not
  depend on w is a Drake LinearConstraint (c + A w, A and c read from CasADi: exact); any
  other block is a Drake constraint evaluated by a CasADi Function of the block's own
  variables, with its exact Jacobian;
* the cost f cut at its top-level sums (constant factors pushed down) into terms: every
  term whose Hessian does not depend on w goes into one Drake QuadraticCost (exact: the
  running cost, the proximal term, the relaxation costs); the others (the ERM's erf terms)
  are grouped by their variables into Drake costs evaluated like the nonlinear blocks.

So the Drake program evaluates the same functions as erm_planner's NLP, piece by piece;
``check`` compares g and f (and the cost gradient) at given points against the CasADi
functions of the whole NLP, before any solve. Every Python-evaluated piece counts its
calls and the time spent in them (``callback_calls``, ``callback_seconds``), so a solve
time can be told apart from the Python evaluation overhead it contains.

Importing this module needs casadi and numpy only; building a program needs pydrake.
"""

from __future__ import annotations

import time

import casadi as ca
import numpy as np

MAX_BLOCK_ROWS = 64
MAX_BLOCK_SUPPORT = 96


def _jacobian_rows(jac: ca.SX) -> list[np.ndarray]:
    """The columns (variables) of each row of a sparse Jacobian."""
    rows, cols = jac.sparsity().get_triplet()
    out: list[list[int]] = [[] for _ in range(jac.shape[0])]
    for r, c in zip(rows, cols):
        out[r].append(c)
    return [np.unique(np.asarray(c, dtype=int)) for c in out]


def row_blocks(supports: list[np.ndarray], max_rows: int = MAX_BLOCK_ROWS,
               max_support: int = MAX_BLOCK_SUPPORT) -> list[tuple[np.ndarray, np.ndarray]]:
    """Consecutive rows grouped into (rows, variables) blocks: a block is closed when one
    more row would exceed ``max_rows`` rows or ``max_support`` variables."""
    blocks = []
    rows: list[int] = []
    support: set[int] = set()
    for i, s in enumerate(supports):
        merged = support | set(s.tolist())
        if rows and (len(rows) >= max_rows or len(merged) > max_support):
            blocks.append((np.asarray(rows), np.asarray(sorted(support), dtype=int)))
            rows, merged = [], set(s.tolist())
        rows.append(i)
        support = merged
    if rows:
        blocks.append((np.asarray(rows), np.asarray(sorted(support), dtype=int)))
    return blocks


def _depends_on(expr: ca.SX, w: ca.SX) -> bool:
    return bool(ca.depends_on(expr, w)) if expr.nnz() else False


def cost_terms(f: ca.SX) -> list[ca.SX]:
    """f split at its top-level sums: f = sum of the returned scalar terms (a constant
    factor of a sum is pushed into its terms, a difference's right side negated)."""
    terms: list[ca.SX] = []
    stack: list[tuple[ca.SX, float]] = [(f, 1.0)]
    while stack:
        e, factor = stack.pop()
        if e.is_constant():
            terms.append(ca.SX(factor * float(e)))
            continue
        op = e.op() if not e.is_symbolic() else -1
        if op == ca.OP_ADD:
            stack.extend([(e.dep(0), factor), (e.dep(1), factor)])
        elif op == ca.OP_SUB:
            stack.extend([(e.dep(0), factor), (e.dep(1), -factor)])
        elif op == ca.OP_NEG:
            stack.append((e.dep(0), -factor))
        elif op == ca.OP_MUL and e.dep(0).is_constant():
            stack.append((e.dep(1), factor * float(e.dep(0))))
        elif op == ca.OP_MUL and e.dep(1).is_constant():
            stack.append((e.dep(0), factor * float(e.dep(1))))
        else:
            terms.append(factor * e if factor != 1.0 else e)
    return terms


def _chain(jac: np.ndarray, dy: np.ndarray) -> np.ndarray:
    """jac @ dy. Drake's solvers seed a binding's variables with the identity, so that
    case is jac itself; otherwise a plain product that calls no threaded BLAS (on a loaded
    machine OpenBLAS's threads made this small product cost milliseconds)."""
    n = jac.shape[1]
    if dy.shape == (n, n) and np.count_nonzero(dy) == n and np.all(np.diagonal(dy) == 1.0):
        return jac
    return np.einsum("ij,jk->ik", jac, dy)


class TimeBudgetReached(RuntimeError):
    """Raised from inside a solve (by an evaluation) once its time budget is spent."""


class CasadiPiece:
    """A piece of the NLP, y -> value (and d value / d y), for Drake: it is given floats
    or AutoDiffXd; counts its calls and the time spent in them, and ends the solve
    (TimeBudgetReached) once ``timer['deadline']`` (time.perf_counter) is past. The
    first piece of a program also counts the program's evaluations (``counts``)."""

    def __init__(self, expr: ca.SX, y: ca.SX, scalar: bool, timer: dict,
                 counts: bool = False):
        self.function = ca.Function("piece", [y], [expr, ca.jacobian(expr, y)])
        self.value_only = ca.Function("piece_value", [y], [expr])
        self.scalar, self.timer, self.counts = scalar, timer, counts

    def __call__(self, y):
        start = time.perf_counter()
        deadline = self.timer.get("deadline")
        if deadline is not None and start > deadline:
            raise TimeBudgetReached("the solve's time budget is spent")
        if self.counts:
            self.timer["evaluations"] += 1
        if y.dtype == object:
            from pydrake.autodiffutils import AutoDiffXd, ExtractGradient, ExtractValue
            from pydrake.autodiffutils import InitializeAutoDiff
            values = ExtractValue(y).ravel()
            dy = ExtractGradient(y)
            value, jac = self.function(values)
            value = np.asarray(value, dtype=float).ravel()
            grad = _chain(np.asarray(ca.DM(jac).full()), dy)
            out = (AutoDiffXd(float(value[0]), grad[0]) if self.scalar
                   else InitializeAutoDiff(value, grad).ravel())
        else:
            value = np.asarray(self.value_only(np.asarray(y, dtype=float)),
                               dtype=float).ravel()
            out = float(value[0]) if self.scalar else value
        self.timer["calls"] += 1
        self.timer["seconds"] += time.perf_counter() - start
        return out


def _quadratic(expr: ca.SX, w: ca.SX):
    """expr = c + b'w + 1/2 w'Qw, exactly (expr's Hessian must be constant)."""
    H, grad = ca.hessian(expr, w)
    c, b, Q = ca.Function("q", [w], [expr, grad, H])(np.zeros(w.shape[0]))
    return float(c), np.asarray(b).ravel(), np.asarray(ca.DM(Q).full())


class ExportedProgram:
    """One stage's NLP, f(w) and lbg <= g(w) <= ubg with lbx <= w <= ubx, in Drake."""

    def __init__(self, w: ca.SX, f: ca.SX, g: ca.SX, lbg, ubg, lbx, ubx,
                 max_rows: int = MAX_BLOCK_ROWS, max_support: int = MAX_BLOCK_SUPPORT):
        from pydrake.solvers import MathematicalProgram
        start = time.perf_counter()
        # calls and seconds of every Python-evaluated piece; evaluations of the program
        # (counted by its first piece); a solve's deadline (None: none)
        self.timer: dict = {"calls": 0, "seconds": 0.0, "evaluations": 0, "deadline": None}
        nw = w.shape[0]
        self.nw = nw
        prog = MathematicalProgram()
        z = prog.NewContinuousVariables(nw, "w")
        self.prog, self.z = prog, z
        prog.AddBoundingBoxConstraint(np.asarray(lbx, float), np.asarray(ubx, float), z)
        lbg, ubg = np.asarray(lbg, float), np.asarray(ubg, float)
        # (binding, rows of g, offset): a linear block is A w in [lbg - c, ubg - c], so its
        # value is g - c (offset c); a nonlinear block evaluates g itself (offset 0)
        self.constraints: list = []
        self.linear_blocks = self.nonlinear_blocks = 0
        jac = ca.jacobian(g, w)
        for rows, support in row_blocks(_jacobian_rows(jac), max_rows, max_support):
            g_block = g[rows.tolist()]
            y = w[support.tolist()]
            jac_block = ca.jacobian(g_block, w)
            if not _depends_on(jac_block, w):
                c, A = ca.Function("lin", [w], [g_block, jac_block])(np.zeros(nw))
                c = np.asarray(c, float).ravel()
                A = np.asarray(ca.DM(A).full())[:, support]
                binding = prog.AddLinearConstraint(A, lbg[rows] - c, ubg[rows] - c,
                                                   z[support])
                self.linear_blocks += 1
                offset = c
            else:
                piece = CasadiPiece(g_block, y, False, self.timer,
                                    counts=not self.nonlinear_blocks)
                binding = prog.AddConstraint(piece, lbg[rows], ubg[rows], z[support],
                                             description=f"g[{rows[0]}:{rows[-1] + 1}]")
                self.nonlinear_blocks += 1
                offset = np.zeros(len(rows))
            self.constraints.append((binding, rows, offset))
        self.ng = g.shape[0]
        # the cost: its quadratic terms in one exact QuadraticCost, the rest by variables
        quadratic: ca.SX = ca.SX(0)
        others: list[ca.SX] = []
        for term in cost_terms(f):
            if not _depends_on(ca.hessian(term, w)[0], w):
                quadratic += term
            else:
                others.append(term)
        c, b, Q = _quadratic(quadratic, w)
        used = np.flatnonzero((b != 0) | (Q != 0).any(axis=0))
        if not used.size:           # a constant cost still needs one variable to hold c
            used = np.array([0])
        self.quadratic_cost = prog.AddQuadraticCost(Q[np.ix_(used, used)], b[used], c,
                                                    z[used], is_convex=False)
        self.nonlinear_costs = 0
        if others:
            term_support = [np.unique(np.asarray(ca.jacobian(t, w).sparsity().get_col(),
                                                 dtype=int)) for t in others]
            for rows, support in row_blocks(term_support, max_rows, max_support):
                expr = ca.sum1(ca.vertcat(*[others[i] for i in rows]))
                piece = CasadiPiece(expr, w[support.tolist()], True, self.timer,
                                    counts=not (self.nonlinear_blocks or self.nonlinear_costs))
                prog.AddCost(piece, z[support], description="nonlinear cost terms")
                self.nonlinear_costs += 1
        self.build_time = time.perf_counter() - start

    def eval_g(self, x) -> np.ndarray:
        out = np.empty(self.ng)
        for binding, rows, offset in self.constraints:
            out[rows] = np.asarray(self.prog.EvalBinding(binding, x), float).ravel() + offset
        return out

    def eval_f(self, x) -> float:
        return float(sum(np.asarray(self.prog.EvalBinding(b, x), float).ravel()[0]
                         for b in self.prog.GetAllCosts()))

    def eval_grad_f(self, x) -> np.ndarray:
        from pydrake.autodiffutils import ExtractGradient
        from pydrake.autodiffutils import InitializeAutoDiff
        xa = InitializeAutoDiff(np.asarray(x, float))
        total = sum(self.prog.EvalBinding(b, xa).ravel()[0] for b in self.prog.GetAllCosts())
        return np.asarray(ExtractGradient(np.array([total]))).ravel()

    def describe(self) -> dict:
        return {"variables": int(self.nw), "constraint_rows": int(self.ng),
                "linear_constraint_blocks": self.linear_blocks,
                "nonlinear_constraint_blocks": self.nonlinear_blocks,
                "nonlinear_cost_blocks": self.nonlinear_costs,
                "build_s": self.build_time}


def check(exported: ExportedProgram, w: ca.SX, f: ca.SX, g: ca.SX, points) -> dict:
    """The Drake program's g, f and grad f against the CasADi functions of the whole NLP
    at ``points``: the largest relative errors |drake - casadi| / (1 + |casadi|)."""
    gfg = ca.Function("gfg", [w], [g, f, ca.gradient(f, w)])
    worst_g = worst_f = worst_grad = 0.0
    for x in points:
        g_ref, f_ref, grad_ref = (np.asarray(v, float).ravel() for v in gfg(x))
        g_d = exported.eval_g(x)
        worst_g = max(worst_g, float(np.max(np.abs(g_d - g_ref) / (1 + np.abs(g_ref)),
                                            initial=0.0)))
        worst_f = max(worst_f, float(abs(exported.eval_f(x) - f_ref[0]) / (1 + abs(f_ref[0]))))
        grad_d = exported.eval_grad_f(x)
        worst_grad = max(worst_grad, float(np.max(np.abs(grad_d - grad_ref)
                                                  / (1 + np.abs(grad_ref)))))
    return {"points": len(points), "max_rel_error_g": worst_g, "max_rel_error_f": worst_f,
            "max_rel_error_grad_f": worst_grad}
