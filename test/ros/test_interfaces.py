"""Smoke tests of the erm_planner_msgs interfaces (no ROS node, no DDS)."""
import pytest

from erm_planner_msgs.action import PlanTrajectory as PlanTrajectoryAction
from erm_planner_msgs.msg import (
    PlannedTrajectory,
    PlanRequest,
    ReplayReport,
    TerrainProfile,
    TerrainUncertainty,
)
from erm_planner_msgs.srv import PlanTrajectory as PlanTrajectorySrv
from rclpy.serialization import deserialize_message, serialize_message

ERROR_CODES = {
    'NONE': 0,
    'UNKNOWN': 1,
    'INVALID_REQUEST': 2,
    'UNKNOWN_MODEL': 3,
    'UNKNOWN_METHOD': 4,
    'INVALID_TERRAIN': 5,
    'INVALID_STATE': 6,
    'INVALID_HORIZON': 7,
    'SOLVER_FAILED': 10,
    'INFEASIBLE': 11,
    'MAX_ITERATIONS': 12,
    'TIMEOUT': 13,
    'NUMERICAL_ERROR': 14,
    'CANCELED': 15,
    'BUSY': 16,
    'DUPLICATE_REQUEST': 17,
}


@pytest.mark.parametrize('name,value', sorted(ERROR_CODES.items()))
def test_error_code_constants(name, value):
    assert getattr(PlannedTrajectory, name) == value


def test_force_units_constants():
    assert PlannedTrajectory.FORCE_UNITS_FORCE == 'force'
    assert PlannedTrajectory.FORCE_UNITS_IMPULSE == 'impulse'


def _fields(msg_type):
    return dict(msg_type.get_fields_and_field_types())


def test_field_names_and_types():
    assert _fields(TerrainUncertainty) == {
        'height_mean': 'double', 'height_sigma': 'double',
        'friction_mean': 'double', 'friction_sigma': 'double',
        'height_distribution': 'string', 'friction_distribution': 'string',
    }
    assert _fields(TerrainProfile) == {
        'x': 'sequence<double>', 'height_mean': 'sequence<double>',
        'height_sigma': 'sequence<double>', 'friction_mean': 'sequence<double>',
        'friction_sigma': 'sequence<double>', 'interpolation': 'string',
        'smoothing': 'double', 'correlation_length': 'double',
    }
    assert _fields(PlanRequest) == {
        'header': 'std_msgs/Header',
        'request_id': 'string',
        'model': 'string',
        'method': 'string',
        'contact_handling': 'string',
        'initial_state': 'sequence<double>',
        'goal_state': 'sequence<double>',
        'duration': 'double',
        'knots': 'uint32',
        'terrain': 'erm_planner_msgs/TerrainUncertainty',
        'terrain_profile': 'erm_planner_msgs/TerrainProfile',
        'erm_weight': 'double',
        'worst_case_frictions': 'sequence<double>',
        'max_solve_time': 'double',
        'replay_controller': 'string', 'control_limits': 'sequence<double>',
        'start': 'string',
    }
    planned = _fields(PlannedTrajectory)
    assert list(planned)[:4] == ['header', 'request_id', 'error_code', 'error_msg']
    assert planned['error_code'] == 'uint16'
    assert planned['request'] == 'erm_planner_msgs/PlanRequest'
    for name in ('coordinate_names', 'control_names', 'contact_names'):
        assert planned[name] == 'sequence<string>'
    for name in ('num_knots', 'nq', 'nu', 'nc', 'iterations'):
        assert planned[name] == 'uint32'
    for name in ('time', 'q', 'v', 'u', 'lambda_normal', 'lambda_tangent', 'gamma'):
        assert planned[name] == 'sequence<double>'
    for name in ('solve_time', 'cost', 'max_complementarity_violation',
                 'max_dynamics_residual'):
        assert planned[name] == 'double'
    assert planned['solver_status'] == 'string'
    assert planned['force_units'] == 'string'
    assert list(planned)[-9:] == ['force_units', 'min_phi', 'distance_impulse_fraction',
                                  'max_phi_under_load', 'friction_cone_excess',
                                  'start_source', 'start_entry', 'start_distance',
                                  'start_note']
    assert all(planned[f] == 'double' for f in list(planned)[-8:-4])
    assert [planned[f] for f in list(planned)[-4:]] == ['string', 'string', 'double',
                                                        'string']

    assert list(_fields(ReplayReport)) == [
        'header', 'request_id', 'method', 'replay_index', 'friction',
        'height_offset', 'final_state', 'final_position_error', 'lcp_failures',
        'lcp_failure_times', 'mcap_path', 'controller', 'tracking_rms', 'tracking_max',
        'control_effort', 'mode_mismatch', 'outcome', 'goal_tolerance', 'goal_distance',
        'min_body_clearance', 'joint_limit_violation', 'error_msg',
    ]
    from erm_planner_msgs.msg import ContactForceTrajectory, FeedbackGains
    assert list(_fields(FeedbackGains)) == [
        'header', 'request_id', 'state_names', 'control_names', 'num_intervals',
        'state_dim', 'control_dim', 'time_from_start', 'gains', 'num_contacts', 'modes',
        'u_lower', 'u_upper']
    assert list(_fields(ContactForceTrajectory)) == [
        'header', 'request_id', 'contact_names', 'time_from_start', 'normal_force',
        'friction_force', 'modes']


