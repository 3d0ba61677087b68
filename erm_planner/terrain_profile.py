"""Terrain profiles along x: height and friction, each with a mean and a sigma per sample.

A :class:`TerrainProfile` is what an elevation-mapping pipeline gives a planar robot:
samples ``x_0 < x_1 < ... < x_{n-1}`` (m) with, at each, the mean and standard deviation
of the ground height (m) and of the Coulomb friction coefficient. Between samples the
values are interpolated, beyond the ends they are held constant. Two interpolations:

* ``linear``: piecewise linear, the samples' values exactly; its slope jumps at every
  sample, so phi's gradient (the contact normal) is discontinuous there;
* ``smooth`` (the default): the piecewise-linear profile convolved with a logistic
  kernel of width ``smoothing`` (m): C-infinity, within ``smoothing * ln 2`` of the
  linear one at a sample and exponentially close to it away from the samples, so a
  uniform slope stays a uniform slope. It is the default because IPOPT uses exact
  second derivatives: phi, the normal and mu(x) must be twice differentiable in q
  where a contact can be.

Both are one formula, ``v(x) = v_0 + sum_j s_j (r(x - x_j) - r(x - x_{j+1}))`` with
``s_j`` the slope of segment j and ``r`` the ramp ``max(s, 0)`` (linear) or the softplus
``w log(1 + exp(s / w))`` (smooth), evaluated by the same code in CasADi (planner,
simulator) and numpy (markers, tests) through :func:`interpolate`.

The contact geometry on a profile (:func:`contact_frames`), used by the transcription and
the simulator alike: at a contact point ``p = (p_x, p_z)`` the surface height is
``H(p_x)`` and its slope ``H'(p_x)``; the unit normal and tangent are

    n = (-H', 1) / sqrt(1 + H'^2),   t = (1, H') / sqrt(1 + H'^2),

and ``phi = n . (p - (p_x, H(p_x))) = (p_z - H(p_x)) / sqrt(1 + H'^2)``: the signed
distance of the point to the surface's tangent line at ``p_x`` (exact for a straight
segment; on a curved surface the distance to its local tangent). ``J_N = n^T dp/dq`` and
``J_T = t^T dp/dq``. ``mu``, ``sigma_mu`` and ``sigma_phi`` are the profile's values at
``p_x`` (the paper's configuration-dependent sigma_phi(q) of section IV-C).

Sampling (:meth:`TerrainProfile.sample`): whole profiles for replays, height and friction
per sample from a :class:`~erm_planner.optimization.distributions.Distribution`,
correlated along x with the squared-exponential covariance
``exp(-(x_i - x_j)^2 / (2 l^2))`` of the ``correlation_length`` l (0: independent).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Any

import casadi as ca
import numpy as np

INTERPOLATIONS = ("smooth", "linear")
DEFAULT_INTERPOLATION = "smooth"
# default smoothing width: this fraction of the smallest sample spacing, at most
# DEFAULT_SMOOTHING_MAX (m), so a sparse profile keeps its slopes (the softplus is within
# exp(-d / w) of the ramp at a distance d from a sample)
DEFAULT_SMOOTHING_FRACTION = 0.1
DEFAULT_SMOOTHING_MAX = 0.05
MAX_SAMPLES = 500
FIELDS = ("x", "height_mean", "height_sigma", "friction_mean", "friction_sigma")
MAX_ABS = 1e4          # |x| and |height| (m)
MAX_FRICTION = 10.0
MAX_SIGMA = 100.0


class TerrainProfileError(ValueError):
    """A profile field is missing, malformed or out of range; ``field`` names it
    (``terrain_profile.height_sigma``, ...)."""

    def __init__(self, field_name: str, message: str):
        super().__init__(f"{field_name}: {message}")
        self.field = field_name


def _array(value, name: str, where: str, n: int | None) -> np.ndarray:
    """A 1-D float array of ``n`` values (a scalar is broadcast to ``n``)."""
    at = f"{where}.{name}"
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise TerrainProfileError(at, f"expected numbers, got {str(value)[:80]!r}") from None
    if arr.ndim == 0:
        if n is None:
            raise TerrainProfileError(at, "expected a list of numbers")
        arr = np.full(n, float(arr))
    if arr.ndim != 1:
        raise TerrainProfileError(at, f"expected a flat list, got shape {arr.shape}")
    if n is not None and arr.size != n:
        raise TerrainProfileError(at, f"expected {n} values (one per sample of x), "
                                      f"got {arr.size}")
    bad = np.flatnonzero(~np.isfinite(arr))
    if bad.size:
        raise TerrainProfileError(at, f"must be finite, got {arr[bad[0]]} at index {bad[0]}")
    return arr


def _checked_field(value, name: str, where: str, n: int) -> np.ndarray:
    """The per-sample field ``name`` (one of FIELDS[1:]) as an array, its range checked."""
    arr = _array(value, name, where, n)
    if name.endswith("sigma") and np.any(arr < 0):
        i = int(np.flatnonzero(arr < 0)[0])
        raise TerrainProfileError(f"{where}.{name}",
                                  f"must be >= 0, got {arr[i]} at index {i}")
    if name.endswith("sigma") and np.any(arr > MAX_SIGMA):
        raise TerrainProfileError(f"{where}.{name}", f"must be <= {MAX_SIGMA:g}")
    if name == "friction_mean" and np.any(arr <= 0):
        i = int(np.flatnonzero(arr <= 0)[0])
        raise TerrainProfileError(f"{where}.{name}",
                                  f"must be > 0, got {arr[i]} at index {i}")
    if name == "friction_mean" and np.any(arr > MAX_FRICTION):
        raise TerrainProfileError(f"{where}.{name}", f"must be <= {MAX_FRICTION:g}")
    if name == "height_mean" and np.any(np.abs(arr) > MAX_ABS):
        raise TerrainProfileError(f"{where}.{name}",
                                  f"values must be within +-{MAX_ABS:g} m")
    return arr


def _length(value, name: str, where: str) -> float:
    """A length field (``smoothing``, ``correlation_length``): a finite number >= 0."""
    try:
        value = float(value)
    except (TypeError, ValueError):
        raise TerrainProfileError(f"{where}.{name}",
                                  f"expected a number, got {value!r}") from None
    if not (math.isfinite(value) and value >= 0):
        raise TerrainProfileError(f"{where}.{name}",
                                  f"must be finite and >= 0, got {value}")
    return value


@dataclass(frozen=True)
class TerrainProfile:
    """Height and friction along x with a mean and a standard deviation per sample.

    ``smoothing`` (m): the smooth interpolation's width (0: the default, a tenth of the
    smallest sample spacing, at most 5 cm); ``correlation_length`` (m): of the sampled profiles (0:
    samples independent, see :meth:`sample`). Fields are tuples; build one with
    :meth:`from_dict` (lists or scalars broadcast per sample), which validates.
    """

    x: tuple[float, ...]
    height_mean: tuple[float, ...]
    height_sigma: tuple[float, ...]
    friction_mean: tuple[float, ...]
    friction_sigma: tuple[float, ...]
    interpolation: str = DEFAULT_INTERPOLATION
    smoothing: float = 0.0
    correlation_length: float = 0.0
    where: str = field(default="terrain_profile", compare=False, repr=False)

    def __post_init__(self):
        where = self.where
        x = _array(self.x, "x", where, None)
        n = x.size
        if n < 1:
            raise TerrainProfileError(f"{where}.x", "expected at least one sample")
        if n > MAX_SAMPLES:
            raise TerrainProfileError(f"{where}.x", f"at most {MAX_SAMPLES} samples, got {n}")
        if n > 1 and not np.all(np.diff(x) > 0):
            i = int(np.flatnonzero(np.diff(x) <= 0)[0])
            raise TerrainProfileError(f"{where}.x", f"must be strictly increasing, got "
                                                    f"x[{i}] = {x[i]} >= x[{i + 1}] = {x[i + 1]}")
        if np.any(np.abs(x) > MAX_ABS):
            raise TerrainProfileError(f"{where}.x", f"values must be within +-{MAX_ABS:g} m")
        values = {"x": x}
        for name in FIELDS[1:]:
            values[name] = _checked_field(getattr(self, name), name, where, n)
        if self.interpolation not in INTERPOLATIONS:
            raise TerrainProfileError(f"{where}.interpolation",
                                      f"expected one of {list(INTERPOLATIONS)}, "
                                      f"got {self.interpolation!r}")
        for name in ("smoothing", "correlation_length"):
            object.__setattr__(self, name, _length(getattr(self, name), name, where))
        if self.smoothing == 0.0:
            spacing = float(np.min(np.diff(x))) if n > 1 else 1.0
            object.__setattr__(self, "smoothing", min(DEFAULT_SMOOTHING_FRACTION * spacing,
                                                      DEFAULT_SMOOTHING_MAX))
        for name, arr in values.items():
            object.__setattr__(self, name, tuple(float(v) for v in arr))

    # -- construction -------------------------------------------------------------------
    @classmethod
    def from_dict(cls, data: Any, where: str = "terrain_profile") -> TerrainProfile | None:
        """A profile from a mapping (YAML, JSON, a message's fields): ``x`` a list, the
        other four lists of the same length or scalars (broadcast). ``None`` or an empty
        ``x``: no profile (flat terrain), returns None. Unknown keys are errors."""
        if data is None:
            return None
        if isinstance(data, TerrainProfile):
            return data
        if not isinstance(data, dict):
            raise TerrainProfileError(where, f"expected a mapping, got {str(data)[:80]!r}")
        known = FIELDS + ("interpolation", "smoothing", "correlation_length")
        unknown = sorted(set(data) - set(known))
        if unknown:
            raise TerrainProfileError(where, f"unknown keys {unknown}; expected {list(known)}")
        x = data.get("x")
        if x is None or (hasattr(x, "__len__") and len(x) == 0):
            return None
        missing = [k for k in FIELDS[1:] if k not in data]
        if missing:
            raise TerrainProfileError(f"{where}.{missing[0]}", "missing")
        return cls(x=x, height_mean=data["height_mean"], height_sigma=data["height_sigma"],
                   friction_mean=data["friction_mean"], friction_sigma=data["friction_sigma"],
                   interpolation=str(data.get("interpolation") or DEFAULT_INTERPOLATION),
                   smoothing=data.get("smoothing") or 0.0,
                   correlation_length=data.get("correlation_length") or 0.0, where=where)

    def to_dict(self) -> dict:
        return {"x": list(self.x), "height_mean": list(self.height_mean),
                "height_sigma": list(self.height_sigma),
                "friction_mean": list(self.friction_mean),
                "friction_sigma": list(self.friction_sigma),
                "interpolation": self.interpolation, "smoothing": self.smoothing,
                "correlation_length": self.correlation_length}

    @property
    def samples(self) -> int:
        return len(self.x)

    @property
    def has_height_uncertainty(self) -> bool:
        return any(s > 0 for s in self.height_sigma)

    @property
    def has_friction_uncertainty(self) -> bool:
        return any(s > 0 for s in self.friction_sigma)

    def parameter_values(self) -> dict[str, Any]:
        """The NLP / simulator parameter values of this profile, by parameter name."""
        return {"profile_x": np.asarray(self.x),
                "profile_height_mean": np.asarray(self.height_mean),
                "profile_height_sigma": np.asarray(self.height_sigma),
                "profile_friction_mean": np.asarray(self.friction_mean),
                "profile_friction_sigma": np.asarray(self.friction_sigma),
                "profile_smoothing": self.smoothing}

    # -- evaluation ---------------------------------------------------------------------
    def evaluate(self, name: str, xq) -> np.ndarray:
        """The interpolated ``name`` (height_mean, height_sigma, friction_mean,
        friction_sigma) at the points ``xq`` (numpy)."""
        value, _ = interpolate(np.asarray(xq, dtype=float), np.asarray(self.x),
                               np.asarray(getattr(self, name)), self.interpolation,
                               self.smoothing)
        return np.asarray(value)

    def slope(self, xq) -> np.ndarray:
        """dH/dx of the mean height at ``xq``."""
        _, slope = interpolate(np.asarray(xq, dtype=float), np.asarray(self.x),
                               np.asarray(self.height_mean), self.interpolation,
                               self.smoothing)
        return np.asarray(slope)

    def distance(self, px, pz) -> np.ndarray:
        """phi of points (px, pz) to the mean surface's tangent line at px (numpy; the
        formula of :func:`contact_frames`)."""
        px = np.asarray(px, dtype=float)
        height, slope = interpolate(px, np.asarray(self.x), np.asarray(self.height_mean),
                                    self.interpolation, self.smoothing)
        return (np.asarray(pz, dtype=float) - height) / np.sqrt(1.0 + slope ** 2)

    # -- sampling -----------------------------------------------------------------------
    def correlation(self) -> np.ndarray:
        """The samples' correlation matrix ``exp(-(x_i - x_j)^2 / (2 l^2))`` (identity
        for l = 0)."""
        x = np.asarray(self.x)
        if self.correlation_length == 0.0:
            return np.eye(x.size)
        d = x[:, None] - x[None, :]
        return np.exp(-0.5 * (d / self.correlation_length) ** 2)

    def sample(self, count: int, seed: int = 0, distribution=None, *,
               height_distribution=None, friction_distribution=None) -> list[TerrainProfile]:
        """``count`` concrete profiles (sigmas zero) drawn from this one.

        Per quantity (height, then friction, from ``numpy.random.default_rng(seed)``):
        standardized draws ``xi`` from ``distribution`` (mean 0, sigma 1; default
        Gaussian), correlated along x as ``L xi`` with ``L L^T`` the correlation matrix,
        then ``mean_j + sigma_j (L xi)_j``. For the Gaussian that is exactly a Gaussian
        process with these means, sigmas and correlation; for another law the marginals
        are exact when l = 0 (L = I) and a linear mix of its draws otherwise. Frictions
        are clipped at 0 (a negative Coulomb coefficient has no meaning).
        ``height_distribution`` / ``friction_distribution`` (a Distribution or a registered
        name) give one quantity another law than ``distribution``.
        """
        from .optimization.distributions import GAUSSIAN, get_distribution

        def law(value):
            if value is None:
                return distribution or GAUSSIAN
            return get_distribution(value) if isinstance(value, str) else value
        laws = {"height": law(height_distribution), "friction": law(friction_distribution)}
        if count < 0:
            raise ValueError(f"samples: must be >= 0, got {count}")
        rng = np.random.default_rng(seed)
        n = self.samples
        C = self.correlation()
        L = np.linalg.cholesky(C + 1e-10 * np.eye(n))
        out = []
        draws = {}
        for name in ("height", "friction"):
            xi = np.asarray(laws[name].sample(rng, 0.0, 1.0, count * n)).reshape(count, n)
            draws[name] = xi @ L.T
        for i in range(count):
            height = np.asarray(self.height_mean) + np.asarray(self.height_sigma) * \
                draws["height"][i]
            friction = np.maximum(0.0, np.asarray(self.friction_mean)
                                  + np.asarray(self.friction_sigma) * draws["friction"][i])
            out.append(self.concrete(height, np.maximum(friction, 1e-12)))
        return out

    def concrete(self, height=None, friction=None) -> TerrainProfile:
        """A profile with these heights and frictions (default: the means) and no
        uncertainty: one terrain a replay runs on."""
        n = self.samples
        return replace(self, height_mean=tuple(np.broadcast_to(
            self.height_mean if height is None else height, n).tolist()),
            friction_mean=tuple(np.broadcast_to(
                self.friction_mean if friction is None else friction, n).tolist()),
            height_sigma=(0.0,) * n, friction_sigma=(0.0,) * n)

    def shifted(self, height_offset: float) -> TerrainProfile:
        return replace(self, height_mean=tuple(h + float(height_offset)
                                               for h in self.height_mean))


def _ramp(s, interpolation: str, width, lib):
    """max(s, 0) (linear) or the softplus w log(1 + exp(s / w)) (smooth), and its
    derivative; written so that neither overflows."""
    if interpolation == "linear":
        return lib.fmax(s, 0.0), 0.5 * (1.0 + lib.sign(s))
    e = lib.exp(-lib.fabs(s) / width)
    value = lib.fmax(s, 0.0) + width * lib.log1p(e)
    # sigmoid(s / w) in the same stable form
    derivative = lib.if_else(s >= 0, 1.0 / (1.0 + e), e / (1.0 + e))
    return value, derivative


class _Numpy:
    """numpy under casadi's names (fmax, sign, exp, fabs, log1p, if_else), so _ramp serves
    both: the casadi module itself is the symbolic one."""

    fmax = staticmethod(np.maximum)
    sign = staticmethod(np.sign)
    exp = staticmethod(np.exp)
    fabs = staticmethod(np.abs)
    log1p = staticmethod(np.log1p)

    @staticmethod
    def if_else(c, a, b):
        return np.where(c, a, b)


def interpolate(xq, xs, values, interpolation: str = DEFAULT_INTERPOLATION, smoothing=0.1):
    """(value, d value / dx) of the profile ``values`` at samples ``xs``, at ``xq``.

    numpy arrays (``xq`` any shape) or CasADi expressions (``xq`` a scalar or a column,
    ``xs`` and ``values`` columns or lists of expressions of the same length: the
    samples may be NLP parameters). Constant beyond the ends.
    """
    symbolic = any(isinstance(a, (ca.SX, ca.MX, ca.DM)) for a in (xq, xs, values))
    lib: Any = ca if symbolic else _Numpy
    n = int(xs.shape[0]) if hasattr(xs, "shape") else len(xs)
    value = values[0] + 0.0 * xq
    slope = 0.0 * xq
    for j in range(n - 1):
        s_j = (values[j + 1] - values[j]) / (xs[j + 1] - xs[j])
        r0, d0 = _ramp(xq - xs[j], interpolation, smoothing, lib)
        r1, d1 = _ramp(xq - xs[j + 1], interpolation, smoothing, lib)
        value = value + s_j * (r0 - r1)
        slope = slope + s_j * (d0 - d1)
    return value, slope


@dataclass
class ContactFrames:
    """Per contact (columns over contacts, CasADi): the signed distance ``phi`` to the
    local surface, ``J_N`` and ``J_T`` (nc x nq: the contact-position Jacobian projected
    on the normal and tangent), and the profile's ``friction_mean``, ``friction_sigma``,
    ``height_sigma`` at the contact's x."""

    phi: Any
    normal_jacobian: Any
    tangent_jacobian: Any
    friction_mean: Any
    friction_sigma: Any
    height_sigma: Any


