"""Backward-Euler direct transcription of contact-implicit trajectory optimization.

Knots k = 0..N-1 carry the state x_k = (q_k, v_k). Interval k (from knot k to
k+1) carries the control u_k and, per contact, lambda_N, lambda_T+, lambda_T- and
the sliding slack gamma; they pair with x_{k+1}:

    q_{k+1} - q_k - h v_{k+1} = 0
    M(q_{k+1}) (v_{k+1} - v_k) + h (C(q_{k+1}, v_{k+1}) - B u_k) - c J(q_{k+1})^T lambda_k = 0

with ``c = h`` when lambda is a force (``force_units: force``) and ``c = 1`` when it
is an impulse (``force_units: impulse``). ``dynamics: momentum`` writes the second row
in momentum form instead (Lagrange's equations as d/dt (M v) = dL/dq + B u + J^T lambda):

    M(q_{k+1}) v_{k+1} - M(q_k) v_k - h (dL/dq(q_{k+1}, v_{k+1}) + B u_k)
        - c J(q_{k+1})^T lambda_k = 0

with L = T - V. It is the same backward Euler to first order, but the momentum of a
coordinate the Lagrangian does not depend on (the cart's x) changes exactly by its
contact impulse, so a plan cannot gain momentum from the discretization: at joint speeds
of ~100 rad/s the velocity form creates horizontal momentum with no contact force
(docs/replay-and-study.md, "Closed loop"). The contact conditions (see
:mod:`.contact`) hold at every knot k+1. The cost is

    h * sum_k 1/2 [(x_{k+1} - x_f)^T Q (x_{k+1} - x_f) + u_k^T R u_k]
      + beta * sum_k (the treatments' cost terms: expected residuals, robust-LCP slacks).

Everything that varies between requests of the same shape (step, terrain,
uncertainty, beta, relaxation, weights, goal, friction set) is an NLP *parameter*,
and the boundary states and joint limits are variable *bounds*, so one built
solver serves every request of the same shape (model, knots, handling, force
units, size of the friction set).

The dynamics form and the terrain are components (:mod:`.components`: a
:class:`~.components.DynamicsForm` writes the defect's second row, a
:class:`~.components.TerrainModel` gives the contact geometry at each knot), as the
contact treatments (:mod:`.treatments`) add the complementarity pairs.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from ..robots import RobotModel
from ..terrain_profile import DEFAULT_INTERPOLATION, INTERPOLATIONS
from .components import DYNAMICS, dynamics_form, terrain_model
from .distributions import get_distribution
from .treatments import (CONTACT_BLOCKS, COST_ORDER, PAIR_NAMES, ContactHandling, Curvature,
                         KnotTerms, PairTerms)

FORCE_UNITS = ("force", "impulse")
# how the dynamics defect is written (see the module docstring and .components.dynamics);
# "velocity" is the paper's
DYNAMICS_FORMS = tuple(DYNAMICS)
# How IPOPT gets second derivatives: "exact" (CasADi's exact Hessian of the Lagrangian) or
# "gauss-newton" (exact for the running cost and the constraints' own curvature, the
# treatments' Gauss-Newton models for their cost terms, none from complementarity
# products: see TranscriptionBuilder). Gradients are exact either way, so a converged
# point is a KKT point of the same NLP.
HESSIANS = ("exact", "gauss-newton")
# the uncertain quantity of each pair that has one: its distribution is the request's
# <quantity>_distribution
UNCERTAIN_QUANTITY = {"normal": "height", "friction": "friction"}
DEFAULT_DISTRIBUTION = "gaussian"


@dataclass(frozen=True)
class ProblemShape:
    """What fixes the NLP's structure: requests of equal shape share a solver."""

    model: str
    knots: int
    handling: str          # ContactHandling.structure
    force_units: str
    n_frictions: int       # size of the robust-LCP friction set (0 otherwise)
    hessian: str = "exact"
    # the laws of the uncertain height and friction (distributions' names); each is
    # "gaussian" unless the handling's treatment of its pair reads it (see
    # TranscriptionBuilder), so that NLPs that do not depend on it share a solver
    height_distribution: str = "gaussian"
    friction_distribution: str = "gaussian"
    dynamics: str = "velocity"   # DYNAMICS_FORMS
    # samples of the terrain profile (0: flat terrain, the scalar height and friction)
    # and its interpolation (terrain_profile.INTERPOLATIONS; "" when flat)
    profile_samples: int = 0
    interpolation: str = ""


