"""The solver called through a FunctionBuffer: the keyword call's solution, to the bit."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from twolink_mj.control.buffered import BufferedNLP
from twolink_mj.control.nmpc import NMPCSpec, NonlinearMPC
from twolink_mj.runs.config import PAPER_QD


@pytest.mark.parametrize("solver", ["ipopt", "fatrop"])
def test_the_buffered_solve_is_the_keyword_calls_to_the_bit(params, rng, solver):
    nmpc = NonlinearMPC(params, PAPER_QD, spec=NMPCSpec(horizon=5, solver=solver), tau_max=20.0)
    io = BufferedNLP(nmpc._solver)
    bounds = {name: getattr(nmpc._nlp_io, name).copy() for name in ("lbx", "ubx", "lbg", "ubg")}
    for name, values in bounds.items():
        getattr(io, name)[:] = values
    for _ in range(3):
        x0 = rng.uniform(-1.0, 1.0, 4)
        guess = nmpc._initial_guess(x0)
        par = nmpc._parameters(0.0, x0)
        lam = {"lam_x0": rng.normal(size=io.lam_x0.size), "lam_g0": rng.normal(size=io.lam_g0.size)}
        io.x0[:], io.p[:] = guess, par
        io.lam_x0[:], io.lam_g0[:] = lam["lam_x0"], lam["lam_g0"]
        stats = io.solve()
        sol = nmpc._solver(x0=guess, p=par, **bounds, **lam)
        assert stats["success"] and stats["iter_count"] == nmpc._solver.stats()["iter_count"]
        for name, got in (("x", io.x), ("lam_x", io.lam_x), ("lam_g", io.lam_g)):
            np.testing.assert_array_equal(got, np.asarray(ca.DM(sol[name])).reshape(-1))
