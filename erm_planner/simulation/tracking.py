"""Closed-loop replay: a time-varying LQR that tracks a plan in the simulator.

The plan's contact mode sequence is read from its forces: at knot interval k a
contact is *active* where ``lambda_N > threshold`` (relative to the plan's largest
normal force), *sliding* where its sliding speed ``gamma`` is above the threshold
too, *sticking* otherwise. The mode fixes the complementary basis of the
simulator's step LCP (:mod:`.simulator`):

* active: ``p_N`` basic, i.e. ``phi(q_k)/dt + J_N v_{k+1} = 0`` (the contact stays closed);
* sticking: the tangential impulse of the plan's sign basic (``J_T v_{k+1} = 0``), gamma 0;
* sliding: gamma basic (``mu p_N = p_T+ + p_T-``) and the impulse opposing the slide basic;
* inactive: every impulse zero (free flight).

With the basis fixed, the step ``x_{k+1} = f_s(x_k, u_k)`` is smooth: the LCP becomes
a linear system whose rows are the active contact constraints as equalities. Its
Jacobians ``A_k = df/dx``, ``B_k = df/du`` at the plan's ``(x_k, u_k)`` (CasADi, of
the robot model's symbolic M, C, J_N, J_T and phi) define the time-varying linear
model of the planned mode sequence; a backward Riccati recursion with the scenario's
state and control weights gives ``K_k``, and the control applied at a simulation
step in knot interval k is

    u = clip(u_k - K_k (x - x_ref(t)), u_lower, u_upper)

with ``x_ref(t)`` the plan's state interpolated linearly in time. The saturation is at
the actuator limits of the plan's request (``control_limits``: every robot's scenario
sets them), otherwise at ``saturation_factor`` times the plan's peak control per
channel.

Contact timing: the gains of knot k are those of the plan's contact mode at k; they
assume the robot's contacts are where the plan's are. The simulator reports, at every
step, the normal forces of the step before and its knot interval p
(:class:`.simulator.ContactReport`); a contact is active where its force exceeds the
planned modes' threshold. The robot is on schedule when each contact is as the plan
has it at p, or at p - 1 (within an interval where the plan makes or breaks a contact
the simulator's shorter steps see it either way). Off schedule (a touchdown later or
earlier than planned, a lift-off that did not happen) the gains come from the plan's
*nearest interval in the robot's contact state*: the interval i whose planned active
set differs from the reported one in the fewest contacts, the nearest to p among
those (j = i):

    u = clip(u_k - K_j (x - x_ref(t)), u_lower, u_upper),

the reference and its feed-forward still the plan's at time t. A touchdown that comes
late thus keeps flight gains (made for a free leg) until the foot is down, where
gains made for stance would push against a ground that is not there; the planned mode
sequence is never imposed on a robot whose contacts are elsewhere
(``switching=False`` gives the fixed-schedule controller).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from ..robots import RobotModel, get_robot

CONTROLLERS = ("open-loop", "tvlqr", "mpc")   # mpc: simulation/mpc.py
MODE_NONE, MODE_STICK, MODE_SLIDE = 0, 1, 2
MODE_NAMES = ("none", "stick", "slide")
# relative force threshold (of the plan's peak normal force) for "in contact"
CONTACT_THRESHOLD = 1e-3
SATURATION_FACTOR = 1.5
TERMINAL_WEIGHT = 10.0
# the tracking R is the plan's control weights scaled down to at most this entry: the
# planner's R (the block's 100) weighs effort against reaching the goal, far too much
# for a tracking controller
MAX_CONTROL_WEIGHT = 1e-2


def contact_modes(lambda_normal, gamma, threshold: float = CONTACT_THRESHOLD,
                  scale: float | None = None, gamma_threshold: float = 1e-4) -> np.ndarray:
    """Per step and contact: MODE_NONE, MODE_STICK or MODE_SLIDE (an int array).

    ``lambda_normal`` and ``gamma`` are (K, nc); a contact is active where its normal
    force exceeds ``threshold * scale`` (``scale`` default: the largest |lambda_N|),
    sliding where it is active and gamma exceeds ``gamma_threshold`` (m/s).
    """
    ln = np.nan_to_num(np.atleast_2d(np.asarray(lambda_normal, dtype=float)))
    g = np.nan_to_num(np.atleast_2d(np.asarray(gamma, dtype=float)))
    if scale is None:
        scale = float(np.max(np.abs(ln), initial=0.0))
    active = ln > threshold * max(scale, 1e-12)
    sliding = active & (g > gamma_threshold)
    return np.where(sliding, MODE_SLIDE, np.where(active, MODE_STICK, MODE_NONE)).astype(int)


def mode_basis(modes, tangent_pos, tangent_neg, slide_sign=None) -> np.ndarray:
    """The LCP basis (4 nc, 1.0 where z is basic) of one step's planned mode."""
    modes = np.asarray(modes, dtype=int)
    nc = modes.size
    s = np.zeros(4 * nc)
    for i, mode in enumerate(modes):
        if mode == MODE_NONE:
            continue
        s[i] = 1.0
        positive = tangent_pos[i] >= tangent_neg[i]
        if mode == MODE_SLIDE and slide_sign is not None:
            positive = slide_sign[i] <= 0      # friction opposes the slide
        s[nc + i if positive else 2 * nc + i] = 1.0
        if mode == MODE_SLIDE:
            s[3 * nc + i] = 1.0
    return s


