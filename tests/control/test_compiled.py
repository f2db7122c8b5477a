"""The NMPC's NLP compiled to C: the virtual machine's values, the same solves, the cache, and
the fallback without a compiler."""

from __future__ import annotations

import io
import sys
from typing import Any

import casadi as ca
import numpy as np
import pytest

from twolink_mj.control import compiled as compiled_module
from twolink_mj.control.compiled import c_compiler, library
from twolink_mj.control.nmpc import NMPCSpec, NonlinearMPC
from twolink_mj.runs.config import PAPER_Q0, PAPER_QD

needs_cc = pytest.mark.skipif(c_compiler() is None, reason="no C compiler on PATH")

# A short horizon, for quick solves (the build takes some 4 s of CPU at any horizon: most of the
# code is F's derivatives, generated once and called at every stage).
SPEC = NMPCSpec(horizon=4, solver="fatrop")


@pytest.fixture
def cache(tmp_path, monkeypatch):
    monkeypatch.setenv("TWOLINK_MJ_CACHE", str(tmp_path))
    return tmp_path / "casadi"


def _values(f: ca.Function, args: list[np.ndarray]) -> list[np.ndarray]:
    out = f.call([ca.DM(a) for a in args])
    return [np.asarray(o.full()) for o in out]


@pytest.fixture(scope="module")
def built(params, tmp_path_factory):
    """A FATROP NMPC whose library was built once for the module into a cache of its own: the
    cache folder, the controller and what the build printed on stderr."""
    with pytest.MonkeyPatch.context() as mp:
        root = tmp_path_factory.mktemp("compiled")
        mp.setenv("TWOLINK_MJ_CACHE", str(root))
        printed = io.StringIO()
        mp.setattr(sys, "stderr", printed)
        nmpc = NonlinearMPC(params, PAPER_QD, spec=SPEC, tau_max=50.0)
    return root / "casadi", nmpc, printed.getvalue()


@needs_cc
def test_the_compiled_nlp_functions_equal_the_virtual_machine_to_the_bit(params, rng, built):
    # Slow by nature (in its fixture): gcc builds the NLP's library once for the module.
    cache, nmpc, _ = built
    assert nmpc.compiled
    (path,) = cache.glob("nmpc_nlp_*.so")
    for reference in nmpc._nlp_functions:
        loaded = ca.external(reference.name(), str(path))
        assert loaded.name_in() == reference.name_in()
        assert loaded.name_out() == reference.name_out()
        for _ in range(10):
            args = [rng.uniform(-3.0, 3.0, reference.size_in(i)) for i in range(reference.n_in())]
            for a, b in zip(_values(reference, args), _values(loaded, args), strict=True):
                np.testing.assert_array_equal(a, b)


@pytest.mark.parametrize("name", ["nlp_hess_l", "nlp_jac_g"])
def test_the_stagewise_functions_equal_casadis_own(params, rng, name):
    # CasADi's function of the same MX graph (its AD through each call of F) is the reference.
    # N = 5: the NLP (and so the cached library) of test_nmpc's shift test.
    nmpc = NonlinearMPC(params, PAPER_QD, spec=NMPCSpec(horizon=5, solver="fatrop"))
    ours = {f.name(): f for f in nmpc._nlp_functions}[name]
    assert any(called.startswith("stage_") for called in ours.get_function())  # not CasADi's
    n_g = 4 * (nmpc.spec.horizon + 1)
    opts: dict[str, Any] = {"structure_detection": "auto", "equality": [True] * n_g}
    theirs = ca.nlpsol("graph", "fatrop", nmpc._nlp, opts).get_function(name)
    assert ours.name_in() == theirs.name_in() and ours.name_out() == theirs.name_out()
    for i in range(theirs.n_out()):
        assert ours.sparsity_out(i) == theirs.sparsity_out(i)
    for _ in range(10):
        args = [rng.uniform(-3.0, 3.0, theirs.size_in(i)) for i in range(theirs.n_in())]
        for a, b in zip(_values(ours, args), _values(theirs, args), strict=True):
            np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-12 * np.abs(b).max())


