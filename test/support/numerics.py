"""Numerical checks shared by the tests."""

from __future__ import annotations

import numpy as np


def assert_gradient_matches_central_differences(value_and_gradient, point, *, eps=1e-6,
                                                rel=1e-6):
    """``value_and_gradient(*point)`` returns (value, gradient); each gradient entry must
    match the central difference (f(p + eps e_i) - f(p - eps e_i)) / 2 eps to ``rel``
    relative (absolute below 1)."""
    point = np.asarray(point, dtype=float)
    _, grad = value_and_gradient(*point)
    for i in range(point.size):
        step = np.zeros(point.size)
        step[i] = eps
        fd = (float(value_and_gradient(*(point + step))[0])
              - float(value_and_gradient(*(point - step))[0])) / (2 * eps)
        assert abs(grad[i] - fd) <= rel * max(1.0, abs(fd)), (point, i, grad[i], fd)
