"""The run folder: what ``twolink simulate`` (and the other commands) write, and how it reads back.

:func:`write_run` writes ``trajectory.npz``, ``metrics.json``, any extra files such as the
recording, then ``manifest.json`` last, and :func:`read_run` reads the folder back.
:func:`run_folder` makes, locks and claims an output folder for one kind of run (:data:`KINDS`),
refusing one that holds another kind, or anything that is not a run, unless ``overwrite``. The
folder's transactions (lock, staging, journal, atomic writes) are :mod:`twolink_mj.runs.staging`.
"""

from __future__ import annotations

import contextlib
import dataclasses
import hashlib
import json
import os
from collections.abc import Callable, Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from twolink_mj.control.spec import ControllerSpec
from twolink_mj.errors import ConfigError
from twolink_mj.plant.mjcf import DEFAULT_MODEL_PATH
from twolink_mj.plant.params import unmodeled
from twolink_mj.runs.config import RunResult
from twolink_mj.runs.staging import (
    MANIFEST,
    StagedRun,
    atomic_write,
    is_machinery,
    manifest,
    output_lock,
    set_aside,
    staged_run,
    write_json,
)
from twolink_mj.sim.trajectory import Trajectory

Array = NDArray[np.float64]

TRAJECTORY = "trajectory.npz"
METRICS = "metrics.json"
SWEEP_PLAN = "sweep.json"  # a sweep's plan, there from its start (experiments/sweep/store.py)
# The kinds of run folder, by the command that writes them.
KINDS = ("simulate", "compare", "sweep", "reproduce-paper")


def check_writable(path: str | Path, *, flag: str = "out") -> Path:
    """Refuse a folder that could not be made and written, without creating anything.

    Raises:
        ConfigError: naming the folder and the reason.
    """
    out = Path(path)
    probe = out
    while not probe.exists():
        if probe.parent == probe:
            break
        probe = probe.parent
    reason = None
    if probe.exists() and not probe.is_dir():
        reason = f"{str(probe)!r} is not a folder"
    elif not os.access(probe, os.W_OK | os.X_OK):
        reason = f"{str(probe)!r} is not writable"
    if reason is not None:
        raise ConfigError(
            f"output dir {str(out)!r} cannot be written ({reason}); pass {flag} with a writable "
            "folder",
            param=flag,
        )
    return out


def prepare_output_dir(path: str | Path, *, flag: str = "out") -> Path:
    """Create the output folder if needed and prove it is writable, before any work is done.

    Raises:
        ConfigError: naming the folder and the reason it cannot be written.
    """
    out = Path(path)
    check_writable(out, flag=flag)
    try:
        out.mkdir(parents=True, exist_ok=True)
        probe = out / f".write-probe-{os.getpid()}"
        probe.write_bytes(b"")
        probe.unlink()
    except OSError as exc:
        reason = exc.strerror or str(exc)
        raise ConfigError(
            f"output dir {str(out)!r} cannot be written ({reason}); "
            f"pass {flag} with a writable folder",
            param=flag,
        ) from exc
    return out


@dataclasses.dataclass(frozen=True)
class Contents:
    """What an output folder holds, its machinery (lock, staging folders) left out.

    Attributes:
        kind: the command whose run it is (one of :data:`KINDS`), or None: empty, or not a run.
        names: its top-level entries, sorted (folders end in ``/``).
        note: why a folder with a manifest is not a run, or "".
    """

    kind: str | None
    names: tuple[str, ...]
    note: str = ""

    @property
    def empty(self) -> bool:
        """True for a folder with nothing in it (or none at all)."""
        return not self.names

    def describe(self) -> str:
        """``a simulate run (manifest.json, run.rrd, ...)``, as a message says it."""
        shown = ", ".join(self.names[:4]) + (", ..." if len(self.names) > 4 else "")
        if self.kind is not None:
            what = "a sweep" if self.kind == "sweep" else f"a {self.kind} run"
            return f"{what} ({shown})"
        n = len(self.names)
        what = self.note or ("an entry that is" if n == 1 else f"{n} entries that are")
        return f"{what} not a twolink run ({shown})"


