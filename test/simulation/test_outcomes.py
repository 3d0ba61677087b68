"""Replay outcomes (simulation/outcomes.py): a replay says whether the robot reached its
goal, fell, went beyond a joint limit, or stopped the simulator; checked against the
leg's geometry computed here by hand from its URDF (config/robots/leg.urdf)."""

import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from erm_planner.planner import PlanRequest
from erm_planner.robots import get_robot
from erm_planner.simulation.outcomes import (BASE_HEIGHT_FRACTION, GOAL_TOLERANCE,
                                             GROUND_TOLERANCE, JOINT_LIMIT_TOLERANCE,
                                             STOP_DIVERGED, judge)
from erm_planner.simulation.simulator import replay
from erm_planner.simulation.terrain import Terrain
from support.robot_registry import registry_restored

REPO = Path(__file__).resolve().parents[2]
LEG = str(REPO / "config" / "robots" / "leg.yaml")
# the leg's URDF: 0.5 m thigh and shank, hip within +-1.5 rad, knee within [-2.5, 0]
LINK = 0.5
HIP_LIMITS, KNEE_LIMITS = (-1.5, 1.5), (-2.5, 0.0)


@pytest.fixture(scope="module")
def leg_plans(planner):
    """The leg's reference and its distance ERM at sigma_phi = 0.1 m (the scenario's
    16 knots); the leg is unregistered after the module."""
    with registry_restored():
        reference = planner.plan(PlanRequest(model=LEG, method="reference"))
        erm = planner.plan(PlanRequest(model=LEG, method="erm", height_sigma=0.1))
        assert reference.success and erm.success
        yield reference, erm


def leg_points(q):
    """Hip, knee and foot (x, z) of the leg at q = (slider_z, hip, knee), by hand: each
    joint turns about -y, so a link at absolute angle a hangs along (sin a, -cos a)."""
    z, hip, knee = q
    hip_point = np.array([0.0, z])
    knee_point = hip_point + LINK * np.array([math.sin(hip), -math.cos(hip)])
    foot = knee_point + LINK * np.array([math.sin(hip + knee), -math.cos(hip + knee)])
    return hip_point, knee_point, foot


def expected_outcome(time, q, height, goal_q, plan_q):
    """The outcome by the rules of simulation/outcomes.py, from leg_points."""
    lowest_hip = min(leg_points(row)[0][1] for row in plan_q)     # planned over height 0
    fall = limit = math.nan
    for t, row in zip(time, q):
        hip_point, knee_point, _ = leg_points(row)
        if math.isnan(fall) and (min(hip_point[1], knee_point[1]) - height < -GROUND_TOLERANCE
                                 or hip_point[1] - height < BASE_HEIGHT_FRACTION * lowest_hip):
            fall = t
        beyond = max(HIP_LIMITS[0] - row[1], row[1] - HIP_LIMITS[1],
                     KNEE_LIMITS[0] - row[2], row[2] - KNEE_LIMITS[1])
        if math.isnan(limit) and beyond > JOINT_LIMIT_TOLERANCE:
            limit = t
    end, goal = leg_points(q[-1]), leg_points(goal_q)
    distance = max(float(np.linalg.norm(a - b)) for a, b in zip(end, goal))
    if not (math.isnan(fall) and math.isnan(limit)):
        first = "fell" if math.isnan(limit) or (not math.isnan(fall) and fall <= limit) \
            else "joint_limit"
    else:
        first = "reached" if distance <= GOAL_TOLERANCE else "missed"
    return first, fall, limit, distance


@pytest.mark.heavy
def test_collapsed_leg_replay_is_not_a_success(leg_plans):
    """The leg's ERM plan at sigma_phi = 0.1 m, open loop on ground at -2 cm: the
    simulator runs to the end without a failure (status ok), but the knee folds far
    beyond its limit; the outcome says so, and the same judgement from the hand
    computation of the leg's geometry agrees, times and goal distance included."""
    _, erm = leg_plans
    result = replay(erm, Terrain(friction=1.0, height=-0.02))
    assert result.status == "ok" and not result.lcp_failures
    assert result.outcome in ("fell", "joint_limit")
    assert not result.success
    outcome, fall, limit, distance = expected_outcome(
        result.time, result.q, -0.02, erm.request.goal_state[:3], erm.q)
    assert result.outcome == outcome
    np.testing.assert_allclose([result.fall_time, result.joint_limit_time],
                               [fall, limit], equal_nan=True)
    assert result.goal_distance == pytest.approx(distance, abs=1e-9)
    assert result.joint_limit_violation > 1.0


