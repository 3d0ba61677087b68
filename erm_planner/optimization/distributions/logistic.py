"""The logistic expected residual of the min-function (the authors' second distribution).

``F ~ Logistic(m, s)`` with the scale ``s = sigma sqrt(3) / pi``, so that ``sigma`` is
its standard deviation, as for the Gaussian (a request's sigma means the same spread
under either law; the logistic has heavier tails). With ``t = (z - m) / s`` and
``X = (F - m) / s`` standard logistic (cdf the sigmoid ``L``),

    E[min(z, F)^2] = z^2 - 2 z s log(1 + e^t) - 2 s^2 Li2(-e^t)

(the authors' ``ermCostLogistic``, with their sigma the scale), ``Li2`` the dilogarithm.
Written that way it overflows for large ``t`` and cancels its t^2 terms, so it is
evaluated in two branches that are the same analytic function, each with an argument
``u = e^{-|t|}`` in (0, 1]:

* ``t <= 0``: ``z^2 + 2 z s w - 2 s^2 Li2(-u)``, ``u = e^t``;
* ``t > 0``: ``m^2 + s^2 pi^2/3 + 2 z s w + 2 s^2 Li2(-u)``, ``u = e^{-t}`` (the first
  form through ``Li2(-e^t) = -pi^2/6 - t^2/2 - Li2(-e^{-t})``, ``E[F^2] = m^2 + s^2 pi^2/3``),

with ``w = -log(1 + u)``. In each branch no term exceeds the result by more than a
bounded factor (no catastrophic cancellation), every exponential has a non-positive
argument, and as sigma -> 0 the value tends to ``min(z, m)^2``. A floor on sigma (as
the Gaussian's) keeps ``t`` finite at sigma = 0.

CasADi has no dilogarithm. ``Li2(-u)`` for ``u`` in [0, 1] is the Bernoulli series in
``w = -log(1 + u)`` (``|w| <= log 2``):

    Li2(-u) = sum_{n>=0} B_n w^{n+1} / (n+1)!  =  w - w^2/4 + sum_{k>=1} B_2k w^{2k+1} / (2k+1)!

a polynomial in ``w`` (so smooth, with exact derivatives). Its terms are bounded by
``2 zeta(2k) |w|^{2k+1} / ((2k+1) (2 pi)^{2k})``; with the terms up to B_18 the
truncation error is below ``2.01 |w| (|w| / 2 pi)^20 / (21 (1 - (log 2 / 2 pi)^2))
<= 8e-21 |w|`` (``|w|`` <= log 2), far below double rounding: |Li2(-u)| >= |w| on this
range (the series' second term has the first's sign), so the relative error
is that of the floating-point evaluation (a few 1e-16), which the tests check against
an independent evaluation (the power series in ``-u``, summed in exact rationals).
"""

from __future__ import annotations

import math

import casadi as ca
import numpy as np

from . import Distribution, gauss_newton_weights, get_distribution, register
from .gaussian import _probability, _smooth_sigma

# standard deviation -> logistic scale: Var = s^2 pi^2 / 3
SCALE_PER_SIGMA = math.sqrt(3.0) / math.pi
_PI2_3 = math.pi ** 2 / 3.0
# Bernoulli numbers B_2 .. B_18 over (2k+1)!: the odd-power coefficients of the series
_BERNOULLI_EVEN = (1 / 6, -1 / 30, 1 / 42, -1 / 30, 5 / 66, -691 / 2730, 7 / 6,
                   -3617 / 510, 43867 / 798)
_ODD_COEFFICIENTS = tuple(b / math.factorial(2 * k + 1)
                          for k, b in enumerate(_BERNOULLI_EVEN, start=1))


def dilog_neg(u):
    """``Li2(-u)`` for ``u`` in [0, 1] (CasADi symbolic or numeric): the Bernoulli series
    in ``w = -log(1 + u)`` (see the module docstring for its error bound)."""
    w = -ca.log1p(u)
    w2 = w * w
    # Horner in w^2 for sum_k c_k w^{2k+1}
    acc = 0.0
    for c in reversed(_ODD_COEFFICIENTS):
        acc = acc * w2 + c
    return w - 0.25 * w2 + acc * w2 * w


def _branches(z, mean, sigma):
    """The logistic scale, t, and the clamped branch arguments (each exp argument <= 0);
    the clamps are if_else so that at t = 0 the selected (t <= 0) branch's gradient is
    the exact one."""
    s = SCALE_PER_SIGMA * _smooth_sigma(sigma)
    t = (z - mean) / s
    below = t <= 0
    t_neg = ca.if_else(below, t, 0.0)        # t where t <= 0, else 0
    t_pos = ca.if_else(below, 0.0, t)        # t where t > 0, else 0
    return s, t, below, t_neg, t_pos