def folder_contents(path: str | Path) -> Contents:
    """What ``path`` holds: nothing, a run of one of :data:`KINDS`, or files that are not a run.

    A run is named by its manifest's ``kind``; a manifest written before manifests had one is
    recognised by its entries, and a sweep by its plan (``sweep.json``, there from its start).
    """
    out = Path(path)
    try:
        entries = sorted(p for p in out.iterdir() if not is_machinery(p.name))
    except (FileNotFoundError, NotADirectoryError):
        return Contents(None, ())
    names = tuple(p.name + ("/" if p.is_dir() else "") for p in entries)
    if not names:
        return Contents(None, ())
    present = {p.name for p in entries}
    if MANIFEST not in present:
        return Contents("sweep" if SWEEP_PLAN in present else None, names)
    try:
        info = json.loads((out / MANIFEST).read_text())
    except (OSError, ValueError):
        info = None
    if not isinstance(info, dict):
        return Contents(None, names, f"{MANIFEST} is unreadable:")
    kind = _kind_of(info, present)
    return Contents(kind, names, "" if kind else f"{MANIFEST} is a manifest of")


def _kind_of(info: dict[str, Any], present: set[str]) -> str | None:
    kind = info.get("kind")
    if isinstance(kind, str):
        return kind if kind in KINDS else None
    params = info.get("parameters")
    if SWEEP_PLAN in present or "tasks" in info:
        return "sweep"
    if "controllers" in info and "limits" in info:
        return "compare"
    if isinstance(params, dict) and "w0s_rad_s" in params:
        return "reproduce-paper"
    if isinstance(params, dict) and ("rows" in info or TRAJECTORY in present):
        return "simulate"
    return None


def check_claim(out: str | Path, kind: str, *, overwrite: bool = False, flag: str = "out") -> bool:
    """Refuse a folder that holds another kind of run, or anything that is not a run.

    Args:
        out: the output folder.
        kind: the kind of run about to be written (one of :data:`KINDS`).
        overwrite: replace whatever the folder holds (the caller then does).
        flag: the parameter (or option) that named the folder, for the message.

    Returns:
        True when the folder holds something (of any kind) that ``overwrite`` replaces.

    Raises:
        ConfigError: naming what the folder holds, and ``--overwrite``.
    """
    out = Path(out)
    contents = folder_contents(out)
    if contents.empty:
        return False
    if overwrite:
        return True
    if contents.kind == kind:
        return False
    raise ConfigError(
        f"output dir {str(out)!r} holds {contents.describe()}; twolink {kind} would mix its "
        f"files with them or delete them: choose another {flag}, or pass overwrite=True to "
        "replace what it holds",
        param=flag,
    )


@dataclasses.dataclass(frozen=True)
class RunFolder:
    """An output folder, made, locked and claimed for one run (:func:`run_folder`).

    Attributes:
        path: the folder.
        kind: the run's kind (one of :data:`KINDS`).
        replace: True with ``--overwrite`` on a folder that held something: the commit
            removes every old file, not only the previous run's.
    """

    path: Path
    kind: str
    replace: bool = False

    def staged(
        self, *, parameters: Mapping[str, Any] | None = None, keep: Sequence[str] = ()
    ) -> contextlib.AbstractContextManager[StagedRun]:
        """:func:`staged_run` of this folder, with its kind and ``replace``."""
        return staged_run(
            self.path, kind=self.kind, parameters=parameters, keep=keep, replace=self.replace
        )

    def clear(self) -> RunFolder:
        """Remove what the folder holds now, for a command that writes into it as it goes.

        A sweep writes its plan and parts in place, so ``--overwrite`` cannot wait for the
        commit: the old entries are renamed into ``.replaced-<pid>/`` with SIGINT and SIGTERM
        held back (renames in one folder: no half-moved folder), then removed; a run killed
        meanwhile leaves that hidden folder, which the next lock removes.

        Returns:
            This folder, with nothing left to replace.
        """
        set_aside(self.path)
        return dataclasses.replace(self, replace=False)


