"""Contact handling: how each contact's complementarity conditions enter the NLP.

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

``gamma`` is the sliding-speed slack. A *handling* decides, pair by pair, whether
the pair is enforced (``a >= 0``, ``b >= 0``, ``a * b <= s`` with the relaxation
``s``; ``s = 0`` is strict complementarity) or replaced:

* ``erm-friction``: the friction pair becomes the cost
  ``beta * E[min(gamma, F)^2]``, ``F = mu lambda_N - e^T lambda_T ~
  N(mu_bar lambda_N - e^T lambda_T, (sigma_mu lambda_N)^2)`` (paper eq. 10);
* ``erm-distance``: the normal pair becomes ``beta * E[min(lambda_N, F)^2]``,
  ``F ~ N(phi(q), sigma_phi^2)`` (paper section IV-C.2);
* ``erm-combined``: both;
* ``robust-lcp``: the friction pair becomes the robust counterpart of section IV-B
  over a finite friction set ``{mu_k}``: ``mu_k lambda_N - e^T lambda_T >= 0`` and
  ``gamma (mu_k lambda_N - e^T lambda_T) <= eps`` for every k, with ``eps >= 0``
  minimized (weighted by beta).

The sliding pairs are always enforced (deterministic in every method, as in the
paper).
"""

from __future__ import annotations

from dataclasses import dataclass

PAIR_NAMES = ("normal", "sliding_pos", "sliding_neg", "friction")


@dataclass(frozen=True)
class ContactHandling:
    name: str
    erm_friction: bool = False
    erm_distance: bool = False
    robust_lcp: bool = False
    description: str = ""

    def enforced_pairs(self) -> tuple[str, ...]:
        """Pairs enforced as (relaxed) complementarity constraints."""
        dropped = set()
        if self.erm_friction or self.robust_lcp:
            dropped.add("friction")
        if self.erm_distance:
            dropped.add("normal")
        return tuple(p for p in PAIR_NAMES if p not in dropped)

    @property
    def uses_erm(self) -> bool:
        return self.erm_friction or self.erm_distance

    @property
    def structure(self) -> str:
        """Handlings with the same structure share one NLP (strict == relaxed, s = 0)."""
        return "complementarity" if self.name in ("strict", "relaxed") else self.name


CONTACT_HANDLINGS = {
    h.name: h for h in (
        ContactHandling("strict", description="strict complementarity, s = 0"),
        ContactHandling("relaxed", description="Scholtes relaxation a*b <= s, tightened to 0"),
        ContactHandling("erm-friction", erm_friction=True,
                        description="ERM cost replaces the friction-cone condition"),
        ContactHandling("erm-distance", erm_distance=True,
                        description="ERM cost replaces the normal-distance condition"),
        ContactHandling("erm-combined", erm_friction=True, erm_distance=True,
                        description="ERM on both friction and distance"),
        ContactHandling("robust-lcp", robust_lcp=True,
                        description="robust LCP counterpart over a friction set (IV-B)"),
    )
}


def get_contact_handling(name: str) -> ContactHandling:
    try:
        return CONTACT_HANDLINGS[name]
    except KeyError:
        raise ValueError(f"contact_handling: unknown handling {name!r}; expected one of "
                         f"{sorted(CONTACT_HANDLINGS)}") from None
