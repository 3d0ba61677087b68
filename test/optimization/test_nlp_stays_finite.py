"""Numerical robustness (NaN, extreme values, degenerate problems), through the transcription.

test/optimization/test_erm.py checks the ERM function's value and gradient on a grid; here the
whole NLP IPOPT sees is evaluated: objective, its gradient, the constraints, their
Jacobian and the Hessian of the Lagrangian (IPOPT runs with the exact Hessian) stay
finite for every ERM handling, at extreme decision variables (forces 0 ... 1e6,
states -1e6 ... 1e6) and at extreme parameters within and at the edges of what a
request may ask (sigma 0 ... MAX_SIGMA, friction mean 1e-9 ... MAX_FRICTION, height
+-MAX_HEIGHT, beta 0 ... 1e12, step 1e-6 ... MAX_DURATION).
(The ERM function's own grid is widened here too, to its second derivatives.)
The solve that produces NaN is covered in test/ros/test_worker_faults.py.
"""
import itertools

import casadi as ca
import numpy as np
import pytest

from erm_planner.optimization.distributions.gaussian import gaussian_erm
from erm_planner.optimization.treatments import get_contact_handling
from erm_planner.robots import get_robot
from erm_planner.optimization.transcription import build_transcription
from erm_planner.request import MAX_DURATION, MAX_FRICTION, MAX_HEIGHT, MAX_SIGMA
from support.figures import record_figures

KNOTS = 4
SIGMAS = [0.0, 1e-12, 1e-3, 1.0, MAX_SIGMA]
FRICTIONS = [1e-9, 0.5, MAX_FRICTION]
HEIGHTS = [-MAX_HEIGHT, 0.0, MAX_HEIGHT]
BETAS = [0.0, 1e6, 1e12]
STEPS = [1e-6, MAX_DURATION / (KNOTS - 1)]


def nlp_functions(model_name: str, handling_name: str):
    model = get_robot(model_name).build()
    tr = build_transcription(model, KNOTS, get_contact_handling(handling_name))
    w, p, f, g = tr.nlp["x"], tr.nlp["p"], tr.nlp["f"], tr.nlp["g"]
    lam_f = ca.SX.sym("lam_f")
    lam_g = ca.SX.sym("lam_g", g.shape[0])
    hess, _ = ca.hessian(lam_f * f + ca.dot(lam_g, g), w)
    fn = ca.Function("nlp", [w, p, lam_f, lam_g],
                     [f, ca.gradient(f, w), g, ca.jacobian(g, w), hess])
    return model, tr, fn


def extreme_points(tr, model, rng, count: int):
    """Decision vectors: zeros, ones, and random mixes of extreme magnitudes
    (non-negative where the NLP bounds them so)."""
    lbx, _ = tr.bounds(np.zeros(model.nx), np.zeros(model.nx))
    nonneg = np.isfinite(lbx) & (lbx == 0.0)
    magnitudes = np.array([0.0, 1e-12, 1e-6, 1.0, 1e3, 1e6])
    points = [np.zeros(tr.variables.size), np.ones(tr.variables.size)]
    for _ in range(count):
        w = rng.choice(magnitudes, tr.variables.size) * rng.choice([-1.0, 1.0],
                                                                    tr.variables.size)
        w[nonneg] = np.abs(w[nonneg])
        points.append(w)
    return np.array(points).T


@pytest.mark.parametrize("model_name,handling", [
    ("block", "erm-friction"), ("block", "erm-distance"), ("block", "erm-combined"),
    ("block", "erm-friction-penalty"), ("block", "erm-distance-nonpenetrating"),
    ("hopper", "erm-combined"),
    ("hopper", "erm-combined-penalty")])
@pytest.mark.heavy
def test_nlp_value_gradient_and_hessian_are_finite_at_extremes(model_name, handling):
    model, tr, fn = nlp_functions(model_name, handling)
    rng = np.random.default_rng(5)
    points = extreme_points(tr, model, rng, 6)
    combos = list(itertools.product(SIGMAS, SIGMAS, FRICTIONS, HEIGHTS, BETAS, STEPS))
    if model_name == "hopper":                  # the bigger model: a sample of the grid
        combos = [combos[i] for i in rng.choice(len(combos), 150, replace=False)]
    params, ws = [], []
    for fs, hs, mu, height, beta, h in combos:
        p = tr.parameters.pack(
            h=h, friction_mean=mu, friction_sigma=fs, height_mean=height, height_sigma=hs,
            erm_weight=beta, relaxation=0.0, distance_scale=1.0, penalty_ratio=0.1, standoff=1e-3,
            goal_state=np.zeros(model.nx), state_weights=np.ones(model.nx),
            control_weights=np.ones(model.nu), frictions=[])
        for j in range(points.shape[1]):
            params.append(p)
            ws.append(points[:, j])
    n = len(ws)
    ng = tr.lbg.size
    batched = fn.map(n, "serial")
    out = batched(np.array(ws).T, np.array(params).T, np.ones((1, n)), np.ones((ng, n)))
    names = ["objective", "gradient", "constraints", "jacobian", "hessian"]
    for name, value in zip(names, out):
        value = np.asarray(ca.DM(value)) if not isinstance(value, np.ndarray) else value
        bad = ~np.isfinite(np.asarray(value))
        assert not bad.any(), f"{handling}: {name} not finite at {int(bad.sum())} entries"
    record_figures("numerics", **{f"nlp_points_{model_name}_{handling}": n})


@pytest.mark.heavy
def test_erm_second_derivatives_are_finite_on_a_wide_grid():
    z, m, s = ca.SX.sym("z"), ca.SX.sym("m"), ca.SX.sym("s")
    value = gaussian_erm(z, m, s)
    args = ca.vertcat(z, m, s)
    hess, grad = ca.hessian(value, args)
    fn = ca.Function("erm", [z, m, s], [value, grad, hess])
    zs = np.array([-1e6, -1e3, -1.0, -1e-9, 0.0, 1e-12, 1e-6, 1.0, 1e3, 1e6])
    means = zs
    sigmas = np.concatenate([[0.0], np.logspace(-12, 8, 21)])
    Z, M, S = (a.ravel() for a in np.meshgrid(zs, means, sigmas, indexing="ij"))
    out = fn.map(Z.size)(Z, M, S)
    for name, part in zip(("value", "gradient", "hessian"), out):
        assert np.all(np.isfinite(np.asarray(part))), name
    record_figures("numerics", erm_grid_points=int(Z.size))
