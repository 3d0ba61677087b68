"""Tests of the robustness study (erm_planner.study) and its commands.

The quick ones run a tiny block study (21 knots, one ERM sigma, three frictions:
seconds). The slow ones run the paper's block study and the cart and hopper studies.
No test asserts a wall-clock time.
"""

from __future__ import annotations

import csv
import json
import math
import os

import numpy as np
import pytest

from erm_planner.study import TABLE_COLUMNS, StudyConfig, format_table, run_study

PAPER_FRICTIONS = np.linspace(0.3, 0.7, 10).tolist()


def tiny(**kw) -> StudyConfig:
    base = dict(model="block", sigmas=[0.3], frictions=[0.3, 0.5, 0.7], knots=21, workers=1)
    base.update(kw)
    return StudyConfig(**base)


def _quiet(lines):
    return lines.append


@pytest.mark.heavy
def test_tiny_study_writes_table_plans_replays_figures(tmp_path):
    lines = []
    result = run_study(tiny(), tmp_path, progress=_quiet(lines))
    labels = [r["label"] for r in result.table]
    assert labels == ["reference", "erm sigma=0.3", "worst-case"]
    assert any("[study 6/6]" in line for line in lines)      # progress lines, in order
    with open(tmp_path / "table.csv") as f:
        rows = list(csv.DictReader(f))
    assert list(rows[0].keys()) == list(TABLE_COLUMNS) and len(rows) == 3
    data = json.loads((tmp_path / "table.json").read_text())
    assert [t["friction"] for t in data["terrains"]] == [0.3, 0.5, 0.7]
    for row in data["table"]:
        errors = np.array(data["final_errors"][row["label"]])
        assert row["final_error_mean"] == pytest.approx(errors.mean())
        assert row["final_error_std"] == pytest.approx(errors.std())
        assert row["final_error_range"] == pytest.approx(np.ptp(errors))
        assert row["replays"] == 3 and row["lcp_failures"] == 0
        assert row["max_lcp_residual"] <= 1e-9
    for name in ("reference", "erm_sigma_0.3", "worst-case"):
        assert (tmp_path / "plans" / f"{name}.json").exists()
        replays = json.loads((tmp_path / "replays" / f"{name}.json").read_text())
        assert len(replays["replays"]) == 3
    for fig in ("fig3ab_trajectories.png", "fig3c_error_vs_sigma.png",
                "fig2_control_friction.png"):
        assert (tmp_path / fig).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    # the paper's ordering already shows at 21 knots
    ref, erm, worst = (result.row(label) for label in labels)
    assert erm["final_error_range"] < 0.5 * ref["final_error_range"]
    assert worst["final_error_mean"] < -0.5
    assert "erm sigma=0.3" in format_table(result.table)


@pytest.mark.heavy
def test_study_on_dask_cluster_matches_local_pool(tmp_path):
    """The same study on a real Dask LocalCluster (loopback) and on the local pool."""
    from distributed import LocalCluster

    config = dict(frictions=None, samples=4, seed=11, sample_friction_sigma=0.1,
                  worst_case=False, figures=False)
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
                      dashboard_address=None) as cluster:
        lines = []
        on_dask = run_study(tiny(scheduler=cluster.scheduler_address, **config),
                            tmp_path / "dask", progress=_quiet(lines))
    assert "dask cluster at tcp://127.0.0.1:" in lines[0]
    local = run_study(tiny(workers=2, **config), tmp_path / "local", progress=_quiet([]))
    assert on_dask.terrains == local.terrains and len(local.terrains) == 4
    assert len({t.friction for t in local.terrains}) == 4          # sampled
    dask_table = json.loads((tmp_path / "dask" / "table.json").read_text())["table"]
    local_table = json.loads((tmp_path / "local" / "table.json").read_text())["table"]
    assert [r["label"] for r in dask_table] == [r["label"] for r in local_table]
    for a, b in zip(dask_table, local_table):
        for key in TABLE_COLUMNS:
            if key == "solve_time":
                continue
            if isinstance(a[key], float):
                assert a[key] == pytest.approx(b[key], rel=1e-9, abs=1e-12), key
            else:
                assert a[key] == b[key], key


@pytest.mark.heavy
def test_study_command(tmp_path):
    from erm_planner.cli import main

    out = tmp_path / "study"
    code = main(["study", "--model", "block", "--knots", "21", "--sigmas", "0.3",
                 "--frictions", "0.3,0.7", "--workers", "1", "--no-figures",
                 "--no-worst-case", "--output", str(out)])
    assert code == 0
    data = json.loads((out / "table.json").read_text())
    assert [r["label"] for r in data["table"]] == ["reference", "erm sigma=0.3"]
    assert not list(out.glob("*.png"))


@pytest.mark.heavy
def test_study_command_plans_its_erm_in_the_formulation_it_is_given(tmp_path):
    """--formulation reaches the ERM plans (the block's default is the penalty form;
    complementarity is the paper's), not the reference; the plan meets the strict
    conditions either way (the planner's own check, recomputed in the result)."""
    from erm_planner.cli import main
    from erm_planner.result import PlanResult

    handlings = {}
    for form in ("penalty", "complementarity"):
        out = tmp_path / form
        assert main(["study", "--model", "block", "--knots", "21", "--sigmas", "0.3",
                     "--frictions", "0.3,0.7", "--workers", "1", "--no-figures",
                     "--no-worst-case", "--formulation", form, "--output", str(out)]) == 0
        erm = PlanResult.from_json(out / "plans" / "erm_sigma_0.3.json")
        reference = PlanResult.from_json(out / "plans" / "reference.json")
        assert erm.success and erm.request.formulation == form
        assert erm.max_complementarity_violation <= erm.request.complementarity_tolerance
        handlings[form] = (reference.request.contact_handling, erm.request.contact_handling)
    assert handlings == {"penalty": ("strict", "erm-friction-penalty"),
                         "complementarity": ("strict", "erm-friction")}


