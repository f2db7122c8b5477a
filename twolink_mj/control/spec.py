"""A controller named from outside the package: a spec, its factory, its source's hash.

A spec is ``NAME`` (built in, or an entry point of :data:`ENTRY_POINT_GROUP`),
``path/to/file.py:FACTORY``, ``package.module:FACTORY``, or ``LABEL=SPEC``. :func:`resolve` finds
the factory and records a :class:`ControllerSpec` (with its source's sha256, so that a replay can
refuse a changed source); :func:`build` calls it and :func:`probe` makes a run's first control
call before the run. Details: ``docs/controllers.md`` ("Controller specs").
"""

from __future__ import annotations

import dataclasses
import hashlib
import importlib
import importlib.util
import inspect
import math
import re
import sys
from collections.abc import Callable, Mapping
from importlib import metadata
from pathlib import Path
from typing import Any

from twolink_mj.control.factory import RunSettings, Target
from twolink_mj.control.protocol import Controller
from twolink_mj.errors import ConfigError, TwolinkError
from twolink_mj.plant.params import ArmParams
from twolink_mj.plant.torque_box import TorqueLimits

ENTRY_POINT_GROUP = "twolink_mj.controllers"
KINDS = ("builtin", "file", "module", "entry_point")
_LABEL = re.compile(r"^[A-Za-z_][A-Za-z0-9_.\-]*$")


@dataclasses.dataclass(frozen=True)
class ControllerSpec:
    """How a controller was named, enough to build it again.

    Attributes:
        label: its name in tables, plots, result rows and recordings.
        text: the spec as given, without the label (``file.py:f``, ``pkg.mod:f`` or ``NAME``).
        kind: one of :data:`KINDS`.
        params: keyword parameters passed to the factory (JSON values).
        source: the absolute path of the factory's source file; None for a built-in.
        sha256: the hex sha256 of ``source``; None for a built-in.
        factory: the callable found (not compared, not stored).
    """

    label: str
    text: str
    kind: str
    params: Mapping[str, Any] = dataclasses.field(default_factory=dict)
    source: str | None = None
    sha256: str | None = None
    factory: Callable[..., Any] | None = dataclasses.field(default=None, compare=False, repr=False)

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise ConfigError(f"controller spec kind = {self.kind!r}; valid: {KINDS}")

    @property
    def named(self) -> str:
        """The full spec text, ``LABEL=TEXT`` where the label is not the default."""
        return self.text if self.label == default_label(self.text) else f"{self.label}={self.text}"

    def __reduce__(self) -> tuple[Any, ...]:
        """Pickled without a user's factory, found again on unpickling (a sweep's worker)."""
        fields = (self.label, self.text, self.kind, dict(self.params), self.source, self.sha256)
        if self.kind == "builtin":
            return (ControllerSpec, (*fields, self.factory))
        return (_found_again, fields)

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready form, for a manifest."""
        return {
            "label": self.label,
            "spec": self.text,
            "kind": self.kind,
            "params": dict(self.params),
            "source": self.source,
            "sha256": self.sha256,
        }

    def check_source(self) -> None:
        """Refuse a factory whose source file is gone or differs from the one recorded.

        Raises:
            ConfigError: naming the file and the recorded and present hashes.
        """
        if self.source is None or self.sha256 is None:
            return
        try:
            now = file_sha256(Path(self.source))
        except OSError as exc:
            raise ConfigError(
                f"controller {self.named!r}: its source {self.source} (sha256 {self.sha256}) "
                f"cannot be read ({exc.strerror or exc})"
            ) from None
        if now != self.sha256:
            raise ConfigError(
                f"controller {self.named!r}: its source {self.source} changed since the run "
                f"(sha256 {now}, the run had {self.sha256}); restore that file to replay it"
            )


def file_sha256(path: Path) -> str:
    """The hex sha256 of a file's bytes."""
    return hashlib.sha256(path.read_bytes()).hexdigest()


def split_label(text: str) -> tuple[str, str]:
    """``(label, spec)`` of ``LABEL=SPEC`` or of a bare ``SPEC`` (its default label)."""
    text = text.strip()
    head, sep, rest = text.partition("=")
    if sep and _LABEL.match(head) and rest.strip():
        return head, rest.strip()
    return default_label(text), text


def default_label(text: str) -> str:
    """A spec's name when none is given: the factory's name, or the built-in's or entry point's."""
    return text.rsplit(":", 1)[1] if ":" in text else text


