"""Open-loop replay: a time-stepping rigid-body simulator with an LCP for contact.

The contact model is the planner's (Stewart-Trinkle / Anitescu-Potra, velocity
level, the friction cone linearized with the two tangent directions +t and -t). One
step of length ``dt`` from ``(q_k, v_k)`` with the control ``u_k`` held (zero-order
hold) solves for the contact impulses ``p = dt * lambda`` and the sliding speed
``gamma``, then updates semi-implicitly (v first, then q with the new v):

    M(q_k) (v_{k+1} - v_k) = dt (B u_k - C(q_k, v_k)) + J_N^T p_N + J_T^T (p_T+ - p_T-)
    q_{k+1} = q_k + dt v_{k+1}

    0 <= p_N   _|_  phi(q_k)/dt + J_N v_{k+1}           >= 0
    0 <= p_T+  _|_  gamma + J_T v_{k+1}                 >= 0
    0 <= p_T-  _|_  gamma - J_T v_{k+1}                 >= 0
    0 <= gamma _|_  mu p_N - p_T+ - p_T-                >= 0

with M, C, J_N, J_T and phi evaluated at ``q_k``. With ``G = [J_N; J_T; -J_T]`` and
``v_free = v_k + dt M^-1 (B u_k - C)`` that is LCP(A, b) in ``z = (p_N, p_T+, p_T-,
gamma)`` (4 nc unknowns):

    A = [[G M^-1 G^T, E], [mu I, -I, -I, 0]],   E = [0; I; I],
    b = (phi/dt + J_N v_free, J_T v_free, -J_T v_free, 0).

The normal row carries ``phi(q_k)/dt``: it is the first-order prediction
``phi(q_{k+1})/dt ~ phi(q_k)/dt + J_N v_{k+1}``, so the contact may close a gap
within the step but not overshoot it, and a penetration (phi < 0) left by the
linearization is pushed out in the next step (a Baumgarte-like correction with
gain 1/dt). For a contact whose height is linear in q (the block) the prediction is
exact and the condition equals the planner's ``phi(q_{k+1}) >= 0 _|_ lambda_N``.

With ``joint_stops`` (:class:`Simulator`) each finite joint limit adds a unilateral
row of the same kind as a contact's normal row, ``gap(q_k)/dt + L v_{k+1} >= 0 _|_
p_L >= 0``, and z ends with the stops' impulses p_L.

Differences from the planner's backward Euler, which evaluates M, C and J at
``q_{k+1}`` (and C at ``v_{k+1}``): none for the block (M, J constant and C = m g),
first order in dt for the cart and the hopper.

Speed: one CasADi function per model evaluates, at once, A, b, v_free, M^-1 G^T,
phi, and the solution of the LCP for a guessed complementary basis (the previous
step's) with its residual and the next state; it is called through CasADi's buffer
interface (no argument conversion). The guess is accepted when its residual
``max(-min z, -min w, max |z_i w_i|)`` is within ``feasibility_tol``; otherwise the
step's LCP is solved by Lemke's method (:mod:`.lcp`) in numpy. A step whose LCP
Lemke cannot solve is retried on a slightly regularized matrix (A + eps I) and
*recorded* in ``lcp_failures`` with its time and reason (and its residual against
the true LCP in ``lcp_residual``); if the regularized problem fails too the replay
stops there (status ``aborted``). No step is ever silently given zero force.

The implicit integrator's step (:meth:`Simulator._implicit_step`) is solved to a
residual of its own equations (``IMPLICIT_TOL``): its fallbacks (a damped iteration,
sub-steps, Lemke's other covering vectors) are counted per replay, a step none of them
solves stops the replay (``lcp_failed``), and where the step has several solutions it
takes the one continuing the previous step's contact mode.
"""

from __future__ import annotations

import math
import os
import time as _time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field
from typing import NamedTuple
from collections.abc import Sequence

import casadi as ca
import numpy as np

from ..outcome import ReplayOutcome
from ..jsonio import nan_to_none, none_to_nan, read_json, write_json_atomic
from ..robots import RobotModel, get_robot, robot_names
from .lcp import FIRST_PATH, complementarity_residual, lemke, solve_lcp
from .outcomes import (GOAL_TOLERANCE, STOP_DIVERGED, STOP_LCP, judge, outcome_counts,
                       success_rate)
from ..terrain_profile import contact_frames
from .terrain import Terrain, nominal_terrain

# Residual (absolute) under which a warm-started LCP solution is accepted. Lemke's
# solutions are re-solved exactly from their basis, so both paths end at round-off.
FEASIBILITY_TOL = 1e-10
REGULARIZATIONS = (1e-10, 1e-8, 1e-6)
# The implicit step is solved when the max-norm of its equations' residual (the momentum
# balance in N s, the natural residual min(z, w) of the complementarity conditions) is
# within this; a step that cannot reach it by any fallback fails.
IMPLICIT_TOL = 1e-8
# the implicit step's last fallback: up to this many halvings of the step (2^n sub-steps)
MAX_HALVINGS = 2
# fallback names (StepResult.fallback, ReplayResult.step_fallbacks)
LINE_SEARCH = "line_search"
SUB_STEPS = "sub_steps"
# A replay whose state grows past this is stopped and reported as diverged.
DIVERGENCE = 1e6

STATUS_OK = "ok"
STATUS_LCP_FAILURES = "lcp_failures"
STATUS_ABORTED = "aborted"


@dataclass
class StepResult:
    """One simulation step."""

    q: np.ndarray            # q_{k+1}
    v: np.ndarray            # v_{k+1}
    z: np.ndarray            # LCP solution (p_N, p_T+, p_T-, gamma), impulses and m/s
    residual: float          # complementarity residual of z against the step's LCP
    pivots: int              # Lemke pivots (0: the warm-start basis held)
    basis: np.ndarray        # complementary basis of z (1.0 where z is basic)
    failure: str = ""        # non-empty when Lemke failed on the true LCP
    # the implicit step's fallbacks that solved it (space-separated names: LINE_SEARCH,
    # SUB_STEPS, and lcp.OTHER_COVERING / lcp.REGULARIZED for one of its LCPs)
    fallback: str = ""


INTEGRATORS = ("semi-implicit", "implicit")


class ContactReport(NamedTuple):
    """What the simulator tells a controller about the contacts: the normal force of
    each contact (N) in the last step, and that step's knot interval."""

    interval: int
    normal_force: np.ndarray


def _input_layout(nq: int, nu: int, nc: int, n: int,
                  profile_samples: int) -> tuple[dict[str, slice], int]:
    """The step kernel's input ``x``: each part's slice, and the size of ``x`` (``n``: the
    LCP's size)."""
    layout = [("q", nq), ("v", nq), ("u", nu), ("dt", 1), ("mu", 1), ("height", 1),
              ("s", n), ("v_hat", nq), ("z_hat", 4 * nc), ("newton", 1)]
    if profile_samples:
        # a concrete terrain profile (terrain.Terrain.profile): the contacts see its
        # height, slope and friction at their x; the scalar mu and height are unused
        layout += [("profile_x", profile_samples), ("profile_height", profile_samples),
                   ("profile_friction", profile_samples), ("profile_smoothing", 1)]
    sl = {}
    o = 0
    for name, size in layout:
        sl[name] = slice(o, o + size)
        o += size
    return sl, o


def _profile_inputs(x, sl: dict[str, slice], profile_samples: int) -> dict:
    """The concrete terrain profile's fields in the kernel's input (its sigmas are 0)."""
    zeros = ca.SX.zeros(profile_samples)
    return {"profile_x": x[sl["profile_x"]],
            "profile_height_mean": x[sl["profile_height"]],
            "profile_height_sigma": zeros,
            "profile_friction_mean": x[sl["profile_friction"]],
            "profile_friction_sigma": zeros,
            "profile_smoothing": x[sl["profile_smoothing"]]}


def _output_layout(pieces) -> dict[str, slice]:
    """Each named output piece's slice in the kernel's stacked output."""
    slices = {}
    start = 0
    for name, expr in pieces:
        slices[name] = slice(start, start + expr.numel())
        start += expr.numel()
    return slices


