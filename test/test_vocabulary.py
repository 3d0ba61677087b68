"""The typed vocabulary: outcomes, typed scenario sections, the resolved request kept
typed in results, the warm-start iterate, the treatment and distribution registries."""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest
import yaml

from erm_planner.jsonio import read_json, to_jsonable, write_json_atomic
from erm_planner.optimization.distributions import GAUSSIAN, get_distribution
from erm_planner.optimization.treatments import (CONTACT_HANDLINGS, PAIR_NAMES, Treatment,
                                                 default_handling, get_contact_handling,
                                                 handlings_for)
from erm_planner.optimization.treatments.expected_residual import ExpectedResidual
from erm_planner.outcome import Outcome
from erm_planner.planner import Planner
from erm_planner.request import InvalidRequestError, PlanRequest, ResolvedRequest
from erm_planner.result import PlanResult
from erm_planner.scenario import config_dir, load_scenario
from erm_planner.simulation.terrain import sample_terrains


def _scenario_file(tmp_path, edit):
    data = yaml.safe_load((config_dir() / "block.yaml").read_text())
    edit(data)
    path = tmp_path / "scenario.yaml"
    path.write_text(yaml.safe_dump(data))
    return str(path)


@pytest.mark.parametrize("section,key", [("erm", "sigma_swep"), ("terrain", "friction_mu"),
                                         ("reference", "schedule"), ("worst_case", "mus")])
def test_scenario_sections_reject_unknown_keys_by_name(tmp_path, section, key):
    path = _scenario_file(tmp_path, lambda d: d[section].__setitem__(key, 1.0))
    with pytest.raises(ValueError, match=f"{section}: unknown key '{key}'"):
        load_scenario(path)


def test_scenario_sections_are_typed():
    s = load_scenario("hopper")
    assert s.terrain.friction_mean == 0.5 and s.erm.friction_sigma == 0.01
    assert s.erm.sigma_sweep == (0.05, 0.28, 0.5)
    assert s.reference_schedule[0] == 10.0 and s.reference_schedule[-1] == 0.0
    assert load_scenario("block").erm.warm_start_multipliers is True
    assert load_scenario("cart").erm.friction_sigma is None


def test_scenario_list_of_numbers_is_checked(tmp_path):
    path = _scenario_file(tmp_path, lambda d: d["erm"].__setitem__("sigma_sweep", ["a"]))
    with pytest.raises(ValueError, match="erm: sigma_sweep: expected a list of numbers"):
        load_scenario(path)


def test_outcome_is_its_string_and_survives_json():
    assert Outcome("timeout") is Outcome.TIMEOUT and Outcome.TIMEOUT == "timeout"
    assert f"{Outcome.CANCELED}" == "canceled" and json.dumps(Outcome.BUSY) == '"busy"'
    assert Outcome.parse("no such outcome") is Outcome.UNKNOWN
    err = InvalidRequestError("invalid_state", "goal_state", "bad")
    assert err.code is Outcome.INVALID_STATE
    with pytest.raises(ValueError):
        InvalidRequestError("timeout", "x", "a solve outcome is not a request error")


def test_jsonio_writes_nan_as_null_and_atomically(tmp_path):
    path = tmp_path / "x.json"
    write_json_atomic(path, {"a": np.array([1.0, np.nan]), "o": Outcome.SUCCESS,
                             "i": np.int64(3), "inf": float("inf")})
    assert read_json(path) == {"a": [1.0, None], "o": "success", "i": 3, "inf": None}
    assert [p.name for p in tmp_path.iterdir()] == ["x.json"]       # no temporary left
    with pytest.raises(TypeError):
        write_json_atomic(path, {"bad": object()})
    assert read_json(path)["i"] == 3                                # the old file is intact
    assert to_jsonable((1, 2.5)) == [1, 2.5]


def test_result_keeps_the_request_typed_through_json(tmp_path):
    planner = Planner()
    result = planner.plan(PlanRequest(model="block", knots=11, request_id="typed"))
    assert isinstance(result.request, ResolvedRequest) and result.status is Outcome.SUCCESS
    result.to_json(tmp_path / "p.json")
    back = PlanResult.from_json(tmp_path / "p.json")
    assert isinstance(back.request, ResolvedRequest) and back.request == result.request
    assert back.status is Outcome.SUCCESS and back.stages[0].outcome is Outcome.SUCCESS
    assert back.request.step == pytest.approx(0.1)
    with pytest.raises(ValueError, match="unknown keys"):
        ResolvedRequest.from_dict({**result.request.to_dict(), "no_such_field": 1})


@pytest.mark.heavy
def test_warm_start_from_an_iterate_equals_one_from_the_result():
    planner = Planner()
    ref = planner.plan(PlanRequest(model="block", knots=21))
    request = PlanRequest(model="block", method="erm", knots=21, friction_sigma=0.1)
    from_result = planner.plan(request, warm_start=ref)
    from_iterate = planner.plan(request, warm_start=ref.iterate())
    assert len(from_result.stages) == 1                              # the reference is reused
    np.testing.assert_array_equal(from_result.u, from_iterate.u)
    assert from_result.iterations == from_iterate.iterations
    other_knots = planner.plan(request, warm_start=planner.plan(PlanRequest(model="block",
                                                                           knots=11)))
    assert len(other_knots.stages) == 2                              # not usable: solved anew


