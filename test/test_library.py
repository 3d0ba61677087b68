"""The plan library (erm_planner.library): mapping a stored plan onto a request, the
library's persistence and budget, and the planner's starts from it (library, cold,
best, the fall-back to the cold chain) on the block, whose solves take well under a
second each.

The mapped starts are checked against closed-form trajectories, not against earlier
runs; the planner's answers against a planner without a library solving the same
request in the same test.
"""

from __future__ import annotations

import dataclasses
import json
import logging

import numpy as np
import pytest

from erm_planner.library import (FORMAT, PlanLibrary, family_of, mapped_iterate,
                                 request_distance, request_features, shifted_plan)
from erm_planner.outcome import Outcome
from erm_planner.planner import Planner, PlanRequest
from erm_planner.request import InvalidRequestError, resolve_request
from erm_planner.result import PlanResult
from erm_planner.scenario import load_scenario


def _quadratic_plan(T: float, N: int) -> PlanResult:
    """A synthetic block 'plan' with x(t) = t^2, z = 0.5, vx = 2t; forces constant."""
    req = resolve_request(PlanRequest(model="block", duration=T, knots=N,
                                      initial_state=[0.0, 0.5, 0.0, 0.0],
                                      goal_state=[T * T, 0.5, 2 * T, 0.0]))
    t = np.linspace(0.0, T, N)
    q = np.stack([t * t, np.full(N, 0.5)], axis=1)
    v = np.stack([2 * t, np.zeros(N)], axis=1)
    rows = N - 1
    return PlanResult(status=Outcome.SUCCESS, message="synthetic", request=req, time=t, q=q,
                      v=v, u=np.full((rows, 1), 3.0), lambda_normal=np.full((rows, 1), 9.81),
                      lambda_tangent_pos=np.zeros((rows, 1)),
                      lambda_tangent_neg=np.full((rows, 1), 1.0),
                      gamma=np.full((rows, 1), 0.2), force_units="force", cost=1.0)


def test_a_plan_mapped_onto_its_own_request_is_itself():
    plan = _quadratic_plan(1.0, 11)
    it = mapped_iterate(plan, plan.request)
    np.testing.assert_allclose(it.blocks["x"], np.vstack([plan.q.T, plan.v.T]), atol=1e-12)
    np.testing.assert_allclose(it.blocks["u"], plan.u.T)
    np.testing.assert_allclose(it.blocks["gamma"], plan.gamma.T)


def test_a_retimed_and_shifted_start_meets_the_requests_boundary_states():
    plan = _quadratic_plan(1.0, 21)
    # twice the horizon, other knots, the start moved by +1 m and the goal by +3 m
    req = resolve_request(PlanRequest(model="block", duration=2.0, knots=31,
                                      initial_state=[1.0, 0.5, 0.0, 0.0],
                                      goal_state=[4.0, 0.5, 1.0, 0.0]))
    it = mapped_iterate(plan, req)
    x = it.blocks["x"]
    assert x.shape == (4, 31)
    np.testing.assert_allclose(x[:, 0], req.initial_state, atol=1e-12)
    np.testing.assert_allclose(x[:, -1], req.goal_state, atol=1e-12)
    # in closed form: phase s = t / 2, x(s) = s^2 + 1 + 2 s (the offsets 1 -> 3 blended)
    s = np.linspace(0.0, 1.0, 31)
    np.testing.assert_allclose(x[0], s * s + 1.0 + 2.0 * s, atol=2e-3)
    # vx: the plan's 2 s (per s) retimed by 1/2, plus the drift of the position offsets
    # (3 - 1) / 2 = 1 m/s, then the velocity offsets left at the ends (0 - 1, 1 - 2)
    np.testing.assert_allclose(x[2], s + 1.0 - 1.0, atol=1e-9)
    # per interval blocks at the interval midpoints; a force stays a force
    assert it.blocks["u"].shape == (1, 30)
    np.testing.assert_allclose(it.blocks["u"], 3.0)
    assert it.multipliers is None         # other knots: the multipliers' layout differs


