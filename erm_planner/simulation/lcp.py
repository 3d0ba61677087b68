"""Linear complementarity problems: Lemke's complementary pivoting method.

The problem LCP(M, q): find z such that

    z >= 0,   w = M z + q >= 0,   z . w = 0.

:func:`lemke` implements Lemke's method with a covering vector ``d > 0`` (default
all ones) and the artificial variable ``z0``:

    w = q + M z + d z0,   w, z, z0 >= 0,   w _|_ z.

It starts from the almost-complementary basis {w} with ``z0`` entering, then keeps
pivoting in the complement of the variable that just left until ``z0`` leaves
(a solution) or no pivot row exists (a secondary ray). ``M`` need not be symmetric;
the method solves every LCP whose matrix is a P-matrix, and every feasible LCP whose
matrix is copositive-plus (PSD matrices and the Stewart-Trinkle friction matrices
with mu >= 0 among them). Degenerate problems (several rows tying in the ratio
test, basic variables at zero) are handled with the lexicographic ratio test on the
rows of ``[B^-1 q, B^-1]`` (Murty, *Linear Complementarity, Linear and Nonlinear
Programming*, 1988, sec. 2.3), which cannot cycle; the first pivot picks, among
tied rows, the last one, which makes the starting tableau lexico-positive.

The solution read from the final basis is *polished*: the complementary set is
re-solved directly (``M[S, S] z_S = -q[S]``), so the result is accurate to
round-off, not to the accumulated error of the pivots.

:func:`solve_with_basis` checks a guessed complementary basis with one small linear
solve; a time-stepping simulator whose contact mode rarely changes uses it as a
warm start and falls back to :func:`lemke` when the guess does not hold.

:func:`solve_lcp` is Lemke's method with fallbacks for nearly dependent rows (two
contacts of one flat foot: their tangent rows equal to round-off), where the pivots of
the first path end in an ill-conditioned basis: Lemke again with other covering
vectors (each a different pivot path, ending at a solution the final basis is polished
to), then on the regularized matrix ``M + eps I``, whose solution is kept only if it
solves the *true* LCP within the tolerance. It says which of them answered.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

SOLVED = "solved"
TRIVIAL = "trivial"              # q >= 0: z = 0 without pivoting
WARM_START = "warm_start"        # a guessed basis held (solve_with_basis)
RAY_TERMINATION = "ray_termination"
MAX_PIVOTS = "max_pivots"
NUMERICAL_ERROR = "numerical_error"
INVALID_INPUT = "invalid_input"


@dataclass(frozen=True)
class LCPStatus:
    """How an LCP solve ended.

    ``code`` is one of ``solved``, ``trivial``, ``warm_start`` (a solution) or
    ``ray_termination``, ``max_pivots``, ``numerical_error``, ``invalid_input``
    (no solution found). ``basis`` marks the components whose ``z`` is basic.
    """

    code: str
    pivots: int = 0
    message: str = ""
    basis: tuple = ()

    @property
    def ok(self) -> bool:
        return self.code in (SOLVED, TRIVIAL, WARM_START)

    def __bool__(self) -> bool:  # ``if status:`` reads as "solved"
        return self.ok


# Covering vectors tried after d = 1: a decreasing ramp and a smooth perturbation of 1,
# each its own pivot path, so that round-off ties of the first path are not repeated.
def _covering_vectors(n: int) -> list[np.ndarray]:
    i = np.arange(n)
    return [np.linspace(2.0, 1.0, n), 1.0 + 0.1 * np.sin(i + 1.0), 1.0 + i / max(n, 1)]


REGULARIZATIONS = (1e-12, 1e-10, 1e-8)

# how solve_lcp answered
FIRST_PATH = "lemke"
OTHER_COVERING = "covering_vector"
REGULARIZED = "regularized"


def solve_lcp(M, q, tol: float, feas_tol: float = 1e-10):
    """LCP(M, q) by :func:`lemke` with fallbacks; returns ``(z, w, status, how)``.

    ``how`` is :data:`FIRST_PATH` (Lemke with d = 1 solved it), :data:`OTHER_COVERING`
    (another covering vector's path did) or :data:`REGULARIZED` (the LCP of ``M + eps
    I``, ``eps`` relative to ``max |M|``, did, and its solution's
    :func:`complementarity_residual` against ``(M, q)`` is within ``tol``). When none
    did, the first path's failure is returned (NaN ``z``) with ``how`` empty.
    """
    M = np.asarray(M, dtype=float)
    q = np.asarray(q, dtype=float).ravel()
    z, w, status = lemke(M, q, feas_tol=feas_tol)
    if status.ok or status.code == INVALID_INPUT:
        return z, w, status, FIRST_PATH if status.ok else ""
    for d in _covering_vectors(q.shape[0]):
        zd, wd, st = lemke(M, q, d=d, feas_tol=feas_tol)
        if st.ok:
            return zd, wd, st, OTHER_COVERING
    scale = 1.0 + float(np.abs(M).max())
    for eps in REGULARIZATIONS:
        zr, _, st = lemke(M + eps * scale * np.eye(q.shape[0]), q, feas_tol=feas_tol)
        if st.ok and complementarity_residual(M, q, zr) <= tol:
            return zr, M @ zr + q, st, REGULARIZED
    return z, w, status, ""


def complementarity_residual(M, q, z, w=None) -> float:
    """max(-min z, -min w, max |z_i w_i|) with ``w = M z + q`` unless given: 0 at a solution."""
    z = np.asarray(z, dtype=float)
    if w is None:
        w = np.asarray(M, dtype=float) @ z + np.asarray(q, dtype=float)
    if z.size == 0:
        return 0.0
    return float(max(0.0, -z.min(), -w.min(), np.abs(z * w).max()))


def _scale(M, q, z) -> float:
    """Size of the terms of w = M z + q: round-off is relative to it."""
    return 1.0 + float(np.abs(q).max()) + float(np.abs(z).max()) * (1.0 + float(np.abs(M).max()))


def _polish(M, q, in_basis, feas_tol):
    """Re-solve the complementary set ``in_basis`` exactly; None if it is not a solution."""
    n = q.shape[0]
    z = np.zeros(n)
    S = np.flatnonzero(in_basis)
    if S.size:
        try:
            z[S] = np.linalg.solve(M[np.ix_(S, S)], -q[S])
        except np.linalg.LinAlgError:
            return None
    if not np.all(np.isfinite(z)):
        return None
    scale = _scale(M, q, z)
    if z.min(initial=0.0) < -feas_tol * scale:
        return None
    np.maximum(z, 0.0, out=z)
    w = M @ z + q
    if w.min(initial=0.0) < -feas_tol * scale:
        return None
    # Components of w complementary to basic z are zero up to round-off: make them exact
    # so that z . w is not polluted by the round-off of the product.
    if S.size:
        w[S] = np.where(np.abs(w[S]) <= feas_tol * scale, 0.0, w[S])
    return z, w


def solve_with_basis(M, q, in_basis, feas_tol: float = 1e-10):
    """Try the complementary basis ``in_basis`` (bool per component: z_i basic).

    Returns ``(z, w)`` if it yields a solution (z >= 0, w >= 0 within ``feas_tol``
    relative to the problem's scale), else None.
    """
    M = np.asarray(M, dtype=float)
    q = np.asarray(q, dtype=float).ravel()
    return _polish(M, q, np.asarray(in_basis, dtype=bool), feas_tol)


def lemke(M, q, d=None, max_pivots: int | None = None, pivot_tol: float = 1e-12,
          feas_tol: float = 1e-10):
    """Solve LCP(M, q) by Lemke's method. Returns ``(z, w, status)``.

    Args:
        M: n x n matrix (any; not necessarily symmetric).
        q: n vector.
        d: covering vector, n entries > 0 (default ones).
        max_pivots: pivot limit (default ``max(100, 10 (n + 1)^2)``).
        pivot_tol: smallest pivot-column entry taken as positive in the ratio test
            (relative to the column's largest entry).
        feas_tol: tolerance of the final solution check (relative to the scale of
            the problem).

    On failure ``z`` and ``w`` are NaN-filled and ``status.ok`` is False; nothing is
    silently replaced by a zero solution.
    """
    M = np.asarray(M, dtype=float)
    q = np.asarray(q, dtype=float).ravel()
    n = q.shape[0]
    nan = np.full(n, np.nan)
    early, d = _lemke_without_pivots(M, q, d)
    if early is not None:
        return early
    if max_pivots is None:
        max_pivots = max(100, 10 * (n + 1) ** 2)

    # Variables: 0..n-1 are w, n..2n-1 are z, 2n is z0. Columns of [I, -M, -d]
    # (the system is [I, -M, -d] (w, z, z0) = q).
    z0 = 2 * n
    columns = np.hstack([np.eye(n), -M, -d[:, None]])
    basis = list(range(n))
    Binv = np.eye(n)
    x = q.copy()                      # values of the basic variables, B^-1 q

    # First pivot: z0 enters at max(-q_i / d_i); among tied rows the last one leaves
    # (with B = I this is the lexicographic rule, and it leaves the tableau
    # lexico-positive).
    ratios = -q / d
    top = ratios.max()
    tied = np.flatnonzero(ratios >= top - 1e-12 * max(1.0, abs(top)))
    r = int(tied[-1])
    entering = z0
    col = -d.copy()                   # B^-1 times z0's column, with B = I
    pivots = 0
    while True:
        # pivot on (r, entering)
        piv = col[r]
        if not np.isfinite(piv) or piv == 0.0:
            return nan, nan.copy(), LCPStatus(NUMERICAL_ERROR, pivots, "zero pivot")
        Binv[r] /= piv
        x[r] /= piv
        others = np.arange(n) != r
        Binv[others] -= np.outer(col[others], Binv[r])
        x[others] -= col[others] * x[r]
        leaving = basis[r]
        basis[r] = entering
        pivots += 1
        if leaving == z0:
            break
        if pivots >= max_pivots:
            return nan, nan.copy(), LCPStatus(MAX_PIVOTS, pivots,
                                              f"no solution within {max_pivots} pivots")
        entering = leaving + n if leaving < n else leaving - n
        col = Binv @ columns[:, entering]
        cmax = float(np.abs(col).max())
        if not np.isfinite(cmax):
            return nan, nan.copy(), LCPStatus(NUMERICAL_ERROR, pivots, "non-finite column")
        rows = np.flatnonzero(col > pivot_tol * cmax) if cmax > 0.0 else np.empty(0, int)
        if rows.size == 0:
            return nan, nan.copy(), LCPStatus(
                RAY_TERMINATION, pivots,
                "secondary ray: Lemke's method found no solution (the LCP may be infeasible)")
        r = _lexicographic_row(x, Binv, col, rows, basis, z0)

    return _basis_solution(M, q, basis, x, pivots, feas_tol)


def _basis_solution(M, q, basis, x, pivots: int, feas_tol: float):
    """``(z, w, status)`` of Lemke's final basis: polished from its complementary basis,
    else the tableau's values ``x`` if they solve the LCP, else NaN."""
    n = q.shape[0]
    nan = np.full(n, np.nan)
    in_basis = np.zeros(n, dtype=bool)
    for var in basis:
        if n <= var < 2 * n:
            in_basis[var - n] = True
    polished = _polish(M, q, in_basis, feas_tol)
    if polished is None:
        # Fall back on the tableau's values; report them only if they solve the LCP.
        z = np.zeros(n)
        for i, var in enumerate(basis):
            if n <= var < 2 * n:
                z[var - n] = x[i]
        z = np.maximum(z, 0.0)
        w = M @ z + q
        scale = _scale(M, q, z)
        if w.min() < -feas_tol * scale or np.abs(z * w).max() > feas_tol * scale:
            return nan, nan.copy(), LCPStatus(
                NUMERICAL_ERROR, pivots, "final basis does not solve the LCP (ill-conditioned)",
                tuple(in_basis))
        return z, w, LCPStatus(SOLVED, pivots, "solved (tableau values)", tuple(in_basis))
    z, w = polished
    return z, w, LCPStatus(SOLVED, pivots, "solved", tuple(in_basis))


def _lemke_without_pivots(M, q, d):
    """``(answer, d)``: the ``(z, w, status)`` of an LCP answered before any pivot (invalid
    input, q >= 0) or None, and the covering vector (default ones)."""
    n = q.shape[0]
    nan = np.full(n, np.nan)
    if M.shape != (n, n):
        return (nan, nan.copy(), LCPStatus(INVALID_INPUT, 0,
                                           f"M is {M.shape}, q has {n} entries")), d
    if not (np.all(np.isfinite(M)) and np.all(np.isfinite(q))):
        return (nan, nan.copy(), LCPStatus(INVALID_INPUT, 0, "M or q is not finite")), d
    if n == 0 or q.min() >= 0.0:
        return (np.zeros(n), q.copy(), LCPStatus(TRIVIAL, 0, "q >= 0", (False,) * n)), d
    d = np.ones(n) if d is None else np.asarray(d, dtype=float).ravel()
    if d.shape != (n,) or np.any(d <= 0.0) or not np.all(np.isfinite(d)):
        return (nan, nan.copy(), LCPStatus(INVALID_INPUT, 0,
                                           "covering vector must be > 0")), d
    return None, d


def _lexicographic_row(x, Binv, col, rows, basis, z0) -> int:
    """The lexicographic minimum-ratio row among ``rows`` (z0's row wins ties)."""
    ratios = x[rows] / col[rows]
    best = ratios.min()
    tol = 1e-12 * max(1.0, abs(best))
    cand = rows[ratios <= best + tol]
    if cand.size == 1:
        return int(cand[0])
    for i in cand:
        if basis[i] == z0:
            return int(i)
    n = Binv.shape[0]
    for j in range(n):
        vals = Binv[cand, j] / col[cand]
        lo = vals.min()
        cand = cand[vals <= lo + 1e-12 * max(1.0, abs(lo))]
        if cand.size == 1:
            return int(cand[0])
    # Exact ties in every column are impossible with a non-singular basis; round-off
    # may still leave some: take the largest pivot for stability.
    return int(cand[np.argmax(col[cand])])
