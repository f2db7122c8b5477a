"""A run's files on disk: the output folder, its lock, atomic writes, and the run folder itself.

:func:`write_run` writes a run folder (``trajectory.npz``, ``metrics.json``, any extra files
such as the recording, then ``manifest.json`` last) and :func:`read_run` reads one back; every
command that writes or reads a run goes through these two.

The three-state rule. Every command writes a run through :class:`StagedRun`: its files go into
a hidden staging folder ``OUT/.staging-<pid>/`` and :meth:`StagedRun.commit` swaps them in
together, the manifest last. Whatever happens, ``OUT`` then holds one of three things, named by
its ``manifest.json``:

1. the previous run, untouched (a refusal, an interrupt or a failed write before the swap);
2. a new complete run (``"status": "complete"``);
3. a new partial run (``"interrupted"``, ``"diverged"``, or ``"failed: <reason>"`` when a file
   could not be written and there was no previous complete run to keep).

The swap: the staging folder's file list (and the previous manifest's files that the new run
does not have) go into a journal, ``.staging-<pid>/.commit``; then, with SIGINT and SIGTERM held
back, the old manifest is removed, the old files that the new run lacks are removed, each new
file is renamed over its final name (a rename in one file system, which needs no free space),
and the new manifest is renamed in last. A process killed in the middle (SIGKILL, a power cut)
leaves the journal: the next command that locks the folder finishes the swap (roll forward);
a staging folder of a dead process with no journal is removed.

Every file is written under a temporary name in its folder and renamed into place
(:func:`atomic_write`), so no file is ever truncated under its final name; an ``OSError``
(ENOSPC, EIO, ...) while writing becomes :class:`~twolink_mj.errors.WriteFailed` (exit 1). A
lock (``fcntl.flock`` on ``OUT/.twolink.lock``) refuses a second run writing into the same
folder at the same time, and :func:`run_folder` refuses a folder that holds another kind of
run, or anything that is not a run, unless asked to replace it (``--overwrite``).
"""

from __future__ import annotations

import contextlib
import dataclasses
import datetime
import fcntl
import hashlib
import json
import os
import re
import shutil
import sys
from collections.abc import Callable, Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from twolink_mj import signals
from twolink_mj.control.spec import ControllerSpec
from twolink_mj.errors import ConfigError, WriteFailed
from twolink_mj.plant.mjcf import DEFAULT_MODEL_PATH
from twolink_mj.plant.params import unmodeled
from twolink_mj.runs.config import RunResult
from twolink_mj.runs.environment import package_versions
from twolink_mj.sim.trajectory import Trajectory

Array = NDArray[np.float64]

TRAJECTORY = "trajectory.npz"
METRICS = "metrics.json"
MANIFEST = "manifest.json"
LOCK = ".twolink.lock"
STAGING = ".staging-"
JOURNAL = ".commit"
REPLACED = ".replaced-"
COMPLETE = "complete"
SWEEP_PLAN = "sweep.json"  # a sweep's plan, there from its start (experiments/sweep/store.py)
# The kinds of run folder, by the command that writes them.
KINDS = ("simulate", "compare", "sweep", "reproduce-paper")
_TEMPORARY = re.compile(r"^\..+\.tmp-\d+")  # temporary_sibling's names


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


def _machinery(name: str) -> bool:
    """A top-level name of the folder's own machinery (lock, staging, temporary files)."""
    return (
        name == LOCK
        or name.startswith((STAGING, REPLACED, ".write-probe-"))
        or _TEMPORARY.match(name) is not None
    )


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
        entries = sorted(p for p in out.iterdir() if not _machinery(p.name))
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