def test_impulses_are_scaled_by_the_knot_step():
    plan = dataclasses.replace(_quadratic_plan(1.0, 11), force_units="impulse")
    req = resolve_request(PlanRequest(model="block", duration=1.0, knots=21,
                                      initial_state=[0.0, 0.5, 0.0, 0.0],
                                      goal_state=[1.0, 0.5, 2.0, 0.0]))
    it = mapped_iterate(plan, req)
    np.testing.assert_allclose(it.blocks["lambda_normal"], 9.81 * 0.05 / 0.1)


def test_a_shifted_plan_starts_at_the_given_knot_and_state():
    plan = _quadratic_plan(1.0, 11)
    tail = shifted_plan(plan, 4, state=np.array([0.2, 0.5, 0.9, 0.0]))
    assert tail.time[0] == 0.0 and tail.time.size == 7
    np.testing.assert_allclose(tail.time[-1], 0.6)
    np.testing.assert_allclose(tail.q[0], [0.2, 0.5])
    np.testing.assert_allclose(tail.q[1:], plan.q[5:])
    assert tail.u.shape[0] == 6


def test_the_distance_counts_each_feature_on_its_scale():
    a = request_features(resolve_request(PlanRequest(model="block")))
    b = dict(a, goal_state=list(np.add(a["goal_state"], [0.3, 0.0, 0.0, 0.4])))
    assert request_distance(a, b) == pytest.approx(0.5)
    c = dict(a, friction_mean=a["friction_mean"] + 0.1)        # 0.1 / 0.2
    assert request_distance(a, c) == pytest.approx(0.5)
    d = dict(a, method="erm")
    assert request_distance(a, d) == pytest.approx(1.0)
    assert request_distance(a, a) == 0.0


def test_the_library_persists_and_skips_damaged_and_foreign_files(tmp_path, caplog):
    plan = _quadratic_plan(1.0, 11)
    lib = PlanLibrary(tmp_path)
    entry = lib.add(plan.request, plan)
    assert entry is not None and (tmp_path / f"{entry.id}.json").exists()
    (tmp_path / "broken.json").write_text('{"format": "' + FORMAT + '", "plan": {')
    (tmp_path / "other.json").write_text(json.dumps({"format": "someone-else/3"}))
    with caplog.at_level(logging.WARNING, logger="erm_planner.library"):
        again = PlanLibrary(tmp_path)
    assert len(again) == 1
    assert "broken.json" in caplog.text and "other.json" in caplog.text
    found = again.nearest(plan.request)
    assert found is not None and found[0].id == entry.id and found[1] == 0.0
    np.testing.assert_allclose(found[0].plan.q, plan.q)
    # a file written by another process is seen on the next look-up
    other = _quadratic_plan(1.2, 11)
    PlanLibrary(tmp_path).add(other.request, other)
    assert len(again) == 2


def test_an_entry_of_another_scenario_is_never_a_start(tmp_path):
    plan = _quadratic_plan(1.0, 11)
    lib = PlanLibrary(tmp_path)
    lib.add(plan.request, plan)
    scenario = load_scenario("block")
    changed = dataclasses.replace(scenario, control_weights=[50.0])
    req = resolve_request(PlanRequest(model="block", duration=1.0, knots=11), changed)
    assert req.scenario_fingerprint != plan.request.scenario_fingerprint
    assert family_of(req) != family_of(plan.request)
    assert lib.nearest(req) is None
    assert lib.nearest(resolve_request(PlanRequest(model="block"))) is not None