@needs_cc
def test_the_compiled_solver_solves_as_the_virtual_machines(params, rng, built, cache, monkeypatch):
    _, fast, _ = built
    monkeypatch.setenv("CC", "false")  # a compiler that fails every build, on an empty cache
    slow = NonlinearMPC(params, PAPER_QD, spec=SPEC, tau_max=50.0)
    assert fast.compiled and not slow.compiled
    for nmpc in (fast, slow):
        nmpc.reset(0.0, PAPER_Q0, (0.0, 0.0))
    for state in [(*PAPER_Q0, 0.0, 0.0), *rng.uniform(-1.5, 1.5, (5, 4))]:
        for nmpc in (fast, slow):
            nmpc._reset_state()  # each from its first guess: the same start for both
        np.testing.assert_allclose(
            fast.control(0.0, *state), slow.control(0.0, *state), rtol=0, atol=1e-9
        )
    assert fast.log.status == slow.log.status == ["solved"] * 6
    assert fast.log.iterations == slow.log.iterations


@needs_cc
def test_a_build_says_what_it_compiles_and_where(built):
    cache, _, printed = built
    lines = printed.splitlines()
    assert len(lines) == 2
    assert lines[0].startswith("twolink_mj: compiling nmpc_nlp to C with ")
    assert str(cache) in lines[0]
    assert lines[1].startswith("twolink_mj: nmpc_nlp built in ")


@needs_cc
def test_a_library_is_built_once_and_found_again(params, built, monkeypatch, capsys):
    cache, nmpc, _ = built
    (path,) = cache.glob("nmpc_nlp_*.so")
    built_at = path.stat().st_mtime_ns

    def no_build(*args, **kwargs):
        raise AssertionError("the cached library was built again")

    monkeypatch.setenv("TWOLINK_MJ_CACHE", str(cache.parent))
    monkeypatch.setattr(compiled_module.subprocess, "run", no_build)
    again = NonlinearMPC(params, PAPER_QD, spec=SPEC, tau_max=20.0)  # the box is no part of it
    assert again.compiled and path.stat().st_mtime_ns == built_at
    assert library("nmpc_nlp", nmpc._nlp_functions) == path
    assert capsys.readouterr().err == ""
    assert not list(cache.glob("tmp*"))  # the build's temporary folder is gone


@pytest.mark.parametrize(
    ("cc", "said"),
    [
        ("no-such-compiler-here", "no C compiler (cc, gcc or $CC): nmpc_nlp runs on CasADi's VM"),
        ("false", "nmpc_nlp not built (false failed); CasADi's VM runs it"),
    ],
)
def test_without_a_working_compiler_fatrop_keeps_the_virtual_machine(
    params, cache, monkeypatch, capsys, cc, said
):
    monkeypatch.setenv("CC", cc)  # not on PATH, or a compiler that fails every build
    compiled_module._note_once.cache_clear()
    slow = NonlinearMPC(params, PAPER_QD, spec=NMPCSpec(solver="fatrop"), tau_max=50.0)
    assert capsys.readouterr().err.splitlines()[-1] == f"twolink_mj: {said}"
    assert not slow.compiled
    assert not cache.exists() or not list(cache.glob("*.so"))
    tau = slow.control(0.0, *PAPER_Q0, 0.0, 0.0)
    assert slow.log.status == ["solved"] and abs(tau[0]) <= 50.0 and abs(tau[1]) <= 50.0
    # The same NLP again in this process (simulate builds its controller twice): a build that
    # failed is not tried again, and says nothing more.
    again = NonlinearMPC(params, PAPER_QD, spec=NMPCSpec(solver="fatrop"), tau_max=50.0)
    assert not again.compiled
    assert capsys.readouterr().err == ""