def contact_frames(model, q, profile: dict, interpolation: str) -> ContactFrames:
    """The contact geometry of ``model`` at ``q`` on a profile (see the module doc).

    ``profile``: ``profile_x``, ``profile_height_mean``, ``profile_height_sigma``,
    ``profile_friction_mean``, ``profile_friction_sigma`` (columns of n samples) and
    ``profile_smoothing`` (CasADi expressions, e.g. NLP parameters)."""
    P = model.contact_positions(q)                     # 2 x nc
    Jx, Jz = model.tangent_jacobian(q), model.normal_jacobian(q)   # d p_x / dq, d p_z / dq
    xs, w = profile["profile_x"], profile["profile_smoothing"]
    phis, JN_rows, JT_rows, mus, smus, sphis = [], [], [], [], [], []
    for i in range(model.nc):
        px, pz = P[0, i], P[1, i]
        height, slope = interpolate(px, xs, profile["profile_height_mean"], interpolation, w)
        norm = ca.sqrt(1.0 + slope ** 2)
        n_x, n_z = -slope / norm, 1.0 / norm
        t_x, t_z = 1.0 / norm, slope / norm
        phis.append((pz - height) / norm)
        JN_rows.append(n_x * Jx[i, :] + n_z * Jz[i, :])
        JT_rows.append(t_x * Jx[i, :] + t_z * Jz[i, :])
        mus.append(interpolate(px, xs, profile["profile_friction_mean"], interpolation, w)[0])
        smus.append(interpolate(px, xs, profile["profile_friction_sigma"], interpolation,
                                w)[0])
        sphis.append(interpolate(px, xs, profile["profile_height_sigma"], interpolation,
                                 w)[0])
    return ContactFrames(ca.vertcat(*phis), ca.vertcat(*JN_rows), ca.vertcat(*JT_rows),
                         ca.vertcat(*mus), ca.vertcat(*smus), ca.vertcat(*sphis))


def as_profile(value, where: str = "terrain_profile") -> TerrainProfile | None:
    """A TerrainProfile from a profile, its dict, or None / empty (None)."""
    return value if isinstance(value, TerrainProfile) else TerrainProfile.from_dict(value, where)
