"""The closed-form set-point laws over N arms at once: one numpy evaluation per control instant.

:class:`~twolink_mj.control.baselines.LinearLawController` and
:class:`~twolink_mj.control.paper_mpc.FeedbackLinearizedMPC` are one law (v = k3 θd - k1 θ - k2 θ̇
per joint, τ = M̂ v + Ĉ + Ĝ, clipped to a box). Each says its row (``law_row()``), :func:`stack`
makes one :class:`LawBatch` of many, and :class:`VectorLaw` does the float code's operations in
its order, bit for bit with the scalar controllers where numpy's sin and cos are ``math``'s
(``tests/sim/test_batch.py``). Details: ``docs/controllers.md`` ("One law, vectorized").
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from twolink_mj.errors import ConfigError

Array = NDArray[np.float64]


@dataclasses.dataclass(frozen=True)
class VectorLaw:
    """The linear law and its linearizing torque for N arms; row i is arm i.

    Attributes:
        k1: position gains [1/s^2], (N, 2).
        k2: velocity gains [1/s], (N, 2).
        r: the reference terms k3 θd [rad/s^2], (N, 2).
        consts: (a, b, d, g1, g2) of each nominal model (see ``dynamics.float_constants``):
            M11 = a + 2 b cos θ2, M12 = d + b cos θ2, M22 = d [kg m^2], g1, g2 [N m], (5, N).
        printed: the arm's controller uses the paper's printed Coriolis vector, (N,).
        tau_max: torque box [N m], (N, 2); ``inf`` where the controller does not clip.
        clipped: the arm's controller clips to its box, (N,).
        q_target: each controller's desired angles θd [rad], (N, 2).
    """

    k1: Array
    k2: Array
    r: Array
    consts: Array
    printed: NDArray[np.bool_]
    tau_max: Array
    clipped: NDArray[np.bool_]
    q_target: Array

    def __post_init__(self) -> None:
        n = self.k1.shape[0]
        shapes = {
            "k1": (n, 2),
            "k2": (n, 2),
            "r": (n, 2),
            "consts": (5, n),
            "printed": (n,),
            "tau_max": (n, 2),
            "clipped": (n,),
            "q_target": (n, 2),
        }
        for name, shape in shapes.items():
            if getattr(self, name).shape != shape:
                raise ConfigError(f"VectorLaw.{name} must have shape {shape}")

    @property
    def n(self) -> int:
        """Number of arms."""
        return int(self.k1.shape[0])

    @classmethod
    def of(cls, controllers: Sequence[object]) -> VectorLaw | None:
        """The law of each controller, or None if one of them is not closed-form.

        Closed-form: its ``law_row()`` gives its row (``LinearLawController``,
        ``FeedbackLinearizedMPC``), and None where a subclass changed the law.
        """
        rows = [_row(c) for c in controllers]
        if not rows or any(r is None for r in rows):
            return None
        k1, k2, r, consts, printed, tau_max, clipped, target = zip(*rows, strict=True)
        return cls(
            k1=np.array(k1, dtype=float),
            k2=np.array(k2, dtype=float),
            r=np.array(r, dtype=float),
            consts=np.array(consts, dtype=float).T.copy(),
            printed=np.array(printed, dtype=bool),
            tau_max=np.array(tau_max, dtype=float),
            clipped=np.array(clipped, dtype=bool),
            q_target=np.array(target, dtype=float),
        )

    def take(self, index: Sequence[int] | NDArray[np.intp]) -> VectorLaw:
        """The law of the arms ``index``, in that order."""
        i = np.asarray(index, dtype=np.intp)
        return VectorLaw(
            self.k1[i],
            self.k2[i],
            self.r[i],
            self.consts[:, i],
            self.printed[i],
            self.tau_max[i],
            self.clipped[i],
            self.q_target[i],
        )

    def __call__(self, q: Array, qdot: Array) -> tuple[Array, Array]:
        """τ [N m] and the realized v [rad/s^2] at measured angles [rad] and rates [rad/s].

        Allocates its result (and a scratch :class:`LawEvaluator`); a loop that calls the law
        every step keeps one :meth:`evaluator` instead.

        Args:
            q: angles, (N, 2).
            qdot: rates, (N, 2).

        Returns:
            (τ, v), (N, 2) each: what the scalar controllers' ``control`` returns.
        """
        out = np.empty((4, self.n))
        self.evaluator()(q, qdot, out)
        return out[0:2].T.copy(), out[2:4].T.copy()

    def evaluator(self) -> LawEvaluator:
        """A :class:`LawEvaluator` of this law: the same numbers, no allocation per call."""
        return LawEvaluator(self)


class LawEvaluator:
    """:class:`VectorLaw` evaluated into preallocated arrays: the batch engine's hot path.

    The law's constants are stored joint-major, (2, N) or (N,) contiguous rows, and every
    intermediate has its own scratch row, so that one evaluation is about 30 numpy calls on
    contiguous (N,) or (2, N) arrays with ``out=``, none allocating (except on the arms whose
    torque the box clipped). Each element sees the same floating-point operations, in the same
    order, as the scalar law (:func:`twolink_mj.plant.dynamics.float_inverse_dynamics`,
    :func:`twolink_mj.control.saturation.realized_v`), rearranged only where IEEE arithmetic
    is exact: a product or a sum commuted, ``(-x) * y`` for ``-(x * y)``, ``x - y`` for
    ``x + (-y)``.

    Not thread-safe: one evaluator per thread (its scratch is shared by its calls).
    """

    def __init__(self, law: VectorLaw) -> None:
        n = law.n
        a, b, d4, g1, g2 = law.consts
        self.n = n
        self._k1, self._k2, self._r = law.k1.T.copy(), law.k2.T.copy(), law.r.T.copy()
        self._a, self._b, self._d4, self._g1 = a.copy(), b.copy(), d4.copy(), g1.copy()
        self._neg_b, self._neg_g2 = -b, -g2  # exact: (-b) s = -(b s)
        self._printed = law.printed.copy()
        self._mixed = bool(law.printed.any() and not law.printed.all())
        self._all_printed = bool(law.printed.all())
        self._clipped = law.clipped.copy()
        self._any_clipped = bool(law.clipped.any())
        self._lim, self._neg_lim = law.tau_max.T.copy(), -law.tau_max.T
        self._angles = np.empty((3, n))  # θ1, θ2, θ1 + θ2 [rad]
        self._rates = np.empty((2, n))  # θ̇1, θ̇2 [rad/s]
        self._sin = np.empty((3, n))  # sin of the angles
        self._bc = np.empty(n)  # b cos θ2 [kg m^2]
        self._nh = np.empty(n)  # -h = -b sin θ2 [kg m^2]
        self._g_2 = np.empty(n)  # -g2 sin(θ1 + θ2) [N m]
        self._m = np.empty((3, n))  # M11, M12, M22 [kg m^2]
        self._m[2] = d4
        self._bias = np.empty((2, n))  # C + G [N m]
        self._t = np.empty((2, n))
        self._t2 = np.empty((2, n))
        self._c = np.empty((2, n))
        self._ne = np.empty((2, n), dtype=bool)

    def __call__(self, q: Array, qdot: Array, out: Array) -> None:
        """Write τ [N m] and the realized v [rad/s^2] at ``q`` [rad], ``qdot`` [rad/s].

        Args:
            q: angles, (N, 2) (read before ``out`` is written; may be any view).
            qdot: rates, (N, 2).
            out: (4, N): rows τ1, τ2, v1, v2 on return.
        """
        ang, rates, sin, t, t2 = self._angles, self._rates, self._sin, self._t, self._t2
        bc, nh, g_2, m, bias = self._bc, self._nh, self._g_2, self._m, self._bias
        np.copyto(ang[0:2], q.T)
        np.copyto(rates, qdot.T)
        np.add(ang[0], ang[1], out=ang[2])
        w1, w2 = rates[0], rates[1]
        # v = k3 θd - k1 θ - k2 θ̇
        v = out[2:4]
        np.multiply(self._k1, ang[0:2], out=v)
        np.subtract(self._r, v, out=v)
        np.multiply(self._k2, rates, out=t)
        np.subtract(v, t, out=v)
        # M(θ) and the bias C + G
        np.sin(ang, out=sin)
        np.cos(ang[1], out=bc)
        np.multiply(self._b, bc, out=bc)
        np.multiply(self._neg_b, sin[1], out=nh)
        np.multiply(self._neg_g2, sin[2], out=g_2)
        np.multiply(2.0, bc, out=m[0])
        np.add(self._a, m[0], out=m[0])
        np.add(self._d4, bc, out=m[1])
        # c_1 = -h (2 θ̇1 θ̇2 + θ̇2²) (printed: + θ̇1²); c_2 = h θ̇1² (printed: -h θ̇1 θ̇2)
        np.multiply(2.0, w1, out=t[0])
        np.multiply(t[0], w2, out=t[0])
        if self._mixed:
            np.copyto(t[1], np.where(self._printed, w1 * w1, w2 * w2))
        elif self._all_printed:
            np.multiply(w1, w1, out=t[1])
        else:
            np.multiply(w2, w2, out=t[1])
        np.add(t[0], t[1], out=t[0])
        np.multiply(nh, t[0], out=bias[0])  # c_1
        np.multiply(nh, w1, out=t[1])
        if self._mixed:
            printed_c2 = t[1] * w2  # -h θ̇1 θ̇2 = c_2
            np.multiply(t[1], w1, out=t[1])  # -(h θ̇1²)
            np.copyto(bias[1], np.where(self._printed, printed_c2 + g_2, g_2 - t[1]))
        elif self._all_printed:
            np.multiply(t[1], w2, out=t[1])
            np.add(t[1], g_2, out=bias[1])  # c_2 + g_2
        else:
            np.multiply(t[1], w1, out=t[1])
            np.subtract(g_2, t[1], out=bias[1])  # h θ̇1² + g_2
        np.multiply(self._g1, sin[0], out=t[0])
        np.subtract(bias[0], t[0], out=bias[0])
        np.add(bias[0], g_2, out=bias[0])  # c_1 - g1 sin θ1 + g_2
        # τ = M v + bias
        tau = out[0:2]
        np.multiply(m[0:2], v[0], out=tau)
        np.multiply(m[1:3], v[1], out=t2)
        np.add(tau, t2, out=tau)
        np.add(tau, bias, out=tau)
        if self._any_clipped:
            self._clip(out)

    def _clip(self, out: Array) -> None:
        """τ clipped to the box, and v replaced by what the clipped τ realizes where it bit."""
        tau, c, m, bias = out[0:2], self._c, self._m, self._bias
        np.maximum(tau, self._neg_lim, out=c)
        np.minimum(c, self._lim, out=c)
        np.not_equal(c, tau, out=self._ne)
        hit = self._clipped & (self._ne[0] | self._ne[1])
        np.copyto(tau, c)
        if hit.any():
            # saturation.realized_v, on the arms whose torque was clipped
            r1, r2 = c[0, hit] - bias[0, hit], c[1, hit] - bias[1, hit]
            m11h, m12h, m22h = m[0, hit], m[1, hit], m[2, hit]
            det = m11h * m22h - m12h * m12h
            out[2, hit] = (m22h * r1 - m12h * r2) / det
            out[3, hit] = (m11h * r2 - m12h * r1) / det


def vectorize(controllers: Sequence[object]) -> VectorLaw | None:
    """:meth:`VectorLaw.of`: the controllers as one law, or None if one is not closed-form."""
    return VectorLaw.of(controllers)


Row = tuple[
    tuple[float, float],
    tuple[float, float],
    tuple[float, float],
    tuple[float, float, float, float, float],
    bool,
    tuple[float, float],
    bool,
    tuple[float, float],
]


def _row(c: object) -> Row | None:
    """One controller's gains, reference terms, constants, variant and box; None if it has none."""
    law_row = getattr(c, "law_row", None)
    return None if law_row is None else law_row()