class _Kernel:
    """One CasADi function (called through its buffers) that sets up and tries a step.

    Input ``x = (q, v, u, dt, mu, height, s, v_hat, p_hat)``: the state, the held
    control, the step, the terrain, a guessed complementary basis ``s`` and (implicit
    integrator only) the current iterate of v_{k+1} and of the impulses. Output: the
    step's LCP (A, b), v_free and W with ``v_{k+1} = v_free + W p``, phi at the point
    the contacts are evaluated, and the guessed basis's solution z, v_{k+1}, q_{k+1}
    and complementarity residual.
    """

    def __init__(self, model: RobotModel, implicit: bool, profile_samples: int = 0,
                 interpolation: str = "", stops: np.ndarray | None = None):
        m = model
        nq, nu, nc = m.nq, m.nu, m.nc
        # joint stops (semi-implicit only): rows (coordinate, sign, bound) with the gap
        # sign (q_j - bound) >= 0 and its impulse p_L appended to z
        stops = np.zeros((0, 3)) if stops is None else np.asarray(stops, dtype=float)
        nl = stops.shape[0]
        if nl and implicit:
            raise ValueError("joint_stops: only with the semi-implicit integrator")
        n = 4 * nc + nl
        sl, size = _input_layout(nq, nu, nc, n, profile_samples)
        x = ca.SX.sym("x", size)
        q, v, u = x[sl["q"]], x[sl["v"]], x[sl["u"]]
        dt, mu, height = x[sl["dt"]], x[sl["mu"]], x[sl["height"]]
        s, v_hat, z_hat, newton = x[sl["s"]], x[sl["v_hat"]], x[sl["z_hat"]], x[sl["newton"]]
        p_hat = z_hat[:3 * nc]
        Bu = ca.DM(m.B) @ u
        self.profile_samples = profile_samples
        profile = _profile_inputs(x, sl, profile_samples) if profile_samples else None

        # the profile's contact geometry, built once per configuration expression (the
        # kernel reads phi, J_N, J_T and mu at the same q, or q_hat, every step)
        frames_at: dict[int, tuple] = {}

        def frames_of(qc):
            assert profile is not None
            if id(qc) not in frames_at:
                frames_at[id(qc)] = (qc, contact_frames(m, qc, profile, interpolation))
            return frames_at[id(qc)][1]

        def contact_matrix(qc):
            if profile is not None:
                frames = frames_of(qc)
                JN, JT = frames.normal_jacobian, frames.tangent_jacobian
            else:
                JN, JT = m.normal_jacobian(qc), m.tangent_jacobian(qc)
            return JN, JT, ca.vertcat(JN, JT, -JT)

        def distance(qc):
            if profile is not None:
                return frames_of(qc).phi
            return m.phi(qc, height)

        if not implicit:
            # M, C, J, phi at q_k (and C at v_k): v_{k+1} = v_free + M^-1 G^T p
            JN, JT, G = contact_matrix(q)
            M = m.mass_matrix(q)
            W = ca.solve(M, G.T)
            v_free = v + dt * ca.solve(M, Bu - m.bias_forces(q, v))
            phi = distance(q)
            b_normal = phi / dt + JN @ v_free
            if nl:
                rows = np.zeros((nl, nq))
                rows[np.arange(nl), stops[:, 0].astype(int)] = stops[:, 1]
                L = ca.DM(rows)
                WL = ca.solve(M, L.T)
                gap = L @ q - ca.DM(stops[:, 1] * stops[:, 2])
        else:
            # The planner's backward Euler, solved by Newton on the smooth part about the
            # iterate (v_hat, p_hat) with q_hat = q + dt v_hat:
            #   R(v+) = M(q+)(v+ - v) + dt (C(q+, v+) - B u) - G(q+)^T p_hat,
            #   R(v_hat) + H (v+ - v_hat) - G(q_hat)^T (p - p_hat) = 0,  H = dR/dv+,
            # and the contacts linearized about q_hat:
            #   phi(q+) ~ phi(q_hat) + dt J_N(q_hat) (v+ - v_hat),  J_T(q+) v+ ~ J_T(q_hat) v+.
            # At a fixed point (v_hat = v+, p_hat = p) these are the planner's equations.
            # newton = 0 replaces H by M(q_hat) (a fixed-point iteration with the same
            # fixed points): its LCP keeps the symmetric G M^-1 G^T block, which Lemke
            # always processes, where Newton's non-symmetric H may defeat it.
            vp = ca.SX.sym("vp", nq)
            qp = q + dt * vp
            _, _, Gp = contact_matrix(qp)
            R = (m.mass_matrix(qp) @ (vp - v) + dt * (m.bias_forces(qp, vp) - Bu)
                 - Gp.T @ p_hat)
            q_hat = q + dt * v_hat
            H = (newton * ca.substitute(ca.jacobian(R, vp), vp, v_hat)
                 + (1 - newton) * m.mass_matrix(q_hat))
            R_hat = ca.substitute(R, vp, v_hat)
            JN, JT, G = contact_matrix(q_hat)
            W = ca.solve(H, G.T)
            v_free = v_hat - ca.solve(H, R_hat + G.T @ p_hat)
            phi = distance(q_hat)
            b_normal = phi / dt + JN @ (v_free - v_hat)
            # The residual of the planner's equations at the iterate itself (v_hat, z_hat):
            # the momentum balance R(v_hat) - G^T p_hat and the natural residual min(z, w)
            # of the complementarity conditions with w at q_hat (phi / dt, gamma +- J_T v,
            # mu p_N - p_T+ - p_T-). Zero exactly at a solution of the step.
            gamma_hat = z_hat[3 * nc:]
            slide = JT @ v_hat
            mu_hat = ca.diag(frames_of(q_hat).friction_mean) if profile is not None \
                else mu * ca.SX.eye(nc)
            w_hat = ca.vertcat(phi / dt, gamma_hat + slide, gamma_hat - slide,
                               mu_hat @ p_hat[:nc] - p_hat[nc:2 * nc] - p_hat[2 * nc:])
            equations = ca.vertcat(R_hat, ca.fmin(z_hat, w_hat))
        I, Z = ca.SX.eye(nc), ca.SX.zeros(nc, nc)
        if profile is not None:
            # friction at each contact's x (at q_k, or q_hat when implicit)
            q_friction = q_hat if implicit else q
            mu_rows = ca.diag(frames_of(q_friction).friction_mean)
        else:
            mu_rows = mu * I
        A = ca.blockcat([[G @ W, ca.vertcat(Z, I, I)],
                         [ca.horzcat(mu_rows, -I, -I, Z)]])
        b = ca.vertcat(b_normal, JT @ v_free, -JT @ v_free, ca.SX.zeros(nc))
        if nl:
            # the stops' rows: gap/dt + L v_{k+1} >= 0 _|_ p_L >= 0 (contacts' rows gain
            # the columns G M^-1 L^T, the stops' rows L M^-1 [G^T, 0, L^T])
            A = ca.blockcat([[A, ca.vertcat(G @ WL, ca.SX.zeros(nc, nl))],
                             [ca.horzcat(L @ W, ca.SX.zeros(nl, nc)), L @ WL]])
            b = ca.vertcat(b, gap / dt + L @ v_free)
        # Guessed basis s (1: z_i basic, w_i = 0; 0: z_i = 0, w_i basic):
        # w - A z = b with z = s y, w = (1 - s) y  =>  (diag(1 - s) - A diag(s)) y = b.
        AS = ca.diag(1 - s) - A @ ca.diag(s)
        y = ca.solve(AS, b)
        zg = s * y
        wg = A @ zg + b
        residual = ca.fmax(ca.fmax(0, -ca.mmin(zg)),
                           ca.fmax(-ca.mmin(wg), ca.mmax(ca.fabs(zg * wg))))
        v_next = v_free + W @ zg[:3 * nc]
        if nl:
            v_next = v_next + WL @ zg[4 * nc:]
            W = ca.horzcat(W, ca.SX.zeros(nq, nc), WL)      # v_{k+1} = v_free + W z
        q_next = q + dt * v_next
        pieces = [("A", ca.vec(A)), ("b", b), ("v_free", v_free), ("W", ca.vec(W)),
                  ("phi", phi), ("z", zg), ("v_next", v_next), ("q_next", q_next),
                  ("residual", residual)]
        if implicit:
            pieces.append(("merit", ca.mmax(ca.fabs(equations))))
        self.out_slices = _output_layout(pieces)
        out = ca.densify(ca.vertcat(*[e for _, e in pieces]))
        kind = "implicit" if implicit else "semi_implicit"
        self.function = ca.Function(f"{m.name}_{kind}_step", [x], [out], ["x"], ["out"])
        self.input_slices = sl
        self.in_order = tuple(sl[k] for k in ("q", "v", "u", "dt", "mu", "height", "s",
                                              "v_hat", "z_hat", "newton"))
        self.profile_slices = tuple(sl[k] for k in ("profile_x", "profile_height",
                                                    "profile_friction", "profile_smoothing")
                                    ) if profile_samples else ()
        self.x = np.zeros(x.shape[0])
        self.out = np.zeros(out.shape[0])
        self._buffer, self.evaluate = self.function.buffer()
        # casadi's stubs declare (index, buffer, size); the size is optional at run time
        self._buffer.set_arg(0, memoryview(self.x))  # type: ignore[call-arg,arg-type]
        self._buffer.set_res(0, memoryview(self.out))  # type: ignore[call-arg,arg-type]


