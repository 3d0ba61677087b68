"""PNG figures of a robustness study, after the paper's (matplotlib, Agg backend).

* ``fig3ab_trajectories.png``: x against time of the reference's controls (a) and of
  ERM's (b) replayed on every perturbed terrain, with the planned x dashed.
* ``fig3c_error_vs_sigma.png``: mean final error against sigma with its range
  (min to max) as error bars; the reference and the worst case as bands.
* ``fig2_control_friction.png``: the planned control and the planned friction force
  against time, one curve per sigma.
* the robot's clearance figure, where its study defaults name one
  (:class:`erm_planner.robots.ClearanceFigure`): ``fig4_terrain_distance.png`` (cart):
  the tip's distance to the terrain against time; ``fig5_foot_height.png`` (hopper):
  the foot's height (lower of toe and heel) and the base height against time, one
  curve per sigma.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from ..robots import get_robot


def _pyplot():
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    return plt


def _erm_labels(result):
    rows = [r for r in result.table if r["method"] == "erm"]
    return [r["label"] for r in sorted(rows, key=lambda r: r["sigma"])]


def highlighted_erm(result) -> str | None:
    """The ERM plan shown in Fig. 3b: the smallest final-error range among converged ones."""
    rows = [r for r in result.table
            if r["method"] == "erm" and math.isfinite(r["final_error_range"])]
    ok = [r for r in rows if r["plan_status"] == "success"] or rows
    if not ok:
        return None
    return min(ok, key=lambda r: (r["final_error_range"], r["sigma"]))["label"]


def _x_index(plan) -> int:
    names = list(plan.coordinate_names or [])
    return names.index("x") if "x" in names else 0


def _forces(plan, name):
    value = getattr(plan, name)
    if value is None:
        return None
    if plan.force_units == "impulse":
        h = float(np.diff(plan.time).min())
        return value / h
    return value


def study_figures(result, out: Path) -> list[Path]:
    plt = _pyplot()
    out = Path(out)
    paths = []
    cmap = plt.get_cmap("viridis")
    erm = _erm_labels(result)
    robot = get_robot(result.config.model)

    # Fig. 3a, b: perturbed trajectories
    shown = [lab for lab in ("reference", highlighted_erm(result)) if lab in result.replays]
    if shown:
        paths.append(_trajectories_figure(result, shown, out, plt, cmap))
    # Fig. 3c: final error against sigma
    if erm:
        paths.append(_error_figure(result, erm, robot.study.sigma_label, out, plt))
    # Fig. 2: planned control and friction force across sigma
    curves = [lab for lab in ["reference"] + erm if lab in result.plans
              and result.plans[lab].u is not None]
    if curves:
        paths.append(_control_figure(result, curves, out, plt, cmap))
    # Fig. 4 / 5: clearance
    clearance = robot.study.clearance
    if clearance is not None and curves:
        paths.append(_clearance_figure(result, robot, curves, out, plt, cmap))
    # Fig. 6 (--closed-loop): open vs closed loop per plan
    if getattr(result, "closed_loop", None):
        paths.append(_closed_loop_figure(result, out, plt))
    return paths


def _trajectories_figure(result, shown: list, out: Path, plt, cmap) -> Path:
    """Fig. 3a, b: the replays' x under the perturbations, the plan dashed."""
    fig, axes = plt.subplots(1, len(shown), figsize=(5.5 * len(shown), 4), sharey=True,
                             squeeze=False)
    for ax, label in zip(axes[0], shown):
        plan = result.plans[label]
        xi = _x_index(plan)
        reps = result.replays[label]
        values = [_perturbation_value(r.terrain, result) for r in reps]
        lo, hi = (min(values), max(values)) if values else (0, 1)
        for r, val in zip(reps, values):
            c = cmap(0.5 if hi == lo else (val - lo) / (hi - lo))
            ax.plot(r.time, r.q[:, xi], color=c, lw=1.2)
        ax.plot(plan.time, plan.q[:, xi], "k--", lw=1.5, label="planned")
        goal = plan.request.goal_state[xi]
        ax.axhline(goal, color="0.5", lw=0.8, ls=":")
        ax.set_title(f"{label} controls" + (f" ({_perturbation_name(result)} "
                                            f"{lo:.3g} to {hi:.3g})" if values else ""))
        ax.set_xlabel("time (s)")
        ax.legend(loc="upper left")
    axes[0][0].set_ylabel(f"{plan.coordinate_names[xi] if plan.coordinate_names else 'x'} (m)")
    fig.tight_layout()
    return _save(fig, out / "fig3ab_trajectories.png", plt)


