"""N controllers, one per arm, as one batch controller (the protocol of ``control/protocol.py``).

:func:`batch_of` is how the batch engine and the sweep decide whether controllers can run
batched: by the protocol they implement, never by their class or name. Objects whose class
can ``stack`` them become one (the closed-form laws, into one allocation-free law); one object
for every arm runs them all; other objects with ``control_batch`` each run their own arms
(:class:`Grouped`).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from twolink_mj.control.protocol import BatchController
from twolink_mj.errors import ConfigError

Array = NDArray[np.float64]


def has_batch(controller: object) -> bool:
    """Whether ``controller`` implements the batch protocol.

    A closed-form law whose ``law_row()`` is None (a subclass changed its ``control``) does not.
    """
    if not isinstance(controller, BatchController):
        return False
    law_row = getattr(controller, "law_row", None)
    return law_row is None or law_row() is not None


def batch_of(controllers: Sequence[object]) -> Any | None:
    """One batch controller whose arm i is ``controllers[i]``; None if one has no batch protocol."""
    if not controllers or not all(has_batch(c) for c in controllers):
        return None
    first = controllers[0]
    stack = getattr(type(first), "stack", None)
    if stack is not None and all(getattr(type(c), "stack", None) is stack for c in controllers):
        stacked = stack(controllers)  # one object on every arm too: its law, row by row
        if stacked is not None:
            return stacked
    if all(c is first for c in controllers):
        return first
    return Grouped(controllers)


class Grouped:
    """Controllers with ``control_batch`` that are not one object: each runs its own arms.

    Arms that share an object are one call of its ``control_batch``; the outputs are put back
    in the arms' order.
    """

    def __init__(self, controllers: Sequence[object]) -> None:
        groups: dict[int, tuple[Any, list[int]]] = {}
        for i, c in enumerate(controllers):
            groups.setdefault(id(c), (c, []))[1].append(i)
        self.n = len(controllers)
        self.groups = [(c, np.array(idx, dtype=np.intp)) for c, idx in groups.values()]

    def reset_batch(self, t0: float, q: Array, qdot: Array) -> None:
        """Reset each controller on its arms."""
        for c, idx in self.groups:
            c.reset_batch(t0, q[idx], qdot[idx])

    def control_batch(self, t: float, q: Array, qdot: Array) -> Array:
        """Each controller's output on its arms, (N, 2) or (N, 4), in the arms' order.

        Raises:
            ConfigError: the controllers' outputs differ in width.
        """
        out: Array | None = None
        for c, idx in self.groups:
            part = np.asarray(c.control_batch(t, q[idx], qdot[idx]), dtype=float)
            if out is None:
                out = np.empty((self.n, part.shape[1]))
            if part.shape != (idx.size, out.shape[1]):
                raise ConfigError(
                    f"{type(c).__name__}.control_batch returned shape {part.shape}; the arms "
                    f"need ({idx.size}, {out.shape[1]})"
                )
            out[idx] = part
        assert out is not None
        return out