def resolve(
    text: str,
    *,
    builtins: Mapping[str, Callable[..., Any]] | None = None,
    params: Mapping[str, Any] | None = None,
) -> ControllerSpec:
    """The spec ``text`` (see the module docstring) with its factory found.

    Args:
        text: ``[LABEL=]NAME``, ``[LABEL=]path/file.py:FACTORY`` or ``[LABEL=]module:FACTORY``.
        builtins: the built-in factories by name (they win over entry points); None: none
            (the catalogue's: :data:`twolink_mj.experiments.catalog.controllers.BUILTIN_FACTORIES`).
        params: keyword parameters for the factory.

    Raises:
        ConfigError: naming the spec: no such file, module, attribute or entry point, a file
            that fails to import, or an attribute that is not callable.
    """
    label, spec = split_label(text)
    params = dict(params or {})
    builtins = {} if builtins is None else builtins
    if not spec:
        raise ConfigError("controller spec '': give a name, FILE.py:FACTORY or MODULE:FACTORY")
    if ":" not in spec:
        if spec in builtins:
            return ControllerSpec(label, spec, "builtin", params, factory=builtins[spec])
        factory = _entry_point(spec, builtins)
        kind = "entry_point"
    else:
        where, _, attr = spec.rpartition(":")
        is_file = where.endswith(".py") or "/" in where or "\\" in where
        module = _import_file(spec, where) if is_file else _import_module(spec, where)
        if not attr or not hasattr(module, attr):
            names = sorted(n for n, v in vars(module).items() if callable(v) and n[0] != "_")
            raise ConfigError(
                f"controller {spec!r}: {where} has no attribute {attr!r}; its callables: "
                f"{', '.join(names) or 'none'}"
            )
        factory = getattr(module, attr)
        kind = "file" if is_file else "module"
        if is_file:  # the absolute path, so that a replay finds it from any folder
            spec = f"{Path(where).expanduser().resolve()}:{attr}"
    if not callable(factory):
        raise ConfigError(f"controller {spec!r}: {type(factory).__name__} is not callable")
    source = _source_of(factory)
    sha = None if source is None else file_sha256(source)
    return ControllerSpec(
        label, spec, kind, params, None if source is None else str(source), sha, factory
    )


def from_dict(
    record: Mapping[str, Any], *, builtins: Mapping[str, Callable[..., Any]]
) -> ControllerSpec:
    """A spec recorded by :meth:`ControllerSpec.as_dict`, found again and its source checked.

    Raises:
        ConfigError: the factory cannot be found, or its source changed or is gone.
    """
    try:
        label, text, params = str(record["label"]), str(record["spec"]), dict(record["params"])
    except (KeyError, TypeError, ValueError) as exc:
        raise ConfigError(f"a recorded controller spec {record!r} is malformed ({exc})") from None
    recorded = ControllerSpec(
        label,
        text,
        str(record.get("kind", "builtin")),
        params,
        record.get("source"),
        record.get("sha256"),
    )
    recorded.check_source()  # before importing it: a changed file is never run
    try:
        found = resolve(f"{label}={text}", builtins=builtins, params=params)
    except ConfigError as exc:
        where = "" if recorded.source is None else f" {recorded.source} (sha256 {recorded.sha256})"
        raise ConfigError(f"{exc}; the run's controller{where} cannot be imported") from None
    if recorded.sha256 is not None and found.sha256 != recorded.sha256:
        raise ConfigError(
            f"controller {recorded.named!r}: it now comes from {found.source} (sha256 "
            f"{found.sha256}), the run's from {recorded.source} (sha256 {recorded.sha256})"
        )
    return found


def build(
    spec: ControllerSpec,
    model: ArmParams,
    target: Target,
    limits: TorqueLimits | None,
    run: RunSettings,
    **tuning: Any,
) -> Any:
    """The factory's controller for one run; anything it raises becomes a ConfigError.

    Raises:
        ConfigError: naming the spec: the factory raised, or returned no controller.
    """
    assert spec.factory is not None, "resolve() the spec first"
    try:
        ctrl = spec.factory(model, target, limits, run, **tuning, **spec.params)
    except TwolinkError as exc:
        raise ConfigError(f"controller {spec.named!r}: {exc}") from None
    except Exception as exc:
        raise ConfigError(
            f"controller {spec.named!r}: its factory raised {type(exc).__name__}: {exc}"
        ) from None
    if not isinstance(ctrl, Controller):
        raise ConfigError(
            f"controller {spec.named!r}: its factory returned a {type(ctrl).__name__}, not a "
            "controller (an object with reset(t0, q, qdot) and control(t, q1, q2, w1, w2))"
        )
    return ctrl


