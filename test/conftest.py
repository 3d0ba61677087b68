"""Shared fixtures: one planner per session so tests reuse built solvers."""

import pytest

from erm_planner.planner import Planner, PlanRequest


@pytest.fixture(scope="session")
def planner():
    return Planner()


@pytest.fixture(scope="session")
def block_reference(planner, tmp_path_factory):
    """The block reference plan, written to and read back from JSON."""
    result = planner.plan(PlanRequest(model="block", method="reference", request_id="ref"))
    path = tmp_path_factory.mktemp("plans") / "block_reference.json"
    result.to_json(path)
    return result, path