class ParameterLayout:
    """Named slices of the NLP parameter vector p."""

    SCALARS = ("h", "friction_mean", "friction_sigma", "height_mean", "height_sigma",
               "erm_weight", "relaxation", "distance_scale", "penalty_ratio", "standoff")

    # a pipeline's feasibility stage: weight and point of the proximal term
    # 0.5 h w sum_k |x_k - x_k^0|^2 (zero, and so absent, unless a stage sets it)
    OPTIONAL = ("proximal_weight", "proximal_point")
    # a terrain profile of n samples (terrain_profile.TerrainProfile.parameter_values):
    # present only when n > 0, after everything else, so a flat NLP's p is today's
    PROFILE = ("profile_x", "profile_height_mean", "profile_height_sigma",
               "profile_friction_mean", "profile_friction_sigma")

    def __init__(self, nx: int, nu: int, n_frictions: int, knots: int = 0,
                 profile_samples: int = 0):
        sizes = [(name, 1) for name in self.SCALARS]
        sizes += [("goal_state", nx), ("state_weights", nx), ("control_weights", nu),
                  ("frictions", n_frictions), ("proximal_weight", 1),
                  ("proximal_point", nx * knots)]
        if profile_samples:
            sizes += [(name, profile_samples) for name in self.PROFILE]
            sizes += [("profile_smoothing", 1)]
        self.slices = {}
        start = 0
        for name, size in sizes:
            self.slices[name] = slice(start, start + size)
            start += size
        self.size = start

    def pack(self, **values) -> np.ndarray:
        p = np.zeros(self.size)
        for name, sl in self.slices.items():
            if name in self.OPTIONAL and values.get(name) is None:
                continue
            value = np.atleast_1d(np.asarray(values[name], dtype=float))
            if value.size != sl.stop - sl.start:
                raise ValueError(f"parameter {name}: expected {sl.stop - sl.start} values, "
                                 f"got {value.size}")
            p[sl] = value
        return p

    def split(self, p):
        out = {}
        for name, sl in self.slices.items():
            scalar = name in self.SCALARS + ("proximal_weight", "profile_smoothing")
            out[name] = p[sl.start] if scalar else p[sl]
        return out


class VariableLayout:
    """Named blocks of the decision vector w (each block stored column-major)."""

    def __init__(self, model: RobotModel, knots: int, extra_blocks: tuple[str, ...] = ()):
        nx, nu, nc, n_int = model.nx, model.nu, model.nc, knots - 1
        self.blocks = [("x", (nx, knots)), ("u", (nu, n_int))]
        # the contact blocks, then the treatments' own (each contacts x intervals, >= 0)
        self.blocks += [(name, (nc, n_int)) for name in CONTACT_BLOCKS + tuple(extra_blocks)]
        self.nonnegative = CONTACT_BLOCKS + tuple(extra_blocks)
        self.slices = {}
        start = 0
        for name, (rows, cols) in self.blocks:
            self.slices[name] = (slice(start, start + rows * cols), (rows, cols))
            start += rows * cols
        self.size = start

    def symbols(self):
        w = ca.SX.sym("w", self.size)
        return w, {name: ca.reshape(w[sl], *shape) for name, (sl, shape) in self.slices.items()}

    def unpack(self, w: np.ndarray) -> dict[str, np.ndarray]:
        w = np.asarray(w, dtype=float).ravel()
        return {name: w[sl].reshape(shape, order="F") for name, (sl, shape) in self.slices.items()}

    def pack(self, blocks: dict[str, np.ndarray]) -> np.ndarray:
        w = np.zeros(self.size)
        for name, (sl, shape) in self.slices.items():
            if name in blocks:
                w[sl] = np.asarray(blocks[name], dtype=float).reshape(shape).ravel(order="F")
        return w