class Simulator:
    """Time-stepping simulator of one model; not thread-safe (it owns its buffers).

    ``integrator``: ``semi-implicit`` (default; the paper's replay: M, C, J, phi at
    q_k) or ``implicit`` (the planner's backward Euler: M, C, J at q_{k+1}, solved by
    a Newton/fixed-point iteration with one LCP per iteration; for the block both are
    the same equations).

    ``joint_stops`` (semi-implicit only): the model's finite joint limits become stops,
    one more unilateral row of the step's LCP each, as a contact's normal row:
    ``gap(q_k)/dt + L v_{k+1} >= 0 _|_ p_L >= 0`` with ``gap = q_j - lower_j`` (``L =
    e_j``) or ``upper_j - q_j`` (``L = -e_j``) and the impulse ``L^T p_L`` in the momentum
    balance; z is then ``(p_N, p_T+, p_T-, gamma, p_L)``. Without it (the default) a
    joint passes its limit freely and the replay's outcome reports it (``joint_limit``).
    """

    def __init__(self, model: RobotModel | str, feasibility_tol: float = FEASIBILITY_TOL,
                 integrator: str = "semi-implicit", max_newton: int = 30,
                 newton_tol: float = 1e-9, joint_stops: bool = False,
                 implicit_tol: float = IMPLICIT_TOL):
        if integrator not in INTEGRATORS:
            raise ValueError(f"integrator: expected one of {INTEGRATORS}, got {integrator!r}")
        self.model = get_robot(model).model() if isinstance(model, str) else model
        self.feasibility_tol = float(feasibility_tol)
        self.integrator = integrator
        self.max_newton = int(max_newton)
        self.newton_tol = float(newton_tol)
        self.implicit_tol = float(implicit_tol)
        m = self.model
        self.joint_stops = bool(joint_stops)
        self.stops = np.array(
            [(j, 1.0, lo) for j, lo in enumerate(m.q_lower) if np.isfinite(lo)]
            + [(j, -1.0, up) for j, up in enumerate(m.q_upper) if np.isfinite(up)],
            dtype=float).reshape(-1, 3) if joint_stops else np.zeros((0, 3))
        if self.stops.shape[0] and integrator != "semi-implicit":
            raise ValueError("joint_stops: only with the semi-implicit integrator")
        self.n_lcp = 4 * m.nc + self.stops.shape[0]
        self.n_impulse = 3 * m.nc
        self._semi = _Kernel(m, implicit=False, stops=self.stops)
        self._implicit = _Kernel(m, implicit=True) if integrator == "implicit" else None
        self._kernel = self._semi
        self.step_function = self._semi.function
        q, height = ca.SX.sym("q", m.nq), ca.SX.sym("h")
        self._phi_function = ca.Function(f"{m.name}_sim_phi", [q, height], [m.phi(q, height)])
        # kernels for terrain profiles, built on first use: (samples, interpolation) ->
        # (semi-implicit, implicit or None)
        self._profile_kernels: dict[tuple, tuple] = {}

    def _kernels(self, terrain: Terrain) -> tuple:
        """(semi-implicit kernel, implicit kernel or None) for ``terrain``: today's for flat
        terrain, kernels with the profile's geometry for a terrain profile."""
        profile = terrain.profile
        if profile is None:
            return self._semi, self._implicit
        key = (profile.samples, profile.interpolation)
        if key not in self._profile_kernels:
            m = self.model
            self._profile_kernels[key] = (
                _Kernel(m, False, *key, stops=self.stops),
                _Kernel(m, True, *key) if self.integrator == "implicit" else None)
        return self._profile_kernels[key]

    # -- one step -----------------------------------------------------------------------
    def lcp(self, q, v, u, dt: float, terrain: Terrain) -> tuple[np.ndarray, np.ndarray]:
        """The semi-implicit step's LCP (A, b) at (q, v, u) (for inspection and tests)."""
        semi = self._kernels(terrain)[0]
        self._load(semi, q, v, u, dt, terrain, np.zeros(self.n_lcp))
        return self.last_lcp(semi)

    def last_lcp(self, kernel=None) -> tuple[np.ndarray, np.ndarray]:
        """(A, b) of the LCP the last step solved (its last iteration, if implicit)."""
        k = kernel or self._kernel
        n = self.n_lcp
        return (k.out[k.out_slices["A"]].reshape((n, n), order="F").copy(),
                k.out[k.out_slices["b"]].copy())

    @staticmethod
    def _load(kernel, q, v, u, dt, terrain, basis, v_hat=None, z_hat=None, newton=1.0):
        buf, (sq, sv, su, sdt, smu, sh, ss, svh, szh, sn) = kernel.x, kernel.in_order
        buf[sq] = q
        buf[sv] = v
        buf[su] = u
        buf[sdt] = dt
        buf[smu] = terrain.friction
        buf[sh] = terrain.height
        buf[ss] = basis
        if v_hat is not None:
            buf[svh] = v_hat
            buf[szh] = z_hat
            buf[sn] = newton
        if kernel.profile_slices:
            profile = terrain.profile
            sx, sh_, sf, sw = kernel.profile_slices
            buf[sx] = profile.x
            buf[sh_] = profile.height_mean
            buf[sf] = profile.friction_mean
            buf[sw] = profile.smoothing
        kernel.evaluate()

    def step(self, q, v, u, dt: float, terrain: Terrain, basis=None) -> StepResult:
        """Advance (q, v) by ``dt`` under the control ``u``.

        ``basis`` is the guessed complementary basis (the previous step's
        ``StepResult.basis``); None guesses "no contact force".
        """
        if basis is None:
            basis = np.zeros(self.n_lcp)
        return self._advance(np.asarray(q, dtype=float), np.asarray(v, dtype=float),
                             u, dt, terrain, basis, 0)

    def _advance(self, q, v, u, dt, terrain, basis, halvings: int) -> StepResult:
        """One step: the semi-implicit one, and from it the implicit one if that is the
        integrator (sub-stepped ``halvings`` times already)."""
        semi_kernel, implicit_kernel = self._kernels(terrain)
        self._kernel = semi_kernel
        result = self._solve(semi_kernel, q, v, u, dt, terrain, basis)
        if implicit_kernel is None:
            return result
        return self._implicit_step(implicit_kernel, q, v, u, dt, terrain, result, halvings,
                                   basis)

    def _implicit_step(self, kernel, q, v, u, dt, terrain, semi: StepResult,
                       halvings: int, previous=None) -> StepResult:
        """The planner's backward-Euler step, from the semi-implicit step ``semi``.

        0. the choice among solutions: where a contact pushed in the previous step,
           Newton's iteration in the previous step's contact mode (its complementary
           basis ``previous``, held fixed), from ``semi``: if it contracts and
           converges to a solution of the step's equations (within ``implicit_tol``, so
           z >= 0 and w >= 0 in that mode), that is the step. Where the step has several
           solutions the contacts keep their mode (a sliding foot slides on, a sticking
           one sticks) as long as the equations allow it;
        1. else Newton's iteration with full steps, each LCP from the iterate's basis or by
           Lemke's method (a fixed-point iteration once Lemke fails on Newton's LCP), until
           v changes by less than ``newton_tol``;
        2. where that ends without convergence, or at a point whose residual of the step's
           equations (the kernel's ``merit``) is above ``implicit_tol``: the same
           iteration globalized, each step damped (halved up to 6 times) until the
           merit decreases, from the iterate of least merit so far;
        3. where that fails too: two steps of dt / 2, each by 1-3 (up to
           ``MAX_HALVINGS`` times);
        4. else the step fails (residual NaN): the replay stops as ``lcp_failed``.

        The fallbacks taken are named in the result's ``fallback``.
        """
        self._kernel = kernel
        n = self.n_lcp
        if not (np.all(np.isfinite(semi.v)) and np.all(np.isfinite(semi.z))):
            # the semi-implicit LCP unsolved: start from the free motion, no force
            semi = StepResult(q + dt * v, v.copy(), np.zeros(n), float("nan"), 0,
                              np.zeros(n), semi.failure)
        if previous is not None and np.any(previous[:self.model.nc]):
            kept = self._mode_continuation(kernel, q, v, u, dt, terrain, semi, previous)
            if kept is not None:
                return kept
        result, change, best, fallbacks = self._full_newton(kernel, q, v, u, dt, terrain,
                                                            semi)
        if math.isnan(best[0]):            # converged, and solves the step
            result.fallback = " ".join(dict.fromkeys(fallbacks))
            return result
        damped = self._damped_iteration(kernel, q, v, u, dt, terrain, best[1])
        if damped is not None:
            damped.fallback = " ".join(dict.fromkeys(fallbacks + [LINE_SEARCH]
                                                     + damped.fallback.split()))
            return damped
        if halvings < MAX_HALVINGS:
            halved = self._sub_steps(kernel, q, v, u, dt, terrain, semi, halvings)
            if halved is not None:
                return halved
        self._kernel = kernel
        detail = (f"last change of v {change:.1e}" if math.isfinite(change)
                  else "no iteration solved its LCP")
        return StepResult(np.full_like(q, np.nan), np.full_like(q, np.nan), np.full(n, np.nan),
                          float("nan"), 0, np.zeros(n),
                          f"implicit step: no solution of the step's equations within "
                          f"{self.implicit_tol:g} ({detail}; least residual {best[0]:.1e}), "
                          f"neither damped nor in {2 ** MAX_HALVINGS} sub-steps")

    def _full_newton(self, kernel, q, v, u, dt, terrain, semi: StepResult):
        """Newton's iteration with full steps from ``semi`` (fixed point once Lemke fails
        on Newton's LCP). Returns ``(result, change, best, fallbacks)``: the last iterate,
        its last change of v, ``(NaN, result)`` if it converged to a solution of the step
        or else ``(merit, point)`` of the iterate of least merit, and the LCP fallbacks
        its iterations took."""
        fallbacks: list[str] = []
        result = semi
        best = (float("inf"), semi)
        newton = 1.0
        change = float("inf")
        for _ in range(self.max_newton):
            v_hat, z_hat = result.v, result.z
            trial = self._solve(kernel, q, v, u, dt, terrain, result.basis, v_hat, z_hat,
                                newton)
            merit = float(kernel.out[kernel.out_slices["merit"]][0])
            if merit < best[0]:
                best = (merit, result)
            if trial.failure and newton:
                newton = 0.0      # Lemke failed on Newton's LCP: go on by fixed point
                continue
            if trial.failure:
                break
            fallbacks += trial.fallback.split()
            result = trial
            change = float(np.max(np.abs(result.v - v_hat)))
            if change <= self.newton_tol * (1.0 + float(np.max(np.abs(result.v)))):
                merit = self._merit(kernel, q, v, u, dt, terrain, result)
                if merit <= self.implicit_tol:
                    return result, change, (float("nan"), result), fallbacks
                if merit < best[0]:
                    best = (merit, result)
                break
        return result, change, best, fallbacks

    def _sub_steps(self, kernel, q, v, u, dt, terrain, semi: StepResult,
                   halvings: int) -> StepResult | None:
        """The step as two implicit steps of dt / 2 (each with its own fallbacks); None if
        either fails."""
        half = 0.5 * dt
        first = self._advance(q, v, u, half, terrain, semi.basis, halvings + 1)
        if first.failure:
            return None
        second = self._advance(first.q, first.v, u, half, terrain, first.basis, halvings + 1)
        if second.failure:
            return None
        # the step's impulses are the sub-steps' sums; gamma is the last one's
        impulses = first.z + second.z
        impulses[3 * self.model.nc:] = second.z[3 * self.model.nc:]
        # leave the semi-implicit kernel at this step's start (phi of q_k)
        self._solve(self._kernels(terrain)[0], q, v, u, dt, terrain, semi.basis)
        self._kernel = kernel
        return StepResult(second.q, second.v, impulses, max(first.residual, second.residual),
                          first.pivots + second.pivots, second.basis,
                          fallback=" ".join(dict.fromkeys(
                              [SUB_STEPS] + first.fallback.split() + second.fallback.split())))

    def _mode_continuation(self, kernel, q, v, u, dt, terrain, start: StepResult,
                           basis) -> StepResult | None:
        """Newton's iteration on the step's equations with the complementary basis
        ``basis`` held (each iteration the kernel's guessed-basis solve), from ``start``;
        the converged point if it solves the step (merit within ``implicit_tol``), else
        None (also as soon as an iteration changes v no less than the one before)."""
        basis = np.asarray(basis, dtype=float).copy()
        out, sl = kernel.out, kernel.out_slices
        point = start
        last_change = float("inf")
        for _ in range(self.max_newton):
            self._load(kernel, q, v, u, dt, terrain, basis, point.v, point.z, 1.0)
            residual = float(out[sl["residual"]][0])
            z = out[sl["z"]].copy()
            if not (np.all(np.isfinite(z)) and math.isfinite(residual)):
                return None
            if residual <= self.feasibility_tol:
                z = np.maximum(z, 0.0)
            trial = StepResult(out[sl["q_next"]].copy(), out[sl["v_next"]].copy(), z,
                               residual, 0, basis.copy())
            change = float(np.max(np.abs(trial.v - point.v)))
            point = trial
            if change <= self.newton_tol * (1.0 + float(np.max(np.abs(trial.v)))):
                merit = self._merit(kernel, q, v, u, dt, terrain, point)
                if merit > self.implicit_tol:
                    return None
                point.z = np.maximum(point.z, 0.0)     # -z <= merit: round-off
                return point
            if change >= last_change:
                # not contracting: the mode's equations have no solution near the start
                # (their roots far away are no motion of this step)
                return None
            last_change = change
        return None

    def _merit(self, kernel, q, v, u, dt, terrain, point: StepResult, newton=1.0) -> float:
        """The residual of the implicit step's equations at ``point`` (its v and z); the
        kernel is left holding the step's LCP linearized there."""
        self._load(kernel, q, v, u, dt, terrain, point.basis, point.v, point.z, newton)
        return float(kernel.out[kernel.out_slices["merit"]][0])

    def _damped_iteration(self, kernel, q, v, u, dt, terrain, start: StepResult):
        """Newton's iteration with a backtracking line search on the step's merit (the
        max-norm of its equations' residual), from ``start``: each iteration's LCP
        solution gives the direction (v+ - v_hat, z - z_hat) and the step is halved until
        the merit falls by a share of the step (Armijo); a direction that does not
        descend is tried again from the fixed-point iteration's LCP. None if it ends
        without reaching ``implicit_tol``."""
        newton = 1.0
        point = start
        merit = self._merit(kernel, q, v, u, dt, terrain, point, newton)
        fallbacks: list[str] = []
        for _ in range(self.max_newton):
            if merit <= self.implicit_tol:
                point.residual = merit
                point.fallback = " ".join(dict.fromkeys(fallbacks))
                return point
            trial = self._solve_loaded(kernel, q, dt, point.basis)
            accepted = None
            if not trial.failure:
                fallbacks += trial.fallback.split()
                dv, dz = trial.v - point.v, trial.z - point.z
                alpha = 1.0
                for _ in range(7):
                    candidate = StepResult(q + dt * (point.v + alpha * dv),
                                           point.v + alpha * dv, point.z + alpha * dz,
                                           float("nan"), trial.pivots, trial.basis)
                    value = self._merit(kernel, q, v, u, dt, terrain, candidate, newton)
                    if value <= (1.0 - 1e-4 * alpha) * merit:
                        accepted = (candidate, value)
                        break
                    alpha *= 0.5
            if accepted is None:
                if not newton:
                    return None
                newton = 0.0
                merit = self._merit(kernel, q, v, u, dt, terrain, point, newton)
                continue
            point, merit = accepted
        return None

    def _solve(self, kernel, q, v, u, dt, terrain, basis, v_hat=None, z_hat=None,
               newton=1.0) -> StepResult:
        self._load(kernel, q, v, u, dt, terrain, basis, v_hat, z_hat, newton)
        return self._solve_loaded(kernel, q, dt, basis)

    def _solve_loaded(self, kernel, q, dt, basis) -> StepResult:
        """The step's LCP as the kernel last evaluated it: the guessed basis's solution if
        it holds, else Lemke's."""
        out, sl = kernel.out, kernel.out_slices
        residual = out[sl["residual"]][0]
        if residual <= self.feasibility_tol:
            z = np.maximum(out[sl["z"]], 0.0)
            return StepResult(out[sl["q_next"]].copy(), out[sl["v_next"]].copy(), z,
                              float(residual), 0, np.asarray(basis, dtype=float).copy())
        if "merit" in kernel.out_slices:         # the implicit kernel
            return self._robust_lemke_step(kernel, q, dt)
        return self._lemke_step(kernel, q, dt)

    def _lcp_parts(self, kernel):
        out, sl, n = kernel.out, kernel.out_slices, self.n_lcp
        A = out[sl["A"]].reshape((n, n), order="F").copy()
        b = out[sl["b"]].copy()
        v_free = out[sl["v_free"]].copy()
        W = out[sl["W"]].reshape((self.model.nq, -1), order="F").copy()
        return A, b, v_free, W

    def _robust_lemke_step(self, kernel, q, dt) -> StepResult:
        """The implicit iteration's LCP by :func:`.lcp.solve_lcp` (Lemke, other covering
        vectors, a regularized matrix whose solution solves the true LCP within
        ``feasibility_tol``); a failure when none of them solves it."""
        A, b, v_free, W = self._lcp_parts(kernel)
        n = self.n_lcp
        z, _, status, how = solve_lcp(A, b, self.feasibility_tol)
        if not how:
            return StepResult(np.full_like(q, np.nan), np.full_like(q, np.nan),
                              np.full(n, np.nan), float("nan"), status.pivots, np.zeros(n),
                              f"Lemke: {status.code} after {status.pivots} pivots "
                              f"({status.message}), with other covering vectors and "
                              f"regularized too")
        v_next = v_free + W @ z[:W.shape[1]]
        basis = np.asarray(status.basis, dtype=float) if status.basis else (z > 0).astype(float)
        return StepResult(q + dt * v_next, v_next, z, complementarity_residual(A, b, z),
                          max(status.pivots, 1), basis,
                          fallback="" if how == FIRST_PATH else how)

    def _lemke_step(self, kernel, q, dt) -> StepResult:
        A, b, v_free, W = self._lcp_parts(kernel)
        n = self.n_lcp
        z, w, status = lemke(A, b)
        failure = ""
        if not status.ok:
            failure = f"Lemke: {status.code} after {status.pivots} pivots ({status.message})"
            scale = 1.0 + float(np.abs(A).max())
            for eps in REGULARIZATIONS:
                z, w, reg = lemke(A + eps * scale * np.eye(n), b)
                if reg.ok:
                    failure += f"; solved the regularized LCP A + {eps * scale:.1e} I instead"
                    status = reg
                    break
            else:
                failure += "; the regularized LCPs failed too"
                return StepResult(np.full_like(q, np.nan), np.full_like(q, np.nan),
                                  np.full(n, np.nan), float("nan"), status.pivots,
                                  np.zeros(n), failure)
        residual = complementarity_residual(A, b, z)
        v_next = v_free + W @ z[:W.shape[1]]
        q_next = q + dt * v_next
        basis = np.asarray(status.basis, dtype=float) if status.basis else (z > 0).astype(float)
        return StepResult(q_next, v_next, z, residual, max(status.pivots, 1), basis, failure)

    def contact_distance(self, q, height: float, terrain: Terrain | None = None
                         ) -> np.ndarray:
        """phi(q) against terrain at ``height`` (or against ``terrain``'s profile, when it
        has one), one value per contact."""
        if terrain is not None and terrain.profile is not None:
            semi = self._kernels(terrain)[0]
            self._load(semi, q, np.zeros(self.model.nq), np.zeros(self.model.nu), 1.0,
                       terrain, np.zeros(self.n_lcp))
            return semi.out[semi.out_slices["phi"]].copy()
        return np.asarray(self._phi_function(q, height)).ravel()

    # -- a whole run ----------------------------------------------------------------------
    def simulate(self, q0, v0, controls, knot_times, terrain: Terrain, dt: float,
                 record_lcp: bool = False, controller=None) -> dict:
        """Replay ``controls`` (row k held on [knot_times[k], knot_times[k+1])).

        ``controller``: None (open loop) or ``(k, t, q, v, contact) -> u`` called at
        every step (k the knot interval of the step's start time; ``contact`` the
        :class:`ContactReport` of the step before, None at the first step), which
        replaces the held control.

        Runs from knot_times[0] to knot_times[-1] in steps of ``dt`` (the last one
        shortened if ``dt`` does not divide the horizon). Returns the arrays of a
        :class:`ReplayResult` (see there) as a dict.
        """
        m = self.model
        nq, nc = m.nq, m.nc
        controls = np.atleast_2d(np.asarray(controls, dtype=float))
        knot_times = np.asarray(knot_times, dtype=float)
        t0, t_end = float(knot_times[0]), float(knot_times[-1])
        horizon = t_end - t0
        if not dt > 0:
            raise ValueError(f"dt: must be > 0, got {dt}")
        steps = max(1, int(math.ceil(horizon / dt - 1e-9)))
        times = t0 + dt * np.arange(steps + 1)
        times[-1] = t_end
        K = steps
        q, v = np.empty((K + 1, nq)), np.empty((K + 1, nq))
        u_used = np.empty((K, m.nu))
        z_all = np.full((K, self.n_lcp), np.nan)
        residuals = np.full(K, np.nan)
        pivots = np.zeros(K, dtype=int)
        failures = []
        fallbacks: dict[str, int] = {}
        q[0], v[0] = q0, v0
        basis = np.zeros(self.n_lcp)
        # zero-order hold: the knot interval containing each step's start time
        eps = 1e-9 * max(dt, 1e-12)
        k_index = np.clip(np.searchsorted(knot_times, times[:-1] + eps, side="right") - 1,
                          0, controls.shape[0] - 1)
        lcps: list | None = [] if record_lcp else None
        phi = np.full((K + 1, nc), np.nan)
        semi_kernel = self._kernels(terrain)[0]
        phi_slice = semi_kernel.out_slices["phi"]
        status = STATUS_OK
        stop_reason = ""
        done = K
        for i in range(K):
            h = times[i + 1] - times[i]
            u = controls[k_index[i]] if controller is None else \
                controller(k_index[i], times[i], q[i], v[i], ContactReport(
                    int(k_index[i - 1]), z_all[i - 1, :nc] / (times[i] - times[i - 1]))
                    if i else None)
            u_used[i] = u
            step = self.step(q[i], v[i], u, h, terrain, basis)
            phi[i] = semi_kernel.out[phi_slice]
            if lcps is not None:
                lcps.append(self.last_lcp())
            if step.failure:
                failures.append((float(times[i]), step.failure))
                status = STATUS_LCP_FAILURES
            if step.failure and not math.isfinite(step.residual):
                status = STATUS_ABORTED
                stop_reason, done = STOP_LCP, i
                break
            # (one dot product each: NaN fails the comparison too)
            if not (step.q @ step.q < DIVERGENCE ** 2 and step.v @ step.v < DIVERGENCE ** 2):
                failures.append((float(times[i]), f"state diverged (|q| or |v| >= {DIVERGENCE:g} "
                                 "or not finite): replay stopped"))
                status = STATUS_ABORTED
                stop_reason, done = STOP_DIVERGED, i
                break
            for name in step.fallback.split():
                fallbacks[name] = fallbacks.get(name, 0) + 1
            q[i + 1], v[i + 1] = step.q, step.v
            z_all[i] = step.z
            residuals[i] = step.residual
            pivots[i] = step.pivots
            basis = step.basis
        if status == STATUS_ABORTED:
            q[done + 1:] = np.nan
            v[done + 1:] = np.nan
        if status != STATUS_ABORTED:
            phi[K] = self.contact_distance(q[K], terrain.height, terrain)
        h_steps = np.diff(times)[:, None]
        p = z_all[:, :3 * nc]
        out = {
            "time": times, "q": q, "v": v, "u": u_used,
            "lambda_normal": p[:, :nc] / h_steps,
            "lambda_tangent": (np.stack([p[:, nc:2 * nc], p[:, 2 * nc:3 * nc]], axis=2)
                               / h_steps[:, :, None]),
            "gamma": z_all[:, 3 * nc:4 * nc],
            "contact_distance": phi,
            "lcp_residual": residuals, "lcp_pivots": pivots,
            "lcp_failures": failures, "step_fallbacks": fallbacks,
            "status": status, "stop_reason": stop_reason,
            "stop_time": float(times[done]) if stop_reason else float("nan"),
        }
        if record_lcp:
            out["lcp_problems"] = lcps
            out["lcp_solutions"] = z_all
        return out


