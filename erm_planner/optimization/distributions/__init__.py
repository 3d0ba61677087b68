"""Distributions of an uncertain complementarity function, as objects.

A distribution answers the two questions the method asks of it:

* the planner's: the expected residual ``E[min(z, F)^2]`` of the min-function when
  ``F`` follows the distribution with location ``mean`` and standard deviation
  ``sigma`` (closed form, CasADi-symbolic, smooth in all three arguments; paper eq. 6
  for the Gaussian);
* the simulator's: samples of the uncertain quantity, so that replays perturb the
  terrain by the same law the planner assumed.

Adding a distribution is one file: a module in this package that defines a
:class:`Distribution` subclass and calls :func:`register` on an instance. Every module
here is imported by this package, so the new name is at once accepted wherever a
distribution is named (``get_distribution(name)``).
"""

from __future__ import annotations

import importlib
import pkgutil
from abc import ABC, abstractmethod

import casadi as ca
import numpy as np


class Distribution(ABC):
    """The law of an uncertain scalar with a location and a standard deviation."""

    name: str = ""

    @abstractmethod
    def expected_residual(self, z, mean, sigma):
        """E[min(z, F)^2] for F of this law with ``mean`` and standard deviation ``sigma``
        (CasADi symbolic or numeric inputs; tends to ``min(z, mean)^2`` as sigma -> 0)."""

    @abstractmethod
    def sample(self, rng: np.random.Generator, mean, sigma, size: int) -> np.ndarray:
        """``size`` draws of F with ``mean`` and standard deviation ``sigma`` from ``rng``."""

    def quantile(self, probability: float) -> float:
        """The standardized quantile ``q``: P(F <= mean + q sigma) = ``probability`` (in
        (0, 1)), the same for every mean and sigma (a location-scale law); the
        chance-constrained treatment's deterministic form of P(F >= 0) >= 1 - epsilon."""
        raise NotImplementedError(f"{self.name}: no quantile function")

    def expected_residual_numeric(self, z, mean, sigma):
        """:meth:`expected_residual` and its gradient (d/dz, d/dmean, d/dsigma), vectorized
        over numpy arrays (broadcast together): ``(value, grad)`` with ``grad`` of shape
        ``value.shape + (3,)``. The CasADi function is built once per distribution."""
        function = self.__dict__.get("_numeric")
        if function is None:
            z_, m_, s_ = ca.SX.sym("z"), ca.SX.sym("mean"), ca.SX.sym("sigma")
            value = self.expected_residual(z_, m_, s_)
            function = ca.Function(f"{self.name}_erm", [z_, m_, s_],
                                   [value, ca.gradient(value, ca.vertcat(z_, m_, s_))])
            self._numeric = function
        z, mean, sigma = np.broadcast_arrays(np.asarray(z, float), np.asarray(mean, float),
                                             np.asarray(sigma, float))
        value, grad = function.map(z.size)(z.ravel(), mean.ravel(), sigma.ravel())
        return (np.asarray(value).reshape(z.shape),
                np.asarray(grad).T.reshape(z.shape + (3,)))

    def gauss_newton(self, z, mean, sigma):
        """A Gauss-Newton model of the expected residual's curvature, ``(inputs, W)``:
        ``E[2 grad r grad r^T] = J^T W J`` with ``J`` the Jacobian of the column
        ``inputs`` (functions of z, mean, sigma); None: this law offers none (a
        Gauss-Newton Hessian then uses the exact second derivatives of its term)."""
        return None

    def __repr__(self) -> str:
        return f"{type(self).__name__}()"


def gauss_newton_weights(z, mean, s, below, first, second):
    """The Gauss-Newton model ``(inputs, W)`` of :meth:`Distribution.gauss_newton` for
    F = m + s xi (xi standardized), built from the law's truncated moments at
    x = (z - m) / s: ``below`` = P(xi < x), ``first`` = E[xi; xi < x], ``second`` =
    E[xi^2; xi < x] (columns over the contacts, like ``z``, ``mean`` and ``s``, the
    law's smoothed sigma). With r = min(z, F): r = z where xi > x, else grad r = grad m +
    xi grad s, so

        E[grad r grad r^T] = (1 - below) gz gz^T + below gm gm^T
                             + first (gm gs^T + gs gm^T) + second gs gs^T,

    a Gram matrix (positive semidefinite); W is twice it, block-diagonal per contact."""
    n = z.shape[0]
    W = ca.SX.zeros(3 * n, 3 * n)
    for i in range(n):
        iz, im, i_s = i, n + i, 2 * n + i
        W[iz, iz] = 2.0 * (1.0 - below[i])
        W[im, im] = 2.0 * below[i]
        W[im, i_s] = W[i_s, im] = 2.0 * first[i]
        W[i_s, i_s] = 2.0 * second[i]
    return ca.vertcat(z, mean, s), W


DISTRIBUTIONS: dict[str, Distribution] = {}


def register(distribution: Distribution) -> Distribution:
    if not distribution.name:
        raise ValueError(f"{distribution!r}: a distribution needs a name")
    DISTRIBUTIONS[distribution.name] = distribution
    return distribution


def get_distribution(name: str) -> Distribution:
    try:
        return DISTRIBUTIONS[name]
    except KeyError:
        raise ValueError(f"distribution: unknown distribution {name!r}; expected one of "
                         f"{sorted(DISTRIBUTIONS)}") from None


for _module in pkgutil.iter_modules(__path__):
    importlib.import_module(f"{__name__}.{_module.name}")

GAUSSIAN = get_distribution("gaussian")

__all__ = ["Distribution", "DISTRIBUTIONS", "GAUSSIAN", "get_distribution",
           "gauss_newton_weights", "register"]