def test_the_budget_evicts_the_least_recently_used(tmp_path):
    plans = [_quadratic_plan(T, 11) for T in (1.0, 1.1, 1.2)]
    size = len(json.dumps(PlanLibrary().add(plans[0].request, plans[0]).document()))
    lib = PlanLibrary(tmp_path, max_bytes=int(2.5 * size))
    first = lib.add(plans[0].request, plans[0])
    lib.add(plans[1].request, plans[1])
    lib.nearest(plans[0].request)          # the first is used again: the second is older
    lib.add(plans[2].request, plans[2])
    ids = {e.id for e in lib.entries()}
    assert first.id in ids and len(ids) == 2 and lib.evictions == 1
    assert len(list(tmp_path.glob("*.json"))) == 2


def _stored(lib: PlanLibrary, goal_x: float, **fields) -> str:
    """The id of a synthetic block plan kept in ``lib`` as the plan of the request of
    goal x ``goal_x`` (and ``fields``)."""
    req = resolve_request(PlanRequest(model="block", duration=1.0, knots=11,
                                      goal_state=[goal_x, 0.5, 0.0, 0.0], **fields))
    entry = lib.add(req, dataclasses.replace(_quadratic_plan(1.0, 11), request=req))
    assert entry is not None
    return entry.id


def test_the_starts_of_a_request_come_nearest_first_by_its_start_rule():
    lib = PlanLibrary()
    ref = {x: _stored(lib, x) for x in (1.0, 1.4, 2.0)}
    erm = _stored(lib, 3.0, method="erm", friction_sigma=0.1)
    other_sigma = _stored(lib, 1.1, method="erm", friction_sigma=0.3)

    def request(goal_x: float, **fields):
        return resolve_request(PlanRequest(model="block", duration=1.0, knots=11,
                                           goal_state=[goal_x, 0.5, 0.0, 0.0], **fields))

    # a reference: the nearest references only, never an ERM plan
    starts = lib.starts_for(request(1.3), 2)
    assert [e.id for e, _ in starts] == [ref[1.4], ref[1.0]]
    assert [d for _, d in starts] == pytest.approx([0.1, 0.3])
    assert [e.id for e, _ in lib.starts_for(request(1.3), 9)] == [ref[1.4], ref[1.0], ref[2.0]]
    assert lib.start_for(request(1.3))[0].id == ref[1.4]
    # an ERM request: its own sigmas' plan first (however far), then the references,
    # then the rest (an ERM plan of other sigmas)
    sigma = request(1.3, method="erm", friction_sigma=0.1)
    assert [e.id for e, _ in lib.starts_for(sigma, 3)] == [erm, ref[1.4], ref[1.0]]
    assert [e.id for e, _ in lib.starts_for(sigma, 9)][-1] == other_sigma
    assert lib.start_for(sigma)[0].id == erm


def test_an_unknown_start_is_refused_naming_the_field():
    with pytest.raises(InvalidRequestError) as err:
        resolve_request(PlanRequest(model="block", start="warm"))
    assert err.value.field == "start" and "cold" in str(err.value)


# ---------------------------------------------------------------- the planner
BLOCK = dict(model="block", knots=41)


def _goal(x: float) -> list:
    return [x, 0.5, 0.0, 0.0]


@pytest.mark.heavy
def test_a_request_starts_from_the_nearest_plan_and_says_so(tmp_path):
    cold_planner = Planner()
    planner = Planner(library=PlanLibrary(tmp_path))
    first = planner.plan(PlanRequest(**BLOCK, goal_state=_goal(5.0)))
    assert first.success and first.start.source == "cold"
    assert "no library plan" in first.start.note
    near = planner.plan(PlanRequest(**BLOCK, goal_state=_goal(4.6)))
    cold = cold_planner.plan(PlanRequest(**BLOCK, goal_state=_goal(4.6)))
    assert near.success and cold.success
    assert near.start.source == "library" and near.start.distance == pytest.approx(0.4)
    assert near.start.entry and near.start.entry in {e.id for e in planner.library.entries()}
    assert near.cost <= cold.cost * (1 + 1e-6)
    np.testing.assert_allclose(near.q[-1], _goal(4.6)[:2], atol=1e-6)
    # the answer's JSON names its start
    path = tmp_path / "near.json"
    near.to_json(path)
    again = PlanResult.from_json(path)
    assert again.start.source == "library" and again.start.entry == near.start.entry