_SIMULATORS: dict[tuple, Simulator] = {}


def get_simulator(model: str, integrator: str = "semi-implicit",
                  joint_stops: bool = False) -> Simulator:
    """This process's simulator for ``model`` (built once, well under a second)."""
    key = (model, integrator, bool(joint_stops))
    if key not in _SIMULATORS:
        _SIMULATORS[key] = Simulator(model, integrator=integrator, joint_stops=joint_stops)
    return _SIMULATORS[key]


@dataclass
class ReplayResult:
    """One open-loop replay of a plan's controls on one terrain.

    Arrays: ``time``, ``q``, ``v``, ``contact_distance`` have one row per time step
    point (K + 1); ``u``, ``lambda_normal`` (N), ``lambda_tangent`` (N, K x nc x 2:
    +t then -t), ``gamma`` (m/s), ``lcp_residual`` and ``lcp_pivots`` one per step
    (K). Forces are contact impulses divided by the step length, whatever the
    plan's ``force_units``. ``final_position_error`` is the final x minus the goal's
    x (signed: negative is short of the goal), the paper's metric.
    ``lcp_failures`` lists (time, message) of the steps whose LCP Lemke's method
    did not solve. ``outcome`` says how the replay ended (reached, missed, fell,
    joint_limit, diverged, lcp_failed: :mod:`.outcomes`), ``goal_distance`` how far
    (m) the robot's points end from their places at the goal, against
    ``goal_tolerance``; ``stop_reason`` why the simulator stopped early (or "").
    """

    model: str
    terrain: Terrain
    dt: float
    time: np.ndarray
    q: np.ndarray
    v: np.ndarray
    u: np.ndarray
    lambda_normal: np.ndarray
    lambda_tangent: np.ndarray
    gamma: np.ndarray
    contact_distance: np.ndarray
    lcp_residual: np.ndarray
    lcp_pivots: np.ndarray
    final_state: np.ndarray
    goal_state: np.ndarray
    final_position_error: float
    lcp_failures: list = field(default_factory=list)
    status: str = STATUS_OK
    joint_limit_violation: float = 0.0
    plan: dict = field(default_factory=dict)
    coordinate_names: list = field(default_factory=list)
    contact_names: list = field(default_factory=list)
    wall_time: float = 0.0
    force_units: str = "force"
    integrator: str = "semi-implicit"
    controller: str = "open-loop"
    tracking_rms: float = float("nan")
    tracking_max: float = float("nan")
    position_tracking_max: float = float("nan")
    control_effort: float = float("nan")
    mode_mismatch: float = float("nan")
    # controller "mpc": its re-solves (simulation/mpc.py RecedingHorizon.summary)
    mpc: dict = field(default_factory=dict)
    # the verdict on the replay (simulation/outcomes.py judge): a ReplayOutcome value
    # ("" in a replay recorded before outcomes) and what it rests on
    outcome: str = ""
    goal_tolerance: float = GOAL_TOLERANCE
    goal_distance: float = float("nan")
    min_body_clearance: float = float("nan")
    fall_time: float = float("nan")
    joint_limit_time: float = float("nan")
    stop_reason: str = ""
    stop_time: float = float("nan")
    joint_stops: bool = False           # the simulator had the joint limits as stops
    # start_on_terrain: the vertical moves of the plan's first state ("start") and of
    # its goal ("goal") onto the replayed ground (start.TerrainStart.to_dict); empty
    # when the replay starts at the plan's first state
    terrain_start: dict = field(default_factory=dict)
    # steps the implicit integrator solved by a fallback, per fallback (Simulator's
    # _implicit_step: line_search, sub_steps, covering_vector, regularized)
    step_fallbacks: dict = field(default_factory=dict)

    ARRAYS = ("time", "q", "v", "u", "lambda_normal", "lambda_tangent", "gamma",
              "contact_distance", "lcp_residual", "lcp_pivots", "final_state", "goal_state")

    @property
    def steps(self) -> int:
        return int(self.u.shape[0])

    @property
    def max_lcp_residual(self) -> float:
        r = self.lcp_residual[np.isfinite(self.lcp_residual)]
        return float(r.max()) if r.size else float("nan")

    @property
    def clearance(self) -> np.ndarray:
        """Lowest contact's distance to the true terrain at each time point."""
        return np.min(self.contact_distance, axis=1)

    def to_dict(self) -> dict:
        out = {}
        for key in self.__dataclass_fields__:
            value = getattr(self, key)
            if isinstance(value, np.ndarray):
                value = np.where(np.isfinite(value), value, np.nan).tolist() \
                    if value.dtype.kind == "f" else value.tolist()
                value = nan_to_none(value)
            elif isinstance(value, Terrain):
                value = value.to_dict()
            elif isinstance(value, float) and not math.isfinite(value):
                value = None
            elif key == "lcp_failures":
                value = [[float(t), str(msg)] for t, msg in value]
            out[key] = value
        return out

    @classmethod
    def from_dict(cls, data: dict) -> ReplayResult:
        data = dict(data)
        for key in cls.ARRAYS:
            if key in data:
                dtype = int if key == "lcp_pivots" else float
                data[key] = np.asarray(none_to_nan(data[key]), dtype=dtype)
        data["terrain"] = Terrain.from_dict(data["terrain"])
        if data.get("final_position_error") is None:
            data["final_position_error"] = float("nan")
        for key in ("goal_distance", "min_body_clearance", "fall_time", "joint_limit_time",
                    "stop_time"):
            if key in data and data[key] is None:      # NaN, written as null
                data[key] = float("nan")
        data["lcp_failures"] = [(float(t), str(msg)) for t, msg in data.get("lcp_failures", [])]
        known = set(cls.__dataclass_fields__)
        return cls(**{k: v for k, v in data.items() if k in known})

    @property
    def success(self) -> bool:
        """The replay reached its goal (:attr:`outcome` is ``reached``)."""
        return self.outcome == ReplayOutcome.REACHED

    def summary(self) -> str:
        return (f"{self.model} {self.plan.get('method', '?')} on {self.terrain.label()}: "
                f"{self.outcome or self.status} (goal distance {self.goal_distance:.3f} m, "
                f"tolerance {self.goal_tolerance:g} m), "
                f"final error {self.final_position_error:+.4f} m, {self.steps} steps, "
                f"max LCP residual {self.max_lcp_residual:.1e}, "
                f"{len(self.lcp_failures)} LCP failures ({self.status})")


