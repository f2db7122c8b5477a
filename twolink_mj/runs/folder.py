"""A run's files on disk: the output folder, its lock, and atomic writes of every file.

Files are written under a temporary name in the same folder and renamed into place, so a crash
or a second writer never leaves a truncated file under a final name. A lock file refuses a
second run writing into the same folder at the same time.
"""

from __future__ import annotations

import contextlib
import datetime
import json
import os
import platform
import sys
from collections.abc import Callable, Iterator
from importlib import metadata
from pathlib import Path
from typing import Any

import numpy as np

from twolink_mj.errors import ConfigError
from twolink_mj.sim.closed_loop import Trajectory

TRAJECTORY = "trajectory.npz"
METRICS = "metrics.json"
MANIFEST = "manifest.json"
LOCK = ".twolink.lock"


def prepare_output_dir(path: str | Path) -> Path:
    """Create the output folder if needed and prove it is writable, before any work is done.

    Raises:
        ConfigError: naming the folder and the reason it cannot be written.
    """
    out = Path(path)
    try:
        out.mkdir(parents=True, exist_ok=True)
        probe = out / f".write-probe-{os.getpid()}"
        probe.write_bytes(b"")
        probe.unlink()
    except OSError as exc:
        reason = exc.strerror or str(exc)
        raise ConfigError(
            f"output dir {str(out)!r} cannot be written ({reason}); "
            "pass --out with a writable folder"
        ) from exc
    return out


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


@contextlib.contextmanager
def output_lock(out: Path) -> Iterator[None]:
    """Hold the folder's lock for the block; refuse if a live process holds it.

    A lock left by a dead process (a killed run) is taken over.

    Raises:
        ConfigError: if another live run is writing into ``out``.
    """
    lock = out / LOCK
    for _ in range(2):
        try:
            fd = os.open(lock, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644)
        except FileExistsError:
            try:
                pid = int(lock.read_text().strip() or "0")
            except (OSError, ValueError):
                pid = 0
            if pid and _pid_alive(pid) and pid != os.getpid():
                raise ConfigError(
                    f"output dir {str(out)!r} is in use by another run (pid {pid}); "
                    "wait for it or choose another --out"
                ) from None
            lock.unlink(missing_ok=True)
            continue
        with os.fdopen(fd, "w") as fh:
            fh.write(str(os.getpid()))
        break
    else:  # pragma: no cover - lost a race twice
        raise ConfigError(f"could not lock output dir {str(out)!r}")
    try:
        yield
    finally:
        lock.unlink(missing_ok=True)


def temporary_sibling(path: Path) -> Path:
    """A name in the same folder for writing ``path`` before renaming it into place.

    The suffix is kept so that writers which pick a format from it still work.
    """
    return path.with_name(f".{path.stem}.tmp-{os.getpid()}{path.suffix}")


def atomic_write(path: Path, write: Callable[[Path], None]) -> Path:
    """Call ``write(tmp)`` and rename ``tmp`` to ``path``; remove ``tmp`` if writing fails."""
    tmp = temporary_sibling(path)
    try:
        write(tmp)
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            tmp.unlink()
        raise
    return path


def write_json(path: Path, obj: Any) -> Path:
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


def save_trajectory(path: Path, traj: Trajectory) -> Path:
    """Write the trajectory arrays to an ``.npz``, atomically."""

    def write(tmp: Path) -> None:
        with open(tmp, "wb") as fh:
            arrays: dict[str, Any] = dict(traj.arrays())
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
    path = Path(path)
    if not path.is_file():
        raise ConfigError(f"no trajectory file at {str(path)!r}")
    try:
        with np.load(path) as z:
            arrays = {k: z[k] for k in z.files}
    except (OSError, ValueError) as exc:
        raise ConfigError(f"{str(path)!r} is not a readable .npz: {exc}") from exc
    return Trajectory.from_arrays(
        arrays,
        timestep=float(arrays.get("timestep", np.diff(arrays["t"][:2]).item())),
        control_every=int(arrays.get("control_every", 1)),
        complete=bool(arrays.get("complete", True)),
    )


def package_versions() -> dict[str, str]:
    """Versions of Python and of the packages a run depends on."""
    out = {"python": platform.python_version()}
    for name in ("twolink_mj", "mujoco", "numpy", "rerun-sdk", "imageio", "imageio-ffmpeg"):
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = "not installed"
    return out


def manifest(parameters: dict[str, Any], **extra: Any) -> dict[str, Any]:
    """What a run's ``manifest.json`` holds: parameters, versions, the command and the time."""
    return {
        "command": [Path(sys.argv[0]).name, *sys.argv[1:]],
        "created_utc": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
        "versions": package_versions(),
        "parameters": parameters,
        **extra,
    }
