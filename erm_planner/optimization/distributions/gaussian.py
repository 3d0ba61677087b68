"""The Gaussian expected residual of the min-function (paper eq. 6).

For a scalar decision variable ``z`` and an uncertain complementarity function
``F ~ N(mu_F, sigma_F^2)`` (``sigma_F`` a standard deviation),

    E[min(z, F)^2] = z^2 - sigma_F^2 (z + mu_F) p(z) + (sigma_F^2 + mu_F^2 - z^2) P(z)

with ``p`` and ``P`` the normal pdf and cdf of F evaluated at ``z``. We evaluate
the algebraically identical form

    z^2 (1 - Phi(x)) + (mu_F^2 + sigma_F^2) Phi(x) - sigma_F (z + mu_F) varphi(x),
    x = (z - mu_F) / sigma_F,

where ``varphi``/``Phi`` are the standard normal pdf/cdf: it has no 1/sigma
factor outside the exponent, so it stays finite as sigma -> 0 (where it tends to
``min(z, mu_F)^2``, the paper's Remark 1) and for sigma up to 1e6. A floor
``SIGMA_FLOOR`` keeps x finite when sigma_F is exactly zero, as happens for the
friction ERM whenever lambda_N = 0 (sigma_F = sigma_mu * lambda_N).
"""

from __future__ import annotations

import math
from statistics import NormalDist

import casadi as ca

from . import Distribution, gauss_newton_weights, get_distribution, register

SIGMA_FLOOR = 1e-12
_SQRT2 = math.sqrt(2.0)
_INV_SQRT_2PI = 1.0 / math.sqrt(2.0 * math.pi)


def _smooth_sigma(sigma):
    # sqrt(sigma^2 + floor^2) is smooth at sigma = 0 and equal to |sigma| beyond the floor.
    return ca.sqrt(sigma ** 2 + SIGMA_FLOOR ** 2)


def gaussian_erm(z, mu_F, sigma_F):
    """E[min(z, F)^2] for F ~ N(mu_F, sigma_F^2); CasADi symbolic or numeric inputs."""
    s = _smooth_sigma(sigma_F)
    x = (z - mu_F) / s
    cdf = 0.5 * (1.0 + ca.erf(x / _SQRT2))
    pdf = _INV_SQRT_2PI * ca.exp(-0.5 * x ** 2)
    return z ** 2 * (1.0 - cdf) + (mu_F ** 2 + s ** 2) * cdf - s * (z + mu_F) * pdf


def _probability(p: float) -> float:
    p = float(p)
    if not 0.0 < p < 1.0:
        raise ValueError(f"quantile: probability must be in (0, 1), got {p}")
    return p


def gaussian_erm_numeric(z, mu_F, sigma_F):
    """Vectorized numeric value and gradient (d/dz, d/dmu_F, d/dsigma_F) as numpy arrays
    (:meth:`Distribution.expected_residual_numeric`)."""
    return get_distribution("gaussian").expected_residual_numeric(z, mu_F, sigma_F)


class Gaussian(Distribution):
    """F ~ N(mean, sigma^2): the paper's distribution, eq. 6 in closed form."""

    name = "gaussian"

    def expected_residual(self, z, mean, sigma):
        return gaussian_erm(z, mean, sigma)

    def sample(self, rng, mean, sigma, size):
        return mean + sigma * rng.standard_normal(size)

    def quantile(self, probability):
        return NormalDist().inv_cdf(_probability(probability))

    def gauss_newton(self, z, mean, sigma):
        """r = min(z, F), F = m + s xi with xi ~ N(0, 1) and s the smoothed sigma:
        r = z where xi > x = (z - m) / s, else grad r = grad m + xi grad s. With
        E[1; xi < x] = Phi(x), E[xi; xi < x] = -varphi(x), E[xi^2; xi < x] = Phi(x) - x varphi(x):

            E[grad r grad r^T] = (1 - Phi) gz gz^T + Phi gm gm^T
                                 - varphi (gm gs^T + gs gm^T) + (Phi - x varphi) gs gs^T,

        a Gram matrix (positive semidefinite). Inputs (z, m, s), each a column over the
        contacts; W block-diagonal per contact."""
        n = z.shape[0]
        s = _smooth_sigma(sigma)
        if s.shape[0] != n:                 # one sigma for every contact
            s = ca.repmat(s, n, 1)
        x = (z - mean) / s
        cdf = 0.5 * (1.0 + ca.erf(x / _SQRT2))
        pdf = _INV_SQRT_2PI * ca.exp(-0.5 * x ** 2)
        return gauss_newton_weights(z, mean, s, cdf, -pdf, cdf - x * pdf)


register(Gaussian())
