"""A run's files on disk: the output folder, its lock, atomic writes, and the run folder itself.

:func:`write_run` writes a run folder (``trajectory.npz``, ``metrics.json``, any extra files
such as the recording, then ``manifest.json`` last) and :func:`read_run` reads one back; every
command that writes or reads a run goes through these two.

Files are written under a temporary name in the same folder and renamed into place, so a crash
or a second writer never leaves a truncated file under a final name. A lock file refuses a
second run writing into the same folder at the same time.
"""

from __future__ import annotations

import contextlib
import dataclasses
import datetime
import hashlib
import json
import os
import platform
import sys
from collections.abc import Callable, Iterator, Mapping, Sequence
from importlib import metadata
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from twolink_mj.errors import ConfigError
from twolink_mj.plant.mjcf import DEFAULT_MODEL_PATH
from twolink_mj.plant.params import unmodeled
from twolink_mj.runs.config import RunResult
from twolink_mj.sim.trajectory import Trajectory

Array = NDArray[np.float64]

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


def save_trajectory(path: Path, traj: Trajectory, **extra: Array) -> Path:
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
        with np.load(path) as z:
            arrays = {k: z[k] for k in z.files}
    except (OSError, ValueError) as exc:
        raise ConfigError(f"{str(path)!r} is not a readable .npz: {exc}") from exc
    traj = Trajectory.from_arrays(
        arrays,
        timestep=float(arrays.get("timestep", np.diff(arrays["t"][:2]).item())),
        control_every=int(arrays.get("control_every", 1)),
        complete=bool(arrays.get("complete", True)),
    )
    meta = {"timestep", "control_every", "complete", *Trajectory.ARRAYS}
    return traj, {k: v for k, v in arrays.items() if k not in meta}


def save_run_trajectory(path: Path, result: RunResult) -> Path:
    """The trajectory of a run, with the ideal linear loop's ``q_linear``/``qdot_linear``."""
    return save_trajectory(
        path, result.trajectory, q_linear=result.q_linear, qdot_linear=result.qdot_linear
    )


def write_run(
    out: Path,
    result: RunResult,
    *,
    status: str = "complete",
    elapsed: float | None = None,
    extras: Sequence[Callable[[Path], Path | Sequence[Path]]] = (),
    options: Mapping[str, Any] | None = None,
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

    Returns:
        The paths written, the manifest last.
    """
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