def probe(
    named: str, ctrl: Any, t0: float, q: tuple[float, float], qdot: tuple[float, float]
) -> None:
    """Make a run's first calls, ``reset`` and ``control`` at the initial state, and check them.

    Call it on a controller built for the check alone (its state is then spent).

    Raises:
        ConfigError: naming the spec: a call raised, or ``control`` returned other than 2 or 4
            finite numbers.
    """
    try:
        ctrl.reset(t0, q, qdot)
        out = ctrl.control(t0, q[0], q[1], qdot[0], qdot[1])
    except TwolinkError as exc:
        raise ConfigError(f"controller {named!r}: at its first call: {exc}") from None
    except Exception as exc:
        raise ConfigError(
            f"controller {named!r}: its first call raised {type(exc).__name__}: {exc}"
        ) from None
    try:
        values = [float(x) for x in out]
    except (TypeError, ValueError):
        raise ConfigError(
            f"controller {named!r}: control() returned {out!r}; give (tau1, tau2) [N m] or "
            "(tau1, tau2, v1, v2)"
        ) from None
    if len(values) not in (2, 4):
        raise ConfigError(
            f"controller {named!r}: control() returned {len(values)} values {out!r}; give "
            "(tau1, tau2) [N m] or (tau1, tau2, v1, v2)"
        )
    if not all(math.isfinite(v) for v in values):
        raise ConfigError(
            f"controller {named!r}: control() returned {out!r} at t = {t0:g} s, q = {q}: "
            "every value must be finite"
        )


def _found_again(
    label: str,
    text: str,
    kind: str,
    params: dict[str, Any],
    source: str | None,
    sha256: str | None,
) -> ControllerSpec:
    """A user's spec in another process: its factory imported again, its source checked."""
    spec = from_dict(
        {"label": label, "spec": text, "kind": kind, "params": params, "source": source,
         "sha256": sha256},
        builtins={},
    )  # fmt: skip
    return spec


def _entry_point(name: str, builtins: Mapping[str, Any]) -> Any:
    found = [ep for ep in metadata.entry_points(group=ENTRY_POINT_GROUP) if ep.name == name]
    if not found:
        installed = sorted(ep.name for ep in metadata.entry_points(group=ENTRY_POINT_GROUP))
        eps = ", ".join(installed) or "none installed"
        raise ConfigError(
            f"unknown controller {name!r}: not a built-in ({', '.join(builtins)}), not an "
            f"installed entry point of {ENTRY_POINT_GROUP} ({eps}), "
            "and not FILE.py:FACTORY or MODULE:FACTORY"
        )
    try:
        return found[0].load()
    except Exception as exc:
        raise ConfigError(
            f"controller {name!r}: its entry point {found[0].value} failed to load "
            f"({type(exc).__name__}: {exc})"
        ) from None


def _import_file(spec: str, where: str) -> Any:
    path = Path(where).expanduser().resolve()
    if not path.is_file():
        raise ConfigError(f"controller {spec!r}: no file {where!r} (resolved to {path})")
    key = hashlib.sha256(f"{path}\0{file_sha256(path)}".encode()).hexdigest()
    name = f"twolink_user_{path.stem}_{key[:12]}"
    if name in sys.modules:  # the same file, unchanged: imported once per process
        return sys.modules[name]
    loader_spec = importlib.util.spec_from_file_location(name, path)
    if loader_spec is None or loader_spec.loader is None:
        raise ConfigError(f"controller {spec!r}: {where!r} is not a Python file")
    module = importlib.util.module_from_spec(loader_spec)
    sys.modules[name] = module  # before running it: its classes pickle by this name
    try:
        loader_spec.loader.exec_module(module)
    except Exception as exc:
        del sys.modules[name]
        raise ConfigError(
            f"controller {spec!r}: importing {where} raised {type(exc).__name__}: {exc}"
        ) from None
    return module


def _import_module(spec: str, where: str) -> Any:
    try:
        return importlib.import_module(where)
    except ModuleNotFoundError as exc:
        raise ConfigError(f"controller {spec!r}: no module {exc.name!r} to import") from None
    except Exception as exc:
        raise ConfigError(
            f"controller {spec!r}: importing {where} raised {type(exc).__name__}: {exc}"
        ) from None


def _source_of(factory: Any) -> Path | None:
    try:
        path = inspect.getsourcefile(factory)
    except TypeError:
        path = None
    return None if path is None else Path(path).resolve()