def stack(controllers: Sequence[object]) -> LawBatch | None:
    """The closed-form controllers as one batch controller (arm i: controllers[i]); None if not."""
    law = VectorLaw.of(controllers)
    return None if law is None else LawBatch(law)


class LawBatch:
    """A :class:`VectorLaw` in the batch protocol (``control/protocol.py``'s ``BatchController``).

    The law keeps no state, so ``reset_batch`` has nothing to do; ``control_into`` is the batch
    engine's allocation-free path (:class:`LawEvaluator`).
    """

    def __init__(self, law: VectorLaw) -> None:
        self.law = law
        self._evaluate = law.evaluator()

    @property
    def q_target(self) -> Array:
        """Each arm's θd [rad], (N, 2)."""
        return self.law.q_target

    def reset_batch(self, t0: float, q: Array, qdot: Array) -> None:
        """Nothing to reset: the law has no state."""
        del t0, q, qdot

    def control_batch(self, t: float, q: Array, qdot: Array) -> Array:
        """(τ1, τ2, v1, v2) of each arm [N m, rad/s^2], (N, 4), at angles and rates (N, 2)."""
        del t
        out = np.empty((4, self.law.n))
        self._evaluate(q, qdot, out)
        return out.T.copy()

    def control_into(self, t: float, q: Array, qdot: Array, out: Array) -> None:
        """:meth:`control_batch` written joint-major into ``out``, (4, N)."""
        del t
        self._evaluate(q, qdot, out)


class LawRows:
    """The batch protocol of a closed-form controller, from its ``law_row()``.

    A controller of this kind on N arms is the law N times (``control_batch``); many of them,
    each on its own arm, are :func:`stack` ed into one :class:`LawBatch`.
    """

    stack = staticmethod(stack)

    def law_row(self) -> Row | None:  # pragma: no cover - each class has its own
        """Its row of the law; None if it is not the law (a subclass changed it)."""
        raise NotImplementedError

    def reset_batch(self, t0: float, q: Array, qdot: Array) -> None:
        """Nothing to reset: the law has no state."""
        del t0, q, qdot

    def control_batch(self, t: float, q: Array, qdot: Array) -> Array:
        """(τ, v) of this controller's law on N arms [N m, rad/s^2], (N, 4), at (N, 2) states."""
        batch = stack([self] * int(np.shape(q)[0]))
        if batch is None:
            raise ConfigError(f"{type(self).__name__} changed the law: it has no batch version")
        return batch.control_batch(t, q, qdot)