def plan_info(plan) -> dict:
    """What a replay records of the plan it replays."""
    req = plan.request
    return {key: getattr(req, key) for key in
            ("request_id", "model", "method", "contact_handling", "friction_mean",
             "friction_sigma", "height_mean", "height_sigma", "duration", "knots")
            } | {"status": str(plan.status), "force_units": plan.force_units}


def register_plan_robot(plan) -> str:
    """The name of ``plan``'s robot, registered in this process first when it comes
    from a robot description (the plan's ``robot_description``) not yet loaded here."""
    model_name = plan.request.model
    if getattr(plan.request, "robot_description", "") and model_name not in robot_names():
        get_robot(plan.request.robot_description)    # a robot from URDF, loaded here
    return model_name


def replay(plan, terrain: Terrain, dt: float | None = None, *,
           simulator: Simulator | None = None, record_lcp: bool = False,
           integrator: str = "semi-implicit", controller=None,
           replan_every: int | None = None,
           goal_tolerance: float = GOAL_TOLERANCE, joint_stops: bool = False,
           start_on_terrain: bool = False) -> ReplayResult:
    """Replay ``plan``'s controls on ``terrain``: open loop, or closed loop around it.

    ``controller``: None or ``"open-loop"`` (the plan's controls held between knots),
    ``"tvlqr"`` (a time-varying LQR around the plan on its planned contact modes,
    saturated: :mod:`.tracking`), or a :class:`~.tracking.TrackingGains`, or ``"mpc"``
    (re-solving the plan's problem from the simulated state: :mod:`.mpc`) or a
    :class:`~.mpc.RecedingHorizon` (``replan_every``: its re-solve interval in knots), or
    a picklable callable that makes one from the plan (``functools.partial(RecedingHorizon,
    window=8)``: one per replay, also across :func:`replay_many`'s workers).
    Every result carries the tracking metrics (:func:`.tracking.tracking_metrics`).

    Starts at the plan's first state (with ``start_on_terrain``: that state moved
    vertically so that its contacts standing on the planned ground stand on
    ``terrain``, and the goal it is judged against moved alike: :mod:`.start`; the
    moves are recorded in the result's ``terrain_start``) and runs its whole horizon
    with the controls held between knots; ``dt`` defaults to the plan's knot step and
    may be smaller (not larger: a step longer than a knot interval would skip controls).
    ``integrator`` picks the simulator's (see :class:`Simulator`) unless
    ``simulator`` is given, and so does ``joint_stops`` (the joint limits as stops in
    the step's LCP, :class:`Simulator`). The result's ``outcome`` is judged with
    ``goal_tolerance`` (m; :func:`.outcomes.judge`).
    """
    if plan.u is None or plan.q is None or plan.time is None:
        raise ValueError(f"replay: the plan has no trajectory (status {plan.status!r})")
    model_name = register_plan_robot(plan)
    sim = simulator or get_simulator(model_name, integrator, joint_stops)
    if sim.model.name != model_name:
        raise ValueError(f"replay: simulator is for {sim.model.name!r}, plan for {model_name!r}")
    knot_times = np.asarray(plan.time, dtype=float)
    h = float(np.min(np.diff(knot_times)))
    dt = h if dt is None else float(dt)
    if not (dt > 0 and math.isfinite(dt)):
        raise ValueError(f"dt: must be a positive number, got {dt}")
    if dt > h * (1 + 1e-9):
        raise ValueError(f"dt: {dt} is longer than the plan's knot step {h}")
    from . import mpc, tracking
    gains = controller if isinstance(controller, tracking.TrackingGains) else None
    horizon = None if gains is not None else mpc.horizon_for(plan, controller, replan_every)
    if gains is None and horizon is None and controller not in (None, "open-loop"):
        if controller != "tvlqr":
            raise ValueError(f"controller: expected one of {tracking.CONTROLLERS}, "
                             f"got {controller!r}")
        gains = tracking.tvlqr(plan, sim.model)
    control = gains.control if gains is not None else \
        horizon.control if horizon is not None else None
    m = sim.model
    q0 = np.asarray(plan.q[0], dtype=float)
    goal = np.asarray(plan.request.goal_state, dtype=float)
    moves: dict = {}
    if start_on_terrain:
        q0, goal, moves = _on_terrain(sim, plan, q0, goal, terrain)
    start = _time.perf_counter()
    arrays = sim.simulate(q0, plan.v[0], plan.u, knot_times, terrain, dt, record_lcp,
                          controller=control)
    wall = _time.perf_counter() - start
    valid = np.flatnonzero(np.all(np.isfinite(arrays["q"]), axis=1))
    last = valid[-1]
    final = np.concatenate([arrays["q"][last], arrays["v"][last]])
    x_index = list(m.coordinate_names).index("x") if "x" in m.coordinate_names else 0
    error = float(final[x_index] - goal[x_index]) if arrays["status"] != STATUS_ABORTED \
        else float("nan")
    qv = arrays["q"][valid]
    violation = float(max(0.0, np.max(np.maximum(m.q_lower - qv, qv - m.q_upper),
                                      initial=0.0)))
    extra = {k: arrays.pop(k) for k in ("lcp_problems", "lcp_solutions") if k in arrays}
    result = ReplayResult(
        model=model_name, terrain=terrain, dt=dt, final_state=final, goal_state=goal,
        final_position_error=error, joint_limit_violation=violation, plan=plan_info(plan),
        coordinate_names=list(m.coordinate_names), contact_names=list(m.contact_names),
        wall_time=wall, integrator=sim.integrator, joint_stops=sim.joint_stops,
        terrain_start=moves,
        controller="tvlqr" if gains is not None else "mpc" if horizon is not None
        else "open-loop", **arrays)
    verdict = judge(m, arrays["time"], arrays["q"], terrain, goal[:m.nq], plan.q,
                    float(plan.request.height_mean), arrays["stop_reason"],
                    arrays["stop_time"], goal_tolerance)
    for key, value in verdict.items():
        setattr(result, key, value)
    if horizon is not None:
        result.mpc = horizon.summary()
    for key, value in tracking.tracking_metrics(result, plan).items():
        setattr(result, key, value)
    if record_lcp:
        result.lcp_problems = extra["lcp_problems"]      # type: ignore[attr-defined]
        result.lcp_solutions = extra["lcp_solutions"]    # type: ignore[attr-defined]
    return result


