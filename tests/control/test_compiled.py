"""CasADi functions compiled to C: the virtual machine's values, the cache, and the fallback."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from twolink_mj.control import compiled as compiled_module
from twolink_mj.control.compiled import c_compiler, compiled
from twolink_mj.control.nmpc import NMPCSpec, NonlinearMPC, rk4_map
from twolink_mj.runs.config import PAPER_Q0, PAPER_QD

needs_cc = pytest.mark.skipif(c_compiler() is None, reason="no C compiler on PATH")


@pytest.fixture
def cache(tmp_path, monkeypatch):
    monkeypatch.setenv("TWOLINK_MJ_CACHE", str(tmp_path))
    return tmp_path / "casadi"


def _values(f: ca.Function, args: list[np.ndarray]) -> list[np.ndarray]:
    out = f.call([ca.DM(a) for a in args])
    return [np.asarray(o.full()) for o in out]


@pytest.fixture(scope="module")
def built(params, tmp_path_factory):
    """rk4_map's library, compiled once for the module into a cache of its own (gcc takes some
    3 s of CPU): its cache folder and the loaded function."""
    with pytest.MonkeyPatch.context() as mp:
        root = tmp_path_factory.mktemp("compiled")
        mp.setenv("TWOLINK_MJ_CACHE", str(root))
        fast = compiled(rk4_map(params, 0.05, 2))
    return root / "casadi", fast


@needs_cc
def test_compiled_map_and_derivatives_equal_the_virtual_machine_to_the_bit(params, rng, built):
    # Slow by nature (in its fixture): gcc builds the RK4 map's library once for the module.
    cache, fast = built
    f = rk4_map(params, 0.05, 2)
    assert fast is not None
    assert len(list(cache.glob("F_*.so"))) == 1
    adjoint = f.reverse(1)
    pairs = [(f, fast), (adjoint, fast.reverse(1)), (f.jacobian(), fast.jacobian())]
    pairs.append((adjoint.jacobian(), fast.reverse(1).jacobian()))
    for reference, loaded in pairs:
        assert loaded.name() == reference.name()
        for _ in range(20):
            args = [rng.uniform(-3.0, 3.0, reference.size_in(i)) for i in range(reference.n_in())]
            for a, b in zip(_values(reference, args), _values(loaded, args), strict=True):
                np.testing.assert_array_equal(a, b)


@needs_cc
def test_a_library_is_built_once_and_found_again(params, built, monkeypatch):
    cache, fast = built
    assert fast is not None
    (library,) = cache.glob("F_*.so")
    built_at = library.stat().st_mtime_ns

    def no_build(*args, **kwargs):
        raise AssertionError("the cached library was built again")

    monkeypatch.setenv("TWOLINK_MJ_CACHE", str(cache.parent))
    monkeypatch.setattr(compiled_module.subprocess, "run", no_build)
    again = compiled(rk4_map(params, 0.05, 2))
    assert again is not None and library.stat().st_mtime_ns == built_at
    assert not list(cache.glob("tmp*"))  # the build's temporary folder is gone


@pytest.mark.parametrize("cc", ["no-such-compiler-here", "false"])
def test_without_a_working_compiler_fatrop_keeps_the_virtual_machine(
    params, cache, monkeypatch, cc
):
    monkeypatch.setenv("CC", cc)  # not on PATH, or a compiler that fails every build
    assert compiled(rk4_map(params, 0.05, 2)) is None
    assert not cache.exists() or not list(cache.glob("*.so"))
    slow = NonlinearMPC(params, PAPER_QD, spec=NMPCSpec(solver="fatrop"), tau_max=50.0)
    assert not slow.compiled
    tau = slow.control(0.0, *PAPER_Q0, 0.0, 0.0)
    assert slow.log.status == ["solved"] and abs(tau[0]) <= 50.0 and abs(tau[1]) <= 50.0
