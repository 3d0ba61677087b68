"""Bad input to the library and the command line: clear errors naming the field."""

import math
import subprocess
import sys

import pytest

from erm_planner.planner import PlanRequest
from erm_planner.request import InvalidRequestError, resolve_request

CASES = [
    (dict(model="quadruped"), "unknown_model", "model"),
    (dict(method="magic"), "unknown_method", "method"),
    (dict(method="erm", contact_handling="erm-anything"), "unknown_method", "contact_handling"),
    (dict(method="reference", contact_handling="erm-friction"), "unknown_method",
     "contact_handling"),
    (dict(friction_sigma=-0.1), "invalid_terrain", "friction_sigma"),
    (dict(friction_sigma=math.nan), "invalid_terrain", "friction_sigma"),
    (dict(height_sigma=-1.0), "invalid_terrain", "height_sigma"),
    (dict(height_sigma=math.inf), "invalid_terrain", "height_sigma"),
    (dict(friction_mean=0.0), "invalid_terrain", "friction_mean"),
    (dict(friction_mean=-0.5), "invalid_terrain", "friction_mean"),
    (dict(height_mean=math.nan), "invalid_terrain", "height_mean"),
    (dict(knots=1), "invalid_horizon", "knots"),
    (dict(knots=0), "invalid_horizon", "knots"),
    (dict(knots=1_000_000), "invalid_horizon", "knots"),
    (dict(knots=10.5), "invalid_horizon", "knots"),
    (dict(duration=0.0), "invalid_horizon", "duration"),
    (dict(duration=-1.0), "invalid_horizon", "duration"),
    (dict(duration=1e9), "invalid_horizon", "duration"),
    (dict(initial_state=[0.0, 0.5, 0.0]), "invalid_state", "initial_state"),
    (dict(goal_state=[5.0, 0.5, math.nan, 0.0]), "invalid_state", "goal_state"),
    (dict(erm_weight=-1.0), "invalid_request", "erm_weight"),
    (dict(worst_case_frictions=[]), "invalid_terrain", "worst_case_frictions"),
    (dict(worst_case_frictions=[0.3, -0.1]), "invalid_terrain", "worst_case_frictions"),
    (dict(worst_case_frictions=[0.5] * 51), "invalid_terrain", "worst_case_frictions"),
]


@pytest.mark.parametrize("fields,code,field_name", CASES)
def test_library_rejects_with_code_and_field(fields, code, field_name):
    with pytest.raises(InvalidRequestError) as info:
        resolve_request(PlanRequest(**fields))
    assert info.value.code == code
    assert info.value.field == field_name
    assert field_name in str(info.value)


def test_defaults_resolve_from_scenario():
    req = resolve_request(PlanRequest(model="block", method="erm", friction_sigma=0.1))
    assert req.knots == 101 and req.duration == 1.0
    assert req.goal_state == [5.0, 0.5, 0.0, 0.0]
    assert req.contact_handling == "erm-friction-penalty"      # the block scenario's formulation
    assert resolve_request(PlanRequest(model="block", method="erm", friction_sigma=0.1,
                                       formulation="complementarity")).contact_handling \
        == "erm-friction"
    assert req.erm_weight == 1e4
    hopper = resolve_request(PlanRequest(model="hopper", method="erm", friction_sigma=0.01,
                                         height_sigma=0.05))
    assert hopper.contact_handling == "erm-combined"
    assert hopper.reference_schedule[-1] == 0.0 and hopper.reference_schedule[0] == 10.0


CLI_CASES = [
    (["--model", "block", "--method", "erm", "--friction-sigma", "-1"], "friction_sigma"),
    (["--model", "block", "--friction-mean", "0"], "friction_mean"),
    (["--model", "block", "--knots", "1"], "knots"),
    (["--model", "block", "--duration", "-2"], "duration"),
    (["--model", "block", "--height-sigma", "nan"], "height_sigma"),
    (["--model", "block", "--goal-state", "1,2"], "goal_state"),
    (["--model", "block", "--initial-state", "0,x,0,0"], "--initial-state"),
    (["--model", "block", "--solver-option", "max_iter"], "--solver-option"),
]


@pytest.mark.parametrize("args,field_name", CLI_CASES)
@pytest.mark.heavy
def test_cli_rejects_with_nonzero_exit_and_writes_nothing(tmp_path, args, field_name):
    output = tmp_path / "plan.json"
    proc = subprocess.run([sys.executable, "-m", "erm_planner.cli", "plan", *args,
                           "--output", str(output)], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2, proc.stderr
    assert field_name in proc.stderr
    assert not output.exists()
    assert list(tmp_path.iterdir()) == []


@pytest.mark.heavy
def test_cli_plan_takes_the_start_and_goal_states_and_solver_options(tmp_path):
    """`erm-plan plan --initial-state ... --goal-state ...`: the plan runs from the one
    to the other (no scenario file to write)."""
    import json

    from erm_planner import cli

    output = tmp_path / "short.json"
    status = cli.main(["plan", "--model", "block", "--initial-state", "0,0.5,0,0",
                       "--goal-state", "2, 0.5, 0, 0", "--knots", "21",
                       "--solver-option", "max_iter=400", "--output", str(output)])
    assert status == 0
    plan = json.loads(output.read_text())
    assert plan["request"]["initial_state"] == [0.0, 0.5, 0.0, 0.0]
    assert plan["request"]["goal_state"] == [2.0, 0.5, 0.0, 0.0]
    assert plan["q"][0] == pytest.approx([0.0, 0.5], abs=1e-9)
    assert plan["q"][-1][0] == pytest.approx(2.0, abs=1e-6)


@pytest.mark.heavy
def test_cli_unknown_model_is_rejected_by_argparse(tmp_path):
    proc = subprocess.run([sys.executable, "-m", "erm_planner.cli", "plan", "--model", "tank",
                           "--output", str(tmp_path / "x.json")], capture_output=True, text=True,
                          timeout=120)
    assert proc.returncode != 0
    assert "model" in proc.stderr