# ------------------------------------------------------------------ the paper ---

@pytest.fixture(scope="module")
def block_study(tmp_path_factory):
    out = tmp_path_factory.mktemp("block_study")
    result = run_study(StudyConfig(model="block", sigmas=[0.01, 0.0316, 0.1, 0.316, 1.0],
                                   frictions=PAPER_FRICTIONS, workers=os.cpu_count() or 2),
                       out)
    print(format_table(result.table))
    return result


@pytest.mark.slow
def test_block_study_reproduces_paper_pattern(block_study):
    """Section V-A: frictions linspace(0.3, 0.7, 10), final x minus goal after 1 s."""
    r = block_study
    ref = r.row("reference")
    assert ref["final_error_range"] >= 1.5                       # paper: about 1.9 m
    ranges = [r.row(f"erm sigma={s:g}")["final_error_range"] for s in (0.01, 0.0316, 0.1, 0.316)]
    assert all(b < a for a, b in zip(ranges, ranges[1:])), ranges   # shrinks with sigma
    assert ranges[-1] <= 0.4                                     # paper: about 0.22 m
    assert r.row("erm sigma=1")["final_error_mean"] < -1.0        # paper: about -2.4 m
    worst = r.row("worst-case")
    assert -1.2 <= worst["final_error_mean"] <= -0.7             # paper: about -0.95 m
    assert worst["final_error_range"] >= 1.5                     # paper: about 1.9 m
    for row in r.table:
        assert row["lcp_failures"] == 0 and row["max_lcp_residual"] <= 1e-9
    for fig in ("fig3ab_trajectories.png", "fig3c_error_vs_sigma.png",
                "fig2_control_friction.png"):
        assert (os.path.getsize(os.path.join(r.output, fig))) > 1000


@pytest.mark.slow
def test_block_study_plans_converge(block_study):
    """Every plan of the table is a converged solve (not a stopped iterate)."""
    statuses = {row["label"]: row["plan_status"] for row in block_study.table}
    assert all(s == "success" for s in statuses.values()), statuses


@pytest.mark.slow
@pytest.mark.parametrize("model,sigmas", [("cart", [0.001, 0.01]), ("hopper", [0.05, 0.28])])
def test_cart_and_hopper_studies_raise_clearance(model, sigmas, tmp_path):
    result = run_study(StudyConfig(model=model, sigmas=sigmas, worst_case=False,
                                   workers=os.cpu_count() or 2), tmp_path)
    print(format_table(result.table))
    ref = result.row("reference")
    erms = [result.row(f"erm sigma={s:g}") for s in sigmas]
    for row in [ref] + erms:
        assert row["replays"] == 5
        assert math.isfinite(row["plan_clearance_mean"])
    assert erms[-1]["plan_clearance_mean"] > ref["plan_clearance_mean"]
    if model == "hopper":
        clearances = [row["plan_clearance_mean"] for row in erms]
        assert all(b > a for a, b in zip(clearances, clearances[1:])), clearances
    fig = "fig5_foot_height.png" if model == "hopper" else "fig4_terrain_distance.png"
    assert (tmp_path / fig).exists()


@pytest.mark.heavy
def test_tiny_closed_loop_study(tmp_path):
    """--closed-loop: every plan also replayed under its TVLQR; the closed-loop columns,
    files and figure; on the block the feedback shrinks the reference's final error."""
    from erm_planner.study.core import CLOSED_LOOP_COLUMNS, study_command

    result = run_study(tiny(closed_loop=True, worst_case=False), tmp_path, progress=_quiet([]))
    with open(tmp_path / "table.csv") as f:
        rows = list(csv.DictReader(f))
    assert list(rows[0].keys()) == list(TABLE_COLUMNS) + list(CLOSED_LOOP_COLUMNS)
    data = json.loads((tmp_path / "table.json").read_text())
    for row in result.table:
        closed = result.closed_loop[row["label"]]
        assert len(closed) == 3 and all(r.controller == "tvlqr" for r in closed)
        errors = np.array(data["closed_loop_final_errors"][row["label"]])
        assert row["closed_final_error_mean"] == pytest.approx(errors.mean())
        assert row["closed_aborted"] == 0
        for key in ("tracking_rms", "control_effort", "mode_mismatch"):
            assert math.isfinite(row[f"closed_{key}_mean"])
    ref = result.row("reference")
    assert ref["closed_final_error_abs_mean"] < 0.5 * ref["open_final_error_abs_mean"]
    assert (tmp_path / "replays" / "reference_closed_loop.json").exists()
    assert (tmp_path / "fig6_closed_loop.png").read_bytes()[:4] == b"\x89PNG"
    assert "--closed-loop" in study_command(result.config, tmp_path)
    assert "closed_final_error_mean" in format_table(result.table)