@contextlib.contextmanager
def run_folder(
    path: str | Path, kind: str, *, overwrite: bool = False, flag: str = "out"
) -> Iterator[RunFolder]:
    """Make ``path`` if needed, lock it, and claim it for a run of ``kind`` (:func:`check_claim`).

    The one rule for every command's folder: a run never mixes its files with another
    command's, nor deletes them, unless ``overwrite`` asks (``--overwrite``); a rerun of the same
    command replaces its previous run (a sweep resumes). Folders this made are removed again
    when the block leaves them empty (a refusal, or a failure before anything was written).

    Raises:
        ConfigError: the folder cannot be written, is in use, or holds something else.
    """
    out = Path(path)
    with made_dirs(out, flag=flag):
        with output_lock(out):
            replace = check_claim(out, kind, overwrite=overwrite, flag=flag)
            yield RunFolder(out, kind, replace)


@contextlib.contextmanager
def made_dirs(path: str | Path, *, flag: str = "out") -> Iterator[Path]:
    """:func:`prepare_output_dir` for the block; the folders it made are removed if left empty."""
    out = Path(path)
    made = []
    probe = out.absolute()
    while not probe.exists() and probe.parent != probe:
        made.append(probe)
        probe = probe.parent
    prepare_output_dir(out, flag=flag)
    try:
        yield out
    finally:
        for folder in made:  # deepest first
            try:
                folder.rmdir()
            except OSError:
                break


def save_trajectory(path: str | Path, traj: Trajectory, **extra: Array) -> Path:
    """Write the trajectory arrays (and any ``extra`` arrays) to an ``.npz``, atomically."""

    def write(tmp: Path) -> None:
        with open(tmp, "wb") as fh:
            arrays: dict[str, Any] = {**traj.arrays(), **extra}
            np.savez(
                fh,
                **arrays,
                timestep=traj.timestep,
                control_every=traj.control_every,
                complete=traj.complete,
            )

    return atomic_write(path, write)


def load_trajectory(path: str | Path) -> Trajectory:
    """Read a ``trajectory.npz`` written by :func:`save_trajectory`.

    Raises:
        ConfigError: if the file is missing or not a trajectory.
    """
    return _load_arrays(Path(path))[0]


def _load_arrays(path: Path) -> tuple[Trajectory, dict[str, Array]]:
    """The trajectory of an ``.npz`` and its other arrays."""
    if not path.is_file():
        raise ConfigError(f"no trajectory file at {str(path)!r}")
    try:
        with np.load(path, allow_pickle=False) as z:
            arrays = {k: z[k] for k in z.files}
    except Exception as exc:  # a truncated zip raises BadZipFile, EOFError, ...
        raise ConfigError(
            f"{str(path)!r} is not a readable .npz ({type(exc).__name__}: {exc}); "
            "write it again with twolink simulate"
        ) from exc
    try:
        if "timestep" in arrays:
            timestep = float(arrays["timestep"])
        else:
            timestep = float(np.diff(np.asarray(arrays["t"], dtype=float)[:2]).item())
        traj = Trajectory.from_arrays(
            arrays,
            timestep=timestep,
            control_every=int(arrays.get("control_every", 1)),
            complete=bool(arrays.get("complete", True)),
        )
    except (KeyError, TypeError, ValueError) as exc:
        raise ConfigError(
            f"{str(path)!r} is not a trajectory written by twolink ({exc}); "
            "write it again with twolink simulate"
        ) from exc
    meta = {"timestep", "control_every", "complete", *Trajectory.ARRAYS}
    return traj, {k: v for k, v in arrays.items() if k not in meta}


def save_run_trajectory(path: str | Path, result: RunResult) -> Path:
    """The trajectory of a run, with the ideal linear loop's ``q_linear``/``qdot_linear``."""
    return save_trajectory(
        path, result.trajectory, q_linear=result.q_linear, qdot_linear=result.qdot_linear
    )


