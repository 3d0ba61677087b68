"""Contact treatments: how each complementarity pair enters the NLP.

Per contact and knot the transcription has four complementarity pairs
``0 <= a _|_ b >= 0`` (paper eqs. 1c-1e, with the tangential force split into the
+t and -t directions):

=============  ===================================  ==============
pair           a (a function of x, lambda)          b (a variable)
=============  ===================================  ==============
normal         phi(q) = z_contact(q) - height        lambda_N
sliding_pos    gamma + J_T v                         lambda_T+
sliding_neg    gamma - J_T v                         lambda_T-
friction       mu lambda_N - lambda_T+ - lambda_T-   gamma
=============  ===================================  ==============

``gamma`` is the sliding-speed slack. A :class:`Treatment` decides what one pair
becomes: enforced complementarity (``a >= 0``, ``b >= 0``, ``a * b <= s``), an expected
residual in the cost under a :mod:`distribution <..distributions>`, a robust
counterpart over a friction set, ... It may add variables of its own, constraints
(through :class:`KnotTerms.constrain`) and a cost term (weighted by beta). A
:class:`ContactHandling` is a named choice of treatment for each pair (``strict``,
``erm-friction``, ...), the thing a request names.

Adding a treatment is one file: a module in this package that defines the
:class:`Treatment` subclass and registers the handlings that use it with
:func:`register_handling`. Every module of the package is imported here, so the new
handling is at once a valid ``contact_handling`` of requests, scenarios and messages.
"""

from __future__ import annotations

import importlib
import pkgutil
from dataclasses import dataclass
from typing import Any
from collections.abc import Callable, Mapping

PAIR_NAMES = ("normal", "sliding_pos", "sliding_neg", "friction")
# Cost terms are summed per knot in this order (the friction pair's first): the order
# of the floating-point sums is part of the NLP, so it is fixed here, once.
COST_ORDER = ("friction", "sliding_neg", "sliding_pos", "normal")
# Variable blocks every transcription has; each is >= 0 and sized (contacts x intervals).
CONTACT_BLOCKS = ("lambda_normal", "lambda_tangent_pos", "lambda_tangent_neg", "gamma")


@dataclass
class PairTerms:
    """One complementarity pair at one knot: ``0 <= a _|_ b >= 0`` (vectors over contacts).

    ``uncertainty`` (None for the sliding pairs, which stay deterministic in the method)
    gives, when called, the mean and the standard deviation of ``a`` under the
    planner's terrain model, in the units the ERM term uses (the distance pair's
    ``distance_scale`` applied): the friction pair's
    ``(mu_bar lambda_N - e^T lambda_T, sigma_mu lambda_N)``, the normal pair's
    ``(s phi, s sigma_phi)``. It is a callable so that only treatments that need it
    build those expressions.
    """

    name: str
    a: Any
    b: Any
    uncertainty: Callable[[], tuple[Any, Any]] | None = None
    # the law of ``a`` under the terrain model (a Distribution; None: the pair has none
    # or the problem names none, and a treatment that needs one takes the Gaussian)
    distribution: Any = None


@dataclass
class Curvature:
    """A Gauss-Newton model of a cost term's curvature: ``J^T W J``, ``J`` the Jacobian of
    ``inputs`` (a column of expressions the term is a function of) with respect to the
    decision variables, ``W`` (``weights``, symmetric positive semidefinite) the
    term's second-order weight on them. An empty ``inputs`` gives the term no curvature."""

    inputs: Any
    weights: Any


@dataclass
class KnotTerms:
    """What a treatment may read and add at one knot.

    ``parameters``: the NLP parameters by name (see ``ParameterLayout``);
    ``variables``: this knot's column of every variable block (``lambda_normal``,
    ..., and the treatments' own blocks); ``constrain(expr, lower, upper, group,
    curvature=True)`` adds rows ``lower <= expr <= upper`` to the NLP under a constraint
    group name (groups carry multipliers across NLPs: give the same name to the same
    rows); ``curvature=False`` leaves the rows' second derivatives out of a Gauss-Newton
    Hessian (complementarity products, whose curvature is indefinite).
    """

    knot: int
    parameters: Mapping[str, Any]
    variables: Mapping[str, Any]
    constrain: Callable[..., None]
    n_frictions: int = 0


class Treatment:
    """How one complementarity pair enters the NLP; the base class enforces nothing.

    Class attributes describe the treatment to the transcription and the planner:

    * ``enforces``: the pair stays a (relaxed) complementarity condition, so a solution
      is checked against it;
    * ``starts_from_plan``: a stage with this treatment is warm-started from a
      converged plan (the planner gives it the warm-stage solver options);
    * ``needs_friction_set``: it reads the request's friction set (the NLP's
      ``frictions`` parameter, sized by the set);
    * ``variables``: names of extra variable blocks it adds (contacts x intervals, >= 0);
    * ``uses_distribution``: it reads the pair's distribution (``PairTerms.distribution``),
      so the distribution's name is part of the problem's shape;
    * ``penalizes_product``: the pair's product ``a * b`` is a cost term, so a negative
      product (both factors are >= 0 only up to IPOPT's bound relaxation) lowers the cost
      and is counted as a violation of the pair.
    """

    name = "none"
    uses_distribution = False
    enforces = False
    penalizes_product = False
    starts_from_plan = False
    needs_friction_set = False
    variables: tuple[str, ...] = ()

    def constraints(self, pair: PairTerms, knot: KnotTerms) -> None:
        """Add the pair's constraints at this knot (called pair by pair, in PAIR_NAMES order)."""

    def cost(self, pair: PairTerms, knot: KnotTerms) -> Any:
        """The pair's cost term at this knot (weighted by beta), or None; called in
        COST_ORDER after every pair's constraints. It may add constraints too."""
        return None

    def initial_values(self, a: Any, b: Any) -> dict[str, Any]:
        """Start values of this treatment's own variable blocks (contacts x intervals) for
        a start point that lacks them, from the pair's ``a`` and ``b`` there; {}: zeros."""
        return {}

    def curvature(self, pair: PairTerms, knot: KnotTerms) -> Curvature | None:
        """The cost term's curvature in a Gauss-Newton Hessian (called right after
        :meth:`cost`); None: its exact second derivatives."""
        return None

    def __repr__(self) -> str:
        return f"{type(self).__name__}()"


