"""Planar rigid-body models with point contacts, as symbolic CasADi functions.

Every robot of this package (one module each: ``block.py``, ``cart.py``,
``hopper.py``) has a factory that returns a :class:`RobotModel`: the manipulator equation

    M(q) qdd + C(q, v) = B u + J_N(q)^T lambda_N + J_T(q)^T (lambda_T+ - lambda_T-)

with ``C`` holding the Coriolis, centrifugal and gravity terms, plus the contact
geometry. The terrain is flat; its height is *not* part of the model: the signed
normal distance of contact ``i`` to terrain at height ``h`` is

    phi_i(q; h) = z_i(q) - h,

so the planner (which sees an uncertain height) and the simulator (which owns the
true height) both pass the height they believe in.

The equations are derived once, symbolically, from the Lagrangian of a set of
bodies (:class:`Body`), so every model shares the same derivation code:
``M = sum_b m_b Jp_b^T Jp_b + I_b Jw_b^T Jw_b``, ``C = dM/dt v - dT/dq + dV/dq``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from collections.abc import Callable, Sequence
from typing import Any

import casadi as ca
import numpy as np

GRAVITY = 9.81


def direction(angle):
    """Unit vector (x, z) of a link at absolute ``angle`` from the downward vertical."""
    return ca.vertcat(ca.sin(angle), -ca.cos(angle))


@dataclass(frozen=True)
class Body:
    """A rigid body of the planar chain.

    ``com`` maps the symbolic configuration to the (x, z) centre of mass and
    ``angle`` to its absolute orientation (None for a point mass).
    """

    name: str
    mass: float
    inertia: float
    com: Callable[[ca.SX], ca.SX]
    angle: Callable[[ca.SX], ca.SX] | None = None


@dataclass(frozen=True)
class RobotModel:
    """Symbolic dynamics and contact geometry of one planar robot.

    All functions take and return CasADi types (SX, MX or DM); call them with
    numpy arrays for numeric values.

    Attributes:
        mass_matrix: ``M(q)``, nq x nq.
        bias_forces: ``C(q, v)``, nq: Coriolis, centrifugal and gravity terms.
        B: control selection matrix, nq x nu.
        contact_positions: ``(q) -> 2 x nc`` matrix, row 0 the x and row 1 the
            z coordinate of each contact point.
        normal_jacobian: ``J_N(q)``, nc x nq: d z_i / dq (terrain normal is +z).
        tangent_jacobian: ``J_T(q)``, nc x nq: d x_i / dq (the +t direction;
            the -t direction is its negative).
        energy: ``(q, v) -> (kinetic, potential)``.
        q_lower, q_upper: configuration bounds (joint limits), +-inf if free.
        identity: tells apart two models of one name (a robot from URDF: its name
            and a hash of its description and URDF); "" for the built-in robots.
            The solver cache keys on :attr:`shape_key`.
        keypoints: ``(q) -> 2 x K`` matrix, the points of the robot's drawing
            (row 0 x, row 1 z): the first is where the base body is drawn, all K
            (when K >= 2) the polyline of its links. Built from the same body
            kinematics as the contact points (see :func:`build_model`).
        body_points: ``(q) -> 2 x P`` matrix (row 0 x, row 1 z), the robot's points
            other than its contacts, named by :attr:`body_point_names`: the frame
            origins and ends of its moving links (the first is the base). Nothing holds
            them above the ground (only the contacts touch it), so a replay in which one
            goes into the terrain has fallen (:mod:`erm_planner.simulation.outcomes`).
            None when the model has none.
    """

    name: str
    coordinate_names: tuple[str, ...]
    control_names: tuple[str, ...]
    contact_names: tuple[str, ...]
    mass_matrix: ca.Function
    bias_forces: ca.Function
    B: np.ndarray
    contact_positions: ca.Function
    normal_jacobian: ca.Function
    tangent_jacobian: ca.Function
    energy: ca.Function
    q_lower: np.ndarray
    q_upper: np.ndarray
    description: str = ""
    parameters: dict = field(default_factory=dict)
    total_mass: float = 0.0
    keypoints: ca.Function | None = None
    identity: str = ""
    body_points: ca.Function | None = None
    body_point_names: tuple[str, ...] = ()

    @property
    def shape_key(self) -> str:
        """What :class:`ProblemShape` names the model by: its identity, else its name."""
        return self.identity or self.name

    @property
    def nq(self) -> int:
        return len(self.coordinate_names)

    @property
    def nu(self) -> int:
        return len(self.control_names)

    @property
    def nc(self) -> int:
        return len(self.contact_names)

    @property
    def nx(self) -> int:
        return 2 * self.nq

    def phi(self, q, terrain_height=0.0):
        """Signed normal distance of each contact to flat terrain at ``terrain_height``."""
        return self.contact_positions(q)[1, :].T - terrain_height

    def contact_generalized_force(self, q, lambda_normal, lambda_tangent_pos, lambda_tangent_neg):
        """J_N^T lambda_N + J_T^T (lambda_T+ - lambda_T-) for per-contact force vectors."""
        return (self.normal_jacobian(q).T @ lambda_normal
                + self.tangent_jacobian(q).T @ (lambda_tangent_pos - lambda_tangent_neg))


def build_model(name: str,
                coordinate_names: Sequence[str],
                control_names: Sequence[str],
                bodies: Sequence[Body],
                B: np.ndarray,
                contact_names: Sequence[str],
                contact_points: Callable[[ca.SX], Sequence[Sequence[Any]]],
                q_lower: Sequence[float] | None = None,
                q_upper: Sequence[float] | None = None,
                description: str = "",
                parameters: dict | None = None,
                keypoints: Callable[[ca.SX], Sequence[Sequence[Any]]] | None = None,
                body_points: Callable[[ca.SX], Sequence[tuple[str, Sequence[Any]]]]
                | None = None) -> RobotModel:
    """Derive M, C and the contact Jacobians from the bodies' kinematics.

    ``keypoints(q)`` lists the (x, z) points of the robot's drawing, as
    ``contact_points`` does the contacts; default: the first body's centre of mass.
    ``body_points(q)`` lists ``(name, (x, z))`` of the link origins and ends that are
    not contacts (:attr:`RobotModel.body_points`); default: each body's centre of mass.
    """
    nq = len(coordinate_names)
    q = ca.SX.sym("q", nq)
    v = ca.SX.sym("v", nq)

    M = ca.SX.zeros(nq, nq)
    V = ca.SX(0)
    for body in bodies:
        p = body.com(q)
        Jp = ca.jacobian(p, q)
        M += body.mass * (Jp.T @ Jp)
        if body.angle is not None and body.inertia > 0:
            Jw = ca.jacobian(body.angle(q), q)
            M += body.inertia * (Jw.T @ Jw)
        V += body.mass * GRAVITY * p[1]
    M = ca.simplify(M)
    T = 0.5 * v.T @ M @ v
    # d/dt(dT/dv) - dT/dq + dV/dq with dT/dv = M v
    C = ca.jacobian(M @ v, q) @ v - ca.gradient(T, q) + ca.gradient(V, q)

    points = [ca.vertcat(*pt) for pt in contact_points(q)]
    P: Any = ca.horzcat(*points)  # 2 x nc

    if keypoints is None:
        keypoints = lambda q: [tuple(ca.vertsplit(bodies[0].com(q)))]  # noqa: E731
    K = ca.horzcat(*[ca.vertcat(*pt) for pt in keypoints(q)])  # 2 x K
    named = list(body_points(q)) if body_points is not None else \
        [(body.name, tuple(ca.vertsplit(body.com(q)))) for body in bodies]

    return model_from_expressions(
        name, q, v, M=M, C=C, P=P, K=K, T=T, V=V, coordinate_names=coordinate_names,
        control_names=control_names, contact_names=contact_names, B=B,
        q_lower=q_lower, q_upper=q_upper, description=description, parameters=parameters,
        total_mass=float(sum(body.mass for body in bodies)),
        body_points=ca.horzcat(*[ca.vertcat(*pt) for _, pt in named]) if named else None,
        body_point_names=[n for n, _ in named])


def model_from_expressions(name: str, q: ca.SX, v: ca.SX, *, M, C, P, K, T, V,
                           coordinate_names: Sequence[str], control_names: Sequence[str],
                           contact_names: Sequence[str], B,
                           q_lower: Sequence[float] | np.ndarray | None = None,
                           q_upper: Sequence[float] | np.ndarray | None = None,
                           description: str = "", parameters: dict | None = None,
                           total_mass: float = 0.0, identity: str = "",
                           body_points=None, body_point_names: Sequence[str] = ()
                           ) -> RobotModel:
    """The RobotModel of symbolic expressions in the configuration ``q`` and velocity
    ``v`` (SX symbols of length nq): ``M(q)``, ``C(q, v)``, the contact points ``P(q)``
    (2 x nc: rows x, z), the drawing's points ``K(q)`` (2 x K), the kinetic and
    potential energies ``T(q, v)``, ``V(q)``. The contact Jacobians J_N = dP_z/dq and
    J_T = dP_x/dq are derived here, and each expression becomes its named CasADi
    Function (``<name>_M``, ``<name>_C``, ...). Where both ways to a model end: the
    bodies of :func:`build_model` and a URDF's dynamics (:mod:`.urdf`, adam-robotics).
    Bounds default to +-inf; ``B`` (nq x nu) and the bounds are copied.
    ``body_points`` (2 x P, or None) are :attr:`RobotModel.body_points`, named by
    ``body_point_names``.
    """
    nq, nu = len(coordinate_names), len(control_names)
    J_N = ca.jacobian(P[1, :].T, q)
    J_T = ca.jacobian(P[0, :].T, q)
    inf = np.full(nq, np.inf)
    return RobotModel(
        name=name,
        coordinate_names=tuple(coordinate_names),
        control_names=tuple(control_names),
        contact_names=tuple(contact_names),
        mass_matrix=ca.Function(f"{name}_M", [q], [M], ["q"], ["M"]),
        bias_forces=ca.Function(f"{name}_C", [q, v], [C], ["q", "v"], ["C"]),
        B=np.array(B, dtype=float).reshape(nq, nu),
        contact_positions=ca.Function(f"{name}_contacts", [q], [P], ["q"], ["p"]),
        normal_jacobian=ca.Function(f"{name}_JN", [q], [J_N], ["q"], ["J_N"]),
        tangent_jacobian=ca.Function(f"{name}_JT", [q], [J_T], ["q"], ["J_T"]),
        energy=ca.Function(f"{name}_energy", [q, v], [T, V], ["q", "v"], ["kinetic", "potential"]),
        q_lower=-inf.copy() if q_lower is None else np.array(q_lower, dtype=float),
        q_upper=inf.copy() if q_upper is None else np.array(q_upper, dtype=float),
        description=description,
        parameters=dict(parameters or {}),
        total_mass=float(total_mass),
        keypoints=ca.Function(f"{name}_keypoints", [q], [K], ["q"], ["p"]),
        identity=identity,
        body_points=None if body_points is None else
        ca.Function(f"{name}_body_points", [q], [body_points], ["q"], ["p"]),
        body_point_names=tuple(body_point_names),
    )