@pytest.mark.heavy
def test_leg_reference_under_tvlqr_reaches_its_goal(leg_plans):
    """The reference tracked by its TVLQR on nominal ground ends at its goal: reached,
    as the hand computation says."""
    reference, _ = leg_plans
    result = replay(reference, Terrain(friction=1.0, height=0.0), controller="tvlqr")
    outcome, _, _, distance = expected_outcome(result.time, result.q, 0.0,
                                               reference.request.goal_state[:3], reference.q)
    assert outcome == "reached" and result.outcome == "reached" and result.success
    assert result.goal_distance == pytest.approx(distance, abs=1e-9)


@pytest.mark.heavy
def test_judge_on_constructed_leg_motions(leg_plans):
    """Motions built by hand: the straight leg sinking (its knee goes into the ground
    when the hip passes 0.5 m - GROUND_TOLERANCE: fell at that time), a knee bent past
    its limit while standing (joint_limit), the goal itself (reached), and a replay the
    simulator stopped (diverged)."""
    reference, _ = leg_plans
    model = get_robot(LEG).model()
    time = np.linspace(0.0, 1.0, 101)
    goal = np.asarray(reference.request.goal_state[:3])
    terrain = Terrain(friction=1.0, height=0.0)

    sinking = np.column_stack([0.8 - 0.5 * time, 0 * time, 0 * time])
    verdict = judge(model, time, sinking, terrain, goal, reference.q, 0.0)
    knee_low = 0.5 - GROUND_TOLERANCE                     # hip height at the fall
    assert verdict["outcome"] == "fell"
    assert verdict["fall_time"] == pytest.approx(time[np.argmax(sinking[:, 0] < knee_low)])
    assert verdict["min_body_clearance"] == pytest.approx(0.3 - 0.5)

    bent = np.tile(goal, (time.size, 1))
    bent[60:, 2] = KNEE_LIMITS[0] - 2 * JOINT_LIMIT_TOLERANCE
    verdict = judge(model, time, bent, terrain, goal, reference.q, 0.0)
    assert verdict["outcome"] == "joint_limit"
    assert verdict["joint_limit_time"] == pytest.approx(time[60])
    assert math.isnan(verdict["fall_time"])

    still = np.tile(goal, (time.size, 1))
    verdict = judge(model, time, still, terrain, goal, reference.q, 0.0)
    assert verdict["outcome"] == "reached" and verdict["goal_distance"] == 0.0
    shifted = still + [0.0, 0.2, 0.0]                     # the hip turned 0.2 rad
    verdict = judge(model, time, shifted, terrain, goal, reference.q, 0.0)
    _, _, foot = leg_points(shifted[-1])
    _, _, goal_foot = leg_points(goal)
    assert verdict["outcome"] == "missed"
    assert verdict["goal_distance"] == pytest.approx(np.linalg.norm(foot - goal_foot))

    stopped = still.copy()
    stopped[50:] = np.nan
    verdict = judge(model, time, stopped, terrain, goal, reference.q, 0.0,
                    stop_reason=STOP_DIVERGED, stop_time=float(time[49]))
    assert verdict["outcome"] == "diverged"
    with pytest.raises(ValueError, match="goal_tolerance"):
        judge(model, time, still, terrain, goal, reference.q, 0.0, goal_tolerance=0.0)


