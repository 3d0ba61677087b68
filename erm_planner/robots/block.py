"""The sliding block (Drnach & Zhao 2021, section V-A): model, study defaults, display.

Parameters follow the authors' published code (see ../shared/notes/paper-facts.md).
"""

from __future__ import annotations

import numpy as np

from . import register
from .base import Body, RobotModel, build_model
from .spec import Display, PaperNumber, RobotSpec, StudyDefaults


def block(mass: float = 1.0, side: float = 1.0) -> RobotModel:
    """A 1 m x 1 m, 1 kg block sliding in the plane, pushed by a horizontal force.

    q = (x, z) of the centre of mass, no rotation; one contact at the bottom centre,
    so phi = z - side/2 on flat ground at height 0. Display: the centre of mass.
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
        keypoints=lambda q: [(q[0], q[1])],
        body_points=lambda q: [("centre", (q[0], q[1]))],
    )


def _block_scale(parameters: dict) -> tuple[float, float, float]:
    side = float(parameters.get("side", 1.0))
    return (side, 0.6 * side, side)


SPEC = register(RobotSpec(
    name="block",
    factory=block,
    scenario="block.yaml",
    study=StudyDefaults(
        sigma_field="friction_sigma", sigma_label="sigma_mu",
        frictions=tuple(np.linspace(0.3, 0.7, 10).tolist()),
        paper=(PaperNumber("reference final-x range (m)", "about 1.9", "reference",
                           "final_error_range"),
               PaperNumber("ERM sigma_mu=0.316 final-x range (m)", "about 0.22", "erm",
                           "final_error_range", 0.316),
               PaperNumber("ERM sigma_mu=1 final-x mean (m)", "about -2.4", "erm",
                           "final_error_mean", 1.0),
               PaperNumber("worst case final-x mean (m)", "about -0.95", "worst-case",
                           "final_error_mean"),
               PaperNumber("worst case final-x range (m)", "about 1.9", "worst-case",
                           "final_error_range"))),
    display=Display(shape="cube", scale=_block_scale),
    description="sliding block",
))