def logistic_erm(z, mean, sigma):
    """E[min(z, F)^2] for F logistic with location ``mean`` and standard deviation
    ``sigma``; CasADi symbolic or numeric inputs."""
    s, _, below, t_neg, t_pos = _branches(z, mean, sigma)
    u_neg, u_pos = ca.exp(t_neg), ca.exp(-t_pos)
    w_neg, w_pos = -ca.log1p(u_neg), -ca.log1p(u_pos)
    lower = z ** 2 + 2.0 * z * s * w_neg - 2.0 * s ** 2 * dilog_neg(u_neg)
    upper = (mean ** 2 + _PI2_3 * s ** 2 + 2.0 * z * s * w_pos
             + 2.0 * s ** 2 * dilog_neg(u_pos))
    return ca.if_else(below, lower, upper)


def _truncated_moments(t_neg, t_pos, below):
    """E[1; X < t], E[X; X < t], E[X^2; X < t] for X standard logistic, each branch
    cancellation-free (the upper one through the symmetry X -> -X)."""
    u_neg, u_pos = ca.exp(t_neg), ca.exp(-t_pos)
    # t <= 0: L(t) = u/(1+u), E[X; X<t] = t L - log(1+u), E[X^2; X<t] = t^2 L - 2 t log(1+u)
    # - 2 Li2(-u); every term of the last one is >= 0
    cdf_neg = u_neg / (1.0 + u_neg)
    sp_neg = ca.log1p(u_neg)
    m1_neg = t_neg * cdf_neg - sp_neg
    m2_neg = t_neg ** 2 * cdf_neg - 2.0 * t_neg * sp_neg - 2.0 * dilog_neg(u_neg)
    # t > 0: the same at -t, reflected: 1 - L(-t), -E[X; X<-t] ... (E[X] = 0, E[X^2] = pi^2/3)
    tail = u_pos / (1.0 + u_pos)                       # L(-t)
    sp_pos = ca.log1p(u_pos)
    m1_pos = -(t_pos * tail + sp_pos)
    m2_pos = _PI2_3 - (t_pos ** 2 * tail + 2.0 * t_pos * sp_pos - 2.0 * dilog_neg(u_pos))
    return (ca.if_else(below, cdf_neg, 1.0 - tail), ca.if_else(below, m1_neg, m1_pos),
            ca.if_else(below, m2_neg, m2_pos))


def logistic_erm_numeric(z, mean, sigma):
    """Vectorized numeric value and gradient (d/dz, d/dmean, d/dsigma) as numpy arrays
    (:meth:`Distribution.expected_residual_numeric`)."""
    return get_distribution("logistic").expected_residual_numeric(z, mean, sigma)


class Logistic(Distribution):
    """F logistic with location ``mean`` and standard deviation ``sigma`` (scale
    ``sigma sqrt(3)/pi``): the authors' alternative to the Gaussian, with heavier tails."""

    name = "logistic"

    def expected_residual(self, z, mean, sigma):
        return logistic_erm(z, mean, sigma)

    def sample(self, rng, mean, sigma, size):
        return rng.logistic(mean, SCALE_PER_SIGMA * np.asarray(sigma, float), size)

    def quantile(self, probability):
        p = _probability(probability)
        return SCALE_PER_SIGMA * math.log(p / (1.0 - p))

    def gauss_newton(self, z, mean, sigma):
        """r = min(z, F), F = m + c sigma X (c = sqrt(3)/pi, X standard logistic): r = z
        where X > t, else grad r = grad m + c X grad sigma, so

            E[grad r grad r^T] = (1 - L) gz gz^T + L gm gm^T
                                 + c E[X; X<t] (gm gs^T + gs gm^T) + c^2 E[X^2; X<t] gs gs^T,

        a Gram matrix (positive semidefinite), like the Gaussian's. Inputs (z, m, sigma)
        (sigma smoothed), each a column over the contacts."""
        n = z.shape[0]
        sig = _smooth_sigma(sigma)
        if sig.shape[0] != n:
            sig = ca.repmat(sig, n, 1)
        _, _, below, t_neg, t_pos = _branches(z, mean, sig)
        cdf, m1, m2 = _truncated_moments(t_neg, t_pos, below)
        c = SCALE_PER_SIGMA              # xi = c Y, Y the standard (scale 1) logistic
        return gauss_newton_weights(z, mean, sig, cdf, c * m1, c * c * m2)


register(Logistic())
