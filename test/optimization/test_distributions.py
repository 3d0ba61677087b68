"""A distribution per uncertain quantity: requests, scenarios, the NLP's shape, the
simulator's samples, and logistic against Gaussian ERM plans of the block (the messages:
test/ros/test_distributions_messages.py)."""

import subprocess
import sys

import numpy as np
import pytest
import yaml

from erm_planner.optimization.distributions import GAUSSIAN, get_distribution
from erm_planner.optimization.distributions.gaussian import gaussian_erm_numeric
from erm_planner.optimization.distributions.logistic import logistic_erm_numeric
from erm_planner.optimization.transcription import build_transcription
from erm_planner.optimization.treatments import get_contact_handling
from erm_planner.planner import Planner, PlanRequest
from erm_planner.request import resolve_request
from erm_planner.robots import get_robot
from erm_planner.scenario import Scenario, config_dir
from erm_planner.simulation.terrain import sample_terrains, terrain_set, Terrain
from erm_planner.study.core import StudyConfig



def test_default_is_gaussian_and_names_resolve_per_quantity():
    req = resolve_request(PlanRequest(model="block", method="erm", friction_sigma=0.1))
    assert (req.height_distribution, req.friction_distribution) == ("gaussian", "gaussian")
    req = resolve_request(PlanRequest(model="cart", height_distribution="logistic"))
    assert (req.height_distribution, req.friction_distribution) == ("logistic", "gaussian")


def test_scenario_terrain_section_sets_the_default_and_checks_it():
    with open(config_dir() / "block.yaml") as f:
        data = yaml.safe_load(f)
    data["terrain"]["friction_distribution"] = "logistic"
    scenario = Scenario.from_mapping(data, source="test")
    req = resolve_request(PlanRequest(model="block"), scenario)
    assert req.friction_distribution == "logistic" and req.height_distribution == "gaussian"
    # the request's own name wins over the scenario's
    req = resolve_request(PlanRequest(model="block", friction_distribution="gaussian"),
                          scenario)
    assert req.friction_distribution == "gaussian"
    data["terrain"]["height_distribution"] = "uniform"
    with pytest.raises(ValueError, match="terrain: height_distribution: unknown distribution"
                                         " 'uniform'; expected one of"):
        Scenario.from_mapping(data, source="test")


def test_the_shape_names_a_law_only_where_the_nlp_reads_it():
    model = get_robot("block").build()
    strict = build_transcription(model, 4, get_contact_handling("strict"),
                                 friction_distribution="logistic",
                                 height_distribution="logistic")
    assert (strict.shape.height_distribution, strict.shape.friction_distribution) == \
        ("gaussian", "gaussian")                    # a reference NLP shares its solver
    friction = build_transcription(model, 4, get_contact_handling("erm-friction"),
                                   friction_distribution="logistic",
                                   height_distribution="logistic")
    assert (friction.shape.height_distribution, friction.shape.friction_distribution) == \
        ("gaussian", "logistic")
    combined = build_transcription(model, 4, get_contact_handling("erm-combined"),
                                   height_distribution="logistic")
    assert (combined.shape.height_distribution, combined.shape.friction_distribution) == \
        ("logistic", "gaussian")
    default = build_transcription(model, 4, get_contact_handling("erm-combined"))
    assert default.shape != combined.shape


