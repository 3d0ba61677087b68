"""The "true" terrain of an open-loop replay, owned by the simulator.

The planner only ever sees a *distribution* of the terrain (a friction mean and
standard deviation, a height mean and standard deviation); the simulator replays a
plan on one concrete :class:`Terrain`: flat ground at ``height`` with friction
coefficient ``friction``. Sets of terrains come from lists (a friction sweep like
the paper's ``linspace(0.3, 0.7, 10)``, height offsets), from samples of the plan's
distributions with a seed, or from both (:func:`terrain_set`).
"""

from __future__ import annotations

import itertools
from dataclasses import asdict, dataclass
from collections.abc import Iterable, Sequence

import numpy as np

from ..optimization.distributions import GAUSSIAN, Distribution, get_distribution
from ..terrain_profile import TerrainProfile


def _law(distribution: Distribution | str | None, default: Distribution) -> Distribution:
    """A Distribution from an object or a registered name (None: ``default``)."""
    if distribution is None:
        return default
    return get_distribution(distribution) if isinstance(distribution, str) else distribution


@dataclass(frozen=True)
class Terrain:
    """Flat terrain: Coulomb friction coefficient and surface height (m); or, with a
    ``profile``, the concrete profile (its ``height_mean`` and ``friction_mean`` per
    sample; sigmas unused) that the contacts see at their x, and then ``friction`` and
    ``height`` only label the terrain (its mean friction and height over the samples).

    ``height`` is the absolute height of the surface in the world frame; the
    paper's nominal terrain is at 0, so it is also the offset from nominal.
    """

    friction: float = 0.5
    height: float = 0.0
    profile: TerrainProfile | None = None

    def __post_init__(self):
        if not np.isfinite(self.friction) or self.friction < 0.0:
            raise ValueError(f"terrain: friction must be finite and >= 0, got {self.friction}")
        if not np.isfinite(self.height):
            raise ValueError(f"terrain: height must be finite, got {self.height}")
        object.__setattr__(self, "friction", float(self.friction))
        object.__setattr__(self, "height", float(self.height))

    def to_dict(self) -> dict:
        out = asdict(self)
        if self.profile is None:
            del out["profile"]          # flat terrain: today's form
        else:
            out["profile"] = self.profile.to_dict()
        return out

    @classmethod
    def from_dict(cls, data: dict) -> Terrain:
        return cls(friction=float(data["friction"]), height=float(data.get("height", 0.0)),
                   profile=TerrainProfile.from_dict(data.get("profile")))

    @classmethod
    def from_profile(cls, profile: TerrainProfile) -> Terrain:
        """The terrain of a concrete profile, labelled by its mean friction and height."""
        return cls(friction=float(np.mean(profile.friction_mean)),
                   height=float(np.mean(profile.height_mean)), profile=profile)

    def label(self) -> str:
        if self.profile is not None:
            return f"profile({self.profile.samples}) mu~{self.friction:.4g} h~{self.height:+.4g}"
        return f"mu={self.friction:.4g} h={self.height:+.4g}"


def nominal_terrain(request) -> Terrain:
    """The terrain a plan was made for: the mean friction and mean height of its request
    (its terrain profile's means, when it has one)."""
    profile = TerrainProfile.from_dict(getattr(request, "terrain_profile", None))
    if profile is not None:
        return Terrain.from_profile(profile.concrete())
    return Terrain(friction=float(request.friction_mean), height=float(request.height_mean))


def profile_terrains(profile: TerrainProfile, count: int, seed: int = 0,
                     distribution: Distribution = GAUSSIAN, *,
                     height_distribution: Distribution | str | None = None,
                     friction_distribution: Distribution | str | None = None) -> list[Terrain]:
    """``count`` terrains sampled from ``profile`` (:meth:`TerrainProfile.sample`:
    height and friction per sample from ``distribution``, or each from its own law,
    correlated along x)."""
    return [Terrain.from_profile(p) for p in profile.sample(
        count, seed, distribution, height_distribution=height_distribution,
        friction_distribution=friction_distribution)]


def parse_values(text: str | Sequence[float] | None) -> list[float] | None:
    """``"a:b:n"`` -> ``linspace(a, b, n)``; ``"a,b,c"`` -> that list; a sequence -> floats."""
    if text is None:
        return None
    if not isinstance(text, str):
        return [float(x) for x in text]
    text = text.strip()
    if not text:
        return None
    if ":" in text:
        parts = text.split(":")
        if len(parts) != 3:
            raise ValueError(f"expected START:STOP:COUNT, got {text!r}")
        start, stop = float(parts[0]), float(parts[1])
        count = int(parts[2])
        if count < 1:
            raise ValueError(f"COUNT must be >= 1, got {count}")
        return np.linspace(start, stop, count).tolist()
    return [float(x) for x in text.split(",") if x.strip()]