def test_handlings_are_compositions_of_treatments():
    assert handlings_for("reference") == ["strict", "relaxed", "penalty", "slack"]
    assert handlings_for("erm")[:3] == ["erm-friction", "erm-distance", "erm-combined"]
    assert "robust-lcp" in handlings_for("worst-case")
    assert default_handling("erm", {"friction_sigma", "height_sigma"}) == "erm-combined"
    assert default_handling("erm", set()) is None
    combined = get_contact_handling("erm-combined")
    assert combined.enforced_pairs() == ("sliding_pos", "sliding_neg")
    assert combined.pairs_with(ExpectedResidual) == ("normal", "friction")
    assert get_contact_handling("robust-lcp").extra_variables == ("eps",)
    for name, handling in CONTACT_HANDLINGS.items():
        for pair in PAIR_NAMES:
            assert isinstance(handling.treatment(pair), Treatment), (name, pair)
    with pytest.raises(ValueError, match="unknown handling 'nope'"):
        get_contact_handling("nope")


def test_the_simulator_samples_from_the_planners_distribution():
    assert get_distribution("gaussian") is GAUSSIAN
    terrains = sample_terrains(2000, seed=5, friction_mean=0.5, friction_sigma=0.05,
                               height_mean=0.1, height_sigma=0.02)
    mus = np.array([t.friction for t in terrains])
    heights = np.array([t.height for t in terrains])
    rng = np.random.default_rng(5)
    np.testing.assert_array_equal(mus, GAUSSIAN.sample(rng, 0.5, 0.05, 2000))
    np.testing.assert_array_equal(heights, GAUSSIAN.sample(rng, 0.1, 0.02, 2000))
    # the expected residual the planner minimizes, against Monte Carlo of the same law
    z, mean, sigma = 0.3, 0.35, 0.1
    draws = GAUSSIAN.sample(np.random.default_rng(1), mean, sigma, 400_000)
    mc = np.mean(np.minimum(z, draws) ** 2)
    assert float(GAUSSIAN.expected_residual(z, mean, sigma)) == pytest.approx(mc, rel=3e-3)
    with pytest.raises(ValueError, match="unknown distribution"):
        get_distribution("cauchy")


# Words that name a period of work or a tracker entry instead of the reason itself: the
# project speaks of the software alone (a comment says why, not when or for which entry).
# "round" and "session" count only with a number after them (round(x), round-off and
# pytest's session scope are fine); the pattern is built from parts so this file passes.
_WORK_PERIOD = re.compile("|".join([
    r"\b" + "issue" + r"s?\s*#?\d+", r"\btick" + r"ets?\b", r"\bthe " + "issue" + r"\b",
    r"\b" + "round" + r"s?\s+\d+\b", r"\b" + "session" + r"s?\s+\d+\b"]), re.IGNORECASE)
_TEXT_SUFFIXES = {".py", ".md", ".yaml", ".yml", ".msg", ".srv", ".action", ".cfg", ".ini",
                  ".txt", ".sh", ".toml", ".xml"}
_SKIPPED_DIRS = {".venv", "build", "install", "log", ".git", "node_modules", "__pycache__",
                 ".pytest_cache", ".mypy_cache", ".ruff_cache"}


def _project_text_files():
    root = Path(__file__).resolve().parent.parent
    for path in sorted(root.rglob("*")):
        parts = path.relative_to(root).parts
        if (path.is_file() and not _SKIPPED_DIRS.intersection(parts)
                and not any(p.endswith(".egg-info") for p in parts)
                and (path.suffix in _TEXT_SUFFIXES or path.name in {"Makefile", "README"})):
            yield root, path


def test_no_issue_numbers_or_work_period_labels_in_code_docs_or_config():
    found = []
    for root, path in _project_text_files():
        for number, line in enumerate(path.read_text(errors="replace").splitlines(), 1):
            if _WORK_PERIOD.search(line):
                found.append(f"{path.relative_to(root)}:{number}: {line.strip()[:100]}")
    assert not found, ("state the reason instead of an issue number or a work-period "
                       "label:\n" + "\n".join(found))


# Where and when something was measured is the notebook's (docs/notebook/): elsewhere a
# calendar date, "before this" followed by release or change, or the commit a result was
# made at dates the text (the flagged examples below are spelt in parts).
_DATED = re.compile("|".join([
    r"\b20\d\d-[01]\d-[0-3]\d\b", r"\bbefore this (release|change)\b",
    r"\bat commit [0-9a-f]{7,40}\b"]), re.IGNORECASE)


def test_no_dated_provenance_outside_the_notebook():
    found = []
    for root, path in _project_text_files():
        if path.relative_to(root).parts[:2] == ("docs", "notebook"):
            continue
        for number, line in enumerate(path.read_text(errors="replace").splitlines(), 1):
            if _DATED.search(line):
                found.append(f"{path.relative_to(root)}:{number}: {line.strip()[:100]}")
    assert not found, ("say what holds now and move the dated measurement to "
                       "docs/notebook/:\n" + "\n".join(found))


@pytest.mark.parametrize("text,flagged", [
    ("measured on " + "2026" + "-12-16", True), ("the default before this " + "release", True),
    ("made at commit " + "ba65111", True), ("sigma 0.05-0.28", False),
    ("a commit message", False), ("tol 1e-8 at s = 1e-2", False)])
def test_the_dated_pattern_flags_dates_and_nothing_else(text, flagged):
    assert bool(_DATED.search(text)) is flagged


# the flagged examples are spelt in parts, so that this file passes its own scan
@pytest.mark.parametrize("text,flagged", [
    ("as " + "issue" + " 13 asked", True), ("Issue" + " 12's cost", True),
    ("see #tick" + "et", True), ("Round" + " 3: the cart", True), ("in session" + " 4", True),
    ("covers the " + "issue", True),
    ("round(x, 3)", False), ("round-off", False), ("the ground" + " 2 cm high", False),
    ('scope="session"', False), ("a round trip", False), ("an issue of scale", False)])
def test_the_work_period_pattern_flags_labels_and_nothing_else(text, flagged):
    assert bool(_WORK_PERIOD.search(text)) is flagged
