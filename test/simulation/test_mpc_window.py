"""The receding horizon's fixed window (simulation/mpc.py ``window``): every re-solve plans
the same number of knots to the plan's own state at the window's last knot."""

from __future__ import annotations

import numpy as np
import pytest

from erm_planner.planner import Planner
from erm_planner.simulation.mpc import RecedingHorizon
from erm_planner.simulation.simulator import replay
from erm_planner.simulation.terrain import Terrain, nominal_terrain

WINDOW = 6


class RecordingPlanner(Planner):
    """A planner that keeps each request it solves and its solver builds after it."""

    def __init__(self):
        super().__init__()
        self.requests: list = []
        self.builds_after: list[int] = []

    def plan(self, request, **kwargs):
        result = super().plan(request, **kwargs)
        self.requests.append(request)
        self.builds_after.append(self.solvers.builds)
        return result


@pytest.mark.heavy
def test_window_resolves_plan_the_window_to_the_plans_state_with_one_solver(
        block_reference):
    plan = block_reference[0]
    N = len(plan.time)
    h = float(plan.time[1] - plan.time[0])
    planner = RecordingPlanner()
    horizon = RecedingHorizon(plan, planner=planner, window=WINDOW, replan_every=WINDOW - 1)
    result = replay(plan, Terrain(friction=0.3, height=0.0), controller=horizon)
    assert result.mpc["window"] == WINDOW
    knots = [s.knot for s in horizon.solves]
    assert knots == list(range(0, N - 2, WINDOW - 1))
    assert len(planner.requests) == len(knots) and horizon.failures == 0
    for k, request in zip(knots, planner.requests):
        last = min(k + WINDOW, N) - 1            # the window's last knot in the plan
        assert request.knots == last - k + 1
        assert request.duration == pytest.approx((last - k) * h, rel=1e-12)
        # the window's goal: the plan's own state at its last knot
        np.testing.assert_allclose(request.goal_state,
                                   np.concatenate([plan.q[last], plan.v[last]]),
                                   rtol=0.0, atol=1e-9)
    assert {r.knots for r in planner.requests} == {WINDOW}
    # windows of one length are one NLP: every solver was built by the first re-solve
    assert planner.builds_after[0] > 0
    assert planner.builds_after[-1] == planner.builds_after[0]
    assert len(planner.solvers) == planner.builds_after[0]


@pytest.mark.heavy
def test_window_replay_reaches_the_goal_where_the_shrinking_horizon_does(
        planner, block_reference):
    plan = block_reference[0]
    terrain = nominal_terrain(plan.request)
    shrinking = replay(plan, terrain, controller=RecedingHorizon(plan, planner=planner))
    horizon = RecedingHorizon(plan, planner=planner, window=WINDOW)
    windowed = replay(plan, terrain, controller=horizon)
    assert shrinking.outcome == "reached"
    assert windowed.outcome == "reached" and horizon.failures == 0
    assert horizon.replan_every == WINDOW - 1 and len(horizon.solves) > 1


def test_window_settings_are_checked(block_reference):
    plan = block_reference[0]
    with pytest.raises(ValueError, match="window: must be a whole number of at least 3"):
        RecedingHorizon(plan, planner=Planner(), window=2)
    with pytest.raises(ValueError, match="replan_every: at most window - 1 = 4"):
        RecedingHorizon(plan, planner=Planner(), window=5, replan_every=5)


@pytest.mark.heavy
def test_replay_command_mpc_window(block_reference, tmp_path, capsys):
    from erm_planner.cli import main
    from erm_planner.simulation.simulator import read_replays

    _, path = block_reference
    out = tmp_path / "r.json"
    assert main(["replay", "--plan", str(path), "--frictions", "0.7", "--closed-loop", "mpc",
                 "--mpc-window", "8", "--output", str(out)]) == 0
    replays, _ = read_replays(out)
    assert replays[0].mpc["window"] == 8 and replays[0].mpc["replan_every"] == 7
    assert replays[0].mpc["failures"] == 0
    capsys.readouterr()
    assert main(["replay", "--plan", str(path), "--closed-loop", "mpc", "--mpc-window", "2",
                 "--output", str(out)]) == 2
    assert "--mpc-window: must be a whole number of at least 3" in capsys.readouterr().out
    assert main(["replay", "--plan", str(path), "--mpc-window", "6",
                 "--output", str(out)]) == 2
    assert "use it with --closed-loop mpc" in capsys.readouterr().out


def test_window_goal_out_of_reach_is_a_failed_resolve(planner):
    """The block's plan with its force limited to 1.02 x the largest it uses, replayed on
    more friction (mu 0.9 against the plan's 0.5): the block lags, and a window of two
    intervals cannot bring it to the plan's state at the window's end within the limit.
    Each such re-solve is counted as failed with the planner's status, never as success."""
    from erm_planner.planner import PlanRequest

    free = planner.plan(PlanRequest(model="block", method="reference", knots=21))
    limit = 1.02 * float(np.max(np.abs(free.u)))
    plan = planner.plan(PlanRequest(model="block", method="reference", knots=21,
                                    control_limits=[limit]))
    assert plan.success
    horizon = RecedingHorizon(plan, planner=planner, window=3, replan_every=2)
    result = replay(plan, Terrain(friction=0.9, height=0.0), controller=horizon)
    failed = [s for s in horizon.solves if s.status != "success"]
    assert len(failed) >= len(horizon.solves) // 2
    assert {s.status for s in failed} == {"infeasible"}
    assert all("control_limits" in s.message for s in failed)
    assert result.mpc["failures"] == horizon.failures == len(failed)
    assert result.outcome != "reached"
    assert np.all(np.abs(result.u) <= limit + 1e-9)