def check_claim(
    out: str | Path, kind: str, *, overwrite: bool = False, flag: str = "out"
) -> bool:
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
        aside = self.path / f"{REPLACED}{os.getpid()}"
        entries = [p for p in self.path.iterdir() if not _machinery(p.name)]
        if entries:
            with signals.deferred():
                try:
                    aside.mkdir(exist_ok=True)
                    for p in entries:
                        os.replace(p, aside / p.name)
                except OSError as exc:
                    raise WriteFailed(f"{_reason(exc)} (clearing {self.path})") from exc
            shutil.rmtree(aside, ignore_errors=True)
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


_HELD: set[int] = set()  # the lock files' descriptors this process holds


def _close_held_in_child() -> None:
    # A forked worker (a sweep's process pool) would share the lock: it would outlive a killed
    # parent and hold the folder. Only the process that took the lock holds it.
    for fd in list(_HELD):
        with contextlib.suppress(OSError):
            os.close(fd)
    _HELD.clear()


if hasattr(os, "register_at_fork"):
    os.register_at_fork(after_in_child=_close_held_in_child)


@contextlib.contextmanager
def output_lock(out: str | Path) -> Iterator[None]:
    """Hold the folder's lock for the block; refuse if another process holds it.

    The lock is ``fcntl.flock`` on ``OUT/.twolink.lock``, which holds the holder's pid for the
    message. The kernel drops it when its process ends, however it ends (SIGKILL, an OOM kill,
    a container restart), so a lock file left behind never refuses the folder: the next run
    takes it over. A forked child (a sweep's worker) closes its copy at once, so that it never
    holds the folder after its parent. With the lock held, this finishes or removes what a
    killed run left (:func:`recover_staging`).

    Raises:
        ConfigError: if another process holds the lock, naming the lock file, its pid and the
            fix.
        WriteFailed: if the lock file cannot be created.
    """
    out = Path(out)
    lock = out / LOCK
    for _ in range(100):  # pragma: no branch - another run removing the lock file meanwhile
        try:
            fd = os.open(lock, os.O_CREAT | os.O_RDWR, 0o644)
        except OSError as exc:
            raise WriteFailed(f"{_reason(exc)} (locking {out})") from exc
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = _lock_holder(fd)
            os.close(fd)
            raise ConfigError(
                f"output dir {str(out)!r} is in use by another run ({holder} holds "
                f"{str(lock)!r}); wait for it to end, or stop it, or choose another out",
                param="out",
            ) from None
        except OSError as exc:  # pragma: no cover - a file system without locks
            os.close(fd)
            raise WriteFailed(f"{_reason(exc)} (locking {lock})") from exc
        try:
            same = os.fstat(fd).st_ino == os.stat(lock).st_ino
        except FileNotFoundError:
            same = False
        if same:
            break
        os.close(fd)  # the holder removed the file as we opened it: lock the new one
    else:  # pragma: no cover
        raise ConfigError(f"could not lock output dir {str(out)!r}")
    _HELD.add(fd)
    try:
        try:
            os.ftruncate(fd, 0)
            os.write(fd, str(os.getpid()).encode())
        except OSError as exc:
            raise WriteFailed(f"{_reason(exc)} (locking {out})") from exc
        recover_staging(out)
        yield
    finally:
        with contextlib.suppress(OSError):
            lock.unlink()  # still locked: a run that opened it meanwhile tries again
        _HELD.discard(fd)
        os.close(fd)


def _lock_holder(fd: int) -> str:
    """The pid written in a lock file, as the message says it."""
    try:
        text = os.pread(fd, 32, 0).decode(errors="replace").strip()
    except OSError:
        text = ""
    return f"pid {text}" if text.isdigit() else "a process whose pid it does not name"


def _reason(exc: OSError) -> str:
    return exc.strerror or str(exc) or type(exc).__name__


def temporary_sibling(path: Path) -> Path:
    """A name in the same folder for writing ``path`` before renaming it into place.

    The suffix is kept so that writers which pick a format from it still work.
    """
    return path.with_name(f".{path.stem}.tmp-{os.getpid()}{path.suffix}")


