"""The paper's one-step MPC for one joint: gains from (h, ρ) and the (ζ, w0) tuning.

Each joint, once feedback-linearized, is a double integrator θ̈ = v. With v held over the
prediction horizon h, minimizing J = e²(t+h) + ρ ė²(t+h) (eqs. 11-14) gives eq. 15:

    v = k3 θd - k1 θ - k2 θ̇,   k1 = k3 = 2 / (h² + 4ρ),   k2 = (2h² + 4ρ) / (h³ + 4ρh)

Matching θ/θd = k3 / (p² + k2 p + k1) to w0² / (p² + 2ζ w0 p + w0²) gives (eqs. 20-21)

    ρ = (2 - (w0 h)²) / (4 w0²)   and   w0² h² - 4ζ w0 h + 2 = 0,

so h = (2ζ ± √(4ζ² - 2)) / w0. Only ζ ≥ √2/2 gives real h, and only the "-" root gives ρ ≥ 0.
At ζ = √2/2 the root is double, h = √2/w0, and ρ = 0 exactly.
"""

from __future__ import annotations

import dataclasses
import math

from twolink_mj.errors import ConfigError
from twolink_mj.validate import finite, non_negative, positive

ZETA_PAPER = math.sqrt(2.0) / 2.0

# Relative size below which the discriminant 4ζ² - 2 counts as zero: ζ = √2/2 as a float
# squares to 0.5 only to within a few ulps.
_DOUBLE_ROOT_RTOL = 16 * 2.0**-52


@dataclasses.dataclass(frozen=True)
class JointDesign:
    """The tuned one-step MPC of one joint.

    Attributes:
        h: prediction horizon [s].
        rho: weight of the velocity error in J [s^2].
        k1: position gain [1/s^2].
        k2: velocity gain [1/s].
        k3: reference gain [1/s^2]; equals k1 for the paper's law.
        w0: natural frequency of the designed closed loop [rad/s], or None if given directly.
        zeta: damping ratio of the designed closed loop, or None if given directly.
    """

    h: float
    rho: float
    k1: float
    k2: float
    k3: float
    w0: float | None = None
    zeta: float | None = None

    def __post_init__(self) -> None:
        for name in ("k1", "k2", "k3"):
            finite(f"JointDesign.{name}", getattr(self, name))
        if self.k1 <= 0 or self.k2 <= 0:
            raise ConfigError(
                f"gains k1 = {self.k1:g}, k2 = {self.k2:g} must both be > 0 for a stable loop"
            )

    @property
    def natural_frequency(self) -> float:
        """w0 = √k1 of the continuous closed loop [rad/s]."""
        return math.sqrt(self.k1)

    @property
    def damping_ratio(self) -> float:
        """ζ = k2 / (2 √k1) of the continuous closed loop."""
        return self.k2 / (2.0 * math.sqrt(self.k1))

    def as_dict(self) -> dict[str, float | None]:
        """All fields, for manifests and tables."""
        return dataclasses.asdict(self)


def gains(h: float, rho: float) -> tuple[float, float, float]:
    """Eq. 15: the one-step MPC gains (k1, k2, k3) for horizon h [s] and weight ρ [s^2].

    Raises:
        ConfigError: if h is not > 0 or ρ is not >= 0.
    """
    h = positive("h", h)
    rho = non_negative("rho", rho)
    try:
        k1 = 2.0 / (h * h + 4.0 * rho)
        k2 = (2.0 * h * h + 4.0 * rho) / (h**3 + 4.0 * rho * h)
    except (ZeroDivisionError, OverflowError):
        k1 = k2 = math.inf
    if not (math.isfinite(k1) and math.isfinite(k2) and k1 > 0 and k2 > 0):
        raise ConfigError(
            f"h = {h:g} s, rho = {rho:g} s^2 give gains k1 = {k1:g}, k2 = {k2:g} that are not "
            "finite floats; give a larger h or rho (a smaller w0), e.g. the paper's h = 0.354 s"
        )
    return k1, k2, k1