def _on_terrain(sim: Simulator, plan, q0: np.ndarray, goal: np.ndarray, terrain: Terrain
                ) -> tuple[np.ndarray, np.ndarray, dict]:
    """The start configuration and the goal state moved onto ``terrain`` (:mod:`.start`),
    and the record of both moves."""
    from .start import terrain_start
    m = sim.model
    planned = nominal_terrain(plan.request)
    moves = {}
    for key, q in (("start", q0), ("goal", goal[:m.nq])):
        gap = sim.contact_distance(q, planned.height, planned)
        moves[key] = terrain_start(m, q, gap, planned, terrain)
    goal = goal.copy()
    goal[:m.nq] = moves["goal"].apply(m, goal[:m.nq])
    return moves["start"].apply(m, q0), goal, {k: v.to_dict() for k, v in moves.items()}


def contact_mode(z, slide, tol: float = 1e-6) -> np.ndarray:
    """The complementary basis (1.0: z_i basic) of a step's contact solution ``z = (p_N,
    p_T+, p_T-, gamma)`` with the contacts' sliding speeds ``slide = J_T v+``: what a
    step continuing it guesses (:meth:`Simulator.step`'s ``basis``).

    Per contact: p_N basic where it pushes (> ``tol``); a contact sliding (gamma >
    ``tol``) or in the air has gamma basic (gamma = |slide|) and the friction impulse
    opposing the slide (p_T- for slide >= 0, else p_T+); a sticking contact has the
    larger of p_T+ and p_T- basic.
    """
    z = np.asarray(z, dtype=float)
    slide = np.asarray(slide, dtype=float).ravel()
    nc = slide.size
    p_n, p_plus, p_minus, gamma = (z[i * nc:(i + 1) * nc] for i in range(4))
    basis = np.zeros(4 * nc)
    for c in range(nc):
        pushing = p_n[c] > tol
        basis[c] = float(pushing)
        if pushing and gamma[c] <= tol:                   # sticking
            basis[(2 if p_minus[c] > p_plus[c] else 1) * nc + c] = 1.0
        else:                                             # sliding, or in the air
            basis[3 * nc + c] = 1.0
            basis[(2 if slide[c] >= 0 else 1) * nc + c] = 1.0
    return basis