def sample_terrains(count: int, seed: int, friction_mean: float, friction_sigma: float = 0.0,
                    height_mean: float = 0.0, height_sigma: float = 0.0,
                    distribution: Distribution | str = GAUSSIAN,
                    friction_distribution: Distribution | str | None = None,
                    height_distribution: Distribution | str | None = None) -> list[Terrain]:
    """``count`` terrains with friction and height drawn from ``distribution`` (the law the
    planner's ERM assumed; Gaussian by default) with these means and standard deviations;
    ``friction_distribution`` / ``height_distribution`` (objects or registered names, as
    a request's fields of those names) choose the law of one quantity.

    Frictions are drawn first, then heights, from ``numpy.random.default_rng(seed)``,
    so a seed fixes the whole set. A negative friction draw (possible for a large
    sigma) is clipped to 0: a negative Coulomb coefficient has no meaning.
    """
    if count < 0:
        raise ValueError(f"samples: must be >= 0, got {count}")
    rng = np.random.default_rng(seed)
    law = _law(distribution, GAUSSIAN)
    mus = _law(friction_distribution, law).sample(rng, friction_mean, friction_sigma, count)
    heights = _law(height_distribution, law).sample(rng, height_mean, height_sigma, count)
    return [Terrain(max(0.0, float(m)), float(h)) for m, h in zip(mus, heights)]


def terrain_set(nominal: Terrain, frictions: Iterable[float] | None = None,
                height_offsets: Iterable[float] | None = None, samples: int = 0,
                seed: int = 0, friction_sigma: float = 0.0,
                height_sigma: float = 0.0,
                friction_distribution: Distribution | str | None = None,
                height_distribution: Distribution | str | None = None) -> list[Terrain]:
    """The terrains of a replay set, from lists, samples, or both.

    * Lists: every combination of ``frictions`` and ``height_offsets`` (offsets are
      added to the nominal height); a quantity without a list keeps its nominal value.
    * ``samples = N``: each quantity *without* a list is drawn N times from its
      distribution (``friction_distribution``, ``height_distribution``: Gaussian unless
      given) with the nominal mean and that sigma (seeded), for every combination of
      the listed ones. With neither list, that is N samples of both.
    """
    if nominal.profile is not None:
        raise ValueError("terrain_set: the nominal terrain is a profile; use "
                         "profile_terrain_set")
    frictions = None if frictions is None else [float(m) for m in frictions]
    heights = None if height_offsets is None else [nominal.height + float(o)
                                                   for o in height_offsets]
    if samples and frictions is not None and heights is not None:
        raise ValueError("samples: both frictions and height offsets are listed, "
                         "nothing is left to sample")
    if not samples:
        return [Terrain(m, h) for m, h in itertools.product(
            frictions if frictions is not None else [nominal.friction],
            heights if heights is not None else [nominal.height])]
    draws = sample_terrains(samples, seed, nominal.friction,
                            friction_sigma if frictions is None else 0.0,
                            nominal.height, height_sigma if heights is None else 0.0,
                            friction_distribution=friction_distribution,
                            height_distribution=height_distribution)
    out = []
    for m, h in itertools.product(frictions if frictions is not None else [None],
                                  heights if heights is not None else [None]):
        for d in draws:
            out.append(Terrain(d.friction if m is None else m, d.height if h is None else h))
    return out


def profile_terrain_set(profile: TerrainProfile, frictions: Iterable[float] | None = None,
                        height_offsets: Iterable[float] | None = None, samples: int = 0,
                        seed: int = 0, distribution: Distribution = GAUSSIAN, *,
                        height_distribution: Distribution | str | None = None,
                        friction_distribution: Distribution | str | None = None
                        ) -> list[Terrain]:
    """The replay set of a plan made on a terrain ``profile``, as :func:`terrain_set` for
    flat terrain: every combination of the listed ``frictions`` (each replaces the
    friction profile by that constant) and ``height_offsets`` (each shifts the heights),
    applied to the mean profile, or, with ``samples = N``, to each of N whole profiles
    drawn from ``profile`` (:func:`profile_terrains`; a listed quantity replaces its
    draws). Both lists and samples: nothing is left to sample, an error."""
    if samples and frictions is not None and height_offsets is not None:
        raise ValueError("samples: both frictions and height offsets are listed, "
                         "nothing is left to sample")
    bases = [t.profile for t in profile_terrains(
        profile, samples, seed, distribution, height_distribution=height_distribution,
        friction_distribution=friction_distribution)] if samples else [profile.concrete()]
    out = []
    for m, h in itertools.product([None] if frictions is None else list(frictions),
                                  [None] if height_offsets is None else list(height_offsets)):
        for base in bases:
            assert base is not None
            p = base if h is None else base.shifted(float(h))
            if m is not None:
                p = p.concrete(friction=float(m))
            out.append(Terrain.from_profile(p))
    return out
