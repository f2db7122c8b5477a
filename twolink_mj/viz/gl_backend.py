"""Choosing MuJoCo's OpenGL backend for offscreen rendering, headless by default.

MuJoCo's Python package reads ``MUJOCO_GL`` once, when ``mujoco`` is first imported, and an
unknown value makes that import itself fail. :func:`prepare_environment` therefore runs when
``twolink_mj`` is imported, before anything imports ``mujoco``: with nothing set and no display
it selects EGL, and it keeps an invalid value from breaking the import so that only rendering
fails, with a message that names the fix. :func:`open_context` then creates the GL context for
the backend the environment asks for at the time of rendering, independently of what ``mujoco``
bound at import.
"""

from __future__ import annotations

import importlib
import os
import platform
import sys
import warnings
from collections.abc import MutableMapping
from typing import Any

from twolink_mj.errors import TwolinkError

HEADLESS_BACKEND = "egl"
_DISABLED = ("disable", "disabled", "off", "false", "0")
_ENABLED = ("enable", "enabled", "on", "true", "1", "")
# Which module of the mujoco package provides each backend's GLContext; MuJoCo itself maps glx
# and wgl to its GLFW context.
_MODULES = {
    "egl": "mujoco.egl",
    "osmesa": "mujoco.osmesa",
    "glfw": "mujoco.glfw",
    "glx": "mujoco.glfw",
    "wgl": "mujoco.glfw",
    "cgl": "mujoco.cgl",
}
_PLATFORM_BACKENDS = {
    "Linux": ("egl", "osmesa", "glfw", "glx"),
    "Darwin": ("cgl", "glfw"),
    "Windows": ("glfw", "wgl"),
}
FIX = (
    "for headless rendering set MUJOCO_GL=egl (Debian/Ubuntu: apt-get install libegl1 "
    "libgl1-mesa-dri), or unset MUJOCO_GL to let twolink choose"
)


class RenderError(TwolinkError):
    """No OpenGL context could be created for rendering; the message names the fix."""


def _valid_backends() -> tuple[str, ...]:
    return _PLATFORM_BACKENDS.get(platform.system(), ("glfw",))


def has_display(environ: MutableMapping[str, str] | None = None) -> bool:
    """True where a window system is available (always outside Linux)."""
    env = os.environ if environ is None else environ
    if platform.system() != "Linux":
        return True
    return bool(env.get("DISPLAY") or env.get("WAYLAND_DISPLAY"))


def prefer_headless(environ: MutableMapping[str, str] | None = None) -> None:
    """Set ``MUJOCO_GL=egl`` when it is unset (or empty) and there is no display."""
    env = os.environ if environ is None else environ
    if not env.get("MUJOCO_GL", "").strip() and not has_display(env):
        env["MUJOCO_GL"] = HEADLESS_BACKEND


def prepare_environment() -> None:
    """Run before the first ``import mujoco``: default to EGL when headless, survive a bad value.

    An unknown ``MUJOCO_GL`` makes ``import mujoco`` raise; here mujoco is imported with
    rendering disabled instead and the user's value is put back, so that every command that does
    not render still works and :func:`open_context` can report the bad value.
    """
    prefer_headless()
    requested = os.environ.get("MUJOCO_GL")
    if requested is None or _backend_name(requested) is not None:
        return
    import_mujoco_without_gl()


def import_mujoco_without_gl() -> None:
    """Import mujoco with its own OpenGL binding disabled, then put ``MUJOCO_GL`` back.

    Only mujoco's ``GLContext`` (and the ``mujoco.Renderer`` built on it) take the backend
    ``MUJOCO_GL`` names at import; twolink renders through :func:`open_context`, which imports
    the backend's module itself when it renders. A process that uses neither skips importing
    the backend (PyOpenGL's EGL: about 45 ms of a ``twolink simulate``, issue 21). Does
    nothing once mujoco is imported.
    """
    if "mujoco" in sys.modules:
        return
    requested = os.environ.get("MUJOCO_GL")
    os.environ["MUJOCO_GL"] = "disable"
    try:
        importlib.import_module("mujoco")
    finally:
        if requested is None:
            os.environ.pop("MUJOCO_GL", None)
        else:
            os.environ["MUJOCO_GL"] = requested