@pytest.mark.heavy
def test_start_cold_reproduces_the_cold_answer_exactly(tmp_path):
    planner = Planner(library=PlanLibrary())
    planner.plan(PlanRequest(**BLOCK, goal_state=_goal(5.0)))
    cold = Planner().plan(PlanRequest(**BLOCK, goal_state=_goal(4.5)))
    opted_out = planner.plan(PlanRequest(**BLOCK, goal_state=_goal(4.5), start="cold"))
    assert opted_out.start.source == "cold" and opted_out.start.mode == "cold"
    assert opted_out.iterations == cold.iterations
    np.testing.assert_array_equal(opted_out.q, cold.q)
    assert opted_out.cost == cold.cost


@pytest.mark.heavy
def test_start_best_answers_the_cheaper_and_reports_both():
    planner = Planner(library=PlanLibrary())
    planner.plan(PlanRequest(**BLOCK, goal_state=_goal(5.0)))
    best = planner.plan(PlanRequest(**BLOCK, goal_state=_goal(4.5), start="best"))
    cold = Planner().plan(PlanRequest(**BLOCK, goal_state=_goal(4.5)))
    other = best.start.alternative
    assert best.success and other is not None
    assert {best.start.source, other["source"]} == {"library", "cold"}
    assert best.cost <= other["cost"]
    assert best.cost <= cold.cost * (1 + 1e-9)


@pytest.mark.heavy
def test_a_library_start_that_fails_falls_back_to_the_cold_chain():
    planner = Planner(library=PlanLibrary())
    planner.plan(PlanRequest(**BLOCK, goal_state=_goal(5.0)))
    (entry,) = planner.library.entries()
    entry.plan.q = np.full_like(entry.plan.q, np.nan)      # a start IPOPT cannot use
    answer = planner.plan(PlanRequest(**BLOCK, goal_state=_goal(4.5)))
    cold = Planner().plan(PlanRequest(**BLOCK, goal_state=_goal(4.5)))
    assert answer.success and answer.start.source == "cold"
    assert entry.id in answer.start.note and "solved cold" in answer.start.note
    assert answer.start.alternative["source"] == "library"
    assert answer.start.alternative["status"] != "success"
    assert answer.cost == pytest.approx(cold.cost, rel=1e-9)


@pytest.mark.heavy
def test_receding_horizon_resolves_start_from_the_shifted_previous_plan(block_reference):
    """Each re-solve starts from the previous solution shifted to its knot, through the
    planner's start from a stored plan, and reports its iterations and real-time
    factor; on nominal terrain the shifted plan is already the answer, so each re-solve
    needs a few iterations where a cold one needs the whole chain."""
    from erm_planner.simulation.mpc import RecedingHorizon
    from erm_planner.simulation.simulator import replay
    from erm_planner.simulation.terrain import Terrain, nominal_terrain

    plan = block_reference[0]
    planner = Planner()
    horizon = RecedingHorizon(plan, planner=planner, replan_every=25)
    replay(plan, nominal_terrain(plan.request), controller=horizon)
    assert [s.start for s in horizon.solves] == ["plan"] * 4
    assert all(s.status == "success" for s in horizon.solves)
    per_solve = horizon.summary()["per_solve"]
    assert [p["knot"] for p in per_solve] == [0, 25, 50, 75]
    for record, p in zip(horizon.solves, per_solve):
        assert p["real_time_factor"] == pytest.approx(record.solve_time / record.horizon)
        assert record.horizon == pytest.approx((100 - record.knot) * 0.01)
    # the first re-solve, from the plan's own start, is the plan's own problem: not solved
    assert horizon.solves[0].iterations == 0 and horizon.solves[1].iterations > 0
    off = RecedingHorizon(plan, planner=planner, replan_every=25)
    replay(plan, Terrain(friction=0.3, height=0.0), controller=off)
    assert off.failures == 0
    cold = RecedingHorizon(plan, planner=planner, replan_every=50, start="cold")
    replay(plan, Terrain(friction=0.3, height=0.0), controller=cold)
    assert [s.start for s in cold.solves] == ["cold", "cold"]
    assert all(s.iterations > 0 for s in cold.solves)
    with pytest.raises(ValueError, match="start"):
        RecedingHorizon(plan, planner=planner, start="warm")


