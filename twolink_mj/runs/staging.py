"""The output folder as a transaction: its lock, a run staged and swapped in, atomic writes.

A run's files go into a hidden staging folder and :meth:`StagedRun.commit` swaps them in through
a journal, ``manifest.json`` last, so that the folder always holds the previous run, a new
complete run, or a new partial run its manifest names; the lock (``fcntl.flock``) refuses a
second writer. The three-state rule, the swap and the roll-forward after a kill are in
``docs/run-folder.md``. What the files are is :mod:`twolink_mj.runs.folder`.
"""

from __future__ import annotations

import contextlib
import datetime
import fcntl
import json
import os
import re
import shutil
import sys
from collections.abc import Callable, Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from twolink_mj import signals
from twolink_mj.errors import ConfigError, WriteFailed
from twolink_mj.runs.environment import package_versions

MANIFEST = "manifest.json"
LOCK = ".twolink.lock"
STAGING = ".staging-"
JOURNAL = ".commit"
REPLACED = ".replaced-"
COMPLETE = "complete"
_TEMPORARY = re.compile(r"^\..+\.tmp-\d+")  # temporary_sibling's names


def is_machinery(name: str) -> bool:
    """A top-level name of the folder's own machinery (lock, staging, temporary files)."""
    return (
        name == LOCK
        or name.startswith((STAGING, REPLACED, ".write-probe-"))
        or _TEMPORARY.match(name) is not None
    )


def set_aside(path: Path) -> None:
    """Remove what ``path`` holds but its machinery, leaving no half-removed folder.

    The entries are renamed into ``.replaced-<pid>/`` with SIGINT and SIGTERM held back (renames
    in one folder), then removed; a run killed meanwhile leaves that hidden folder, which the
    next lock removes (:func:`recover_staging`).

    Raises:
        WriteFailed: an entry could not be moved aside.
    """
    aside = path / f"{REPLACED}{os.getpid()}"
    entries = [p for p in path.iterdir() if not is_machinery(p.name)]
    if entries:
        with signals.deferred():
            try:
                aside.mkdir(exist_ok=True)
                for p in entries:
                    os.replace(p, aside / p.name)
            except OSError as exc:
                raise WriteFailed(f"{_reason(exc)} (clearing {path})") from exc
        shutil.rmtree(aside, ignore_errors=True)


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


def manifest(
    parameters: dict[str, Any], *, kind: str | None = None, **extra: Any
) -> dict[str, Any]:
    """What a run's ``manifest.json`` holds: parameters, versions, the command and the time.

    Args:
        parameters: what decides the results.
        kind: which command's run it is (one of :data:`twolink_mj.runs.folder.KINDS`), for
            :func:`~twolink_mj.runs.folder.folder_contents`.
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
        if is_machinery(entry.name) or entry.name in keep:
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
    whatever process its pid names now. A ``.replaced-<pid>`` folder (:func:`set_aside`)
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
    (an exception, an interrupt) removes the staging folder and leaves ``OUT`` as it was. See
    ``docs/run-folder.md`` for the three-state rule it keeps.

    Attributes:
        out: the output folder.
        dir: the staging folder; write the run's files here (its layout is ``OUT``'s).
        kind: the run's kind (:data:`twolink_mj.runs.folder.KINDS`), for the manifest of a
            failed run.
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
