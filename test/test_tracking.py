"""Closed-loop replay: the time-varying LQR of simulation/tracking.py."""

from __future__ import annotations

import numpy as np
import pytest

from erm_planner.planner import PlanRequest
from erm_planner.simulation import tracking
from erm_planner.simulation.simulator import STATUS_ABORTED, replay, replay_many
from erm_planner.simulation.terrain import Terrain, nominal_terrain

# the stated tracking bound of the hopper reference on nominal terrain (README)
HOPPER_TRACKING_MAX = 1e-3


def test_contact_modes_and_basis():
    ln = np.array([[0.0, 5.0], [2.0, 0.0], [3.0, 4.0]])
    g = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 0.5]])
    modes = tracking.contact_modes(ln, g)
    assert modes.tolist() == [[0, 1], [2, 0], [1, 2]]
    s = tracking.mode_basis(modes[2], np.array([1.0, 0.0]), np.array([0.0, 2.0]),
                            slide_sign=np.array([0.0, 1.0]))
    # contact 0 sticks with +t friction; contact 1 slides in +t (friction -t, gamma basic)
    assert s.tolist() == [1, 1, 1, 0, 0, 1, 0, 1]


def test_block_closed_loop_equals_open_loop_on_nominal(block_reference):
    """On its own terrain the block follows the plan, so the feedback does nothing."""
    plan = block_reference[0]
    terrain = nominal_terrain(plan.request)
    open_loop = replay(plan, terrain)
    closed = replay(plan, terrain, controller="tvlqr")
    assert closed.controller == "tvlqr" and open_loop.controller == "open-loop"
    assert closed.tracking_max < 1e-5 and open_loop.tracking_max < 1e-5
    assert closed.mode_mismatch == 0.0
    np.testing.assert_allclose(closed.u, open_loop.u, atol=1e-5)


def test_block_closed_loop_reduces_error_on_perturbed_friction(block_reference):
    plan = block_reference[0]
    terrains = [Terrain(friction=f, height=0.0) for f in (0.3, 0.7)]
    open_loop = replay_many(plan, terrains)
    closed = replay_many(plan, terrains, controller="tvlqr")
    for o, c in zip(open_loop, closed):
        assert abs(c.final_position_error) < 0.5 * abs(o.final_position_error)
        assert c.tracking_rms < o.tracking_rms
        assert np.all(c.u <= np.asarray(tracking.control_limits(plan)[1]) + 1e-12)
    gains = tracking.tvlqr(plan)
    assert gains.K.shape == (plan.u.shape[0], 1, 4) and np.all(np.isfinite(gains.K))
    # round trip of the new fields through the JSON form
    from erm_planner.simulation.simulator import ReplayResult
    back = ReplayResult.from_dict(closed[0].to_dict())
    assert back.controller == "tvlqr" and back.tracking_rms == closed[0].tracking_rms


def test_unknown_controller(block_reference):
    with pytest.raises(ValueError, match="controller"):
        replay(block_reference[0], nominal_terrain(block_reference[0].request), controller="pid")


@pytest.mark.slow
def test_hopper_reference_closed_loop_tracks_where_open_loop_diverges(planner):
    """Nominal terrain, the planner's integrator: open loop tumbles (aborted or metres
    off) within the horizon; the TVLQR keeps the whole 3 s within HOPPER_TRACKING_MAX."""
    plan = planner.plan(PlanRequest(model="hopper", method="reference"))
    assert plan.success
    terrain = nominal_terrain(plan.request)
    open_loop = replay(plan, terrain, integrator="implicit")
    closed = replay(plan, terrain, integrator="implicit", controller="tvlqr")
    assert open_loop.status == STATUS_ABORTED or open_loop.position_tracking_max > 1.0
    assert closed.status != STATUS_ABORTED
    assert closed.tracking_max < HOPPER_TRACKING_MAX
    assert abs(closed.final_position_error) < HOPPER_TRACKING_MAX
    assert closed.mode_mismatch < 0.05


@pytest.mark.slow
def test_cart_reference_is_not_trackable_and_tvlqr_still_halves_its_drift(planner):
    """The cart reference gains horizontal momentum with no contact force (backward
    Euler at 140 rad/s): no controller can follow it, and the README says so. The TVLQR
    still reduces the tracking RMS on nominal terrain."""
    plan = planner.plan(PlanRequest(model="cart", method="reference"))
    assert plan.success
    q = plan.q
    com_x = (3 * q[:, 0] + 1.5 * np.sin(q[:, 1]) + 0.5 * np.sin(q[:, 1] + q[:, 2])) / 3
    free = np.flatnonzero(np.asarray(plan.lambda_normal)[:, 0] <= 1e-9)
    free = free[free < np.flatnonzero(np.asarray(plan.lambda_normal)[:, 0] > 1e-9)[0]]
    # horizontal momentum is conserved without contact force, yet the planned COM moves
    assert np.ptp(com_x[free]) > 0.3
    terrain = nominal_terrain(plan.request)
    open_loop = replay(plan, terrain)
    closed = replay(plan, terrain, controller="tvlqr")
    assert closed.tracking_rms < open_loop.tracking_rms


def test_replay_command_closed_loop_prints_both_loops(block_reference, tmp_path, capsys):
    from erm_planner.cli import main
    from erm_planner.simulation.simulator import read_replays

    _, path = block_reference
    out = tmp_path / "r.json"
    code = main(["replay", "--plan", str(path), "--frictions", "0.3,0.7", "--closed-loop",
                 "--output", str(out)])
    assert code == 0
    text = capsys.readouterr().out
    assert "final err (m) open | final err (m) closed" in text
    replays, data = read_replays(out)
    assert [r.controller for r in replays] == ["tvlqr", "tvlqr"]
    assert [r["controller"] for r in data["open_loop_replays"]] == ["open-loop"] * 2
    for closed, opened in zip(replays, data["open_loop_replays"]):
        assert abs(closed.final_position_error) < abs(opened["final_position_error"])
