"""The paper's text numbers beside the study's own (``erm-plan study`` prints both).

Drnach & Zhao, RA-L 2021, section V: the numbers its text gives for each robot. The
cart's sigma was in units of 0.1 m (the authors scaled phi by 10): their sigma = 1 is
our ``height_sigma`` = 0.1 m. The hopper's changes are relative to the reference plan:
foot clearance (the lower of toe and heel above the terrain, its mean and its peak over
the plan) and the mean base height.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

PAPER_COLUMNS = ("quantity", "paper", "ours")


def _erm_label(result, sigma: float) -> str | None:
    """The label of the study's ERM plan at ``sigma`` (within 2 %), or None."""
    for row in result.table:
        s = row.get("sigma")
        if row["method"] == "erm" and isinstance(s, float) and math.isfinite(s) \
                and abs(s - sigma) <= 0.02 * sigma:
            return row["label"]
    return None


def _value(result, label: str | None, column: str) -> float:
    if label is None:
        return float("nan")
    try:
        return float(result.row(label)[column])
    except KeyError:
        return float("nan")


def _base_height(result, label: str | None) -> float:
    plan = result.plans.get(label) if label else None
    if plan is None or plan.q is None or not plan.success:
        return float("nan")
    return float(np.mean(np.asarray(plan.q)[:, 1]))


def _change(new: float, old: float) -> float:
    return 100.0 * (new / old - 1.0) if math.isfinite(new) and math.isfinite(old) and old \
        else float("nan")


def paper_comparison(result) -> list[dict]:
    """Rows {quantity, paper, ours} for the study's model; empty for a model the paper's
    text gives no numbers for."""
    model = result.config.model
    rows: list[dict] = []

    def add(quantity, paper, ours):
        rows.append({"quantity": quantity, "paper": paper, "ours": ours})

    if model == "block":
        add("reference final-x range (m)", "about 1.9",
            _value(result, "reference", "final_error_range"))
        for sigma, text in ((0.316, "about 0.22 (most robust)"),):
            label = _erm_label(result, sigma)
            add(f"ERM sigma_mu={sigma:g} final-x range (m)", text,
                _value(result, label, "final_error_range"))
        label = _erm_label(result, 1.0)
        add("ERM sigma_mu=1 final-x mean (m)", "about -2.4",
            _value(result, label, "final_error_mean"))
        add("worst case final-x mean (m)", "about -0.95",
            _value(result, "worst-case", "final_error_mean"))
        add("worst case final-x range (m)", "about 1.9",
            _value(result, "worst-case", "final_error_range"))
    elif model == "cart":
        add("reference mean tip-to-terrain distance (m)", "0.79",
            _value(result, "reference", "plan_clearance_mean"))
        label = _erm_label(result, 0.1)
        add("distance ERM sigma_phi=0.1 m (their 1) mean tip distance (m)", "0.84 (0.84-0.87)",
            _value(result, label, "plan_clearance_mean"))
    elif model == "hopper":
        ref_mean = _value(result, "reference", "plan_clearance_mean")
        ref_peak = _value(result, "reference", "plan_clearance_max")
        ref_base = _base_height(result, "reference")
        for sigma, foot, base in ((0.05, "+4.7", "+0.8"), (0.28, "+4.32", "+1.7"),
                                  (0.5, "+74.1", "+3.1")):
            label = _erm_label(result, sigma)
            add(f"combined ERM sigma_phi={sigma:g}: foot clearance change, mean (%)", foot,
                _change(_value(result, label, "plan_clearance_mean"), ref_mean))
            add(f"combined ERM sigma_phi={sigma:g}: foot clearance change, peak (%)", foot,
                _change(_value(result, label, "plan_clearance_max"), ref_peak))
            add(f"combined ERM sigma_phi={sigma:g}: mean base height change (%)", base,
                _change(_base_height(result, label), ref_base))
    return rows


def format_paper_table(rows: list[dict]) -> str:
    """The comparison as aligned text."""
    if not rows:
        return ""
    cells = [list(PAPER_COLUMNS)] + [
        [r["quantity"], r["paper"],
         "" if not math.isfinite(r["ours"]) else f"{r['ours']:.3f}"] for r in rows]
    widths = [max(len(row[i]) for row in cells) for i in range(len(PAPER_COLUMNS))]
    return "\n".join("  ".join(c.ljust(w) for c, w in zip(row, widths)) for row in cells)


def write_paper_table(rows: list[dict], output) -> Path:
    """``paper.json`` in the study's output directory (NaN as null)."""
    path = Path(output) / "paper.json"
    with open(path, "w") as f:
        json.dump([{**r, "ours": r["ours"] if math.isfinite(r["ours"]) else None}
                   for r in rows], f, indent=1)
    return path