def _linearization(model: RobotModel) -> ca.Function:
    """(q, v, u, dt, mu, height, s) -> (A, B, x_next) of the semi-implicit step with
    the complementary basis s held fixed (see the module docstring)."""
    m = model
    nq, nu, nc = m.nq, m.nu, m.nc
    q, v, u = ca.SX.sym("q", nq), ca.SX.sym("v", nq), ca.SX.sym("u", nu)
    dt, mu, height = ca.SX.sym("dt"), ca.SX.sym("mu"), ca.SX.sym("height")
    s = ca.SX.sym("s", 4 * nc)
    JN, JT = m.normal_jacobian(q), m.tangent_jacobian(q)
    G = ca.vertcat(JN, JT, -JT)
    M = m.mass_matrix(q)
    W = ca.solve(M, G.T)
    v_free = v + dt * ca.solve(M, ca.DM(m.B) @ u - m.bias_forces(q, v))
    phi = m.phi(q, height)
    I, Z = ca.SX.eye(nc), ca.SX.zeros(nc, nc)
    A = ca.blockcat([[G @ W, ca.vertcat(Z, I, I)], [ca.horzcat(mu * I, -I, -I, Z)]])
    b = ca.vertcat(phi / dt + JN @ v_free, JT @ v_free, -JT @ v_free, ca.SX.zeros(nc))
    y = ca.solve(ca.diag(1 - s) - A @ ca.diag(s), b)
    z = s * y
    v_next = v_free + W @ z[:3 * nc]
    x_next = ca.vertcat(q + dt * v_next, v_next)
    x = ca.vertcat(q, v)
    return ca.Function(f"{m.name}_tracking_linearization", [q, v, u, dt, mu, height, s],
                       [ca.jacobian(x_next, x), ca.jacobian(x_next, u), x_next])


_LINEARIZATIONS: dict[str, ca.Function] = {}


def linearization(model: RobotModel) -> ca.Function:
    """The model's step linearization (:func:`_linearization`), built once per model
    name. Building it creates CasADi expressions (not thread-safe beside another build);
    once built, evaluating it is: a caller that runs :func:`tvlqr` on another thread
    builds it first on its own."""
    if model.name not in _LINEARIZATIONS:
        _LINEARIZATIONS[model.name] = _linearization(model)
    return _LINEARIZATIONS[model.name]


def control_limits(plan, factor: float = SATURATION_FACTOR) -> tuple[np.ndarray, np.ndarray]:
    """(lower, upper) control limits for the plan's robot: the actuator limits the plan
    was made under (its request's ``control_limits``, from the scenario or the request;
    one value = every input), else +-``factor`` times the plan's peak |u| per channel."""
    u = np.asarray(plan.u, dtype=float)
    limits = list(getattr(plan.request, "control_limits", None) or [])
    if limits:
        upper = np.broadcast_to(np.abs(np.asarray(limits, dtype=float)), (u.shape[1],)).copy()
        return -upper, upper
    peak = factor * np.max(np.abs(u), axis=0, initial=0.0)
    peak = np.where(peak > 0, peak, 1.0)
    return -peak, peak