def atomic_write(path: str | Path, write: Callable[[Path], None]) -> Path:
    """Call ``write(tmp)`` and rename ``tmp`` to ``path``; remove ``tmp`` if writing fails."""
    path = Path(path)
    tmp = temporary_sibling(path)
    try:
        write(tmp)
        os.replace(tmp, path)
    except BaseException as exc:
        with contextlib.suppress(OSError):
            tmp.unlink()
        if isinstance(exc, OSError):
            raise WriteFailed(f"{_reason(exc)} (writing {path.name})") from exc
        raise
    return path


def write_json(path: str | Path, obj: Any) -> Path:
    """Write ``obj`` as indented JSON, atomically (NaN is written as null)."""

    def default(o: Any) -> Any:
        if isinstance(o, np.generic):
            return o.item()
        if isinstance(o, np.ndarray):
            return o.tolist()
        if isinstance(o, Path):
            return str(o)
        raise TypeError(f"cannot serialise {type(o).__name__}")

    text = json.dumps(_nan_to_none(obj), indent=2, default=default, allow_nan=False) + "\n"

    def write(tmp: Path) -> None:
        tmp.write_text(text)

    return atomic_write(path, write)


def _nan_to_none(obj: Any) -> Any:
    if isinstance(obj, float) and not np.isfinite(obj):
        return None
    if isinstance(obj, dict):
        return {k: _nan_to_none(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_nan_to_none(v) for v in obj]
    return obj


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


def manifest(
    parameters: dict[str, Any], *, kind: str | None = None, **extra: Any
) -> dict[str, Any]:
    """What a run's ``manifest.json`` holds: parameters, versions, the command and the time.

    Args:
        parameters: what decides the results.
        kind: which command's run it is (one of :data:`KINDS`), for :func:`folder_contents`.
        extra: the command's other entries (status, files, ...).
    """
    return {
        **({} if kind is None else {"kind": kind}),
        "command": [Path(sys.argv[0]).name, *sys.argv[1:]],
        "created_utc": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
        "versions": package_versions(),
        "parameters": parameters,
        **extra,
    }


def _staged_files(folder: Path) -> list[str]:
    """Every file under ``folder`` as a relative POSIX path, the journal and lock left out."""
    names = []
    for p in sorted(folder.rglob("*")):
        if p.is_file() and p.name not in (JOURNAL, LOCK):
            names.append(p.relative_to(folder).as_posix())
    return names


def _manifest_files(path: Path) -> tuple[list[str], str | None]:
    """The files a manifest lists (relative paths inside its folder only) and its status."""
    try:
        info = json.loads(path.read_text())
    except (OSError, ValueError):
        return [], None
    if not isinstance(info, dict):
        return [], None
    files = info.get("files") or []
    inside = [
        f for f in files
        if isinstance(f, str) and not Path(f).is_absolute() and ".." not in Path(f).parts
    ]  # fmt: skip
    status = info.get("status")
    return inside, status if isinstance(status, str) else None


def list_in_manifest(folder: str | Path, paths: Sequence[str | Path]) -> Path:
    """Add ``paths`` (files written after the manifest, e.g. a video) to ``folder``'s manifest."""
    folder = Path(folder)
    path = folder / MANIFEST
    info = json.loads(path.read_text())
    files = [Path(p) for p in paths]
    names = [str(p.relative_to(folder)) if p.is_relative_to(folder) else str(p) for p in files]
    info["files"] = [*info.get("files", []), *(n for n in names if n not in info.get("files", []))]
    return write_json(path, info)


def previous_status(out: str | Path) -> str | None:
    """The status of the run now in ``out`` (its manifest's), or None if there is none."""
    return _manifest_files(Path(out) / MANIFEST)[1]


def _apply(out: Path, staging: Path) -> None:
    """Swap a journaled staging folder into ``out``, manifest last; safe to repeat."""
    journal = json.loads((staging / JOURNAL).read_text())
    files: list[str] = journal["files"]
    (out / MANIFEST).unlink(missing_ok=True)
    for name in journal["remove"]:
        (out / name).unlink(missing_ok=True)
        for parent in Path(name).parents[:-1]:  # the folders that held it, if now empty
            try:
                (out / parent).rmdir()
            except OSError:
                break
    for name in [*(f for f in files if f != MANIFEST), MANIFEST]:
        src = staging / name
        if src.is_file():
            (out / name).parent.mkdir(parents=True, exist_ok=True)
            os.replace(src, out / name)
    shutil.rmtree(staging, ignore_errors=True)


def _all_files(out: Path, keep: Sequence[str]) -> list[str]:
    """Every file (and link) under ``out`` but its machinery and ``keep``, relative, POSIX."""
    found = []
    for entry in sorted(out.iterdir()):
        if _machinery(entry.name) or entry.name in keep:
            continue
        if entry.is_dir() and not entry.is_symlink():
            for root, dirs, names in os.walk(entry):
                links = [d for d in dirs if os.path.islink(os.path.join(root, d))]
                for name in [*names, *links]:
                    found.append(Path(root, name).relative_to(out).as_posix())
        else:
            found.append(entry.name)
    return sorted(found)


def recover_staging(out: str | Path) -> None:
    """Finish the swap of a killed run's journaled staging folder; remove unjournaled ones.

    Called with the folder's lock held (:func:`output_lock`): every run writing into ``out``
    holds it, so any staging folder but this process's own was left by a run that has ended,
    whatever process its pid names now. A ``.replaced-<pid>`` folder (:meth:`RunFolder.clear`)
    is removed.
    """
    out = Path(out)
    for folder in sorted(out.glob(f"{STAGING}*")):
        pid_text = folder.name[len(STAGING) :]
        if not folder.is_dir() or not pid_text.isdigit() or int(pid_text) == os.getpid():
            continue
        if (folder / JOURNAL).is_file():
            with contextlib.suppress(OSError, ValueError, KeyError):
                _apply(out, folder)
        shutil.rmtree(folder, ignore_errors=True)
    for folder in out.glob(f"{REPLACED}*"):
        if folder.is_dir() and folder.name != f"{REPLACED}{os.getpid()}":
            shutil.rmtree(folder, ignore_errors=True)


class StagedRun:
    """A run being written: files go into ``OUT/.staging-<pid>/``, :meth:`commit` swaps them in.

    Use it as a context manager, with ``OUT``'s lock held; leaving the block without a commit
    (an exception, an interrupt) removes the staging folder and leaves ``OUT`` as it was. See the
    module docstring for the three-state rule it keeps.

    Attributes:
        out: the output folder.
        dir: the staging folder; write the run's files here (its layout is ``OUT``'s).
        kind: the run's kind (one of :data:`KINDS`), for the manifest of a failed run.
        keep: files of ``OUT`` that belong to every run there and are never removed (a sweep's
            plan and parts).
        replace: the commit removes every file of ``OUT`` (but ``keep``), not only those the
            previous run's manifest lists (``--overwrite``).
    """

    def __init__(
        self,
        out: str | Path,
        *,
        kind: str | None = None,
        keep: Sequence[str] = (),
        replace: bool = False,
    ) -> None:
        self.out = Path(out)
        self.dir = self.out / f"{STAGING}{os.getpid()}"
        self.kind = kind
        self.keep = tuple(keep)
        self.replace = replace
        self.committed = False

    def __enter__(self) -> StagedRun:
        shutil.rmtree(self.dir, ignore_errors=True)
        try:
            self.dir.mkdir(parents=True)
        except OSError as exc:
            raise WriteFailed(f"{_reason(exc)} (creating {self.dir})") from exc
        return self

    def __exit__(self, *exc: object) -> None:
        if not self.committed:
            self.discard()

    def discard(self) -> None:
        """Remove the staging folder; ``OUT`` keeps what it had."""
        shutil.rmtree(self.dir, ignore_errors=True)

    def files(self) -> list[str]:
        """The files staged so far, relative to the staging folder."""
        return _staged_files(self.dir)

    def commit(self) -> list[Path]:
        """Swap the staged files into ``OUT``, the manifest last, with signals held back.

        Returns:
            The final paths, the manifest last.

        Raises:
            WriteFailed: the journal could not be written (nothing in ``OUT`` has changed).
        """
        files = self.files()
        if MANIFEST not in files:
            raise ValueError("a staged run needs its manifest before the commit")
        new_listed, _ = _manifest_files(self.dir / MANIFEST)
        # In the manifest's order (the order the run wrote them), the manifest last.
        rank = {f: i for i, f in enumerate(new_listed)}
        files = sorted((f for f in files if f != MANIFEST), key=lambda f: rank.get(f, len(rank)))
        files.append(MANIFEST)
        if self.replace:
            old_listed = _all_files(self.out, self.keep)
        else:
            old_listed, _ = _manifest_files(self.out / MANIFEST)
        remove = sorted(set(old_listed) - set(files) - set(new_listed) - set(self.keep))
        try:
            (self.dir / JOURNAL).write_text(json.dumps({"files": files, "remove": remove}))
        except OSError as exc:
            raise WriteFailed(f"{_reason(exc)} (writing the commit journal)") from exc
        with signals.deferred():
            try:
                _apply(self.out, self.dir)
            except OSError as exc:  # pragma: no cover - a rename failed in one file system
                raise WriteFailed(f"{_reason(exc)} (swapping the run into {self.out})") from exc
            self.committed = True
        return [self.out / f for f in files]

    def fail(self, reason: str, parameters: Mapping[str, Any] | None = None) -> list[Path]:
        """After a failed write: keep a previous complete run, else commit what was staged.

        The staged files are complete (each was written atomically), so the new partial run is
        them with a manifest whose status is ``failed: <reason>``, when that manifest still fits.

        Returns:
            The paths committed; none when the previous complete run was kept or nothing fit.
        """
        if previous_status(self.out) == COMPLETE:
            self.discard()
            return []
        staged = [f for f in self.files() if f != MANIFEST]
        info = manifest(
            dict(parameters or {}), kind=self.kind, status=f"failed: {reason}", files=staged,
            rows=None,
        )  # fmt: skip
        try:
            write_json(self.dir / MANIFEST, info)
            return self.commit()
        except WriteFailed:
            self.discard()
            return []


@contextlib.contextmanager
def staged_run(
    out: str | Path,
    *,
    kind: str | None = None,
    parameters: Mapping[str, Any] | None = None,
    keep: Sequence[str] = (),
    replace: bool = False,
) -> Iterator[StagedRun]:
    """A :class:`StagedRun` of ``out`` that turns a failed write into one of the three states.

    The block writes into ``stage.dir`` and calls ``stage.commit()``. On
    :class:`~twolink_mj.errors.WriteFailed` the previous complete run is kept, or else what was
    staged is committed with the status ``failed: <reason>`` (:meth:`StagedRun.fail`); the error
    is raised again with ``note`` saying which. Any other exception (an interrupt) leaves ``out``
    as it was.

    Args:
        out: the output folder, locked by the caller.
        kind: the run's kind, for the manifest of a failed run.
        parameters: the run's parameters, for the manifest of a failed run.
        keep: see :class:`StagedRun`.
        replace: see :class:`StagedRun`.
    """
    out = Path(out)
    with StagedRun(out, kind=kind, keep=keep, replace=replace) as stage:
        try:
            yield stage
        except WriteFailed as exc:
            had_complete = previous_status(out) == COMPLETE
            committed = stage.fail(exc.reason, parameters)
            if had_complete:
                exc.note = f"kept the previous complete run in {out}"
            elif committed:
                exc.note = f"wrote the partial run to {out} (status 'failed' in its manifest)"
            else:
                exc.note = f"nothing new could be written to {out}"
            raise
