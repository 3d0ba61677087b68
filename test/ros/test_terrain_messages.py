"""Terrain profiles over ROS: the TerrainProfile message both ways, its size limits, and a
profile plan replayed by the simulator's engine on sampled whole profiles, recorded to
MCAP with the profile drawn (band mean +- 2 sigma, friction patches), read back with
mcap_ros2's decoder (an independent reader)."""

from __future__ import annotations

import numpy as np
import pytest
from erm_planner_msgs.msg import PlanRequest
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from rclpy.serialization import deserialize_message, serialize_message

from erm_planner.planner import Planner
from erm_planner.request import InvalidRequestError, resolve_request
from erm_planner.ros import conversions as conv
from erm_planner.replay.engine import TOPIC_MARKERS, ReplayEngine, ReplaySettings

PROFILE = {"x": [-1.0, 1.75, 2.0, 3.0, 3.25, 6.0],
           "height_mean": [0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
           "height_sigma": [0.0, 0.0, 0.02, 0.02, 0.0, 0.0],
           "friction_mean": [0.5, 0.5, 0.3, 0.3, 0.5, 0.5],
           "friction_sigma": [0.05, 0.05, 0.2, 0.2, 0.05, 0.05],
           "interpolation": "smooth", "smoothing": 0.01, "correlation_length": 0.5}


def _msg(**profile) -> PlanRequest:
    msg = PlanRequest(model="block", method="reference", request_id="terrain")
    for name, value in profile.items():
        setattr(msg.terrain_profile, name, value)
    return msg


def test_profile_message_round_trip():
    msg = deserialize_message(serialize_message(_msg(**PROFILE)), PlanRequest)
    request = conv.request_from_msg(msg)
    resolved = resolve_request(request)
    assert resolved.profile is not None and resolved.profile.x == tuple(PROFILE["x"])
    back = conv.request_to_msg(resolved)
    for name in ("x", "height_mean", "height_sigma", "friction_mean", "friction_sigma"):
        assert list(getattr(back.terrain_profile, name)) == PROFILE[name]
    assert back.terrain_profile.interpolation == "smooth"
    assert back.terrain_profile.correlation_length == 0.5
    assert back.terrain_profile.smoothing == 0.01
    # the default smoothing (0) is echoed resolved: a tenth of the smallest spacing
    default = resolve_request(conv.request_from_msg(_msg(**{**PROFILE, "smoothing": 0.0})))
    assert conv.request_to_msg(default).terrain_profile.smoothing == pytest.approx(0.025)
    # an empty profile: none (flat terrain, as today)
    assert conv.request_from_msg(PlanRequest()).terrain_profile is None
    assert len(conv.request_to_msg(resolve_request(conv.request_from_msg(
        PlanRequest()))).terrain_profile.x) == 0


def test_bad_and_oversized_profiles_are_named():
    bad = conv.request_from_msg(_msg(**{**PROFILE, "height_sigma": [0, 0, -1, 0, 0, 0]}))
    with pytest.raises(InvalidRequestError) as err:
        resolve_request(bad)
    assert err.value.field == "terrain_profile.height_sigma"
    short = conv.request_from_msg(_msg(**{**PROFILE, "friction_mean": [0.5]}))
    with pytest.raises(InvalidRequestError) as err:
        resolve_request(short)
    assert err.value.field == "terrain_profile.friction_mean"
    huge = _msg(x=[float(i) for i in range(20)])
    with pytest.raises(InvalidRequestError) as err:
        conv.check_request_limits(huge, max_values=10)
    assert err.value.field == "terrain_profile.x" and err.value.code.value == "invalid_terrain"
    assert len(conv.trimmed_request(huge, max_values=10).terrain_profile.x) == 0


def _markers(path):
    decoders = DecoderFactory()
    out = []
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[decoders])
        for _schema, channel, _message, decoded in reader.iter_decoded_messages():
            if channel.topic == TOPIC_MARKERS:
                out.append(decoded)
    return out


