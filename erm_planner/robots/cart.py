"""The contact-driven cart (Drnach & Zhao 2021, section V-B): model, study defaults, display.

Parameters follow the authors' published code (see ../shared/notes/paper-facts.md).
Angles are measured from the downward vertical; a link at absolute angle ``a``
points along ``(sin a, -cos a)``.
"""

from __future__ import annotations

import math

import casadi as ca
import numpy as np

from . import register
from .base import Body, RobotModel, build_model, direction
from .spec import ClearanceFigure, Display, PaperNumber, RobotSpec, StudyDefaults


def cart(cart_mass: float = 1.0, link_mass: float = 1.0, link_length: float = 1.0,
         pivot_height: float = 1.5) -> RobotModel:
    """A cart on a frictionless horizontal track with an actuated double pendulum.

    q = (x, theta1, theta2): cart position, link-1 angle from the downward vertical,
    link-2 angle relative to link 1. The cart is not actuated; it moves only through
    the contact of the pendulum tip with the terrain. The pivot is ``pivot_height``
    above the nominal terrain. Display: pivot, elbow, tip.
    """
    l, m = link_length, link_mass
    inertia = m * l ** 2 / 12.0

    def pivot(q):
        return ca.vertcat(q[0], pivot_height)

    def elbow(q):
        return pivot(q) + l * direction(q[1])

    def tip(q):
        return elbow(q) + l * direction(q[1] + q[2])

    bodies = [
        Body("cart", cart_mass, 0.0, com=pivot),
        Body("link1", m, inertia, com=lambda q: pivot(q) + 0.5 * l * direction(q[1]),
             angle=lambda q: q[1]),
        Body("link2", m, inertia, com=lambda q: elbow(q) + 0.5 * l * direction(q[1] + q[2]),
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
        keypoints=lambda q: [tuple(ca.vertsplit(p(q))) for p in (pivot, elbow, tip)],
        body_points=lambda q: [(n, tuple(ca.vertsplit(p(q))))
                               for n, p in (("pivot", pivot), ("elbow", elbow))],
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


SPEC = register(RobotSpec(
    name="cart",
    factory=cart,
    scenario="cart.yaml",
    study=StudyDefaults(
        sigma_field="height_sigma", sigma_label="sigma_phi (m)",
        height_offsets=tuple(np.linspace(-0.05, 0.05, 5).tolist()),
        clearance=ClearanceFigure("fig4_terrain_distance.png", "tip distance to terrain (m)"),
        # the paper's sigma is in units of 0.1 m: its sigma 1 is our 0.1 m
        paper=(PaperNumber("reference mean tip-to-terrain distance (m)", "0.79",
                           "reference", "plan_clearance_mean"),
               PaperNumber("distance ERM sigma_phi=0.1 m (their 1) mean tip distance (m)",
                           "about 0.84 (0.84-0.87)", "erm", "plan_clearance_mean", 0.1))),
    display=Display(shape="cube", scale=lambda parameters: (0.3, 0.3, 0.15)),
    description="contact-driven cart with a double pendulum",
))