@dataclasses.dataclass(frozen=True)
class HorizonRoot:
    """One root of eq. 21 and the ρ it implies through eq. 20.

    Attributes:
        h: horizon [s].
        rho: weight [s^2]; negative for the root that the design must reject.
        valid: True where h > 0 and ρ >= 0.
    """

    h: float
    rho: float
    valid: bool


def horizon_roots(w0: float, zeta: float) -> tuple[HorizonRoot, HorizonRoot]:
    """Both roots of w0² h² - 4ζ w0 h + 2 = 0 (eq. 21), smaller h first, with their ρ.

    ρ is evaluated in the form √d (±2ζ - √d) / (2 w0²), d = 4ζ² - 2, which is algebraically
    eq. 20 but exact at the double root: ζ = √2/2 gives ρ = 0, not a round-off residue.

    Raises:
        ConfigError: if w0 <= 0, ζ <= 0, or ζ < √2/2 (h complex).
    """
    w0 = positive("w0", w0)
    zeta = positive("zeta", zeta)
    d = 4.0 * zeta * zeta - 2.0
    if abs(d) <= _DOUBLE_ROOT_RTOL * 4.0 * zeta * zeta:
        d = 0.0
    if d < 0.0:
        raise ConfigError(
            f"zeta = {zeta!r} makes the horizon h complex (4 zeta^2 - 2 = {d:.3g} < 0); "
            f"eq. 21 has real roots only for zeta >= sqrt(2)/2 = {ZETA_PAPER!r}"
        )
    sd = math.sqrt(d)
    lo = HorizonRoot(
        h=(2.0 * zeta - sd) / w0, rho=sd * (2.0 * zeta - sd) / (2.0 * w0 * w0), valid=True
    )
    rho_hi = -sd * (2.0 * zeta + sd) / (2.0 * w0 * w0)
    hi = HorizonRoot(h=(2.0 * zeta + sd) / w0, rho=rho_hi, valid=rho_hi >= 0.0)
    return lo, hi


def design_from_spec(w0: float, zeta: float = ZETA_PAPER) -> JointDesign:
    """Tune a joint from the desired closed loop (w0 [rad/s], ζ), taking the valid root."""
    root = next(r for r in horizon_roots(w0, zeta) if r.valid)
    k1, k2, k3 = gains(root.h, root.rho)
    return JointDesign(h=root.h, rho=root.rho, k1=k1, k2=k2, k3=k3, w0=float(w0), zeta=float(zeta))


def design_from_horizon(h: float, rho: float) -> JointDesign:
    """A joint tuned by (h [s], ρ [s^2]) directly, eq. 15."""
    k1, k2, k3 = gains(h, rho)
    return JointDesign(h=float(h), rho=float(rho), k1=k1, k2=k2, k3=k3)


def design_from_gains(k1: float, k2: float, k3: float | None = None) -> JointDesign:
    """A joint given its gains directly; h and ρ are recovered where eq. 15 allows, else NaN."""
    k1 = positive("k1", k1)
    k2 = positive("k2", k2)
    k3 = k1 if k3 is None else finite("k3", k3)
    # Invert eq. 15: h² + 4ρ = 2/k1 and k2 = (h² + 2/k1) / (h · 2/k1),
    # so h² - k2 (2/k1) h + 2/k1 = 0.
    s = 2.0 / k1
    disc = (k2 * s) ** 2 - 4.0 * s
    h = rho = math.nan
    if disc >= 0.0:
        for cand in ((k2 * s - math.sqrt(disc)) / 2.0, (k2 * s + math.sqrt(disc)) / 2.0):
            r = (s - cand * cand) / 4.0
            if cand > 0 and r >= 0:
                h, rho = cand, r
                break
    return JointDesign(h=h, rho=rho, k1=k1, k2=k2, k3=k3)