@pytest.mark.heavy
def test_study_table_counts_the_falls(leg_plans, tmp_path):
    """The leg's study at sigma_phi 0.1 m on ground at -2 cm and nominal: each row counts
    its replays' outcomes; the ERM plan's collapses are counted as what they are, its
    success rate is what its outcomes say, and the error range over upright replays
    leaves the collapsed ones out."""
    from erm_planner.study.core import StudyConfig, format_table, run_study

    result = run_study(StudyConfig(model=LEG, sigmas=[0.1], height_offsets=[-0.02, 0.0],
                                   worst_case=False, figures=False, workers=1), tmp_path)
    rows = {r["label"]: r for r in result.table}
    erm = rows["erm sigma=0.1"]
    outcomes = [r.outcome for r in result.replays["erm sigma=0.1"]]
    assert erm["fell"] + erm["joint_limit"] >= 1
    assert erm["fell"] == outcomes.count("fell")
    assert erm["joint_limit"] == outcomes.count("joint_limit")
    assert sum(erm[k] for k in ("reached", "missed", "fell", "joint_limit", "diverged",
                                "lcp_failed")) == erm["replays"] == 2
    assert erm["success_rate"] == outcomes.count("reached") / 2
    upright = [r.final_position_error for r in result.replays["erm sigma=0.1"]
               if r.outcome in ("reached", "missed")]
    if len(upright) < 1:
        assert math.isnan(erm["upright_final_error_range"])
    else:
        assert erm["upright_final_error_range"] == pytest.approx(max(upright) - min(upright))
    assert "outcomes" in format_table(result.table).splitlines()[0]
    assert "reached" in (tmp_path / "table.csv").read_text().splitlines()[0]


@pytest.mark.heavy
def test_tvlqr_replay_command_of_a_robot_from_a_description(leg_plans, tmp_path):
    """`erm-plan replay --closed-loop tvlqr` in a fresh process, for a plan of a robot
    from a description: the robot is registered before its TVLQR is built."""
    reference, _ = leg_plans
    plan_path, out = tmp_path / "leg.json", tmp_path / "replays.json"
    reference.to_json(plan_path)
    env = dict(os.environ, PYTHONPATH=str(REPO))
    run = subprocess.run([sys.executable, "-m", "erm_planner.cli", "replay", "--plan",
                          str(plan_path), "--height-offsets", "0", "--closed-loop", "tvlqr",
                          "--output", str(out)], capture_output=True, text=True, env=env,
                         cwd=tmp_path, timeout=300)
    assert run.returncode == 0, run.stdout + run.stderr
    assert "unknown model" not in run.stdout + run.stderr
    assert "outcomes over 1 terrains" in run.stdout
    from erm_planner.simulation.simulator import read_replays
    replays, data = read_replays(out)
    assert [r.controller for r in replays] == ["tvlqr"]
    assert replays[0].outcome == "reached"
    assert data["summary"]["outcomes"]["reached"] == 1