@dataclass(frozen=True)
class ContactHandling:
    """A named choice of treatment for each complementarity pair.

    ``methods``: the request methods it fits (reference, erm, worst-case).
    ``uncertain``: the request's sigma fields it reads (``friction_sigma``,
    ``height_sigma``); the ERM method picks, by default, the handling whose
    ``uncertain`` set equals the set of sigmas the request gives (> 0) among those with
    ``default_for_method`` and the request's ``formulation``. ``formulation``: how
    the pairs that stay deterministic are kept: ``complementarity`` (constraints
    ``a * b <= s``, the paper's) or ``penalty`` (the sliding pairs as an exact penalty,
    see penalty.py). ``structure``: handlings that build the same NLP (they differ only
    in parameters, e.g. the relaxation) share one name here, and so one built solver.
    """

    name: str
    treatments: Mapping[str, Treatment]
    methods: tuple[str, ...]
    description: str = ""
    uncertain: frozenset = frozenset()
    default_for_method: bool = True
    structure_name: str = ""
    formulation: str = "complementarity"
    # the complementarity handling a penalty handling's plans are polished on, when they
    # fall short of the strict conditions
    strict_counterpart: str = ""

    def __post_init__(self):
        unknown = set(self.treatments) - set(PAIR_NAMES)
        if unknown:
            raise ValueError(f"contact handling {self.name!r}: unknown pairs {sorted(unknown)}")

    def treatment(self, pair: str) -> Treatment:
        return self.treatments.get(pair) or _DEFAULT

    @property
    def structure(self) -> str:
        return self.structure_name or self.name

    def enforced_pairs(self) -> tuple[str, ...]:
        """Pairs kept as (relaxed) complementarity constraints."""
        return tuple(p for p in PAIR_NAMES if self.treatment(p).enforces)

    def penalized_pairs(self) -> tuple[str, ...]:
        """Pairs whose product ``a * b`` is in the cost (an exact penalty)."""
        return tuple(p for p in PAIR_NAMES if self.treatment(p).penalizes_product)

    def pairs_with(self, kind: type) -> tuple[str, ...]:
        return tuple(p for p in PAIR_NAMES if isinstance(self.treatment(p), kind))

    @property
    def starts_from_plan(self) -> bool:
        return any(self.treatment(p).starts_from_plan for p in PAIR_NAMES)

    def uses_distribution(self, pair: str) -> bool:
        """Whether the NLP depends on the distribution of ``pair``'s uncertain function."""
        return self.treatment(pair).uses_distribution

    @property
    def needs_friction_set(self) -> bool:
        return any(self.treatment(p).needs_friction_set for p in PAIR_NAMES)

    @property
    def extra_variables(self) -> tuple[str, ...]:
        out: list[str] = []
        for p in PAIR_NAMES:
            out += [v for v in self.treatment(p).variables if v not in out]
        return tuple(out)


CONTACT_HANDLINGS: dict[str, ContactHandling] = {}


def register_handling(handling: ContactHandling) -> ContactHandling:
    CONTACT_HANDLINGS[handling.name] = handling
    return handling


def get_contact_handling(name: str) -> ContactHandling:
    try:
        return CONTACT_HANDLINGS[name]
    except KeyError:
        raise ValueError(f"contact_handling: unknown handling {name!r}; expected one of "
                         f"{sorted(CONTACT_HANDLINGS)}") from None


def handlings_for(method: str) -> list[str]:
    """Names of the handlings that fit ``method``, in registration order."""
    return [name for name, h in CONTACT_HANDLINGS.items() if method in h.methods]


FORMULATIONS = ("complementarity", "penalty", "warm-barrier")
# Formulations that keep another's NLP and change only the IPOPT path through a scenario's
# stages (the scenario's per-formulation options, erm.formulation_warm_start_solver: the
# cart's default, config/cart.yaml), mapped to the formulation whose contact handlings
# they use.
SAME_NLP_AS = {"warm-barrier": "complementarity"}


def default_handling(method: str, uncertain: set,
                     formulation: str = "complementarity") -> str | None:
    """The handling a ``method`` request uses when it names none, given the sigma fields
    it sets (> 0) and the formulation; None when no registered default matches."""
    formulation = SAME_NLP_AS.get(formulation, formulation)
    for name, h in CONTACT_HANDLINGS.items():
        if (method in h.methods and h.default_for_method and h.formulation == formulation
                and h.uncertain == frozenset(uncertain)):
            return name
    return None


from .enforce import Enforce  # noqa: E402  (the default treatment, needed below)

_DEFAULT = Enforce()

for _module in pkgutil.iter_modules(__path__):
    importlib.import_module(f"{__name__}.{_module.name}")

__all__ = ["PAIR_NAMES", "COST_ORDER", "CONTACT_BLOCKS", "PairTerms", "KnotTerms", "Curvature",
           "Treatment", "ContactHandling", "CONTACT_HANDLINGS", "register_handling",
           "get_contact_handling", "handlings_for", "default_handling", "FORMULATIONS",
           "SAME_NLP_AS"]
