"""Terrain profiles: validation, interpolation, the transcription's
geometry against a direct point-to-line computation, correlated sampling, and the
simulator on slopes against the closed-form motion of a block on an incline."""

from __future__ import annotations

import copy
import json
import math
import pickle

import numpy as np
import pytest

from erm_planner.optimization.transcription import build_transcription
from erm_planner.optimization.treatments import get_contact_handling
from erm_planner.planner import PlanRequest
from erm_planner.request import InvalidRequestError, ResolvedRequest, resolve_request
from erm_planner.result import PlanResult
from erm_planner.robots import get_robot
from erm_planner.scenario import Scenario, load_scenario
from erm_planner.simulation.simulator import Simulator, replay
from erm_planner.simulation.terrain import Terrain, nominal_terrain, profile_terrain_set
from erm_planner.terrain_profile import TerrainProfile, TerrainProfileError, interpolate


def _profile(**overrides) -> dict:
    data = {"x": [0.0, 1.0, 2.0], "height_mean": [0.0, 0.1, 0.0],
            "height_sigma": [0.0, 0.01, 0.0], "friction_mean": 0.5, "friction_sigma": 0.0}
    data.update(overrides)
    return data


@pytest.mark.parametrize("overrides, field", [
    ({"x": [0.0, 2.0, 1.0]}, "terrain_profile.x"),                      # unsorted
    ({"x": [0.0, 1.0, 1.0]}, "terrain_profile.x"),                      # repeated
    ({"height_sigma": [0.0, -0.01, 0.0]}, "terrain_profile.height_sigma"),
    ({"friction_sigma": [0.0, -1.0, 0.0]}, "terrain_profile.friction_sigma"),
    ({"height_mean": [0.0, 0.1]}, "terrain_profile.height_mean"),       # length
    ({"friction_mean": [0.5, float("nan"), 0.5]}, "terrain_profile.friction_mean"),
    ({"friction_mean": [0.5, 0.0, 0.5]}, "terrain_profile.friction_mean"),
    ({"x": [0.0, float("inf"), 3.0]}, "terrain_profile.x"),
    ({"interpolation": "cubic"}, "terrain_profile.interpolation"),
    ({"smoothing": -1.0}, "terrain_profile.smoothing"),
    ({"correlation_length": float("nan")}, "terrain_profile.correlation_length"),
    ({"height_mean": "high"}, "terrain_profile.height_mean"),
])
def test_bad_profiles_name_the_field(overrides, field):
    with pytest.raises(TerrainProfileError) as err:
        TerrainProfile.from_dict(_profile(**overrides))
    assert err.value.field == field
    # the same through a request: INVALID_TERRAIN naming the field
    with pytest.raises(InvalidRequestError) as req_err:
        resolve_request(PlanRequest(model="block", terrain_profile=_profile(**overrides)))
    assert req_err.value.field == field
    assert req_err.value.code.value == "invalid_terrain"


def test_missing_and_unknown_keys_and_empty_profile():
    data = _profile()
    del data["friction_sigma"]
    with pytest.raises(TerrainProfileError, match="friction_sigma: missing"):
        TerrainProfile.from_dict(data)
    with pytest.raises(TerrainProfileError, match="unknown keys"):
        TerrainProfile.from_dict(_profile(slope=1.0))
    assert TerrainProfile.from_dict({"x": []}) is None
    assert resolve_request(PlanRequest(model="block", terrain_profile={})).terrain_profile is None


def test_scenario_profile_is_validated_and_used(tmp_path):
    data = dict(vars(load_scenario("block")))
    base = {k: v for k, v in data.items() if k in ("model", "duration", "knots",
                                                    "initial_state", "goal_state",
                                                    "state_weights", "control_weights",
                                                    "erm_weight")}
    bad = dict(base, terrain={"profile": _profile(height_sigma=[0, -1, 0])})
    with pytest.raises(ValueError, match=r"terrain\.profile\.height_sigma"):
        Scenario.from_mapping(bad)
    good = Scenario.from_mapping(dict(base, terrain={"profile": _profile()}))
    req = resolve_request(PlanRequest(model="block"), good)
    assert req.profile == TerrainProfile.from_dict(_profile())
    # a request's empty profile overrides the scenario's: flat terrain
    assert resolve_request(PlanRequest(model="block", terrain_profile={}),
                           good).terrain_profile is None


