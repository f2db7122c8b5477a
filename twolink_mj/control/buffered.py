"""A CasADi nlpsol Function called through a ``FunctionBuffer`` bound to numpy arrays.

A call of a CasADi Function from Python converts every argument to a DM and every result back:
one of the NMPC's FATROP solves took 0.68 ms called by keywords and 0.53 ms through a buffer
(measured). A ``FunctionBuffer`` bound once to preallocated arrays reads its inputs from them
and writes its outputs into them in place, with the same solver and the same values.
"""

from __future__ import annotations

from typing import Any

import casadi as ca
import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]

INPUTS = ("x0", "p", "lbx", "ubx", "lbg", "ubg", "lam_x0", "lam_g0")
OUTPUTS = ("x", "lam_x", "lam_g")


class BufferedNLP:
    """An NLP solver whose inputs and outputs are numpy arrays, read and written in place.

    Set the inputs' values (``x0[:] = ...``), call :meth:`solve`, read the outputs. The
    multipliers' guesses start at zero, CasADi's default for an input not given.

    Attributes:
        solver: the nlpsol Function.
        x0: the initial guess, (n_x,).
        p: the parameters, (n_p,).
        lbx: lower bounds of the variables, (n_x,).
        ubx: upper bounds of the variables, (n_x,).
        lbg: lower bounds of the constraints, (n_g,).
        ubg: upper bounds of the constraints, (n_g,).
        lam_x0: the guess of the variables' bound multipliers, (n_x,).
        lam_g0: the guess of the constraints' multipliers, (n_g,).
        x: the last solve's solution, (n_x,).
        lam_x: its bound multipliers, (n_x,).
        lam_g: its constraint multipliers, (n_g,).
    """

    def __init__(self, solver: ca.Function) -> None:
        self.solver = solver
        self._buffer, self._eval = solver.buffer()
        arrays: dict[str, Array] = {}
        # CasADi's stubs name a size argument that its SWIG wrapper takes from the buffer.
        for name in INPUTS:
            arrays[name] = np.zeros(solver.nnz_in(name))
            self._buffer.set_arg(solver.index_in(name), arrays[name].data)  # type: ignore[call-arg]
        for name in OUTPUTS:
            arrays[name] = np.zeros(solver.nnz_out(name))
            self._buffer.set_res(solver.index_out(name), arrays[name].data)  # type: ignore[call-arg]
        # The buffer holds raw pointers into these arrays: they live as long as this object and
        # are only ever written in place.
        self.x0, self.p = arrays["x0"], arrays["p"]
        self.lbx, self.ubx = arrays["lbx"], arrays["ubx"]
        self.lbg, self.ubg = arrays["lbg"], arrays["ubg"]
        self.lam_x0, self.lam_g0 = arrays["lam_x0"], arrays["lam_g0"]
        self.x, self.lam_x, self.lam_g = arrays["x"], arrays["lam_x"], arrays["lam_g"]

    def solve(self) -> dict[str, Any]:
        """Solve from the inputs' current values into the outputs; the solver's stats."""
        self._eval()
        stats: dict[str, Any] = self._buffer.stats()
        return stats
