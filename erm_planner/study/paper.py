"""The paper's text numbers beside the study's own (``erm-plan study`` prints both).

Drnach & Zhao, RA-L 2021, section V: the numbers its text gives for each robot. The
cart's sigma was in units of 0.1 m (the authors scaled phi by 10): their sigma = 1 is
our ``height_sigma`` = 0.1 m. The hopper's changes are relative to the reference plan:
foot clearance (the lower of toe and heel above the terrain, its mean and its peak over
the plan) and the mean base height.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from ..jsonio import write_json_atomic
from ..robots import get_robot

PAPER_COLUMNS = ("quantity", "paper", "ours")


def _erm_label(result, sigma: float | None) -> str | None:
    """The label of the study's ERM plan at ``sigma`` (within 2 %), or None."""
    if sigma is None:
        return None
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


def _coordinate_mean(result, label: str | None, index: int) -> float:
    plan = result.plans.get(label) if label else None
    if plan is None or plan.q is None or not plan.success:
        return float("nan")
    return float(np.mean(np.asarray(plan.q)[:, index]))


def _change(new: float, old: float) -> float:
    return 100.0 * (new / old - 1.0) if math.isfinite(new) and math.isfinite(old) and old \
        else float("nan")


def paper_comparison(result) -> list[dict]:
    """Rows {quantity, paper, ours} from the robot's ``study.paper`` numbers
    (:class:`erm_planner.robots.spec.PaperNumber`); empty when it has none."""
    rows: list[dict] = []
    for number in get_robot(result.config.model).study.paper:
        label = _erm_label(result, number.sigma) if number.plan == "erm" else number.plan
        ours = _column(result, label, number.column)
        if number.relative:
            ours = _change(ours, _column(result, "reference", number.column))
        rows.append({"quantity": number.quantity, "paper": number.paper, "ours": ours})
    return rows


def _column(result, label: str | None, column: str) -> float:
    if column.startswith("mean_q"):
        return _coordinate_mean(result, label, int(column[len("mean_q"):]))
    return _value(result, label, column)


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
    write_json_atomic(path, rows)
    return path