def test_profile_round_trips_through_request_and_plan_json(tmp_path):
    req = resolve_request(PlanRequest(model="block", terrain_profile=_profile()))
    again = ResolvedRequest.from_dict(req.to_dict())
    assert again.profile == req.profile
    terrain = nominal_terrain(req)
    assert terrain.profile is not None and terrain.profile.height_sigma == (0.0,) * 3
    assert Terrain.from_dict(terrain.to_dict()) == terrain
    assert "profile" not in Terrain(0.5, 0.0).to_dict()        # flat: today's form
    assert PlanResult.from_dict({**_plan_dict(req)}).request.profile == req.profile


def test_resolved_profile_is_validated_once_and_follows_its_field():
    """ResolvedRequest.profile is built once (the same object on every access) and
    built again, validated, only when terrain_profile changes; the cache never shows in
    the request's dict, JSON, equality or pickles."""
    req = resolve_request(PlanRequest(model="block", terrain_profile=_profile()))
    first = req.profile
    assert first is not None and req.profile is first
    assert req.to_dict() == resolve_request(PlanRequest(model="block",
                                                        terrain_profile=_profile())).to_dict()
    again = ResolvedRequest.from_dict(json.loads(json.dumps(req.to_dict())))
    assert again == req and again.profile == first
    clone = pickle.loads(pickle.dumps(req))
    assert clone == req and "_profile_cache" not in vars(clone) and clone.profile == first
    assert copy.copy(req).profile == first
    # edited in place: read again, and validated again
    req.terrain_profile["friction_mean"] = [0.9, 0.9, 0.9]
    assert req.profile is not first and req.profile.friction_mean == (0.9, 0.9, 0.9)
    req.terrain_profile["height_sigma"] = [0.0, -1.0, 0.0]
    with pytest.raises(TerrainProfileError, match="height_sigma"):
        _ = req.profile
    # assigned anew (None: flat terrain)
    req.terrain_profile = _profile(friction_mean=0.4)
    assert req.profile.friction_mean == (0.4, 0.4, 0.4)
    req.terrain_profile = None
    assert req.profile is None


def _plan_dict(req) -> dict:
    from erm_planner.outcome import Outcome
    return PlanResult(status=Outcome.INVALID_REQUEST, message="", request=req).to_dict()


def test_interpolations_hit_the_samples_and_agree_away_from_them():
    xs = np.array([0.0, 1.0, 1.5, 4.0])
    ys = np.array([0.2, -0.3, 0.4, 0.4])
    lin, lin_slope = interpolate(xs, xs, ys, "linear")
    assert np.allclose(lin, ys, atol=1e-15)
    # between samples, more than 20 smoothing widths from any: the same to exp(-20)
    w = 0.01
    xq = np.array([0.5, 1.25, 2.75, -3.0, 9.0])
    smooth, smooth_slope = interpolate(xq, xs, ys, "smooth", w)
    lin, lin_slope = interpolate(xq, xs, ys, "linear")
    assert np.allclose(smooth, lin, atol=1e-8) and np.allclose(smooth_slope, lin_slope, atol=1e-7)
    assert np.allclose(lin[-2:], [0.2, 0.4]) and np.allclose(lin_slope[-2:], 0.0)   # held
    # the smooth slope is the derivative of the smooth value (central differences)
    xr = np.random.default_rng(3).uniform(-0.5, 4.5, 50)
    d = 1e-6
    up, _ = interpolate(xr + d, xs, ys, "smooth", 0.1)
    down, _ = interpolate(xr - d, xs, ys, "smooth", 0.1)
    _, slope = interpolate(xr, xs, ys, "smooth", 0.1)
    assert np.allclose((up - down) / (2 * d), slope, atol=1e-6)