LEG = "config/robots/leg.yaml"


@pytest.mark.heavy
def test_a_start_from_a_stored_plan_runs_only_the_chains_final_stage(robot_registry_restored):
    """The leg's reference chain relaxes s = 0.1 ... 0; from a converged plan of a
    neighbouring request only its strict stage runs (library.stages final), and the
    scenario's ``library: {stages: all}`` runs the whole chain from it."""
    import os

    here = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    leg = os.path.join(here, LEG)
    planner = Planner(library=PlanLibrary())
    cold = planner.plan(PlanRequest(model=leg))
    assert cold.success and len(cold.stages) == 4
    near = planner.plan(PlanRequest(model=leg, friction_mean=0.9))
    assert near.success and near.start.source == "library"
    assert [s.label for s in near.stages] == ["reference s=0"]
    scenario = load_scenario(cold.request.model)
    every = dataclasses.replace(scenario, library=dataclasses.replace(scenario.library,
                                                                      stages="all"))
    # another scenario is another family: the plan is given as the start instead
    chain = planner.plan(PlanRequest(model=leg, friction_mean=0.9), scenario=every,
                         start_plan=cold)
    assert chain.success and chain.start.source == "plan" and len(chain.stages) == 4


@pytest.mark.heavy
def test_erm_plan_plan_with_a_library_directory(tmp_path, capsys):
    from erm_planner.cli import main

    library = tmp_path / "plans"
    first, second = tmp_path / "a.json", tmp_path / "b.json"
    assert main(["plan", "--model", "block", "--knots", "41", "--library", str(library),
                 "--output", str(first)]) == 0
    assert main(["plan", "--model", "block", "--knots", "41", "--goal-state",
                 "4.5,0.5,0,0", "--library", str(library), "--output", str(second)]) == 0
    out = capsys.readouterr().out
    assert "start=cold" in out and "start=library entry" in out
    answer = PlanResult.from_json(second)
    assert answer.start.source == "library" and answer.start.distance == pytest.approx(0.5)
    assert len(list(library.glob("*.json"))) == 2
    cold = tmp_path / "c.json"
    assert main(["plan", "--model", "block", "--knots", "41", "--goal-state", "4.5,0.5,0,0",
                 "--library", str(library), "--start", "cold", "--output", str(cold)]) == 0
    assert PlanResult.from_json(cold).start.source == "cold"


@pytest.mark.heavy
def test_a_study_plans_from_its_library_directory(tmp_path):
    from erm_planner.study import StudyConfig, run_study

    config = StudyConfig(model="block", sigmas=[0.1], frictions=[0.5], height_offsets=[0.0],
                         workers=1, knots=21, worst_case=False, figures=False,
                         library=str(tmp_path / "plans"))
    first = run_study(config, tmp_path / "one", progress=lambda line: None)
    assert first.plans["reference"].start.source == "cold"
    again = run_study(config, tmp_path / "two", progress=lambda line: None)
    assert again.plans["reference"].start.source == "library"
    assert again.plans["reference"].start.distance == 0.0
    # the ERM plan starts from the study's own reference either way
    assert again.plans["erm sigma=0.1"].start.source == "plan"
    cold = run_study(dataclasses.replace(config, start="cold"), tmp_path / "three",
                     progress=lambda line: None)
    assert cold.plans["reference"].start.source == "cold"
    assert cold.plans["erm sigma=0.1"].cost == pytest.approx(
        first.plans["erm sigma=0.1"].cost, rel=1e-12)