def test_profile_plan_replayed_on_sampled_profiles_and_drawn(tmp_path):
    """~5 s. The block's reference on the profile (31 knots), replayed on three whole
    profiles sampled from it; the MCAP's plan lane draws the height band at mean +- 2
    sigma (checked against np.interp of the samples, away from them, where the smooth
    interpolation is the linear one to exp(-20)) and colours the patch bluer."""
    request = _msg(**PROFILE)
    request.knots = 31
    plan = Planner().plan(conv.request_from_msg(request))
    assert plan.success
    msg = conv.trajectory_from_result(plan, request)
    assert len(msg.request.terrain_profile.x) == 6          # echoed with the plan
    engine = ReplayEngine(ReplaySettings(frictions="", samples=3, seed=2,
                                         output_dir=str(tmp_path), marker_period=0.5))
    batch = engine.process(msg)
    assert len(batch.results) == 3 and not batch.errors
    profiles = [r.terrain.profile for r in batch.results]
    assert all(p is not None and p.height_sigma == (0.0,) * 6 for p in profiles)
    assert len({p.friction_mean for p in profiles}) == 3     # three different draws
    finals = [r.final_position_error for r in batch.results]
    assert len(set(np.round(finals, 9))) == 3
    frames = _markers(batch.mcap_path)
    assert frames
    plan_markers = {m.ns.split("/")[-1]: m for m in frames[0].markers
                    if m.header.frame_id == "plan"}
    band = plan_markers["terrain_band"]
    xs = np.array([p.x for p in band.points])
    zs = np.array([p.z for p in band.points])
    mean = np.interp(xs, PROFILE["x"], PROFILE["height_mean"])
    sigma = np.interp(xs, PROFILE["x"], PROFILE["height_sigma"])
    away = np.min(np.abs(xs[:, None] - np.array(PROFILE["x"])[None, :]), axis=1) > 0.2
    on_low = np.isclose(zs, mean - 2 * sigma, atol=1e-8)
    on_high = np.isclose(zs, mean + 2 * sigma, atol=1e-8)
    assert np.all((on_low | on_high)[away]) and on_low[away].any() and on_high[away].any()
    assert zs.max() == pytest.approx(0.04, abs=1e-8)
    surface = plan_markers["terrain"]
    mid = np.array([0.5 * (a.x + b.x) for a, b in zip(surface.points[::2],
                                                      surface.points[1::2])])
    red = np.array([c.r for c in surface.colors[::2]])
    on_patch = (mid > 2.05) & (mid < 2.95)
    off_patch = (mid < 1.7) | (mid > 3.3)
    assert red[on_patch].max() < red[off_patch].min()        # the patch is slipperier
    # the replays' lanes draw their own (sampled) surfaces
    lanes = [m for m in frames[0].markers
             if m.ns.endswith("/terrain") and m.header.frame_id != "plan"]
    assert len(lanes) == 3


@pytest.mark.slow
def test_planner_node_plans_on_a_profile_and_names_a_bad_one(harness):
    """~15 s (two solves of the patch profile's reference). A profile request over the
    node's service: planned (the reply echoes the profile, and the plan read back from
    the reply sits on it); a bad profile answered INVALID_TERRAIN naming the field."""
    from support.ros_harness import PlannerCalls, add_planner
    add_planner(harness)
    calls = PlannerCalls(harness)
    profile = ("{x: [-1.0, 1.75, 2.0, 3.0, 3.25, 6.0], height_mean: [0, 0, 0, 0, 0, 0], "
               "height_sigma: [0, 0, 0, 0, 0, 0], friction_mean: [0.5, 0.5, 0.3, 0.3, 0.5, 0.5], "
               "friction_sigma: [0, 0, 0, 0, 0, 0]}")
    answer = calls.call(f"{{request_id: prof, model: block, method: reference, "
                        f"terrain_profile: {profile}}}")
    assert answer.error_code == conv.error_code("success"), answer.error_msg
    assert list(answer.request.terrain_profile.friction_mean) == [0.5, 0.5, 0.3, 0.3, 0.5, 0.5]
    plan = conv.result_from_trajectory(answer)
    assert plan.request.profile is not None and plan.request.profile.samples == 6
    # the plan the node made is the library's plan of the same request
    direct = Planner().plan(conv.request_from_msg(answer.request))
    assert np.max(np.abs(direct.q - plan.q)) < 1e-9
    bad = calls.call("{request_id: bad, model: block, terrain_profile: "
                     "{x: [0.0, 1.0], height_mean: [0, 0], height_sigma: [0, -1], "
                     "friction_mean: [0.5, 0.5], friction_sigma: [0, 0]}}")
    assert bad.error_code == conv.error_code("invalid_terrain")
    assert "terrain_profile.height_sigma" in bad.error_msg