def test_the_simulator_samples_each_quantity_from_its_law():
    terrains = sample_terrains(3000, seed=7, friction_mean=0.5, friction_sigma=0.05,
                               height_mean=0.0, height_sigma=0.01,
                               friction_distribution="logistic")
    rng = np.random.default_rng(7)
    logistic = get_distribution("logistic")
    np.testing.assert_array_equal([t.friction for t in terrains],
                                  logistic.sample(rng, 0.5, 0.05, 3000))
    np.testing.assert_array_equal([t.height for t in terrains],
                                  GAUSSIAN.sample(rng, 0.0, 0.01, 3000))
    # the default draws are those of before (Gaussian for both)
    default = sample_terrains(50, seed=7, friction_mean=0.5, friction_sigma=0.05)
    rng = np.random.default_rng(7)
    np.testing.assert_array_equal([t.friction for t in default],
                                  GAUSSIAN.sample(rng, 0.5, 0.05, 50))
    # terrain_set passes the laws on
    sampled = terrain_set(Terrain(0.5, 0.0), samples=3000, seed=7, friction_sigma=0.05,
                          height_sigma=0.01, friction_distribution="logistic")
    assert [t.friction for t in sampled] == [t.friction for t in terrains]
    # heavier tails at the same standard deviation: more draws beyond 3 sigma
    beyond = np.mean(np.abs(np.array([t.friction for t in terrains]) - 0.5) > 0.15)
    assert 0.004 < beyond < 0.02          # logistic: 2 / (1 + e^{3 pi / sqrt 3}) = 0.0086


@pytest.mark.heavy
def test_study_and_cli_check_the_name():
    with pytest.raises(ValueError, match="distribution: unknown distribution 'cauchy'"):
        StudyConfig(model="block", distribution="cauchy").resolved()
    out = subprocess.run([sys.executable, "-m", "erm_planner.cli", "plan", "--model", "block",
                          "--friction-distribution", "cauchy", "--output", "/dev/null"],
                         capture_output=True, text=True)
    assert out.returncode == 2 and "--friction-distribution" in out.stderr
    assert "logistic" in out.stderr


def recomputed_treatment_cost(plan, law: str) -> float:
    """The block plan's treatment cost from its returned arrays: the friction expected
    residual under ``law`` plus the sliding pairs' exact penalty rho a b (penalty.py),
    a = gamma -+ the contact's tangential velocity (the block's x velocity)."""
    req = plan.request
    lam_n = np.asarray(plan.lambda_normal).ravel()
    lam_tp = np.asarray(plan.lambda_tangent_pos).ravel()
    lam_tm = np.asarray(plan.lambda_tangent_neg).ravel()
    gamma = np.asarray(plan.gamma).ravel()
    cone = req.friction_mean * lam_n - lam_tp - lam_tm
    erm = {"gaussian": gaussian_erm_numeric, "logistic": logistic_erm_numeric}[law]
    residual = float(np.sum(erm(gamma, cone, req.friction_sigma * lam_n)[0]))
    v_x = np.asarray(plan.v)[1:, 0]
    penalty = req.penalty_ratio * float(np.sum((gamma + v_x) * lam_tp
                                               + (gamma - v_x) * lam_tm))
    return residual + penalty


@pytest.mark.heavy
def test_logistic_and_gaussian_erm_plans_are_close_but_different():
    planner = Planner()
    reference = planner.plan(PlanRequest(model="block", method="reference"))
    plans = {law: planner.plan(PlanRequest(model="block", method="erm", friction_sigma=0.01,
                                           friction_distribution=law), warm_start=reference)
             for law in ("gaussian", "logistic")}
    for law, plan in plans.items():
        assert plan.success, (law, plan.summary())
        assert plan.request.friction_distribution == law
        # the solved NLP's treatment cost is the one of its own law, not the other's
        own = recomputed_treatment_cost(plan, law)
        other = recomputed_treatment_cost(plan, "logistic" if law == "gaussian" else
                                          "gaussian")
        assert own == pytest.approx(plan.erm_cost, rel=1e-9, abs=1e-9)
        assert abs(other - plan.erm_cost) > 1e3 * abs(own - plan.erm_cost) + 1e-8
    g, lo = (np.asarray(plans[k].u) for k in ("gaussian", "logistic"))
    relative = np.linalg.norm(lo - g) / np.linalg.norm(g)
    # same mean and variance: close plans (under 5 % apart), yet different ones
    assert 1e-5 < relative < 0.05
    assert plans["logistic"].cost == pytest.approx(plans["gaussian"].cost, rel=0.01)