def test_service_and_action_types():
    assert _fields(PlanTrajectorySrv.Request) == {'request': 'erm_planner_msgs/PlanRequest'}
    assert _fields(PlanTrajectorySrv.Response) == {
        'result': 'erm_planner_msgs/PlannedTrajectory'}
    assert _fields(PlanTrajectoryAction.Goal) == {'request': 'erm_planner_msgs/PlanRequest'}
    assert _fields(PlanTrajectoryAction.Result) == {
        'result': 'erm_planner_msgs/PlannedTrajectory'}
    assert _fields(PlanTrajectoryAction.Feedback) == {
        'iteration': 'uint32',
        'objective': 'double',
        'primal_infeasibility': 'double',
        'dual_infeasibility': 'double',
        'elapsed_time': 'double',
        'relaxation_stage': 'uint32',
        'relaxation_stages': 'uint32',
        'stage_label': 'string',
    }


def _request():
    req = PlanRequest(
        request_id='req-42',
        model='block',
        method='erm',
        contact_handling='erm-friction',
        initial_state=[0.0, 0.1, 0.0, 0.0],
        goal_state=[1.0, 0.1, 0.0, 0.0],
        duration=1.5,
        knots=101,
        terrain=TerrainUncertainty(height_mean=0.01, height_sigma=0.002,
                                   friction_mean=0.5, friction_sigma=0.1),
        erm_weight=1e3,
        worst_case_frictions=[0.3, 0.5, 0.7],
        max_solve_time=30.0,
    )
    req.header.frame_id = 'world'
    req.header.stamp.sec = 12
    req.header.stamp.nanosec = 345
    return req


def test_plan_request_round_trip():
    req = _request()
    data = serialize_message(req)
    assert isinstance(data, bytes) and len(data) > 0
    back = deserialize_message(data, PlanRequest)
    assert back == req
    assert back.terrain.friction_sigma == pytest.approx(0.1)
    assert list(back.worst_case_frictions) == [0.3, 0.5, 0.7]
    assert back.header.frame_id == 'world'


def test_default_request_is_all_defaults():
    # Empty / zero fields mean "use the scenario default from config/".
    back = deserialize_message(serialize_message(PlanRequest()), PlanRequest)
    assert back.model == '' and back.knots == 0 and back.duration == 0.0
    assert len(back.initial_state) == 0 and len(back.worst_case_frictions) == 0


def test_planned_trajectory_round_trip():
    n, nq, nu, nc = 3, 2, 1, 1
    traj = PlannedTrajectory(
        request_id='req-42',
        error_code=PlannedTrajectory.NONE,
        request=_request(),
        solver_status='Solve_Succeeded',
        iterations=17,
        coordinate_names=['x', 'z'], control_names=['f'], contact_names=['foot'],
        time=[0.0, 0.5, 1.0], num_knots=n, nq=nq, nu=nu, nc=nc,
        q=[float(i) for i in range(n * nq)], v=[0.0] * (n * nq), u=[1.0] * (n * nu),
        lambda_normal=[9.81] * (n * nc), lambda_tangent=[0.0, 1.0] * (n * nc),
        gamma=[0.0] * (n * nc), force_units=PlannedTrajectory.FORCE_UNITS_IMPULSE,
    )
    back = deserialize_message(serialize_message(traj), PlannedTrajectory)
    assert back == traj
    assert back.force_units == 'impulse'
    assert back.request.model == 'block'
    assert list(back.lambda_tangent) == [0.0, 1.0] * n