def _plan_impulses(plan, k: int) -> np.ndarray:
    """The plan's contact solution on knot interval k, in a step's units (impulses)."""
    h = float(plan.time[k + 1] - plan.time[k])
    scale = 1.0 if plan.force_units == "impulse" else h
    return np.concatenate([np.asarray(plan.lambda_normal[k]) * scale,
                           np.asarray(plan.lambda_tangent_pos[k]) * scale,
                           np.asarray(plan.lambda_tangent_neg[k]) * scale,
                           np.asarray(plan.gamma[k])])


def step_defects(plan, integrator: str = "implicit",
                 simulator: Simulator | None = None) -> dict:
    """Does the simulator agree with ``plan``, one knot interval at a time?

    From each knot k of the plan (its state, its control, the plan's own terrain) one
    simulator step of the knot step, continuing the plan's contact mode of the interval
    before (:func:`contact_mode`, the guess a replay's step makes); its defect is the
    largest difference of the state it reaches from the plan's knot k+1 (``max |q -
    q_plan|``, ``max |v - v_plan|``). A plan that satisfies the simulator's equations (the implicit
    integrator is the planner's backward Euler) has defects at the planner's tolerance;
    large ones say where plan and simulation part: a contact the simulator resolves
    otherwise (the step's contact problem may have more than one solution) or a step it
    cannot solve (``failures``, as :attr:`ReplayResult.lcp_failures`).

    Returns ``defect`` (per interval), ``max``, ``knot`` (of the largest), ``median``,
    ``failures`` ``[(knot, message)]`` and ``fallbacks`` ``{name: [knot, ...]}`` (the
    implicit step's fallbacks that solved a step, :attr:`StepResult.fallback`).
    """
    model_name = register_plan_robot(plan)
    sim = simulator or get_simulator(model_name, integrator)
    terrain = nominal_terrain(plan.request)
    t = np.asarray(plan.time, dtype=float)
    defect = np.zeros(len(t) - 1)
    failures = []
    fallbacks: dict[str, list[int]] = {}
    m = sim.model
    previous = None
    for k in range(len(t) - 1):
        if k and plan.lambda_normal is not None:
            # the step continues the plan's contact mode on the interval before
            slide = np.asarray(m.tangent_jacobian(plan.q[k]), dtype=float) @ plan.v[k]
            previous = contact_mode(_plan_impulses(plan, k - 1), slide)
            previous = np.concatenate([previous, np.zeros(sim.n_lcp - previous.size)])
        r = sim.step(plan.q[k], plan.v[k], plan.u[k], float(t[k + 1] - t[k]), terrain,
                     previous)
        defect[k] = max(float(np.max(np.abs(r.q - plan.q[k + 1]))),
                        float(np.max(np.abs(r.v - plan.v[k + 1]))))
        if r.failure:
            failures.append((k, r.failure))
        for name in r.fallback.split():
            fallbacks.setdefault(name, []).append(k)
    finite = np.where(np.isfinite(defect), defect, np.inf)
    return {"defect": defect, "max": float(np.max(finite)), "knot": int(np.argmax(finite)),
            "median": float(np.median(finite)), "failures": failures, "fallbacks": fallbacks}