@pytest.mark.parametrize("interpolation", ["linear", "smooth"])
def test_transcription_phi_normal_tangent_match_point_to_line_geometry(interpolation):
    """phi, J_N and J_T of the block's transcription on a straight slope, at random
    states, against the signed distance of the contact point to the line and the line's
    unit normal / direction computed directly."""
    a, b = np.array([-10.0, -1.0]), np.array([10.0, 3.0])       # the line, 11.3 degrees
    mu_a, mu_b = 0.3, 0.7
    profile = TerrainProfile.from_dict({
        "x": [a[0], b[0]], "height_mean": [a[1], b[1]], "height_sigma": 0.0,
        "friction_mean": [mu_a, mu_b], "friction_sigma": 0.0,
        "interpolation": interpolation})
    model = get_robot("block").build()
    tr = build_transcription(model, 3, get_contact_handling("strict"), "force",
                             profile_samples=profile.samples, interpolation=interpolation)
    h = 0.1
    p = tr.parameters.pack(
        h=h, friction_mean=0.5, friction_sigma=0.0, height_mean=0.0, height_sigma=0.0,
        erm_weight=0.0, relaxation=0.0, distance_scale=1.0, penalty_ratio=0.1, standoff=0.0,
        goal_state=np.zeros(4), state_weights=np.ones(4), control_weights=np.ones(1),
        frictions=[], **profile.parameter_values())
    rng = np.random.default_rng(7)
    d = (b - a) / np.linalg.norm(b - a)
    n = np.array([-d[1], d[0]])
    for _ in range(20):
        x = np.zeros((4, 3))
        x[:2, :] = rng.uniform([-6.0, -2.0], [6.0, 3.0], size=(3, 2)).T
        x[2:, 1:] = rng.uniform(-2, 2, size=(2, 2))
        x[2:, 1] = x[2:, 2]                          # v_{k+1} = v_k on interval 1
        blocks = {"x": x, "u": np.zeros((1, 2)), "lambda_normal": np.ones((1, 2)),
                  "lambda_tangent_pos": np.zeros((1, 2)), "lambda_tangent_neg": np.zeros((1, 2)),
                  "gamma": np.zeros((1, 2))}
        values = tr.diagnostic_values(tr.variables.pack(blocks), p)
        contact = x[:2, 2] - np.array([0.0, 0.5])    # the block's bottom centre at knot 2
        assert values["a_normal"][0, 1] == pytest.approx(n @ (contact - a), abs=1e-9)
        # dynamics defect with v_{k+1} = v_k, u = 0, lambda_N = 1: h (C - J_N^T) = defect
        defect = values["defects"][2:, 1]
        J_N = np.array([0.0, 9.81]) - defect / h
        assert np.allclose(J_N, n, atol=1e-9)
        # the sliding pair a = gamma + J_T v_{k+1} with gamma = 0: the tangent
        assert values["a_sliding_pos"][0, 1] == pytest.approx(d @ x[2:, 2], abs=1e-9)
        # the friction cone mu(x) lambda_N at the contact's x
        mu = mu_a + (mu_b - mu_a) * (contact[0] - a[0]) / (b[0] - a[0])
        assert values["a_friction"][0, 1] == pytest.approx(mu, abs=1e-9)


@pytest.mark.heavy
def test_sampled_profiles_have_the_profile_statistics_and_correlation():
    x = [0.0, 0.3, 0.6, 1.5, 3.0]
    profile = TerrainProfile.from_dict({
        "x": x, "height_mean": [0.0, 0.1, 0.2, 0.1, 0.0],
        "height_sigma": [0.01, 0.02, 0.03, 0.02, 0.01], "friction_mean": 0.5,
        "friction_sigma": [0.05, 0.05, 0.1, 0.1, 0.05], "correlation_length": 0.5})
    draws = profile.sample(6000, seed=11)
    heights = np.array([d.height_mean for d in draws])
    frictions = np.array([d.friction_mean for d in draws])
    assert all(d.height_sigma == (0.0,) * 5 for d in draws[:3])
    se = np.array(profile.height_sigma) / math.sqrt(len(draws))
    assert np.all(np.abs(heights.mean(axis=0) - profile.height_mean) < 5 * se)
    assert np.allclose(heights.std(axis=0), profile.height_sigma, rtol=0.05)
    assert np.allclose(frictions.std(axis=0), profile.friction_sigma, rtol=0.05)
    xa = np.array(x)
    expected = np.exp(-0.5 * ((xa[:, None] - xa[None, :]) / 0.5) ** 2)
    assert np.allclose(np.corrcoef(heights.T), expected, atol=0.05)
    assert np.allclose(np.corrcoef(frictions.T), expected, atol=0.05)
    # no correlation length: independent samples
    independent = TerrainProfile.from_dict({**profile.to_dict(), "correlation_length": 0.0})
    h0 = np.array([d.height_mean for d in independent.sample(6000, seed=12)])
    assert np.allclose(np.corrcoef(h0.T), np.eye(5), atol=0.05)
    # seeded
    assert profile.sample(3, seed=5) == profile.sample(3, seed=5)


