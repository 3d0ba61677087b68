"""What terrain profiles must show: the block's ERM plan adapts to a
friction patch and is more robust over sampled terrains; the hopper's foot clearance
over a step grows with the step's height sigma, not elsewhere. Full solves: slow."""

from __future__ import annotations

import numpy as np
import pytest

from erm_planner.study.terrain import friction_patch_study, hopper_step_study


@pytest.mark.slow
def test_block_erm_adapts_to_a_friction_patch_and_narrows_the_spread(planner):
    """~15 s here. Over the patch (mean 0.3, sigma 0.2 against 0.5, 0.05) the ERM plan
    pushes harder and crosses faster than the ERM plan on the same terrain without the
    patch; replayed on 30 terrains sampled from the patch profile (correlated along x),
    its final errors spread less than the reference's."""
    result = friction_patch_study(planner, samples=30, seed=1)
    plans = result["plans"]
    assert all(p["status"] == "success" for p in plans.values())
    erm, without, reference = plans["erm"], plans["erm_without_patch"], plans["reference"]
    # the adaptation is where the patch is: much more push there, less elsewhere
    assert erm["push_over_patch"] > 2 * without["push_over_patch"]
    assert erm["push_over_patch"] > 2 * erm["push_elsewhere"]
    assert erm["time_over_patch"] < without["time_over_patch"]
    # the reference slides over the patch as over the rest: no such adaptation
    assert reference["push_over_patch"] < 1.5 * reference["push_elsewhere"]
    # robustness over sampled terrains: a smaller spread of the final error
    assert erm["final_error"]["count"] == reference["final_error"]["count"] == 30
    assert erm["final_error"]["std"] < 0.5 * reference["final_error"]["std"]
    assert erm["final_error"]["range"] < 0.5 * reference["final_error"]["range"]


@pytest.mark.slow
def test_hopper_clearance_over_an_uncertain_step_grows_with_its_sigma(planner):
    """~35 s here (31 knots). The step (5 cm high on x in [1.8, 2.4] m) has a height
    sigma, the rest of the ground none; the distance ERM at step sigma 0.01 and 0.05 m
    lifts the foot over the step more as the sigma grows, and leaves the clearance
    elsewhere as it was (within a tenth of the growth over the step)."""
    result = hopper_step_study(planner, sigmas=(0.01, 0.05), knots=31)
    rows = result["plans"]
    assert [r["status"] for r in rows] == ["success"] * 3
    over = [r["over_step_mean"] for r in rows]
    elsewhere = [r["elsewhere_mean"] for r in rows]
    assert all(r["knots_over_step"] >= 2 for r in rows)
    assert over[0] < over[1] < over[2]
    growth = over[2] - over[0]
    assert growth > 0.01                                  # m: more than 1 cm on average
    assert max(abs(e - elsewhere[0]) for e in elsewhere) < 0.1 * growth
    # no real penetration anywhere (phi to the mean surface, knot by knot)
    clearance = np.asarray(rows[2]["clearance"])
    assert clearance.shape == (30,) and np.all(clearance > -2e-3)


def test_the_sigma_study_refuses_a_scenario_on_a_terrain_profile(tmp_path):
    """`erm-plan study` sweeps one scalar sigma and replays flat terrain: a robot whose
    scenario plans on a terrain profile is refused, naming the profile, not measured wrong."""
    from pathlib import Path

    import yaml

    from erm_planner.study import StudyConfig

    config = Path(__file__).resolve().parents[2] / "config"
    scenario = yaml.safe_load((config / "block.yaml").read_text())
    scenario["terrain"]["profile"] = {"x": [0.0, 6.0], "height_mean": 0.0,
                                      "height_sigma": 0.0, "friction_mean": 0.5,
                                      "friction_sigma": 0.1}
    (tmp_path / "scenario.yaml").write_text(yaml.safe_dump(scenario))
    description = yaml.safe_load((config / "robots" / "block.yaml").read_text())
    description.update(name="block_on_profile", urdf=str(config / "robots" / "block.urdf"),
                       scenario="scenario.yaml")
    (tmp_path / "robot.yaml").write_text(yaml.safe_dump(description))
    with pytest.raises(ValueError, match="terrain profile"):
        StudyConfig(model=str(tmp_path / "robot.yaml")).resolved()
    # the same robot on flat terrain is accepted
    scenario["terrain"].pop("profile")
    flat = tmp_path / "flat"
    flat.mkdir()
    (flat / "scenario.yaml").write_text(yaml.safe_dump(scenario))
    description.update(name="block_on_flat")
    (flat / "robot.yaml").write_text(yaml.safe_dump(description))
    assert StudyConfig(model=str(flat / "robot.yaml")).resolved().sigmas