@pytest.mark.heavy
def test_plan_and_study_solve_from_their_library_candidates(tmp_path, capsys):
    """``--library-candidates K`` (erm-plan plan and study; StudyConfig.library_candidates,
    which the study's workers open their library with): each request solved from its K
    nearest library plans, the cheapest answered; K < 1 refused, naming the flag or field."""
    from erm_planner.cli import main
    from erm_planner.study import StudyConfig, run_study

    library = tmp_path / "plans"
    seed = Planner(library=PlanLibrary(library))
    for x in (4.5, 5.5):
        assert seed.plan(PlanRequest(model="block", knots=21, goal_state=_goal(x))).success
    out = tmp_path / "a.json"
    assert main(["plan", "--model", "block", "--knots", "21", "--library", str(library),
                 "--library-candidates", "2", "--output", str(out)]) == 0
    answer = PlanResult.from_json(out)
    assert answer.start.source == "library"
    assert "cheapest of 2 library starts" in answer.start.note
    config = StudyConfig(model="block", sigmas=[0.1], frictions=[0.5], height_offsets=[0.0],
                         workers=1, knots=21, worst_case=False, figures=False,
                         library=str(library), library_candidates=2)
    study = run_study(config, tmp_path / "study", progress=lambda line: None)
    assert "cheapest of 2 library starts" in study.plans["reference"].start.note
    with pytest.raises(ValueError, match="^library_candidates: must be a whole number"):
        dataclasses.replace(config, library_candidates=0).resolved()
    capsys.readouterr()
    for command in ("plan", "study"):
        with pytest.raises(SystemExit):
            main([command, "--model", "block", "--library", str(library),
                  "--library-candidates", "0", "--output", str(tmp_path / "refused")])
        assert "--library-candidates: must be a whole number of at least 1" in \
            capsys.readouterr().err


@pytest.mark.heavy
def test_an_erm_request_starts_from_a_reference_plan_unless_its_own_is_stored():
    planner = Planner(library=PlanLibrary())
    reference = planner.plan(PlanRequest(**BLOCK))
    erm = planner.plan(PlanRequest(**BLOCK, method="erm", friction_sigma=0.1))
    assert reference.success and erm.success
    ref_id = next(e.id for e in planner.library.entries()
                  if e.features["method"] == "reference")
    # from the reference: another method (1) and sigma_mu 0.1 (0.1 / 0.2) away
    assert erm.start.entry == ref_id and erm.start.distance == pytest.approx(1.25 ** 0.5)
    other = planner.plan(PlanRequest(**BLOCK, method="erm", friction_sigma=0.3))
    ids = {e.features["friction_sigma"]: e.id for e in planner.library.entries()
           if e.features["method"] == "erm"}
    assert other.start.entry == ref_id             # not the nearer ERM plan at 0.1
    again = planner.plan(PlanRequest(**BLOCK, method="erm", friction_sigma=0.1))
    assert again.start.entry == ids[0.1] and again.start.distance == 0.0
    assert [s.label.split(":")[0] for s in again.stages] == [erm.stages[-1].label.split(":")[0]]


