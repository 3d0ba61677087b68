"""A plan's treatment cost, term by term, recomputed from its JSON (Gaussian laws).

    .venv/bin/python bench/cost_terms.py PLAN.json

Rebuilds the NLP of the plan's last stage, evaluates its diagnostics at the returned
trajectory and prints the treatment cost beside its parts: the normal and friction
expected residuals (gaussian_erm of the returned arrays) and the sliding pairs'
penalty products rho a b, with the knot of the most negative product. This is how
the negative hopper cost was traced (docs/distributions.md).
"""

import sys

import numpy as np

from erm_planner.planner import Planner
from erm_planner.result import PlanResult
from erm_planner.optimization.transcription import build_transcription
from erm_planner.optimization.distributions.gaussian import gaussian_erm_numeric

r = PlanResult.from_json(sys.argv[1])
req = r.request
pl = Planner()
model = pl.model(req.model)
stage = pl._stages(req, True)[-1]
tr = build_transcription(model, req.knots, stage.handling, req.force_units)
p = Planner._parameters(tr, req, stage)
blocks = {"x": np.vstack([np.asarray(r.q).T, np.asarray(r.v).T]),
          "u": np.asarray(r.u).T,
          "lambda_normal": np.asarray(r.lambda_normal).T,
          "lambda_tangent_pos": np.asarray(r.lambda_tangent_pos).T,
          "lambda_tangent_neg": np.asarray(r.lambda_tangent_neg).T,
          "gamma": np.asarray(r.gamma).T}
w = tr.variables.pack(blocks)
vals = tr.diagnostic_values(w, p)
print("stage", stage.label, "diag erm_cost", vals["erm_cost"], "running", vals["running_cost"],
      "reported erm_cost", r.erm_cost)
lam, phi = vals["b_normal"], vals["a_normal"]
s = req.distance_scale
normal = gaussian_erm_numeric(lam, s * phi, s * req.height_sigma)[0]
cone, gam = vals["a_friction"], vals["b_friction"]
friction = gaussian_erm_numeric(gam, cone, req.friction_sigma * lam)[0]
pen = {pair: req.penalty_ratio * vals[f"a_{pair}"] * vals[f"b_{pair}"]
       for pair in ("sliding_pos", "sliding_neg")}
print("normal ERM sum", normal.sum(), "min", normal.min())
print("friction ERM sum", friction.sum(), "min", friction.min())
for pair, v in pen.items():
    a, b = vals[f"a_{pair}"], vals[f"b_{pair}"]
    i = np.unravel_index(np.argmin(v), v.shape)
    print(pair, "penalty sum", v.sum(), "min", v.min(), "at", i, "a", a[i], "b", b[i],
          "min a", a.min(), "max b", b.max())
print("sum of parts", normal.sum() + friction.sum() + sum(v.sum() for v in pen.values()))
print("min phi", phi.min(), "max lambda_N", lam.max())
