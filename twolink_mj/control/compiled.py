"""CasADi functions compiled to C, with the derivatives an NLP solver asks of them, cached on disk.

:func:`compiled` builds a function of ``(x, u)`` and the derivatives CasADi's MX rules call
into a shared library named by the code's sha256, cached under
``$XDG_CACHE_HOME/twolink_mj/casadi`` (or ``$TWOLINK_MJ_CACHE/casadi``); it returns None
without a compiler or when a build fails, and the caller keeps CasADi's virtual machine. What
is compiled and why the result is the same is in ``docs/controllers.md`` ("The compiled NMPC
functions").
"""

from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
import tempfile
from pathlib import Path

import casadi as ca

# -O1: the map's Hessian ran as fast as with -O2 or -O3 (93 against 97 and 106 µs for 20 stages,
# measured), and builds in two thirds of the time. No -march=native and no contraction, so that
# the library performs the IEEE double operations as written (no fused multiply-adds, which
# some targets contract to by default).
FLAGS = ("-O1", "-ffp-contract=off", "-shared", "-fPIC")


def cache_dir() -> Path:
    """Where compiled libraries are kept."""
    root = os.environ.get("TWOLINK_MJ_CACHE")
    if root:
        return Path(root) / "casadi"
    xdg = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(xdg) / "twolink_mj" / "casadi"


def c_compiler() -> str | None:
    """The C compiler to build with: ``$CC``, else ``cc`` or ``gcc`` on ``PATH``; None if none."""
    named = os.environ.get("CC")
    if named:
        return shutil.which(named)
    return shutil.which("cc") or shutil.which("gcc")


def _source(f: ca.Function) -> str:
    """C code of ``f`` and of the derivatives that an MX expression calling it needs."""
    gen = ca.CodeGenerator(f"{f.name()}.c", {"with_header": False})
    adjoint = f.reverse(1)
    for g in (f, adjoint, f.jacobian(), adjoint.jacobian()):
        gen.add(g)
    code: str = gen.dump()
    return code


def compiled(f: ca.Function) -> ca.Function | None:
    """``f`` (an SX function) loaded from a compiled, cached library, or None without a compiler.

    Args:
        f: the function; its name names the library's entry points.

    Returns:
        An external function with the values of ``f`` and the derivatives described in the
        module docstring, or None when no C compiler is found or the build fails.
    """
    compiler = c_compiler()
    if compiler is None:
        return None
    code = _source(f)
    key = hashlib.sha256(f"{ca.CasadiMeta.version()}\n{FLAGS}\n{code}".encode()).hexdigest()[:24]
    folder = cache_dir()
    library = folder / f"{f.name()}_{key}.so"
    if not library.is_file():
        try:
            folder.mkdir(parents=True, exist_ok=True)
            with tempfile.TemporaryDirectory(dir=folder) as tmp:
                source = Path(tmp) / f"{f.name()}.c"
                source.write_text(code)
                built = Path(tmp) / library.name
                subprocess.run(
                    [compiler, *FLAGS, str(source), "-o", str(built)],
                    check=True,
                    capture_output=True,
                )
                os.replace(built, library)
        except (OSError, subprocess.CalledProcessError):
            return None
    return ca.external(f.name(), str(library))
