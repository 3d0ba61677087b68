"""Every way a request can end, as one enum.

The library, the CLI and the ROS layer all speak :class:`Outcome`. Its values are the
strings that plan JSON files and study tables carry (``"success"``, ``"timeout"``, ...),
so ``Outcome("timeout")`` reads them back, and an ``Outcome`` is a ``str`` equal to its
value (it formats, hashes and JSON-encodes as that string). The ROS error codes of
``erm_planner_msgs/PlannedTrajectory`` are mapped from it in one table,
:data:`erm_planner.ros.conversions.OUTCOME_ERROR_CODES`.
"""

from __future__ import annotations

from enum import StrEnum


class Outcome(StrEnum):
    """How a request ended. Only ``SUCCESS`` carries a usable plan."""

    SUCCESS = "success"
    # the request itself (raised as InvalidRequestError before any solve)
    INVALID_REQUEST = "invalid_request"
    UNKNOWN_MODEL = "unknown_model"
    UNKNOWN_METHOD = "unknown_method"
    INVALID_TERRAIN = "invalid_terrain"
    INVALID_STATE = "invalid_state"
    INVALID_HORIZON = "invalid_horizon"
    # the solve
    SOLVER_FAILED = "solver_failed"
    INFEASIBLE = "infeasible"
    MAX_ITERATIONS = "max_iterations"
    TIMEOUT = "timeout"
    NUMERICAL_ERROR = "numerical_error"
    CANCELED = "canceled"
    # the service around the solve
    BUSY = "busy"
    DUPLICATE_REQUEST = "duplicate_request"
    UNKNOWN = "unknown"

    @property
    def is_success(self) -> bool:
        return self is Outcome.SUCCESS

    @property
    def stops_the_plan(self) -> bool:
        """A stage that ends so leaves no point worth warm-starting the next stage from."""
        return self in (Outcome.CANCELED, Outcome.TIMEOUT, Outcome.NUMERICAL_ERROR)

    @classmethod
    def parse(cls, value: str | Outcome) -> Outcome:
        """The outcome of a string; an unknown string is ``UNKNOWN``."""
        try:
            return cls(value)
        except ValueError:
            return cls.UNKNOWN


# The outcomes a request can be refused with before it is solved (InvalidRequestError.code).
REQUEST_ERRORS = frozenset({Outcome.INVALID_REQUEST, Outcome.UNKNOWN_MODEL,
                            Outcome.UNKNOWN_METHOD, Outcome.INVALID_TERRAIN,
                            Outcome.INVALID_STATE, Outcome.INVALID_HORIZON})
# IPOPT return statuses and the outcome of each; any other status is SOLVER_FAILED.
IPOPT_STATUS_OUTCOMES = {
    "Solve_Succeeded": Outcome.SUCCESS,
    "Solved_To_Acceptable_Level": Outcome.SUCCESS,
    "Infeasible_Problem_Detected": Outcome.INFEASIBLE,
    "Maximum_Iterations_Exceeded": Outcome.MAX_ITERATIONS,
    "Maximum_CpuTime_Exceeded": Outcome.TIMEOUT,
    "Maximum_WallTime_Exceeded": Outcome.TIMEOUT,
    "Invalid_Number_Detected": Outcome.NUMERICAL_ERROR,
    "User_Requested_Stop": Outcome.CANCELED,
}


class ReplayOutcome(StrEnum):
    """How one replay of a plan on one terrain ended (the simulator's verdict, not the
    planner's: :mod:`erm_planner.simulation.outcomes` decides it). Only ``REACHED``
    is a success."""

    REACHED = "reached"            # within the goal tolerance, nothing went wrong
    MISSED = "missed"              # upright, within the joint limits, away from the goal
    FELL = "fell"                  # a body point (not a contact) in the ground, or base sunk
    JOINT_LIMIT = "joint_limit"    # a joint beyond its limit (the simulator has no stops)
    DIVERGED = "diverged"          # the state grew without bound or became NaN: stopped
    LCP_FAILED = "lcp_failed"      # a step's LCP could not be solved: the replay stopped

    @property
    def is_success(self) -> bool:
        return self is ReplayOutcome.REACHED