@pytest.mark.parametrize("interpolation", ["linear", "smooth"])
@pytest.mark.parametrize("mu", [0.2, 0.5])
def test_block_on_an_incline_sticks_or_slides_as_coulomb_says(interpolation, mu):
    """A block released on a 20 degree slope: with mu > tan 20 deg it stays; with mu <
    tan it slides down with a = g (sin - mu cos), exactly as the semi-implicit steps of a
    constant acceleration (x_K = a dt^2 K (K + 1) / 2), on the surface (phi = 0)."""
    theta = math.radians(20.0)
    s = math.tan(theta)
    profile = TerrainProfile.from_dict({
        "x": [-10.0, 10.0], "height_mean": [-10 * s, 10 * s], "height_sigma": 0.0,
        "friction_mean": mu, "friction_sigma": 0.0, "interpolation": interpolation})
    sim = Simulator("block")
    dt, K = 0.01, 100
    out = sim.simulate([0.0, 0.5], [0.0, 0.0], np.zeros((1, 1)), [0.0, K * dt],
                       Terrain.from_profile(profile), dt)
    assert out["status"] == "ok"
    along = (out["q"][-1] - [0.0, 0.5]) @ np.array([math.cos(theta), math.sin(theta)])
    a = max(0.0, 9.81 * (math.sin(theta) - mu * math.cos(theta)))
    assert along == pytest.approx(-a * dt ** 2 * K * (K + 1) / 2, abs=1e-9)
    assert np.max(np.abs(out["contact_distance"][1:])) < 1e-7


def test_flat_profile_replays_as_flat_terrain(block_reference):
    plan, _ = block_reference
    flat = TerrainProfile.from_dict({"x": [-5.0, 10.0], "height_mean": 0.0,
                                     "height_sigma": 0.0, "friction_mean": 0.4,
                                     "friction_sigma": 0.0})
    a = replay(plan, Terrain(0.4, 0.0))
    b = replay(plan, Terrain.from_profile(flat))
    assert np.max(np.abs(a.q - b.q)) < 1e-10
    assert a.final_position_error == pytest.approx(b.final_position_error, abs=1e-10)
    # a profile replay set: listed frictions replace the friction profile, offsets shift it
    terrains = profile_terrain_set(flat, frictions=[0.3, 0.6], height_offsets=[0.0, 0.1])
    assert np.allclose([(t.friction, t.height) for t in terrains],
                       [(0.3, 0.0), (0.3, 0.1), (0.6, 0.0), (0.6, 0.1)])


@pytest.mark.heavy
def test_flat_profile_plan_equals_the_flat_plan(planner, block_reference):
    """The block's reference on a constant profile (height 0, friction 0.5) is the flat
    plan: the profile's geometry reduces to the flat one."""
    plan, _ = block_reference
    flat = {"x": [-5.0, 10.0], "height_mean": 0.0, "height_sigma": 0.0,
            "friction_mean": 0.5, "friction_sigma": 0.0}
    on_profile = planner.plan(PlanRequest(model="block", terrain_profile=flat))
    assert on_profile.success
    assert np.max(np.abs(on_profile.q - plan.q)) < 1e-6
    assert np.max(np.abs(on_profile.u - plan.u)) < 1e-4
    assert on_profile.cost == pytest.approx(plan.cost, rel=1e-8)
    # closed-loop tracking is built for flat terrain only: refused, not silently wrong
    with pytest.raises(ValueError, match="terrain profile"):
        replay(on_profile, nominal_terrain(on_profile.request), controller="tvlqr")


def test_worst_case_with_a_profile_is_refused():
    with pytest.raises(InvalidRequestError) as err:
        resolve_request(PlanRequest(model="block", method="worst-case",
                                    terrain_profile=_profile()))
    assert err.value.field == "terrain_profile"


def test_erm_handling_follows_the_profile_sigmas():
    friction_only = _profile(height_sigma=0.0, friction_sigma=0.1)
    req = resolve_request(PlanRequest(model="block", method="erm",
                                      terrain_profile=friction_only))
    assert "friction" in req.contact_handling
    # flat under the hopper's feet (its toe would start inside _profile()'s bump)
    height_only = resolve_request(PlanRequest(model="hopper", method="erm",
                                              terrain_profile=_profile(
                                                  height_mean=[0.0, 0.0, 0.0])))
    assert height_only.contact_handling == "erm-distance"


def test_profile_replay_sets_sample_what_is_not_listed():
    profile = TerrainProfile.from_dict(_profile(friction_sigma=0.1, correlation_length=0.5))
    sampled = profile_terrain_set(profile, samples=4, seed=3)
    assert len(sampled) == 4 and len({t.profile.height_mean for t in sampled}) == 4
    # listed frictions replace the sampled friction profiles; the heights stay sampled
    mixed = profile_terrain_set(profile, frictions=[0.3, 0.6], samples=4, seed=3)
    assert len(mixed) == 8
    assert [t.profile.height_mean for t in mixed[:4]] == [t.profile.height_mean
                                                          for t in sampled]
    assert {t.profile.friction_mean for t in mixed} == {(0.3,) * 3, (0.6,) * 3}
    with pytest.raises(ValueError, match="nothing is left to sample"):
        profile_terrain_set(profile, frictions=[0.3], height_offsets=[0.0], samples=2)