@pytest.mark.heavy
def test_joint_stops_hold_the_collapsing_leg(leg_plans):
    """With the joint limits as stops (``joint_stops=True``) the ERM plan's knee stops at
    its limit instead of folding through it: the replay ends upright (not joint_limit),
    within the limits; the stops' rows of the step's LCP are L M^-1 L^T and
    gap/dt + L v_free, recomputed here from the model's M and C with numpy; a stop's
    impulse is positive only at its limit."""
    from erm_planner.simulation.simulator import Simulator

    _, erm = leg_plans
    terrain = Terrain(friction=1.0, height=-0.02)
    free = replay(erm, terrain)
    stopped = replay(erm, terrain, joint_stops=True, record_lcp=True)
    assert free.outcome == "joint_limit"
    assert stopped.joint_stops and stopped.outcome in ("reached", "missed")
    q = stopped.q
    assert np.all(q[:, 1] >= HIP_LIMITS[0] - 1e-3) and np.all(q[:, 1] <= HIP_LIMITS[1] + 1e-3)
    assert np.all(q[:, 2] >= KNEE_LIMITS[0] - 1e-3) and np.all(q[:, 2] <= KNEE_LIMITS[1] + 1e-3)
    model = get_robot(LEG).model()
    nc = model.nc
    z = stopped.lcp_solutions
    p_stop = z[:, 4 * nc:]                       # hip lower, knee lower, hip upper, knee upper
    bounds = [(1, HIP_LIMITS[0], 1), (2, KNEE_LIMITS[0], 1), (1, HIP_LIMITS[1], -1),
              (2, KNEE_LIMITS[1], -1)]
    assert p_stop.shape[1] == len(bounds) and np.max(p_stop) > 0
    for i, (j, bound, sign) in enumerate(bounds):
        gap_next = sign * (q[1:, j] - bound)
        assert np.all(gap_next[p_stop[:, i] > 1e-9] < 1e-6)     # pushing only at the stop

    sim = Simulator(model, joint_stops=True)
    k = int(np.argmax(p_stop[:, 1]))                     # a step at the knee's stop
    qk, vk, uk = q[k], stopped.v[k], stopped.u[k]
    dt = float(stopped.time[k + 1] - stopped.time[k])
    A, b = sim.lcp(qk, vk, uk, dt, terrain)
    M = np.asarray(model.mass_matrix(qk), dtype=float)
    C = np.asarray(model.bias_forces(qk, vk), dtype=float).ravel()
    L = np.zeros((4, model.nq))
    for i, (j, _, sign) in enumerate(bounds):
        L[i, j] = sign
    gap = np.array([sign * (qk[j] - bound) for j, bound, sign in bounds])
    v_free = vk + dt * np.linalg.solve(M, model.B @ uk - C)
    np.testing.assert_allclose(A[4 * nc:, 4 * nc:], L @ np.linalg.solve(M, L.T), atol=1e-9)
    np.testing.assert_allclose(b[4 * nc:], gap / dt + L @ v_free, rtol=1e-9, atol=1e-9)
    with pytest.raises(ValueError, match="joint_stops"):
        Simulator(model, integrator="implicit", joint_stops=True)


@pytest.mark.heavy
def test_joint_stops_in_the_study(leg_plans):
    """The opt-in reaches the study's replays (``StudyConfig.joint_stops``, the
    ``--joint-stops`` flag of ``erm-plan study`` and its recorded command line) and the
    with the implicit integrator, which has no stop rows, it is refused naming the field."""
    import argparse

    from erm_planner.study import commands as study_commands
    from erm_planner.study.core import StudyConfig, replay_task, study_command

    _, erm = leg_plans
    terrain = Terrain(friction=1.0, height=-0.02).to_dict()
    free, = replay_task(erm.to_dict(), [terrain], None)
    stopped, = replay_task(erm.to_dict(), [terrain], None, joint_stops=True)
    assert free["outcome"] == "joint_limit" and not free["joint_stops"]
    assert stopped["joint_stops"] and stopped["outcome"] in ("reached", "missed")

    parser = argparse.ArgumentParser()
    study_commands.register(parser.add_subparsers())
    args = parser.parse_args(["study", "--model", LEG, "--joint-stops", "--output", "x"])
    assert args.joint_stops
    config = StudyConfig(model=LEG, sigmas=[0.1], joint_stops=True)
    assert "--joint-stops" in study_command(config, "x").split()
    with pytest.raises(ValueError, match="joint_stops"):
        StudyConfig(model=LEG, sigmas=[0.1], joint_stops=True, integrator="implicit").resolved()


@pytest.mark.heavy
def test_step_defects_say_where_plan_and_simulation_part(leg_plans, block_reference):
    """``step_defects``: one simulator step from each knot of a plan against the plan's
    next knot. The block's contact is linear in q and its M, C constant, so both
    integrators are the planner's equations and every defect is at the solver's
    tolerance; the leg's plan satisfies the implicit step (the planner's backward Euler)
    as well, while the semi-implicit step (M, C, J at q_k) parts from it at first order
    in the knot step."""
    from erm_planner.simulation.simulator import step_defects

    block, _ = block_reference
    for integrator in ("semi-implicit", "implicit"):
        d = step_defects(block, integrator)
        assert d["defect"].shape == (len(block.time) - 1,)
        assert d["max"] < 1e-5 and not d["failures"]
    reference, _ = leg_plans
    implicit, semi = step_defects(reference, "implicit"), step_defects(reference, "semi-implicit")
    assert implicit["max"] < 1e-5 and not implicit["failures"]
    assert semi["max"] > 1e-3 and semi["defect"][semi["knot"]] == semi["max"]