@dataclass
class Iterate:
    """A point a solve starts from: the primal variable blocks by name (``x`` as
    (2 nq, N), the per-interval blocks as (rows, N - 1), see :class:`VariableLayout`)
    and, optionally, IPOPT multipliers by constraint group and variable block (as
    :meth:`Transcription.multipliers_by_group` names them), so that a stage of another
    handling can reuse them. Blocks an NLP has but the iterate lacks start at zero."""

    blocks: dict[str, np.ndarray]
    multipliers: dict[str, np.ndarray] | None = None

    @property
    def knots(self) -> int:
        return int(np.shape(self.blocks["x"])[1])


@dataclass
class Transcription:
    """The symbolic NLP and the functions to inspect a solution of it."""

    shape: ProblemShape
    model: RobotModel
    handling: ContactHandling
    variables: VariableLayout
    parameters: ParameterLayout
    nlp: dict                 # {'x', 'p', 'f', 'g'} for casadi.nlpsol
    lbg: np.ndarray
    ubg: np.ndarray
    # (w, p) -> dynamics defects, pair a's, pair b's, treatment (ERM) cost, running cost
    diagnostics: ca.Function
    lagrangian_gradient: ca.Function  # (w, p, lam_g) -> d/dw (f + lam_g^T g)
    # group name ("defect", "<pair>_a", "<pair>_product", ...) -> rows of g
    constraint_groups: dict
    # (w, p, lam_f, lam_g) -> upper triangle of the Hessian of the Lagrangian that IPOPT
    # uses (None: CasADi's exact one)
    hess_lag: ca.Function | None = None

    def diagnostic_values(self, w, p) -> dict[str, np.ndarray]:
        """:attr:`diagnostics` at (w, p) by output name (``defects``, ``a_<pair>``,
        ``b_<pair>``, ``erm_cost``, ``running_cost``), as numpy arrays."""
        return dict(zip(self.diagnostics.name_out(),
                        (np.asarray(d) for d in self.diagnostics(w, p))))

    def multipliers_by_group(self, lam_g: np.ndarray, lam_x: np.ndarray) -> dict[str, np.ndarray]:
        """A solution's multipliers, named so that another handling's NLP can reuse them:
        one array per constraint group (rows of g, knot-major) and per variable block
        (``bound_<block>``, the multipliers of the variable bounds)."""
        lam_g, lam_x = np.asarray(lam_g, float).ravel(), np.asarray(lam_x, float).ravel()
        out = {name: lam_g[rows] for name, rows in self.constraint_groups.items()}
        out.update({f"bound_{name}": block.ravel(order="F")
                    for name, block in self.variables.unpack(lam_x).items()})
        return out

    def pack_multipliers(self, groups: dict[str, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
        """(lam_g, lam_x) of this NLP from :meth:`multipliers_by_group` output of this or
        another handling's NLP of the same model and knots; groups this NLP does not have
        are dropped, groups the source lacks (or with another size) are zero."""
        lam_g = np.zeros(len(self.lbg))
        for name, rows in self.constraint_groups.items():
            values = groups.get(name)
            if values is not None and np.size(values) == len(rows):
                lam_g[rows] = values
        blocks = {}
        for name, (sl, shape) in self.variables.slices.items():
            values = groups.get(f"bound_{name}")
            if values is not None and np.size(values) == sl.stop - sl.start:
                blocks[name] = np.asarray(values, float).reshape(shape, order="F")
        return lam_g, self.variables.pack(blocks)

    def bounds(self, initial_state, goal_state, control_limits=None, velocity_limits=None
               ) -> tuple[np.ndarray, np.ndarray]:
        """Variable bounds: fixed boundary states, joint limits, non-negative forces,
        actuator limits ``|u_i| <= control_limits[i]`` and speed limits
        ``|v_i| <= velocity_limits[i]`` (None or empty: unbounded)."""
        m, N = self.model, self.shape.knots
        u_max = (np.asarray(control_limits, dtype=float).reshape(m.nu, 1)
                 if control_limits is not None and len(control_limits) else np.inf)
        v_max = (np.asarray(velocity_limits, dtype=float).reshape(m.nq)
                 if velocity_limits is not None and len(velocity_limits)
                 else np.full(m.nq, np.inf))
        lower = {"x": np.tile(np.concatenate([m.q_lower, -v_max])[:, None], N),
                 "u": np.broadcast_to(-u_max, (m.nu, N - 1)).copy()}
        upper = {"x": np.tile(np.concatenate([m.q_upper, v_max])[:, None], N),
                 "u": np.broadcast_to(u_max, (m.nu, N - 1)).copy()}
        for name in self.variables.nonnegative:
            lower[name] = np.zeros((m.nc, N - 1))
            upper[name] = np.full((m.nc, N - 1), np.inf)
        lower["x"][:, 0] = upper["x"][:, 0] = initial_state
        lower["x"][:, -1] = upper["x"][:, -1] = goal_state
        return self.variables.pack(lower), self.variables.pack(upper)


class TranscriptionBuilder:
    """Builds the NLP knot by knot; each complementarity pair is added by its treatment.

    Per knot, in this order (the order is part of the NLP: rows of g, and the order of
    floating-point sums): the dynamics defect; each pair's constraints in PAIR_NAMES
    order; each pair's cost term in COST_ORDER (a treatment may add constraints there
    too); the running cost.
    """

    def __init__(self, model: RobotModel, knots: int, handling: ContactHandling,
                 force_units: str = "force", n_frictions: int = 0, hessian: str = "exact",
                 height_distribution: str = DEFAULT_DISTRIBUTION,
                 friction_distribution: str = DEFAULT_DISTRIBUTION,
                 dynamics: str = "velocity", profile_samples: int = 0,
                 interpolation: str = DEFAULT_INTERPOLATION):
        if profile_samples and interpolation not in INTERPOLATIONS:
            raise ValueError(f"interpolation: expected one of {INTERPOLATIONS}, "
                             f"got {interpolation!r}")
        if force_units not in FORCE_UNITS:
            raise ValueError(f"force_units: expected one of {FORCE_UNITS}, got {force_units!r}")
        if hessian not in HESSIANS:
            raise ValueError(f"hessian: expected one of {HESSIANS}, got {hessian!r}")
        self.hessian = hessian
        self.dynamics = dynamics_form(dynamics, model)       # ValueError naming the forms
        if handling.needs_friction_set and n_frictions < 1:
            raise ValueError(f"{handling.name} handling needs at least one friction in the set")
        self.model, self.knots, self.handling = model, knots, handling
        self.force_units = force_units
        names = shape_distributions(handling, height_distribution, friction_distribution)
        # the law of each uncertain pair function (a name the NLP reads fails here if unknown;
        # requests are checked earlier, naming the field)
        self.distributions = {pair: get_distribution(names[f"{quantity}_distribution"])
                              for pair, quantity in UNCERTAIN_QUANTITY.items()}
        self.shape = ProblemShape(model.shape_key, knots, handling.structure, force_units,
                                  n_frictions if handling.needs_friction_set else 0, hessian,
                                  **names, dynamics=dynamics,
                                  profile_samples=profile_samples,
                                  interpolation=interpolation if profile_samples else "")
        # what the contacts meet: the scalar terrain parameters, or a sampled profile
        self.terrain = terrain_model("profile" if profile_samples else "flat",
                                     self.shape.interpolation)
        self.variables = VariableLayout(model, knots, handling.extra_variables)
        self.parameters = ParameterLayout(model.nx, model.nu, self.shape.n_frictions, knots,
                                          profile_samples)
        self._g: list = []
        self._lbg: list = []
        self._ubg: list = []
        self._groups: dict[str, list[int]] = {}   # constraint group -> its rows of g, knot by knot
        self._rows = 0
        self._flat_rows: list[int] = []    # rows whose curvature a Gauss-Newton Hessian drops
        self._curvatures: list[Curvature] = []
        self._exact_cost_terms: list = []  # cost terms without a Gauss-Newton model

    def constrain(self, expr, lower: float, upper: float, group: str,
                  curvature: bool = True) -> None:
        """Add the rows ``lower <= expr <= upper`` under the constraint group ``group``;
        ``curvature=False``: a Gauss-Newton Hessian leaves out their second derivatives."""
        expr = ca.vec(expr)
        n = expr.shape[0]
        if not curvature:
            self._flat_rows.extend(range(self._rows, self._rows + n))
        self._g.append(expr)
        self._lbg.append(np.full(n, lower))
        self._ubg.append(np.full(n, upper))
        self._groups.setdefault(group, []).extend(range(self._rows, self._rows + n))
        self._rows += n

    def build(self) -> Transcription:
        model, handling, N = self.model, self.handling, self.knots
        nq = model.nq
        w, V = self.variables.symbols()
        p = ca.SX.sym("p", self.parameters.size)
        P = self.parameters.split(p)
        h = P["h"]
        force_scale = h if self.force_units == "force" else 1.0
        treatments = {name: handling.treatment(name) for name in PAIR_NAMES}
        scale = P["distance_scale"]

        X, U = V["x"], V["u"]
        defects: list = []
        pair_a: dict[str, list] = {n: [] for n in PAIR_NAMES}
        pair_b: dict[str, list] = {n: [] for n in PAIR_NAMES}
        running_cost, treatment_cost = 0, 0
        Qd, Rd, xf = P["state_weights"], P["control_weights"], P["goal_state"]
        X_prox = ca.reshape(P["proximal_point"], model.nx, N)
        for k in range(N - 1):
            q, v = X[:nq, k], X[nq:, k]
            q_next, v_next = X[:nq, k + 1], X[nq:, k + 1]
            u = U[:, k]
            at_k = {name: V[name][:, k] for name in self.variables.nonnegative}
            lam_n, lam_tp, lam_tm = (at_k["lambda_normal"], at_k["lambda_tangent_pos"],
                                     at_k["lambda_tangent_neg"])
            gamma = at_k["gamma"]

            contacts = self.terrain.contacts(model, q_next, P, lam_n, lam_tp, lam_tm)
            kinematics = q_next - q - h * v_next
            dynamics = self.dynamics.defect(q, v, q_next, v_next, u, h,
                                            force_scale * contacts.contact_force)
            defect = ca.vertcat(kinematics, dynamics)
            defects.append(defect)
            self.constrain(defect, 0.0, 0.0, "defect")

            phi, tangent_jacobian = contacts.phi, contacts.tangent_jacobian
            friction_mean, friction_sigma = contacts.friction_mean, contacts.friction_sigma
            height_sigma = contacts.height_sigma
            tangential_velocity = tangent_jacobian @ v_next
            friction_cone = friction_mean * lam_n - lam_tp - lam_tm

            # mean and standard deviation of each uncertain pair function (built on demand)
            def distance_uncertainty(phi=phi, height_sigma=height_sigma) -> tuple:
                return scale * phi, scale * height_sigma

            def friction_uncertainty(cone=friction_cone, lam_n=lam_n,
                                     friction_sigma=friction_sigma) -> tuple:
                return cone, friction_sigma * lam_n

            pairs = {
                "normal": PairTerms("normal", phi, lam_n, distance_uncertainty,
                                    self.distributions["normal"]),
                "sliding_pos": PairTerms("sliding_pos", gamma + tangential_velocity, lam_tp),
                "sliding_neg": PairTerms("sliding_neg", gamma - tangential_velocity, lam_tm),
                "friction": PairTerms("friction", friction_cone, gamma, friction_uncertainty,
                                      self.distributions["friction"]),
            }
            knot = KnotTerms(k, P, at_k, self.constrain, self.shape.n_frictions)
            for name in PAIR_NAMES:
                pair_a[name].append(pairs[name].a)
                pair_b[name].append(pairs[name].b)
                treatments[name].constraints(pairs[name], knot)
            for name in COST_ORDER:
                term = treatments[name].cost(pairs[name], knot)
                if term is not None:
                    treatment_cost += term
                    if self.hessian == "gauss-newton":
                        model_k = treatments[name].curvature(pairs[name], knot)
                        if model_k is None:
                            self._exact_cost_terms.append(term)
                        else:
                            self._curvatures.append(model_k)

            dx = X[:, k + 1] - xf
            running_cost += 0.5 * h * (ca.dot(Qd * dx, dx) + ca.dot(Rd * u, u))
            d_prox = X[:, k + 1] - X_prox[:, k + 1]
            running_cost += 0.5 * h * P["proximal_weight"] * ca.dot(d_prox, d_prox)

        f = running_cost + P["erm_weight"] * treatment_cost
        g_all = ca.vertcat(*self._g)
        lam_g = ca.SX.sym("lam_g", g_all.shape[0])
        diagnostics = ca.Function(
            "diagnostics", [w, p],
            [ca.horzcat(*defects)]
            + [ca.horzcat(*pair_a[n]) for n in PAIR_NAMES]
            + [ca.horzcat(*pair_b[n]) for n in PAIR_NAMES]
            + [treatment_cost, running_cost],
            ["w", "p"],
            ["defects"] + [f"a_{n}" for n in PAIR_NAMES] + [f"b_{n}" for n in PAIR_NAMES]
            + ["erm_cost", "running_cost"])
        lagrangian_gradient = ca.Function("lagrangian_gradient", [w, p, lam_g],
                                          [ca.gradient(f + ca.dot(lam_g, g_all), w)])
        hess_lag = None
        if self.hessian == "gauss-newton":
            hess_lag = self._gauss_newton_hessian(w, p, g_all, running_cost, P["erm_weight"])
        return Transcription(
            shape=self.shape, model=model, handling=handling, variables=self.variables,
            parameters=self.parameters, nlp={"x": w, "p": p, "f": f, "g": g_all},
            lbg=np.concatenate(self._lbg), ubg=np.concatenate(self._ubg),
            diagnostics=diagnostics, lagrangian_gradient=lagrangian_gradient,
            constraint_groups={name: np.asarray(rows, dtype=int)
                               for name, rows in self._groups.items()},
            hess_lag=hess_lag)

    def _gauss_newton_hessian(self, w, p, g_all, running_cost, beta) -> ca.Function:
        """sigma_f (H(running cost) + beta sum_t J_t^T W_t J_t) + sum_i lam_i H(g_i), over
        the rows i that keep their curvature (every row but complementarity products);
        cost terms without a Gauss-Newton model keep their exact Hessian."""
        lam_f = ca.SX.sym("lam_f")
        lam_g = ca.SX.sym("lam_g", g_all.shape[0])
        keep = np.ones(g_all.shape[0], dtype=bool)
        keep[self._flat_rows] = False
        rows = np.flatnonzero(keep).tolist()
        exact = lam_f * running_cost + ca.dot(lam_g[rows], g_all[rows])
        if self._exact_cost_terms:
            exact += lam_f * beta * ca.sum1(ca.vertcat(*self._exact_cost_terms))
        H = ca.hessian(exact, w)[0]
        models = [c for c in self._curvatures if c.inputs.shape[0] > 0]
        if models:
            J = ca.jacobian(ca.vertcat(*[c.inputs for c in models]), w)
            W = ca.diagcat(*[c.weights for c in models])
            H = H + lam_f * beta * (J.T @ W @ J)
        return ca.Function("nlp_hess_l", [w, p, lam_f, lam_g], [ca.triu(H)],
                           ["x", "p", "lam_f", "lam_g"], ["triu_hess_gamma_x_x"])


def shape_distributions(handling: ContactHandling, height_distribution: str,
                        friction_distribution: str) -> dict[str, str]:
    """The distribution names that fix an NLP of ``handling``: a pair's quantity keeps its
    name where the pair's treatment reads the distribution, else the default (an NLP
    that does not depend on a law does not name it, and so shares its solver)."""
    given = {"height": height_distribution, "friction": friction_distribution}
    return {f"{quantity}_distribution": (given[quantity] if handling.uses_distribution(pair)
                                         else DEFAULT_DISTRIBUTION)
            for pair, quantity in UNCERTAIN_QUANTITY.items()}


def build_transcription(model: RobotModel, knots: int, handling: ContactHandling,
                        force_units: str = "force", n_frictions: int = 0,
                        hessian: str = "exact",
                        height_distribution: str = DEFAULT_DISTRIBUTION,
                        friction_distribution: str = DEFAULT_DISTRIBUTION,
                        dynamics: str = "velocity", profile_samples: int = 0,
                        interpolation: str = DEFAULT_INTERPOLATION) -> Transcription:
    """The NLP of ``model`` over ``knots`` knots with ``handling``'s treatments, the
    uncertain height and friction following the named distributions, the dynamics
    defect in ``dynamics`` form (``profile_samples`` > 0: on a terrain profile of that
    many samples)."""
    return TranscriptionBuilder(model, knots, handling, force_units, n_frictions,
                                hessian, height_distribution, friction_distribution,
                                dynamics=dynamics, profile_samples=profile_samples,
                                interpolation=interpolation).build()