@pytest.mark.heavy
def test_an_erm_request_starts_from_an_erm_plan_of_its_own_sigmas():
    """Another goal at the same sigma_mu: from that ERM plan through the chain's final
    stage, not from the nearer reference plan; another sigma_mu: from the reference."""
    planner = Planner(library=PlanLibrary())
    planner.plan(PlanRequest(**BLOCK, goal_state=_goal(4.5)))
    erm = planner.plan(PlanRequest(**BLOCK, method="erm", friction_sigma=0.1))
    assert erm.success and erm.start.source == "library"
    ids = {(e.features["method"], e.features["goal_state"][0]): e.id
           for e in planner.library.entries()}
    near = planner.plan(PlanRequest(**BLOCK, method="erm", friction_sigma=0.1,
                                    goal_state=_goal(4.5)))
    assert near.success
    assert near.start.entry == ids[("erm", 5.0)] and near.start.distance == pytest.approx(0.5)
    assert len(near.stages) == 1
    other = planner.plan(PlanRequest(**BLOCK, method="erm", friction_sigma=0.2,
                                     goal_state=_goal(4.5)))
    assert other.start.entry == ids[("reference", 4.5)]


@pytest.mark.heavy
def test_a_reference_request_never_starts_from_an_erm_plan():
    """With only an ERM plan of the same boundaries stored, a reference request starts
    cold and is the cold answer (a start from the ERM plan lands at a costlier optimum)."""
    planner = Planner(library=PlanLibrary())
    erm = planner.plan(PlanRequest(**BLOCK, method="erm", friction_sigma=0.1))
    assert erm.success
    assert [e.features["method"] for e in planner.library.entries()] == ["erm"]
    reference = planner.plan(PlanRequest(**BLOCK))
    cold = Planner().plan(PlanRequest(**BLOCK))
    assert reference.success and reference.start.source == "cold"
    assert reference.cost == pytest.approx(cold.cost, rel=1e-9)


@pytest.mark.heavy
def test_a_library_of_two_candidates_answers_the_cheaper_of_both_starts():
    """With ``candidates=2`` a request is solved from its two nearest plans and answers
    the cheaper, naming the other; each start solved alone (from that plan, by a planner
    without a library) gives the same two plans."""
    with pytest.raises(ValueError, match="^candidates: must be a whole number"):
        PlanLibrary(candidates=0)
    planner = Planner(library=PlanLibrary(candidates=2))
    for x in (5.0, 4.0):
        assert planner.plan(PlanRequest(**BLOCK, goal_state=_goal(x))).success
    plans = {e.features["goal_state"][0]: (e.id, e.plan) for e in planner.library.entries()}
    request = PlanRequest(**BLOCK, goal_state=_goal(4.6))
    alone = {entry: Planner().plan(request, start_plan=plan) for entry, plan in plans.values()}
    answer = planner.plan(request)
    assert answer.success and answer.start.source == "library"
    assert "cheapest of 2 library starts" in answer.start.note
    chosen, other = answer.start.entry, answer.start.alternative["entry"]
    assert {chosen, other} == set(alone)
    assert answer.cost == pytest.approx(min(r.cost for r in alone.values()), rel=1e-9)
    assert answer.cost <= answer.start.alternative["cost"]
    assert answer.iterations == alone[chosen].iterations
    assert answer.start.alternative["iterations"] == alone[other].iterations


@pytest.mark.heavy
def test_a_refused_receding_horizon_resolve_records_why(block_reference):
    """A simulated state the planner refuses (here the block 0.3 m inside the ground)
    is a failed re-solve that names the field and the reason, in its record and in the
    summary a replay reports; the previous controls are kept."""
    from erm_planner.simulation.mpc import RecedingHorizon

    plan, _ = block_reference
    horizon = RecedingHorizon(plan, planner=Planner(), replan_every=25)
    q, v = np.array(plan.q[0], dtype=float), np.array(plan.v[0], dtype=float)
    q[1] -= 0.8                                         # z: deep below the ground
    u = horizon.control(25, float(plan.time[25]), q, v)
    (record,) = horizon.solves
    assert record.status == "invalid_state" and record.iterations == 0
    assert "initial_state" in record.message
    assert horizon.summary()["per_solve"][0]["message"] == record.message
    np.testing.assert_allclose(u, np.clip(plan.u[25], horizon._lower, horizon._upper), atol=0)