@dataclass
class TrackingGains:
    """The time-varying LQR of a plan: one gain per knot interval.

    ``K``: (N-1, nu, 2 nq), ``u = u_ref[k] - K[k] (x - x_ref(t))``; ``modes``:
    (N-1, nc) planned contact modes (MODE_*); ``time``: the N knot times; ``x_ref``
    (N, 2 nq), ``u_ref`` (N-1 or N, nu); ``u_lower`` / ``u_upper``: the saturation.
    """

    model: str
    time: np.ndarray
    K: np.ndarray
    modes: np.ndarray
    x_ref: np.ndarray
    u_ref: np.ndarray
    u_lower: np.ndarray
    u_upper: np.ndarray
    state_names: list = field(default_factory=list)
    control_names: list = field(default_factory=list)
    # N: a contact whose reported normal force exceeds this is active (the planned
    # modes' threshold, CONTACT_THRESHOLD of the plan's peak normal force)
    contact_force: float = 0.0
    # follow the reported contact state (module docstring); False: the planned schedule
    switching: bool = True

    @property
    def nx(self) -> int:
        return int(self.K.shape[2])

    @property
    def nu(self) -> int:
        return int(self.K.shape[1])

    def reference_state(self, t: float) -> np.ndarray:
        return np.array([np.interp(t, self.time, self.x_ref[:, j]) for j in range(self.nx)])

    def control(self, k: int, t: float, q, v, contact=None) -> np.ndarray:
        """The control at knot interval k, time t, state (q, v); ``contact``: the
        simulator's :class:`~.simulator.ContactReport` of its last step (None: on
        schedule)."""
        k = min(max(int(k), 0), self.K.shape[0] - 1)
        j = self.knot_in_contact_state(k, contact)
        dx = np.concatenate([q, v]) - self.reference_state(t)
        u = self.u_ref[min(k, self.u_ref.shape[0] - 1)] - self.K[j] @ dx
        return np.clip(u, self.u_lower, self.u_upper)

    def knot_in_contact_state(self, k: int, contact=None) -> int:
        """The knot whose gains apply at knot interval k after the reported contact
        state (module docstring): k on schedule (or when not switching), else the
        planned interval nearest in contact state to the reported one."""
        if contact is None or not self.switching:
            return k
        last = min(max(int(contact.interval), 0), self.K.shape[0] - 1)
        active = np.asarray(contact.normal_force, dtype=float) > self.contact_force
        planned = self.modes != MODE_NONE
        if np.all((planned[last] == active) | (planned[max(last - 1, 0)] == active)):
            return k
        differ = np.count_nonzero(planned != active, axis=1)
        distance = np.abs(np.arange(planned.shape[0]) - last)
        return int(np.lexsort((distance, differ))[0])


def planned_modes(plan) -> np.ndarray:
    """The plan's contact mode per knot interval (N-1, nc)."""
    return contact_modes(plan.lambda_normal, plan.gamma)[: len(plan.time) - 1]


def tvlqr(plan, model: RobotModel | None = None, Q=None, R=None,
          terminal_weight: float = TERMINAL_WEIGHT,
          limits: tuple | None = None, switching: bool = True) -> TrackingGains:
    """The time-varying LQR of ``plan`` on its planned contact mode sequence.

    ``Q`` / ``R`` default to the plan's ``tracking_state_weights`` (the scenario's; else
    its state weights) and its control weights scaled to
    a largest entry of at most MAX_CONTROL_WEIGHT; the terminal cost is
    ``terminal_weight * Q``; ``limits`` default :func:`control_limits`;
    ``switching``: follow the simulator's contact state (the module docstring).
    """
    req = plan.request
    m = model or get_robot(req.model).model()
    lin = linearization(m)
    nq, nu, nc = m.nq, m.nu, m.nc
    nx = 2 * nq
    t = np.asarray(plan.time, dtype=float)
    N = t.size
    q, v, u = (np.asarray(a, dtype=float) for a in (plan.q, plan.v, plan.u))
    if Q is None:
        Q = getattr(req, "tracking_state_weights", None) or req.state_weights
    Q = np.diag(np.asarray(Q, dtype=float).ravel()) \
        if np.ndim(Q) < 2 else np.asarray(Q, dtype=float)
    if R is None:
        r = np.asarray(req.control_weights, dtype=float).ravel()
        R = r * min(1.0, MAX_CONTROL_WEIGHT / float(r.max()))
    R = np.diag(np.asarray(R, dtype=float).ravel()) if np.ndim(R) < 2 \
        else np.asarray(R, dtype=float)
    modes = planned_modes(plan)
    tp = np.asarray(plan.lambda_tangent_pos, dtype=float)
    tn = np.asarray(plan.lambda_tangent_neg, dtype=float)
    if getattr(req, "terrain_profile", None):
        # the linearization below is of the flat-terrain step; gains for a profile would
        # need its geometry too (not built): refuse rather than track on the wrong ground
        raise ValueError("controller tvlqr: closed-loop tracking of a plan on a terrain "
                         "profile is not supported (the TVLQR linearizes on flat terrain); "
                         "replay it open loop")
    mu, height = float(req.friction_mean), float(req.height_mean)
    As, Bs = np.zeros((N - 1, nx, nx)), np.zeros((N - 1, nx, nu))
    for k in range(N - 1):
        h = float(t[k + 1] - t[k])
        jt = np.asarray(m.tangent_jacobian(q[k + 1]), dtype=float) @ v[k + 1]
        s = mode_basis(modes[k], tp[k], tn[k], slide_sign=jt)
        for basis in (s, np.zeros(4 * nc)):
            A, B, _ = lin(q[k], v[k], u[min(k, u.shape[0] - 1)], h, mu, height, basis)
            A, B = np.asarray(A, dtype=float), np.asarray(B, dtype=float)
            if np.all(np.isfinite(A)) and np.all(np.isfinite(B)):
                break
        As[k], Bs[k] = A, B
    P = terminal_weight * Q
    K = np.zeros((N - 1, nu, nx))
    for k in range(N - 2, -1, -1):
        A, B = As[k], Bs[k]
        BP = B.T @ P
        K[k] = np.linalg.solve(R + BP @ B, BP @ A)
        P = Q + A.T @ P @ (A - B @ K[k])
        P = 0.5 * (P + P.T)
    lower, upper = limits if limits is not None else control_limits(plan)
    return TrackingGains(
        model=m.name, time=t, K=K, modes=modes, x_ref=np.hstack([q, v]), u_ref=u,
        u_lower=np.asarray(lower, dtype=float), u_upper=np.asarray(upper, dtype=float),
        state_names=[*m.coordinate_names, *(f"{n}_dot" for n in m.coordinate_names)],
        control_names=list(m.control_names), contact_force=contact_force_threshold(plan),
        switching=switching)


