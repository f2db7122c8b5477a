"""CasADi functions compiled to C by the system's compiler into one shared library, cached on disk.

:func:`library` writes the C code of a set of functions (an NLP solver's oracle and the
derivatives it evaluates, :func:`nlp_functions`) into a shared library named by the code's
sha256, cached under ``$XDG_CACHE_HOME/twolink_mj/casadi`` (or ``$TWOLINK_MJ_CACHE/casadi``);
it returns None without a compiler or when a build fails, and the caller keeps CasADi's
virtual machine. What is compiled and why the result is the same is in ``docs/controllers.md``
("The compiled NMPC functions").
"""

from __future__ import annotations

import functools
import hashlib
import os
import shutil
import subprocess
import sys
import tempfile
import time
from collections.abc import Mapping, Sequence
from pathlib import Path

import casadi as ca

# -O1: the NLP's functions ran as fast as with -O2 (the Hessian of the Lagrangian 200 against
# 199 µs per solve, measured) and build in two thirds of the time. No -march=native and no
# contraction, so that the library performs the IEEE double operations as written (no fused
# multiply-adds, which some targets contract to by default).
FLAGS = ("-O1", "-ffp-contract=off", "-shared", "-fPIC")

# The functions an NLP solver evaluates, by the names CasADi's nlpsol looks up in a library it is
# given as its NLP (after the oracle ``nlp``, (x, p) -> (f, g)); ``nlp_grad`` gives the
# multipliers of the result.
NLP_FUNCTIONS = ("nlp_f", "nlp_g", "nlp_grad_f", "nlp_jac_g", "nlp_hess_l", "nlp_grad")


_FAILED: set[Path] = set()
"""Libraries whose build failed in this process (a command may build the same NLP twice)."""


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


@functools.cache
def _note_once(line: str) -> None:
    """Print ``line`` on stderr, once per process (a sweep builds many controllers)."""
    print(line, file=sys.stderr)


def nlp_functions(
    solver: ca.Function, replace: Mapping[str, ca.Function] | None = None
) -> list[ca.Function]:
    """An NLP solver's oracle and the functions of ``NLP_FUNCTIONS`` that it built from it.

    Args:
        solver: the nlpsol Function.
        replace: functions to take instead of the solver's, by name (same inputs, outputs and
            sparsity).
    """
    own = replace or {}
    chosen = [own[name] if name in own else solver.get_function(name) for name in NLP_FUNCTIONS]
    return [solver.oracle(), *chosen]


def source(functions: Sequence[ca.Function]) -> str:
    """C code of the functions, each exported under its name, in one file."""
    gen = ca.CodeGenerator("functions.c", {"with_header": False})
    for f in functions:
        gen.add(f)
    code: str = gen.dump()
    return code


def library(name: str, functions: Sequence[ca.Function]) -> Path | None:
    """The functions compiled into a cached shared library: its path, or None without a compiler.

    A build (a few seconds for the NMPC's NLP) prints one line on stderr first, saying what is
    built and where it is kept, and one when it is done or has failed; later calls with the
    same code find the library and print nothing; a failed build is not tried again in the
    same process. Without a compiler a line says so, once per process.

    Args:
        name: the library's name, before its code's hash.
        functions: what it exports, each by its name.

    Returns:
        The library's path, or None when no C compiler is found or the build fails.
    """
    compiler = c_compiler()
    if compiler is None:
        _note_once(f"twolink_mj: no C compiler (cc, gcc or $CC): {name} runs on CasADi's VM")
        return None
    code = source(functions)
    key = hashlib.sha256(f"{ca.CasadiMeta.version()}\n{FLAGS}\n{code}".encode()).hexdigest()[:24]
    folder = cache_dir()
    path = folder / f"{name}_{key}.so"
    if path.is_file():
        return path
    if path in _FAILED:  # tried in this process already: not again (the same code fails alike)
        return None
    print(
        f"twolink_mj: compiling {name} to C with {Path(compiler).name} (once, a few seconds; "
        f"kept in {folder})",
        file=sys.stderr,
        flush=True,
    )
    start = time.perf_counter()
    try:
        folder.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryDirectory(dir=folder) as tmp:
            c_file = Path(tmp) / f"{name}.c"
            c_file.write_text(code)
            built = Path(tmp) / path.name
            subprocess.run(
                [compiler, *FLAGS, str(c_file), "-o", str(built)], check=True, capture_output=True
            )
            os.replace(built, path)
    except (OSError, subprocess.CalledProcessError) as exc:
        why = (
            f"{Path(compiler).name} failed"
            if isinstance(exc, subprocess.CalledProcessError)
            else exc
        )
        print(f"twolink_mj: {name} not built ({why}); CasADi's VM runs it", file=sys.stderr)
        _FAILED.add(path)
        return None
    print(f"twolink_mj: {name} built in {time.perf_counter() - start:.1f} s", file=sys.stderr)
    return path