def write_run(
    out: str | Path,
    result: RunResult,
    *,
    status: str = "complete",
    elapsed: float | None = None,
    extras: Sequence[Callable[[Path], Path | Sequence[Path]]] = (),
    options: Mapping[str, Any] | None = None,
    controller: ControllerSpec | None = None,
) -> list[Path]:
    """Write a run folder: trajectory, metrics, each extra, and the manifest last.

    Args:
        out: the folder (made writable by :func:`prepare_output_dir`).
        result: the run.
        status: ``"complete"``, ``"diverged"`` or ``"interrupted"``.
        elapsed: wall time of the run [s], or None.
        extras: writers called with ``out`` after the data files (the recording, a video);
            each returns the path or paths it wrote, which the manifest lists.
        options: the command's options, stored so that ``--replay`` can run it again.
        controller: the spec of the controller that made ``result.trajectory``
            (:func:`twolink_mj.control.spec.resolve`), when the config does not hold it: the
            manifest then records it (spec, parameters, source sha256) for ``--replay``.

    Returns:
        The paths written, the manifest last.
    """
    out = Path(out)
    if controller is not None:
        result = dataclasses.replace(
            result, config=dataclasses.replace(result.config, controller_spec=controller)
        )
    files: list[Path] = [
        save_run_trajectory(out / TRAJECTORY, result),
        write_json(out / METRICS, result.metrics.as_dict()),
    ]
    for extra in extras:
        written = extra(out)
        files.extend([written] if isinstance(written, Path) else written)
    names = [str(p.relative_to(out)) if p.is_relative_to(out) else str(p) for p in files]
    model_path = resolved_model_path(result.config.model_path)
    info = manifest(
        result.config.as_dict(),
        kind="simulate",
        status=status,
        rows=result.trajectory.n,
        wall_time_s=None if elapsed is None else round(elapsed, 4),
        files=names,
        plant={
            "model_path": str(model_path),
            "model_sha256": hashlib.sha256(model_path.read_bytes()).hexdigest(),
            "perturbation": result.config.plant.as_dict(),
            "unmodeled": unmodeled(result.model),
        },
        disturbances=result.config.measurement.as_dict(),
        **({} if options is None else {"options": dict(options)}),
    )
    return [*files, write_json(out / MANIFEST, info)]


def resolved_model_path(path: str | Path | None) -> Path:
    """The absolute path of a run's MJCF (``models/twolink.xml`` for None)."""
    return (Path(path) if path is not None else DEFAULT_MODEL_PATH).resolve()


@dataclasses.dataclass(frozen=True)
class SavedRun:
    """A run folder read back.

    Attributes:
        folder: where it is.
        manifest: the parsed ``manifest.json``.
        trajectory: the recorded run.
        metrics: the parsed ``metrics.json``, or None if absent or unreadable.
        extras: the other arrays of ``trajectory.npz`` (e.g. ``q_linear``), by name.
    """

    folder: Path
    manifest: dict[str, Any]
    trajectory: Trajectory
    metrics: dict[str, Any] | None
    extras: dict[str, Array]

    @property
    def model_path(self) -> str | None:
        """The MJCF the run used, as its manifest names it (None: ``models/twolink.xml``)."""
        plant = self.manifest.get("plant") or {}
        path = plant.get("model_path") or self.manifest.get("parameters", {}).get("model_path")
        return None if path is None else str(path)


def read_run(run_dir: str | Path) -> SavedRun:
    """Read a run folder written by :func:`write_run`.

    Raises:
        ConfigError: if the folder has no manifest or trajectory, or either is malformed.
    """
    run_dir = Path(run_dir)
    manifest_path = run_dir / MANIFEST
    try:
        info = json.loads(manifest_path.read_text())
        if not isinstance(info, dict) or not isinstance(info["parameters"], dict):
            raise TypeError("no parameters table")
    except FileNotFoundError:
        raise ConfigError(
            f"{str(run_dir)!r} is not a run folder: no {MANIFEST} "
            "(write one with twolink simulate --out)"
        ) from None
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise ConfigError(f"{str(manifest_path)!r} is not a run manifest: {exc}") from exc
    traj, extras = _load_arrays(run_dir / TRAJECTORY)
    metrics = None
    with contextlib.suppress(OSError, ValueError):
        metrics = json.loads((run_dir / METRICS).read_text())
    return SavedRun(run_dir, info, traj, metrics, extras)


def list_in_manifest(folder: str | Path, paths: Sequence[str | Path]) -> Path:
    """Add ``paths`` (files written after the manifest, e.g. a video) to ``folder``'s manifest."""
    folder = Path(folder)
    path = folder / MANIFEST
    info = json.loads(path.read_text())
    files = [Path(p) for p in paths]
    names = [str(p.relative_to(folder)) if p.is_relative_to(folder) else str(p) for p in files]
    info["files"] = [*info.get("files", []), *(n for n in names if n not in info.get("files", []))]
    return write_json(path, info)