def _replay_serial(plan, terrains, dt, integrator, controller, replan_every,
                   goal_tolerance=GOAL_TOLERANCE, joint_stops=False,
                   start_on_terrain=False) -> list[ReplayResult]:
    """``plan`` on each terrain in this process; a ``"tvlqr"`` controller's gains are
    computed once for all of them."""
    if controller == "tvlqr":
        from .tracking import tvlqr
        controller = tvlqr(plan, get_simulator(register_plan_robot(plan), integrator).model)
    return [replay(plan, t, dt, integrator=integrator, controller=controller,
                   replan_every=replan_every, goal_tolerance=goal_tolerance,
                   joint_stops=joint_stops, start_on_terrain=start_on_terrain)
            for t in terrains]


def _replay_chunk(plan_dict: dict, terrains: list[dict], dt, integrator="semi-implicit",
                  controller=None, replan_every=None, goal_tolerance=GOAL_TOLERANCE,
                  joint_stops=False, start_on_terrain=False):
    from ..result import PlanResult
    plan = PlanResult.from_dict(plan_dict)
    return [r.to_dict() for r in _replay_serial(plan, [Terrain.from_dict(t) for t in terrains],
                                                dt, integrator, controller, replan_every,
                                                goal_tolerance, joint_stops,
                                                start_on_terrain)]


def replay_many(plan, terrains: Sequence[Terrain], dt: float | None = None,
                workers: int = 1, integrator: str = "semi-implicit",
                controller: str | None = None,
                replan_every: int | None = None,
                goal_tolerance: float = GOAL_TOLERANCE,
                joint_stops: bool = False,
                start_on_terrain: bool = False) -> list[ReplayResult]:
    """Replay ``plan`` on every terrain; ``workers > 1`` spreads them over processes.

    ``controller`` as :func:`replay` (a name: the gains are computed once per process);
    ``goal_tolerance`` (m), ``joint_stops`` and ``start_on_terrain`` as :func:`replay`.

    The results are in the order of ``terrains`` and do not depend on ``workers``.
    """
    terrains = list(terrains)
    if workers is None or workers <= 1 or len(terrains) <= 1:
        return _replay_serial(plan, terrains, dt, integrator, controller, replan_every,
                              goal_tolerance, joint_stops, start_on_terrain)
    import multiprocessing

    workers = min(int(workers), len(terrains))
    chunks = [terrains[i::workers] for i in range(workers)]
    plan_dict = plan.to_dict()
    with ProcessPoolExecutor(max_workers=workers,
                             mp_context=multiprocessing.get_context("spawn")) as pool:
        futures = [pool.submit(_replay_chunk, plan_dict, [t.to_dict() for t in c], dt,
                               integrator, controller, replan_every, goal_tolerance,
                               joint_stops, start_on_terrain) for c in chunks]
        parts = [f.result() for f in futures]
    out: list = [None] * len(terrains)
    for i, part in enumerate(parts):
        for j, r in enumerate(part):
            out[i + j * workers] = ReplayResult.from_dict(r)
    return out


def error_stats(values) -> dict:
    """Statistics of final errors: {"count", "mean", "std", "min", "max", "range"}.

    Over the finite values only (``count`` of them); NaN for each statistic when
    there is none. ``std`` is the population standard deviation (numpy's default),
    ``range`` is max - min. The one definition of the replay summaries, the
    ``erm-plan replay`` printout and the study's table.
    """
    a = np.asarray(values, dtype=float).ravel()
    a = a[np.isfinite(a)]
    if not a.size:
        nan = float("nan")
        return {"count": 0, "mean": nan, "std": nan, "min": nan, "max": nan, "range": nan}
    return {"count": int(a.size), "mean": float(a.mean()), "std": float(a.std()),
            "min": float(a.min()), "max": float(a.max()), "range": float(a.max() - a.min())}


def write_replays(path: str | os.PathLike, replays: Sequence[ReplayResult],
                  extra: dict | None = None) -> None:
    """Write a replay set as JSON (atomically)."""
    stats = error_stats([r.final_position_error for r in replays])
    data = dict(extra or {})
    data["summary"] = {
        "count": len(replays),
        **{f"final_error_{key}": stats[key] if stats["count"] else None
           for key in ("mean", "std", "min", "max", "range")},
        "outcomes": outcome_counts(r.outcome for r in replays),
        "success_rate": nan_to_none(success_rate([r.outcome for r in replays])),
        "lcp_failures": int(sum(len(r.lcp_failures) for r in replays)),
        "max_lcp_residual": float(np.nanmax([r.max_lcp_residual for r in replays]))
        if replays else None,
    }
    data["replays"] = [r.to_dict() for r in replays]
    write_json_atomic(path, data, prefix=".replay-")


def read_replays(path: str | os.PathLike) -> tuple[list[ReplayResult], dict]:
    data = read_json(path)
    return [ReplayResult.from_dict(r) for r in data.get("replays", [])], data