def contact_force_threshold(plan) -> float:
    """The normal force (N) above which a simulated contact counts as active: the
    planned modes' threshold (CONTACT_THRESHOLD of the plan's peak normal force, its
    impulses divided by the knot step when the plan's forces are impulses)."""
    scale = float(np.max(np.abs(np.asarray(plan.lambda_normal, dtype=float)), initial=0.0))
    if getattr(plan, "force_units", "force") == "impulse":
        scale = scale / float(np.min(np.diff(np.asarray(plan.time, dtype=float))))
    return CONTACT_THRESHOLD * max(scale, 1e-12)


def tracking_metrics(result, plan) -> dict:
    """Tracking error, control effort and contact-mode mismatch of one replay.

    ``tracking_rms`` / ``tracking_max``: RMS and max over the replay's time points of
    |x - x_ref(t)| (the Euclidean norm of the state error, q in m / rad and v in m/s /
    rad/s); ``position_tracking_max``: max |q - q_ref(t)|; ``control_effort``:
    sum dt |u|^2; ``mode_mismatch``: the fraction of steps whose simulated contact mode
    (from the simulated forces, :func:`contact_modes`) differs from the planned one in
    any contact.
    """
    time = np.asarray(result.time, dtype=float)
    pt = np.asarray(plan.time, dtype=float)
    x_plan = np.hstack([np.asarray(plan.q, dtype=float), np.asarray(plan.v, dtype=float)])
    x_ref = np.stack([np.interp(time, pt, x_plan[:, j]) for j in range(x_plan.shape[1])], 1)
    x = np.hstack([result.q, result.v])
    nq = result.q.shape[1]
    ok = np.all(np.isfinite(x), axis=1)
    err = np.linalg.norm(x[ok] - x_ref[ok], axis=1)
    perr = np.linalg.norm(x[ok, :nq] - x_ref[ok, :nq], axis=1)
    nan = float("nan")
    dts = np.diff(time)
    u = np.asarray(result.u, dtype=float)
    effort = float(np.nansum(dts[:, None] * u ** 2)) if u.size else 0.0
    planned = planned_modes(plan)
    sim_modes = contact_modes(result.lambda_normal, result.gamma,
                              scale=contact_force_threshold(plan) / CONTACT_THRESHOLD)
    k_index = np.clip(np.searchsorted(pt, time[:-1] + 1e-9 * dts.min(), side="right") - 1,
                      0, planned.shape[0] - 1)
    steps = np.all(np.isfinite(result.lambda_normal), axis=1)
    differs = np.any(sim_modes != planned[k_index], axis=1)[steps]
    return {
        "tracking_rms": float(np.sqrt(np.mean(err ** 2))) if err.size else nan,
        "tracking_max": float(err.max()) if err.size else nan,
        "position_tracking_max": float(perr.max()) if perr.size else nan,
        "control_effort": effort,
        "mode_mismatch": float(differs.mean()) if differs.size else nan,
    }