def _error_figure(result, erm: list[str], param: str, out: Path, plt) -> Path:
    """Fig. 3c: the final error against sigma (mean and range), reference and worst case
    as bands."""
    sigma_of = {r["label"]: r["sigma"] for r in result.table}
    rows = {r["label"]: r for r in result.table}
    fig, ax = plt.subplots(figsize=(6, 4))
    s = np.array([sigma_of[lab] for lab in erm])
    mean = np.array([rows[lab]["final_error_mean"] for lab in erm])
    low = np.array([rows[lab]["final_error_min"] for lab in erm])
    high = np.array([rows[lab]["final_error_max"] for lab in erm])
    ax.errorbar(s, mean, yerr=[mean - low, high - mean], fmt="o-", capsize=4, color="C0",
                label="ERM: mean, range")
    for label, color in (("reference", "C1"), ("worst-case", "C3")):
        if label in rows and math.isfinite(rows[label]["final_error_mean"]):
            r = rows[label]
            ax.axhline(r["final_error_mean"], color=color, lw=1.2, label=f"{label}: mean")
            ax.axhspan(r["final_error_min"], r["final_error_max"], color=color, alpha=0.12,
                       label=f"{label}: range")
    ax.set_xscale("log")
    ax.set_xlabel(param)
    ax.set_ylabel("final position error (m)")
    ax.axhline(0.0, color="0.3", lw=0.6)
    ax.legend(fontsize=8)
    ax.set_title(f"{result.config.model}: final error over {len(result.terrains)} terrains")
    fig.tight_layout()
    return _save(fig, out / "fig3c_error_vs_sigma.png", plt)


def _control_figure(result, curves: list[str], out: Path, plt, cmap) -> Path:
    """Fig. 2: the planned control and friction force of each plan."""
    fig, axes = plt.subplots(1, 2, figsize=(11, 4))
    for i, label in enumerate(curves):
        plan = result.plans[label]
        color = "k" if label == "reference" else cmap(i / max(1, len(curves) - 1))
        t = plan.time[1:]
        # u_k is held on [t_k, t_k+1): a step plot; the forces pair with knot k+1
        axes[0].step(plan.time[:-1], plan.u[:, 0], where="post", color=color, lw=1.2,
                     label=label)
        ft = _forces(plan, "lambda_tangent_pos")
        fn = _forces(plan, "lambda_tangent_neg")
        if ft is not None and fn is not None:
            axes[1].plot(t, (ft - fn).sum(axis=1), color=color, lw=1.2, label=label)
    axes[0].set_ylabel(f"planned {result.plans[curves[0]].control_names[0]}"
                       if result.plans[curves[0]].control_names else "control")
    axes[1].set_ylabel("planned friction force (N)")
    for ax in axes:
        ax.set_xlabel("time (s)")
    axes[1].legend(fontsize=7)
    fig.tight_layout()
    return _save(fig, out / "fig2_control_friction.png", plt)


