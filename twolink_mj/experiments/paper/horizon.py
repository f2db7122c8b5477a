"""The horizon h and weight ρ of Table I: the double root of eq. 21 and the printed ρ.

At ζ = √2/2 the quadratic w0² h² - 4ζ w0 h + 2 = 0 has the double root h = √2/w0, and eq. 20
then gives ρ = 0 exactly. Table I prints tiny non-zero ρ (1.82e-8 ... 1.66e-10) that shrink
like 1/w0². This module computes what each plausible way of solving the two equations in
floating point gives, so that the errata can say which of them reproduces the printed digits.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Sequence

import numpy as np

from twolink_mj.control.design import ZETA_PAPER, design_from_spec, horizon_roots
from twolink_mj.experiments.paper.table1 import PublishedTable, truncated, truncated_significant


def rho_eq20(w0: float, h: float) -> float:
    """Eq. 20 as printed: ρ = (2 - (w0 h)²) / (4 w0²) [s^2], for w0 [rad/s] and h [s]."""
    return (2.0 - (w0 * h) ** 2) / (4.0 * w0 * w0)


def _smaller_real(roots: np.ndarray) -> float:
    # A double root may come back as a complex pair with a round-off imaginary part.
    return float(np.min(np.real(roots)))


def h_quadratic_formula(w0: float) -> float:
    """H from the textbook formula (2ζ - √(4ζ² - 2)) / w0 in floating point [s]."""
    d = 4.0 * ZETA_PAPER * ZETA_PAPER - 2.0
    return (2.0 * ZETA_PAPER - math.sqrt(max(d, 0.0))) / w0


def h_numpy_roots(w0: float) -> float:
    """H from ``numpy.roots`` (eigenvalues of the companion matrix, as MATLAB's roots) [s]."""
    return _smaller_real(np.roots([w0 * w0, -4.0 * ZETA_PAPER * w0, 2.0]))


def h_normalized_roots(w0: float) -> float:
    """H = u / w0 with u from ``numpy.roots`` of u² - 4ζ u + 2 = 0 (eq. 21 with u = w0 h) [s]."""
    return _smaller_real(np.roots([1.0, -4.0 * ZETA_PAPER, 2.0])) / w0


def h_printed(published: PublishedTable) -> Callable[[float], float]:
    """H as Table I prints it (two decimals) [s]."""
    return lambda w0: published.row(w0).h


def h_four_decimals(w0: float) -> float:
    """The exact h rounded to four decimals [s]."""
    return round(math.sqrt(2.0) / w0, 4)


def printed_digits_match(x: float, printed: float) -> bool:
    """True if ``x`` cut to three significant digits, as Table I prints ρ, is ``printed``."""
    return math.isclose(truncated_significant(x, 3), printed, rel_tol=1e-9)


EXACT = "h exact, √2/w0 in floating point"
PRINTED = "h as printed (two decimals)"


@dataclasses.dataclass(frozen=True)
class RhoCandidate:
    """ρ from eq. 20 with h found one particular way, for every design.

    Attributes:
        name: a short description of how h was found.
        h: h per design [s], (n,).
        rho: eq. 20 at that h per design [s^2], (n,).
        matches: per design, whether ρ shows as the printed value.
    """

    name: str
    h: tuple[float, ...]
    rho: tuple[float, ...]
    matches: tuple[bool, ...]


@dataclasses.dataclass(frozen=True)
class HorizonStudy:
    """The horizon and weight of each design, and where the printed ρ may come from.

    Attributes:
        w0s: the designs [rad/s], (n,).
        discriminant: 4ζ² - 2 evaluated in floating point at ζ = √2/2 (exactly 0 in reals).
        h: the design's h = √2 / w0 [s], (n,).
        rho: the design's ρ [s^2], (n,): exactly 0.
        h_printed: Table I's h [s], (n,).
        h_cut_matches: per design, whether h cut to two decimals is the printed h.
        h_rounded_matches: per design, whether h rounded to two decimals is the printed h.
        k1: the design's k1 [1/s^2], (n,).
        k2: the design's k2 [1/s], (n,).
        candidates: ρ from eq. 20 for each way of finding h.
    """

    w0s: tuple[float, ...]
    discriminant: float
    h: tuple[float, ...]
    rho: tuple[float, ...]
    h_printed: tuple[float, ...]
    h_cut_matches: tuple[bool, ...]
    h_rounded_matches: tuple[bool, ...]
    k1: tuple[float, ...]
    k2: tuple[float, ...]
    candidates: tuple[RhoCandidate, ...]

    def candidate(self, name: str) -> RhoCandidate:
        """The candidate called ``name``."""
        return next(c for c in self.candidates if c.name == name)

    @property
    def double_root(self) -> bool:
        """True if every design's two roots of eq. 21 coincide."""
        return all(lo.h == hi.h for lo, hi in (horizon_roots(w0, ZETA_PAPER) for w0 in self.w0s))


def horizon_study(published: PublishedTable, w0s: Sequence[float] | None = None) -> HorizonStudy:
    """Solve eqs. 20-21 for each design and try each way of reproducing the printed ρ."""
    w0s = tuple(published.w0s if w0s is None else w0s)
    designs = [design_from_spec(w0) for w0 in w0s]
    printed_rho = [published.row(w0).rho for w0 in w0s]
    printed_h = tuple(published.row(w0).h for w0 in w0s)
    ways: list[tuple[str, Callable[[float], float]]] = [
        (EXACT, lambda w0: math.sqrt(2.0) / w0),
        ("h by the quadratic formula, (2ζ − √(4ζ² − 2))/w0", h_quadratic_formula),
        ("h by numpy.roots of eq. 21 for each w0", h_numpy_roots),
        ("h = u/w0, u by numpy.roots of u² − 4ζu + 2 = 0", h_normalized_roots),
        (PRINTED, h_printed(published)),
        ("h rounded to four decimals", h_four_decimals),
    ]
    candidates = []
    for name, way in ways:
        hs = tuple(way(w0) for w0 in w0s)
        rhos = tuple(rho_eq20(w0, h) for w0, h in zip(w0s, hs, strict=True))
        matches = tuple(printed_digits_match(r, p) for r, p in zip(rhos, printed_rho, strict=True))
        candidates.append(RhoCandidate(name, hs, rhos, matches))
    pairs = list(zip(designs, printed_h, strict=True))
    return HorizonStudy(
        w0s=w0s,
        discriminant=4.0 * ZETA_PAPER * ZETA_PAPER - 2.0,
        h=tuple(d.h for d in designs),
        rho=tuple(d.rho for d in designs),
        h_printed=printed_h,
        h_cut_matches=tuple(truncated(d.h, 2) == p for d, p in pairs),
        h_rounded_matches=tuple(round(d.h, 2) == p for d, p in pairs),
        k1=tuple(d.k1 for d in designs),
        k2=tuple(d.k2 for d in designs),
        candidates=tuple(candidates),
    )
