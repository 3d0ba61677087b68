"""Closed-loop replay: the time-varying LQR of simulation/tracking.py."""

from __future__ import annotations

import numpy as np
import pytest

from erm_planner.planner import PlanRequest
from erm_planner.robots import get_robot
from erm_planner.simulation import tracking
from erm_planner.simulation.simulator import STATUS_ABORTED, replay, replay_many
from erm_planner.simulation.terrain import Terrain, nominal_terrain

# the stated tracking bound of the hopper reference on nominal terrain (docs/closed-loop.md)
HOPPER_TRACKING_MAX = 1e-3
# ... and of the cart reference (max |q - q_plan(t)|, m and rad; docs/closed-loop.md:
# measured 0.099 at the knot step, 0.077 at a tenth of it; open loop 0.63 and 0.49)
CART_TRACKING_MAX = 0.15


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
    off) within the horizon; the TVLQR keeps the whole 3 s within HOPPER_TRACKING_MAX
    and reaches the goal. The plan keeps the joint limits and satisfies the implicit
    step (the planner's backward Euler) knot by knot at the solver's tolerance (the
    median; the semi-implicit step parts at first order): the open-loop drift is the
    unstable hopper's amplification, not a plan the simulator disagrees with."""
    from erm_planner.simulation.simulator import step_defects

    plan = planner.plan(PlanRequest(model="hopper", method="reference"))
    assert plan.success
    model = get_robot("hopper").model()
    assert np.all(plan.q >= model.q_lower) and np.all(plan.q <= model.q_upper)
    assert step_defects(plan, "implicit")["median"] < 1e-5
    assert step_defects(plan, "semi-implicit")["median"] > 1e-3
    terrain = nominal_terrain(plan.request)
    open_loop = replay(plan, terrain, integrator="implicit")
    closed = replay(plan, terrain, integrator="implicit", controller="tvlqr")
    assert open_loop.status == STATUS_ABORTED or open_loop.position_tracking_max > 1.0
    assert closed.status != STATUS_ABORTED
    assert closed.tracking_max < HOPPER_TRACKING_MAX
    assert abs(closed.final_position_error) < HOPPER_TRACKING_MAX
    assert closed.mode_mismatch < 0.05
    assert closed.outcome == "reached" and open_loop.outcome != "reached"


@pytest.mark.slow
def test_cart_reference_closed_loop_tracks_where_open_loop_does_not(planner):
    """Nominal terrain, the simulator's default (semi-implicit) step at the plan's knot
    step and at a tenth of it: the TVLQR keeps |q - q_plan(t)| within CART_TRACKING_MAX
    over the whole 1 s and the final x within it too; open loop leaves that bound.

    The plan is made in momentum form (config/cart.yaml): recomputed from the returned
    trajectory, the horizontal momentum of cart + links changes only by the contact
    impulse (the velocity form's plan gained 21 kg m/s in one knot without contact)."""
    plan = planner.plan(PlanRequest(model="cart", method="reference"))
    assert plan.success
    model = planner.model("cart")
    q, v, h = plan.q, plan.v, float(plan.time[1] - plan.time[0])
    p_x = np.array([np.asarray(model.mass_matrix(q[k]), dtype=float)[0] @ v[k]
                    for k in range(len(q))])
    impulse_x = np.array([h * float(np.asarray(model.contact_generalized_force(
        q[k + 1], plan.lambda_normal[k], plan.lambda_tangent_pos[k],
        plan.lambda_tangent_neg[k]), dtype=float)[0, 0]) for k in range(len(q) - 1)])
    np.testing.assert_allclose(np.diff(p_x), impulse_x, atol=1e-6)
    assert np.max(np.abs(v[:, 1:])) <= 10.0 + 1e-6        # the scenario's speed limits
    terrain = nominal_terrain(plan.request)
    for dt in (None, h / 10):
        open_loop = replay(plan, terrain, dt=dt)
        closed = replay(plan, terrain, dt=dt, controller="tvlqr")
        assert closed.status == "ok" and not closed.lcp_failures
        assert closed.position_tracking_max < CART_TRACKING_MAX < open_loop.position_tracking_max
        assert abs(closed.final_position_error) < CART_TRACKING_MAX
        assert closed.mode_mismatch < 0.1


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


@pytest.mark.heavy
def test_block_mpc_reaches_the_goal_where_tvlqr_falls_short(planner, block_reference):
    """Receding horizon (simulation/mpc.py): the plan's problem re-solved every 10 knots
    from the simulated state, with the plan's own terrain model (mu 0.5) on terrain of
    mu 0.3 and 0.7. Measured: final error +0.011 / -0.009 m against the TVLQR's
    +0.167 / -0.166 m and open loop's +0.99 / -0.95 m. On nominal terrain it is the plan."""
    from erm_planner.simulation.mpc import RecedingHorizon

    plan = block_reference[0]
    nominal = replay(plan, nominal_terrain(plan.request),
                     controller=RecedingHorizon(plan, planner=planner))
    assert nominal.controller == "mpc" and nominal.tracking_max < 1e-4
    upper = tracking.control_limits(plan)[1]
    for mu in (0.3, 0.7):
        terrain = Terrain(friction=mu, height=0.0)
        horizon = RecedingHorizon(plan, planner=planner)
        closed = replay(plan, terrain, controller=horizon)
        tvlqr = replay(plan, terrain, controller="tvlqr")
        assert closed.mpc == horizon.summary()
        assert horizon.summary()["solves"] == 10 and horizon.failures == 0
        # every re-solve started from the state the simulation reached at its knot
        assert [s.knot for s in horizon.solves] == list(range(0, 100, 10))
        assert abs(closed.final_position_error) < 0.05
        assert abs(closed.final_position_error) < 0.25 * abs(tvlqr.final_position_error)
        assert np.all(np.abs(closed.u) <= upper + 1e-9)


@pytest.mark.heavy
def test_replay_command_mpc(block_reference, tmp_path, capsys):
    from erm_planner.cli import main
    from erm_planner.simulation.simulator import read_replays

    _, path = block_reference
    out = tmp_path / "r.json"
    assert main(["replay", "--plan", str(path), "--frictions", "0.3", "--closed-loop", "mpc",
                 "--replan-every", "25", "--output", str(out)]) == 0
    assert "final err (m) open | final err (m) closed" in capsys.readouterr().out
    replays, data = read_replays(out)
    assert data["controller"] == "mpc" and replays[0].controller == "mpc"
    assert replays[0].mpc["solves"] == 4 and replays[0].mpc["replan_every"] == 25
    assert abs(replays[0].final_position_error) < abs(
        data["open_loop_replays"][0]["final_position_error"])
    with pytest.raises(SystemExit):
        main(["replay", "--plan", str(path), "--closed-loop", "mpc", "--replan-every", "0",
              "--output", str(out)])
