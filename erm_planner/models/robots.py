"""The paper's three robots (Drnach & Zhao 2021, section V), as model factories.

Parameters follow the authors' published code (see ../shared/notes/paper-facts.md).
Angles are measured from the downward vertical; a link at absolute angle ``a``
points along ``(sin a, -cos a)``.
"""

from __future__ import annotations

import math

import casadi as ca
import numpy as np

from .base import Body, RobotModel, build_model


def _direction(angle):
    return ca.vertcat(ca.sin(angle), -ca.cos(angle))


def block(mass: float = 1.0, side: float = 1.0) -> RobotModel:
    """A 1 m x 1 m, 1 kg block sliding in the plane, pushed by a horizontal force.

    q = (x, z) of the centre of mass, no rotation; one contact at the bottom centre,
    so phi = z - side/2 on flat ground at height 0.
    """
    half = side / 2.0
    return build_model(
        name="block",
        coordinate_names=("x", "z"),
        control_names=("force_x",),
        bodies=[Body("block", mass, 0.0, com=lambda q: q[0:2])],
        B=np.array([[1.0], [0.0]]),
        contact_names=("bottom",),
        contact_points=lambda q: [(q[0], q[1] - half)],
        description="sliding block",
        parameters={"mass": mass, "side": side},
    )


def cart(cart_mass: float = 1.0, link_mass: float = 1.0, link_length: float = 1.0,
         pivot_height: float = 1.5) -> RobotModel:
    """A cart on a frictionless horizontal track with an actuated double pendulum.

    q = (x, theta1, theta2): cart position, link-1 angle from the downward vertical,
    link-2 angle relative to link 1. The cart is not actuated; it moves only through
    the contact of the pendulum tip with the terrain. The pivot is ``pivot_height``
    above the nominal terrain.
    """
    l, m = link_length, link_mass
    inertia = m * l ** 2 / 12.0

    def pivot(q):
        return ca.vertcat(q[0], pivot_height)

    def elbow(q):
        return pivot(q) + l * _direction(q[1])

    def tip(q):
        return elbow(q) + l * _direction(q[1] + q[2])

    bodies = [
        Body("cart", cart_mass, 0.0, com=pivot),
        Body("link1", m, inertia, com=lambda q: pivot(q) + 0.5 * l * _direction(q[1]),
             angle=lambda q: q[1]),
        Body("link2", m, inertia, com=lambda q: elbow(q) + 0.5 * l * _direction(q[1] + q[2]),
             angle=lambda q: q[1] + q[2]),
    ]
    return build_model(
        name="cart",
        coordinate_names=("x", "theta1", "theta2"),
        control_names=("tau1", "tau2"),
        bodies=bodies,
        B=np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]]),
        contact_names=("tip",),
        contact_points=lambda q: [tuple(ca.vertsplit(tip(q)))],
        description="contact-driven cart with a double pendulum",
        parameters={"cart_mass": cart_mass, "link_mass": link_mass,
                    "link_length": link_length, "pivot_height": pivot_height},
    )


def cart_tip_state(x_tip: float, pivot_height: float = 1.5, link_length: float = 1.0,
                   elbow_forward: bool = True) -> np.ndarray:
    """Configuration (x, theta1, theta2) with the cart above a tip resting at (x_tip, 0).

    Inverse kinematics of the two-link pendulum for a tip ``pivot_height`` below the
    pivot: theta2 = +-acos((d^2 - 2 l^2) / (2 l^2)), theta1 = -theta2 / 2.
    """
    d = pivot_height
    cos_t2 = (d ** 2 - 2 * link_length ** 2) / (2 * link_length ** 2)
    theta2 = math.acos(max(-1.0, min(1.0, cos_t2)))
    if elbow_forward:
        theta2 = -theta2
    return np.array([x_tip, -theta2 / 2.0, theta2])


def hopper(base_mass: float = 10.0, link_mass: float = 1.0, link_length: float = 1.0,
           foot_mass: float = 1.0 / 3.0, foot_length: float = 1.0 / 3.0) -> RobotModel:
    """A planar single-legged hopper with a foot touching the ground at toe and heel.

    q = (x, y, hip, knee, ankle): base point mass at (x, y), thigh at absolute angle
    ``hip``, shank at ``hip + knee``, foot at ``hip + knee + ankle`` (the foot lies
    flat when that sum is pi/2). The ankle is at the middle of the foot; the toe and
    heel are ``foot_length / 2`` either side of it. Three joint torques.
    Joint limits: hip +-90 deg, knee [-120, 60] deg, ankle [30, 150] deg.
    """
    l, m = link_length, link_mass
    link_inertia = m * l ** 2 / 12.0
    foot_inertia = foot_mass * foot_length ** 2 / 12.0
    half_foot = foot_length / 2.0

    def base(q):
        return q[0:2]

    def knee_point(q):
        return base(q) + l * _direction(q[2])

    def ankle_point(q):
        return knee_point(q) + l * _direction(q[2] + q[3])

    def foot_angle(q):
        return q[2] + q[3] + q[4]

    bodies = [
        Body("base", base_mass, 0.0, com=base),
        Body("thigh", m, link_inertia, com=lambda q: base(q) + 0.5 * l * _direction(q[2]),
             angle=lambda q: q[2]),
        Body("shank", m, link_inertia,
             com=lambda q: knee_point(q) + 0.5 * l * _direction(q[2] + q[3]),
             angle=lambda q: q[2] + q[3]),
        Body("foot", foot_mass, foot_inertia, com=ankle_point, angle=foot_angle),
    ]

    def contacts(q):
        toe = ankle_point(q) + half_foot * _direction(foot_angle(q))
        heel = ankle_point(q) - half_foot * _direction(foot_angle(q))
        return [tuple(ca.vertsplit(toe)), tuple(ca.vertsplit(heel))]

    deg = math.pi / 180.0
    B = np.zeros((5, 3))
    B[2:, :] = np.eye(3)
    return build_model(
        name="hopper",
        coordinate_names=("x", "y", "hip", "knee", "ankle"),
        control_names=("tau_hip", "tau_knee", "tau_ankle"),
        bodies=bodies,
        B=B,
        contact_names=("toe", "heel"),
        contact_points=contacts,
        q_lower=[-np.inf, -np.inf, -90 * deg, -120 * deg, 30 * deg],
        q_upper=[np.inf, np.inf, 90 * deg, 60 * deg, 150 * deg],
        description="footed single-legged hopper",
        parameters={"base_mass": base_mass, "link_mass": link_mass,
                    "link_length": link_length, "foot_mass": foot_mass,
                    "foot_length": foot_length},
    )


MODEL_FACTORIES = {"block": block, "cart": cart, "hopper": hopper}
# (nq, nu, nc) of each model, known without building it.
MODEL_DIMENSIONS = {"block": (2, 1, 1), "cart": (3, 2, 1), "hopper": (5, 3, 2)}
