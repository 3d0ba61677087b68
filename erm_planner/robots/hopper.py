"""The footed hopper (Drnach & Zhao 2021, section V-C): model, study defaults, display.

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


def hopper(base_mass: float = 10.0, link_mass: float = 1.0, link_length: float = 1.0,
           foot_mass: float = 1.0 / 3.0, foot_length: float = 1.0 / 3.0) -> RobotModel:
    """A planar single-legged hopper with a foot touching the ground at toe and heel.

    q = (x, y, hip, knee, ankle): base point mass at (x, y), thigh at absolute angle
    ``hip``, shank at ``hip + knee``, foot at ``hip + knee + ankle`` (the foot lies
    flat when that sum is pi/2). The ankle is at the middle of the foot; the toe and
    heel are ``foot_length / 2`` either side of it. Three joint torques.
    Joint limits: hip +-90 deg, knee [-120, 60] deg, ankle [30, 150] deg.
    Display: base, knee, ankle, toe, heel, ankle.
    """
    l, m = link_length, link_mass
    link_inertia = m * l ** 2 / 12.0
    foot_inertia = foot_mass * foot_length ** 2 / 12.0
    half_foot = foot_length / 2.0

    def base(q):
        return q[0:2]

    def knee_point(q):
        return base(q) + l * direction(q[2])

    def ankle_point(q):
        return knee_point(q) + l * direction(q[2] + q[3])

    def foot_angle(q):
        return q[2] + q[3] + q[4]

    bodies = [
        Body("base", base_mass, 0.0, com=base),
        Body("thigh", m, link_inertia, com=lambda q: base(q) + 0.5 * l * direction(q[2]),
             angle=lambda q: q[2]),
        Body("shank", m, link_inertia,
             com=lambda q: knee_point(q) + 0.5 * l * direction(q[2] + q[3]),
             angle=lambda q: q[2] + q[3]),
        Body("foot", foot_mass, foot_inertia, com=ankle_point, angle=foot_angle),
    ]

    def contacts(q):
        toe = ankle_point(q) + half_foot * direction(foot_angle(q))
        heel = ankle_point(q) - half_foot * direction(foot_angle(q))
        return [tuple(ca.vertsplit(toe)), tuple(ca.vertsplit(heel))]

    def keypoints(q):
        toe, heel = contacts(q)
        return [tuple(ca.vertsplit(base(q))), tuple(ca.vertsplit(knee_point(q))),
                tuple(ca.vertsplit(ankle_point(q))), toe, heel,
                tuple(ca.vertsplit(ankle_point(q)))]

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
        keypoints=keypoints,
        body_points=lambda q: [(n, tuple(ca.vertsplit(p(q)))) for n, p in
                               (("base", base), ("knee", knee_point), ("ankle", ankle_point))],
    )


SPEC = register(RobotSpec(
    name="hopper",
    factory=hopper,
    scenario="hopper.yaml",
    study=StudyDefaults(
        sigma_field="height_sigma", sigma_label="sigma_phi (m)",
        height_offsets=tuple(np.linspace(-0.05, 0.05, 5).tolist()),
        erm_scenario_fields=("friction_sigma",),
        clearance=ClearanceFigure("fig5_foot_height.png", "foot height (m)",
                                  coordinate_panels=((1, "base height (m)"),)),
        paper=tuple(
            PaperNumber(f"combined ERM sigma_phi={sigma:g}: {what} change (%)", text, "erm",
                        column, sigma, relative=True)
            for sigma, foot, base in ((0.05, "+4.7", "+0.8"), (0.28, "+4.32", "+1.7"),
                                      (0.5, "+74.1", "+3.1"))
            for what, text, column in (("foot clearance, mean", foot, "plan_clearance_mean"),
                                       ("foot clearance, peak", foot, "plan_clearance_max"),
                                       ("mean base height", base, "mean_q1")))),
    display=Display(shape="sphere", scale=lambda parameters: (0.3, 0.3, 0.3)),
    description="footed single-legged hopper",
))