def _clearance_figure(result, robot, curves: list[str], out: Path, plt, cmap) -> Path:
    """Fig. 4 / 5: each plan's contact distance (and the robot's coordinate panels)."""
    clearance = robot.study.clearance
    model = robot.model()
    panels = clearance.coordinate_panels
    fig, axes = plt.subplots(1, 1 + len(panels), figsize=(5.5 * (1 + len(panels))
                                                           if panels else 6, 4),
                             squeeze=False)
    for i, label in enumerate(curves):
        plan = result.plans[label]
        color = "k" if label == "reference" else cmap(i / max(1, len(curves) - 1))
        height = float(plan.request.height_mean)
        phi = np.array([np.asarray(model.phi(q, height)).ravel() for q in plan.q])
        axes[0][0].plot(plan.time, phi.min(axis=1), color=color, lw=1.2, label=label)
        for ax, (index, _) in zip(axes[0][1:], panels):
            ax.plot(plan.time, plan.q[:, index], color=color, lw=1.2, label=label)
    axes[0][0].set_ylabel(clearance.ylabel)
    for ax, (_, ylabel) in zip(axes[0][1:], panels):
        ax.set_ylabel(ylabel)
    for ax in axes[0]:
        ax.set_xlabel("time (s)")
        ax.legend(fontsize=7)
    fig.tight_layout()
    return _save(fig, out / clearance.file, plt)


def _closed_loop_figure(result, out: Path, plt) -> Path:
    """Mean |final error| and mean control effort per plan, open vs closed loop, plus
    the x trajectories of the reference and the highlighted ERM plan under the TVLQR."""
    rows = [r for r in result.table if "closed_final_error_abs_mean" in r]
    labels = [r["label"] for r in rows]
    x = np.arange(len(labels))
    fig, axes = plt.subplots(1, 3, figsize=(16, 4.2))
    for ax, key, ylabel in ((axes[0], "final_error_abs_mean", "mean |final error| (m)"),
                            (axes[1], "control_effort_mean", "mean control effort sum dt u^2")):
        for j, loop in enumerate(("open", "closed")):
            ax.bar(x + (j - 0.5) * 0.4, [r[f"{loop}_{key}"] for r in rows], 0.4,
                   label=f"{loop} loop", color=("C7", "C0")[j])
        ticks = []
        for label in labels:
            aborted = [sum(r is None or r.status == "aborted" for r in reps.get(label, []))
                       for reps in (result.replays, result.closed_loop)]
            ticks.append(label + (f"\n(aborted: {aborted[0]} open, {aborted[1]} closed)"
                                  if any(aborted) else ""))
        ax.set_xticks(x, ticks, rotation=40, ha="right", fontsize=7)
        ax.set_ylabel(ylabel)
        ax.set_yscale("log")
        ax.legend(fontsize=8)
    shown = [lab for lab in ("reference", highlighted_erm(result)) if lab in result.closed_loop]
    for label, color in zip(shown, ("C1", "C0")):
        plan = result.plans[label]
        xi = _x_index(plan)
        for i, r in enumerate(result.closed_loop[label]):
            if r is not None:
                axes[2].plot(r.time, r.q[:, xi], color=color, lw=0.9, alpha=0.7,
                             label=f"{label} (TVLQR)" if i == 0 else None)
        axes[2].plot(plan.time, plan.q[:, xi], "--", color=color, lw=1.2)
    axes[2].set_xlabel("time (s)")
    axes[2].set_ylabel("x (m), dashed: planned")
    axes[0].set_title("over the replays that finished", fontsize=8)
    axes[2].legend(fontsize=7)
    fig.suptitle(f"{result.config.model}: closed loop (TVLQR) vs open loop over "
                 f"{len(result.terrains)} terrains")
    fig.tight_layout()
    return _save(fig, out / "fig6_closed_loop.png", plt)


def _perturbation_name(result) -> str:
    frictions = {t.friction for t in result.terrains}
    return "mu" if len(frictions) > 1 else "height"


def _perturbation_value(terrain, result) -> float:
    return terrain.friction if _perturbation_name(result) == "mu" else terrain.height


def _save(fig, path: Path, plt) -> Path:
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