def _backend_name(value: str) -> str | None:
    """The backend a ``MUJOCO_GL`` value selects, ``"disable"``, or None if it is invalid."""
    v = value.strip().lower()
    if v in _DISABLED:
        return "disable"
    if v in _ENABLED:
        return "glfw" if has_display() else HEADLESS_BACKEND
    return v if v in _valid_backends() else None


def resolve_backend() -> str:
    """The backend to render with, from ``MUJOCO_GL`` (EGL when unset and headless).

    Raises:
        RenderError: if ``MUJOCO_GL`` is invalid on this platform or disables rendering.
    """
    prefer_headless()
    value = os.environ.get("MUJOCO_GL", "")
    name = _backend_name(value)
    if name is None:
        raise RenderError(
            f"MUJOCO_GL={value!r} is not an OpenGL backend MuJoCo knows (valid on "
            f"{platform.system()}: {', '.join(_valid_backends())}); {FIX}"
        )
    if name == "disable":
        raise RenderError(f"MUJOCO_GL={value!r} disables rendering; {FIX}")
    return name


_WORKS: set[str] = set()  # the backends check_rendering has seen work in this process


def check_rendering() -> str:
    """Refuse a backend that cannot render, before a command does any work or makes a folder.

    Resolves ``MUJOCO_GL`` (:func:`resolve_backend`), then creates a small GL context and
    MuJoCo's rendering context on an empty model, and frees both: a missing library (osmesa
    without libosmesa6) or display (glfw without one) is found here, not after the run. Once
    per backend and process.

    Returns:
        The backend's name.

    Raises:
        RenderError: as :func:`open_context`.
    """
    backend = resolve_backend()
    if backend not in _WORKS:
        import mujoco

        gl, mjr = open_context(mujoco.MjModel.from_xml_string("<mujoco/>"), 8, 8, 100)
        mjr.free()
        _free_quietly(gl)
        _WORKS.add(backend)
    return backend


def _new_context(module: Any, width: int, height: int) -> Any:
    """``module.GLContext(width, height)``, without a failed one's ``Exception ignored``.

    MuJoCo's GLContext classes free ``self._context`` in ``__del__``; an ``__init__`` that fails
    before setting it (osmesa without its library) would make that raise AttributeError when
    the object is collected, which Python prints as ``Exception ignored in: GLContext.__del__``.
    """
    cls = module.GLContext
    gl = cls.__new__(cls)
    try:
        gl.__init__(width, height)
    except BaseException:
        vars(gl).setdefault("_context", None)
        raise
    return gl


def open_context(model: Any, width: int, height: int, font_scale: int) -> tuple[Any, Any]:
    """Create and make current a GL context, then MuJoCo's rendering context on it.

    Args:
        model: the ``mujoco.MjModel`` to render; its offscreen buffer must hold width x height.
        width: largest image width [px].
        height: largest image height [px].
        font_scale: a ``mujoco.mjtFontScale`` value for the text overlay.

    Returns:
        ``(gl_context, mjr_context)``; free both (``.free()``) when done.

    Raises:
        RenderError: naming the backend, what failed and the fix.
    """
    import mujoco

    backend = resolve_backend()
    gl = None
    with warnings.catch_warnings(record=True) as caught:
        # GLFW reports a missing display as a warning and a null window, not an exception.
        warnings.simplefilter("always")
        try:
            module = importlib.import_module(_MODULES[backend])
            gl = _new_context(module, width, height)
            gl.make_current()
            mjr = mujoco.MjrContext(model, font_scale)
        except Exception as exc:  # ImportError, OSError, AttributeError, mujoco.FatalError
            if gl is not None:
                _free_quietly(gl)
            messages = dict.fromkeys(str(w.message) for w in caught)  # GLFW repeats itself
            details = "; ".join([*messages, f"{type(exc).__name__}: {exc}"])
            hint = FIX
            if backend in ("glfw", "glx") and not has_display():
                hint = "there is no display (DISPLAY is unset); " + FIX
            raise RenderError(
                f"could not start OpenGL rendering with MUJOCO_GL={backend!r} ({details}); {hint}"
            ) from exc
    mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN, mjr)
    return gl, mjr


def _free_quietly(gl: Any) -> None:
    try:
        gl.free()
    except Exception:  # noqa: BLE001 - already reporting the error that matters
        pass
