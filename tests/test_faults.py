"""Fault injection: every fault ends in one of the three states of ``runs/staging.py``.

Each case runs the real ``twolink`` command (its ``main``: in a subprocess where the process
matters, a fault injected under the imports, a signal, a lock held by another process or a
hang to time out; in this process otherwise) and checks what a user would see:
the exit code, the one-line message, and what the output folder holds (a previous complete
run untouched, a new complete run, or a new partial run whose manifest says ``interrupted``,
``diverged`` or ``failed: <reason>``; never a mix, a staging folder, a lock or a temporary
file). Signals are sent when a marker shows up (a progress line, a file), never after a sleep.

A full disk is a real tmpfs where root can mount one, and an ENOSPC injected at the write
call (a wrapper of ``atomic_write``) everywhere. Also here: the one rule for every folder (a
command never mixes or deletes another command's run; ``--overwrite``; a replay's new folder),
a refused ``MUJOCO_GL`` (osmesa's absence simulated where libosmesa6 is installed), a signal
while a command still loads, locks that a killed run cannot strand, a closed stdout, and the
Python API's paths and controller errors. The viewer's cases are in tests/viz/test_viewer.py.
"""

from __future__ import annotations

import contextlib
import io
import json
import os
import signal
import socket
import subprocess
import sys
import tempfile
import time
import types
from collections.abc import Iterator, Sequence
from pathlib import Path

import numpy as np
import pytest

from twolink_mj.runs.staging import output_lock

ENV = {**os.environ, "RERUN_ANALYTICS": "0", "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")}
TIMEOUT = 60

# Runs one command, or a list of commands in one process (the imports are paid once), each with
# its fault injected; a fault is MODE:FILE:
#   slow:NAME    writing NAME touches $MARKER, then waits (a signal arrives meanwhile);
#   kill-commit: SIGKILL in the middle of the swap, after the first file is renamed in.
# and NO_OSMESA=1 in the environment hides libOSMesa from PyOpenGL's loader.
HARNESS = r"""
import contextlib, io, json, os, signal, sys, time, traceback
from pathlib import Path
if os.environ.get("NO_OSMESA"):  # a machine without libosmesa6: dlopen finds no libOSMesa
    import ctypes, ctypes.util
    find_library, dlopen = ctypes.util.find_library, ctypes.CDLL.__init__
    def no_osmesa(self, name, *args, **kwargs):
        if "osmesa" in str(name).lower():
            raise OSError(f"{name}: cannot open shared object file: No such file or directory")
        dlopen(self, name, *args, **kwargs)
    ctypes.CDLL.__init__ = no_osmesa
    ctypes.util.find_library = lambda name: None if "osmesa" in name.lower() else find_library(name)
import twolink_mj.runs.staging as staging

FAULT = [os.environ.get("FAULT", "")]
atomic_write, apply = staging.atomic_write, staging._apply

def faulty(path, write):
    mode, _, target = FAULT[0].partition(":")
    if Path(path).name == target and mode == "slow":
        Path(os.environ["MARKER"]).touch()
        time.sleep(30)
    return atomic_write(path, write)

def dying(out, stage):
    if not FAULT[0].startswith("kill-commit"):
        return apply(out, stage)
    journal = json.loads((stage / staging.JOURNAL).read_text())
    (out / staging.MANIFEST).unlink(missing_ok=True)
    first = journal["files"][0]
    os.replace(stage / first, out / first)
    os.kill(os.getpid(), signal.SIGKILL)

staging.atomic_write, staging._apply = faulty, dying
from twolink_mj.cli.main import main

if os.environ.get("CASES"):
    results = []
    for case in json.loads(os.environ["CASES"]):
        FAULT[0] = case.get("fault") or ""
        err = io.StringIO()
        with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
            try:
                rc = main(case["argv"])
            except SystemExit as exc:
                rc = exc.code
            except Exception:
                rc = "traceback"
                traceback.print_exc(file=err)
        results.append({"rc": rc, "stderr": err.getvalue()})
    print(json.dumps(results))
else:
    sys.exit(main(sys.argv[1:]))
"""


def cases(*items: tuple[Sequence[str], str | None]) -> list[dict]:
    """Run (argv, fault) cases one after another in one subprocess; their exit codes and stderr.

    An exception that escapes ``main`` is reported as the exit code ``"traceback"``.
    """
    payload = json.dumps([{"argv": list(a), "fault": f} for a, f in items])
    r = subprocess.run(
        [sys.executable, "-c", HARNESS], env={**ENV, "CASES": payload}, capture_output=True,
        text=True, timeout=TIMEOUT,
    )  # fmt: skip
    assert r.returncode == 0, r.stderr
    return json.loads(r.stdout.strip().splitlines()[-1])


def cases_here(*argvs: Sequence[str]) -> list[dict]:
    """Run commands one after another in this process; their exit codes and stderr, as
    :func:`cases` gives them. For the cases whose behaviour is the command's (bad input, a
    refused folder, a divergence), not the process' (a fault injected at import, a signal, a
    lock held by another process): the subprocess' imports cost more than the commands.
    """
    from twolink_mj.cli.main import main

    results = []
    for argv in argvs:
        err = io.StringIO()
        rc: str | int | None
        with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
            try:
                rc = main(list(argv))
            except SystemExit as exc:
                rc = exc.code
        results.append({"rc": rc, "stderr": err.getvalue()})
    return results


def _cmd(*args: str, fault: str | None = None) -> list[str]:
    if fault is None:
        return [sys.executable, "-m", "twolink_mj", *args]
    return [sys.executable, "-c", HARNESS, *args]


def _env(fault: str | None = None, **extra: str) -> dict[str, str]:
    return {**ENV, **({"FAULT": fault} if fault else {}), **extra}


def run(*args: str, fault: str | None = None, **extra: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        _cmd(*args, fault=fault), env=_env(fault, **extra), capture_output=True, text=True,
        timeout=TIMEOUT,
    )  # fmt: skip


def start(*args: str, fault: str | None = None, **extra: str) -> subprocess.Popen:
    return subprocess.Popen(
        _cmd(*args, fault=fault), env=_env(fault, **extra), stdout=subprocess.PIPE,
        stderr=subprocess.PIPE, text=True, start_new_session=True,
    )  # fmt: skip


def wait_for(what: str, ready, timeout: float = TIMEOUT) -> None:
    deadline = time.monotonic() + timeout
    while not ready():
        assert time.monotonic() < deadline, f"timed out waiting for {what}"
        time.sleep(0.02)


def read_stderr_until(proc: subprocess.Popen, marker: str) -> str:
    """Read the child's stderr (progress lines end in \\r) until ``marker`` shows."""
    assert proc.stderr is not None
    seen = ""
    while marker not in seen:
        ch = proc.stderr.read(1)
        assert ch, f"ended before {marker!r}: {seen[-500:]}"
        seen += ch
    return seen


def status(out: Path) -> str:
    return json.loads((out / "manifest.json").read_text())["status"]


def snapshot(out: Path) -> dict[str, bytes]:
    return {str(p.relative_to(out)): p.read_bytes() for p in out.rglob("*") if p.is_file()}


def one_line(err: str) -> str:
    """The stderr of a refused or stopped command: one line, no traceback, nothing ignored."""
    lines = [line for line in err.replace("\r", "\n").splitlines() if line.strip()]
    # Progress lines (compare, sweep) may come first; the message is the last line.
    assert "Traceback" not in err and "Exception ignored" not in err, err
    assert lines and lines[-1].startswith("twolink"), err
    return lines[-1]


def assert_clean(out: Path, *, ignore: set[str] = frozenset()) -> None:  # type: ignore[assignment]
    """No staging folder, lock or temporary file; the manifest lists what is there."""
    names = {p.name for p in out.iterdir()}
    assert not [n for n in names if n.startswith(".")], names
    assert not list(out.rglob("*.tmp-*")), list(out.rglob("*.tmp-*"))
    info = json.loads((out / "manifest.json").read_text())
    on_disk = {
        str(p.relative_to(out)) for p in out.rglob("*")
        if p.is_file() and p.relative_to(out).parts[0] not in ignore
    } - {"manifest.json"}  # fmt: skip
    listed = {f for f in info["files"] if not os.path.isabs(f)} - ignore
    assert on_disk == listed, (on_disk, listed)


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def simulate_here(out: Path, *args: str) -> Path:
    """A complete run made in this process (the faulty runs are the subprocesses)."""
    from twolink_mj.cli.main import main

    with contextlib.redirect_stdout(None):
        assert main(["simulate", "--out", str(out), *args]) == 0
    assert status(out) == "complete"
    return out


@pytest.fixture(scope="module")
def complete_run(tmp_path_factory) -> Path:
    return simulate_here(tmp_path_factory.mktemp("faults") / "complete", "--duration", "0.5")


def copy_of(run_dir: Path, dest: Path) -> Path:
    dest.mkdir(parents=True)
    for name, data in snapshot(run_dir).items():
        (dest / name).parent.mkdir(parents=True, exist_ok=True)  # a sweep's parts/
        (dest / name).write_bytes(data)
    return dest


# -- bad input: exit 2, the value named, nothing written -------------------------------------


def test_bad_input_is_refused_before_anything_is_written(tmp_path):
    taken = socket.socket()
    taken.bind(("127.0.0.1", 0))
    taken.listen()
    closed = free_port()
    simulate = [
        (["--w0", "1e308"], "h = 1.41421e-308 s"),
        (["--h", "1e-200"], "h = 1e-200 s"),
        (["--seed=-1", "--q-noise", "0.01"], "--seed: '-1' must be a whole number >= 0"),
        (["--duration", "1e9"], "memory budget of 2 GiB"),
        (["--timestep", "1e-9"], "memory budget of 2 GiB"),
        (["--q-noise", "0.01", "--duration", "1e9"], "would hold 1e+12 rows"),
        (["--video", "--video-end", "5"], "video span 0..5 s is outside the run"),
        (["--video", "--video-camera", "nope"], "camera 'nope' is not in the model"),
        (["--save", str(tmp_path / "x.txt")], "must name a .rrd file"),
        (["--connect", "--url", f"rerun+http://127.0.0.1:{closed}/proxy"], "no rerun viewer"),
        (["--serve", "--grpc-port", str(taken.getsockname()[1])], "is not a free port"),
        (["--serve", "--bind", "nowhere"], "--bind 'nowhere' is not an IP address"),
    ]
    others = [
        (["compare", "--out", str(tmp_path / "c"), "--duration", "1e9"], "memory budget"),
        (["sweep", "--out", str(tmp_path / "s"), "--vary", "mass2=1,2", "--duration", "1e9"],
         "memory budget"),
        (["reproduce-paper", "--out", str(tmp_path / "p"), "--video", "--video-end", "9"],
         "outside the run"),
    ]  # fmt: skip
    argvs = [
        ["simulate", "--out", str(tmp_path / f"o{i}"), *a] for i, (a, _) in enumerate(simulate)
    ]
    try:
        results = cases_here(*argvs, *(a for a, _ in others))
    finally:
        taken.close()
    for r, (_, message) in zip(results, simulate + others, strict=True):
        assert r["rc"] == 2, r
        assert message in r["stderr"], r
        assert len(r["stderr"].strip().splitlines()[-1]) < 400
    assert list(tmp_path.iterdir()) == []  # not even an empty output folder


# -- divergence at the first step: exit 3, status diverged -----------------------------------


def test_divergence_at_the_first_step_is_a_diverged_run(tmp_path):
    flags = [
        ["--q-noise", "1e300"],
        ["--gains", "1e308", "1e308"],
        ["--qdot0", "1e300"],
        ["--gains", "1e9", "1e9", "--video"],
    ]
    outs = [tmp_path / f"d{i}" for i in range(len(flags))]
    results = cases_here(
        *(["simulate", "--out", str(o), *f] for o, f in zip(outs, flags, strict=False)),
        ["render", str(outs[-1])],  # the one-row run: a message, not a crash
    )
    for r, out in zip(results, outs, strict=False):
        assert r["rc"] == 3, r
        assert status(out) == "diverged"
        assert_clean(out)
        assert json.loads((out / "manifest.json").read_text())["rows"] <= 1
    assert "no video of the diverged run" in results[3]["stderr"]
    assert not (outs[-1] / "video.mp4").exists()
    assert results[4]["rc"] == 2 and "a video needs at least 2" in results[4]["stderr"]


# -- render of corrupt inputs ----------------------------------------------------------------


def test_render_refuses_corrupt_trajectories(tmp_path, complete_run):
    truncated = copy_of(complete_run, tmp_path / "truncated")
    data = (truncated / "trajectory.npz").read_bytes()
    (truncated / "trajectory.npz").write_bytes(data[: len(data) // 3])
    shaped = copy_of(complete_run, tmp_path / "shaped")
    arrays = dict(np.load(complete_run / "trajectory.npz"))
    np.savez(shaped / "trajectory.npz", **{**arrays, "q": arrays["q"][:, :1]})
    nan = copy_of(complete_run, tmp_path / "nan")
    np.savez(nan / "trajectory.npz", **{**arrays, "q": np.full_like(arrays["q"], np.nan)})
    empty = tmp_path / "empty"
    empty.mkdir()
    dirs = (truncated, shaped, nan, empty)
    results = cases_here(*(["render", str(d)] for d in dirs))
    expected = ["not a readable .npz", "q must have shape", "no finite joint angles", "no manifest"]
    for r, d, message in zip(results, dirs, expected, strict=True):
        assert r["rc"] == 2 and message in r["stderr"], r
        assert not (d / "video.mp4").exists()


# -- a full disk: exit 1, failed: <reason>, the previous complete run kept --------------------


@contextlib.contextmanager
def tmpfs(size: str) -> Iterator[Path]:
    if os.geteuid() != 0:
        pytest.skip("mounting a tmpfs needs root (the injected ENOSPC cases still run)")
    folder = Path(tempfile.mkdtemp(prefix="twolink-tmpfs-"))
    mounted = subprocess.run(
        ["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(folder)], capture_output=True
    )
    if mounted.returncode != 0:
        folder.rmdir()
        pytest.skip(f"cannot mount a tmpfs here: {mounted.stderr.decode().strip()}")
    try:
        yield folder
    finally:
        subprocess.run(["umount", str(folder)], check=False)
        folder.rmdir()


def test_a_full_tmpfs_fails_with_a_message_never_a_hang():
    with tmpfs("530k") as disk:
        out = disk / "run"
        # The hang was about 1 try in 4; a hang here is the subprocess' timeout.
        for r in cases(*[(["simulate", "--out", str(out)], None)] * 4):
            assert r["rc"] == 1, r
            assert "failed: No space left on device" in r["stderr"]
            if (out / "manifest.json").exists():
                assert status(out).startswith("failed: No space left on device")
                assert_clean(out)


def test_a_full_tmpfs_keeps_the_previous_complete_run():
    with tmpfs("700k") as disk:
        out = simulate_here(disk / "run", "--duration", "0.5")
        before = snapshot(out)
        (r,) = cases_here(["simulate", "--out", str(out), "--duration", "0.5", "--w0", "8"])
        assert r["rc"] == 1 and "kept the previous complete run" in r["stderr"], r
        assert snapshot(out) == before


SIMULATE = ["simulate", "--duration", "0.3"]
COMPARE = ["compare", "--controllers", "one_step", "--limits", "50", "--maneuvers", "paper",
           "--duration", "0.3"]  # fmt: skip
SWEEP = ["sweep", "--vary", "mass2=1,1.5", "--controllers", "one_step", "--duration", "0.2",
         "--executor", "local", "--no-plots", "--worst", "0"]  # fmt: skip
WRITES = [
    (SIMULATE, "trajectory.npz"),
    (SIMULATE, "metrics.json"),
    (SIMULATE, "run.rrd"),
    (SIMULATE, "manifest.json"),
    (COMPARE, "torque.png"),
    (COMPARE, "table.csv"),
    (SWEEP, "results.parquet"),
    (SWEEP, "summary.md"),
]
RESUMABLE = {"sweep.json", "parts"}  # a sweep's plan and parts stay for the resume


@contextlib.contextmanager
def enospc_at(name: str | None, *, figures: bool) -> Iterator[None]:
    """In this process, writing a file called ``name`` (None: none) fails with ENOSPC after
    its bytes.

    The wrapper replaces ``atomic_write`` in ``runs/staging.py`` and in every module of the
    package that imported it by name; a module first imported meanwhile gets the wrapper, and
    the original back on the way out. Unless ``figures``, compare draws none of its PNGs (a
    fault at a table needs none of them).
    """
    import errno

    from twolink_mj.experiments.compare import overlays, plots
    from twolink_mj.runs import staging

    original = staging.atomic_write

    def failing_at(path, write):
        if Path(path).name != name:
            return original(path, write)

        def failing(tmp):
            write(tmp)
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(tmp))

        return original(path, failing)

    def ours() -> list[types.ModuleType]:
        return [m for m in list(sys.modules.values()) if m.__name__.startswith("twolink_mj")]

    with pytest.MonkeyPatch.context() as patch:
        for module in ours():
            if getattr(module, "atomic_write", None) is original:
                patch.setattr(module, "atomic_write", failing_at)
        if not figures:
            patch.setattr(plots, "write_figures", lambda *_: [])
            patch.setattr(overlays, "write_overlays", lambda *_: [])
        try:
            yield
        finally:
            for module in ours():
                if getattr(module, "atomic_write", None) is failing_at:
                    module.atomic_write = original  # type: ignore[attr-defined]


def test_an_injected_enospc_keeps_the_previous_run_or_says_failed(tmp_path):
    """Sixteen faulty writes, each a whole command (simulate, compare, sweep) with its files,
    run in this process with the write call wrapped; compare draws its figures only where the
    fault is in one of them (their ENOSPC is also end to end in test_docs and test_compare)."""
    from twolink_mj.cli.main import main

    kept, fresh, made = [], [], {}
    for i, (command, _) in enumerate(WRITES):
        out = tmp_path / f"kept{i}"
        if id(command) in made:  # a copy of the same command's run (a run folder is relocatable)
            copy_of(made[id(command)], out)
        else:  # the previous complete runs: a compare's without its figures
            with contextlib.redirect_stdout(None), enospc_at(None, figures=False):
                assert main([*command, "--out", str(out)]) == 0
            made[id(command)] = out
        kept.append((out, snapshot(out)))
        fresh.append(tmp_path / f"fresh{i}")
    for (command, name), (out, before), new in zip(WRITES, kept, fresh, strict=True):
        with enospc_at(name, figures=name.endswith(".png")):
            old_run, new_run = cases_here(
                [*command, "--out", str(out)], [*command, "--out", str(new)]
            )
        assert old_run["rc"] == 1, old_run
        last = old_run["stderr"].strip().splitlines()[-1]
        assert f"failed: No space left on device (writing {name})" in last, last
        assert "kept the previous complete run" in last
        assert snapshot(out) == before
        # With no previous run, the staged files go in with a failed manifest, where it fits.
        assert new_run["rc"] == 1, new_run
        if name == "manifest.json":
            assert not (new / "manifest.json").exists()
            continue
        assert status(new) == f"failed: No space left on device (writing {name})"
        assert_clean(new, ignore=RESUMABLE)


# -- signals: before, during, while writing ----------------------------------------------------


@pytest.mark.parametrize(("sig", "code"), [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_a_signal_during_the_run_writes_the_partial_run(tmp_path, complete_run, sig, code):
    """Slow by nature: a real process and a real signal, sent once it simulates."""
    out = copy_of(complete_run, tmp_path / "run")
    proc = start("simulate", "--out", str(out), "--duration", "600")
    read_stderr_until(proc, "simulating:")
    proc.send_signal(sig)
    _, err = proc.communicate(timeout=TIMEOUT)
    assert proc.returncode == code, err
    assert one_line(err).startswith("twolink simulate: interrupted at t = "), err
    assert status(out) == "interrupted"
    assert_clean(out)  # the lock is released, the old run.rrd replaced, nothing mixed


def test_a_signal_before_the_run_leaves_the_folder_untouched(tmp_path, complete_run):
    out = copy_of(complete_run, tmp_path / "run")
    before = snapshot(out)
    proc = start("simulate", "--out", str(out))
    proc.send_signal(signal.SIGTERM)  # during the imports
    proc.communicate(timeout=TIMEOUT)
    assert proc.returncode in (-signal.SIGTERM, 143)
    assert snapshot(out) == before


def test_a_signal_while_writing_keeps_the_previous_run(tmp_path, complete_run):
    out = copy_of(complete_run, tmp_path / "run")
    before = snapshot(out)
    marker = tmp_path / "writing"
    proc = start(
        "simulate", "--out", str(out), "--w0", "8", fault="slow:run.rrd", MARKER=str(marker)
    )
    wait_for("the write to start", marker.exists)
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=TIMEOUT)
    assert proc.returncode == 143, err
    assert one_line(err) == "twolink simulate: interrupted", err
    assert snapshot(out) == before
    assert_clean(out)


def test_a_run_killed_in_the_swap_is_rolled_forward(tmp_path, complete_run):
    out = copy_of(complete_run, tmp_path / "run")
    r = run("simulate", "--out", str(out), "--w0", "8", "--duration", "0.5", fault="kill-commit:")
    assert r.returncode == -signal.SIGKILL
    assert not (out / "manifest.json").exists()  # mid-swap: not one of the three states yet
    with output_lock(out):  # what the next command into the folder does first
        pass
    assert status(out) == "complete"
    assert json.loads((out / "manifest.json").read_text())["parameters"]["joints"][0]["w0"] == 8
    assert_clean(out)


def test_ctrl_c_inside_the_nmpc_solver_stops_compare(tmp_path):
    """Slow by nature: a real compare process (CasADi imported) stopped inside IPOPT."""
    out = tmp_path / "compare"
    proc = start(
        "compare", "--controllers", "one_step,nmpc", "--limits", "none", "--maneuvers", "paper",
        "--duration", "20", "--no-recording", "--out", str(out), "--nmpc-solver", "ipopt",
    )  # fmt: skip
    read_stderr_until(proc, "one_step")
    time.sleep(0.5)  # into IPOPT's first solves (the NMPC run takes about 10 s)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=TIMEOUT)
    assert proc.returncode == 130, err
    info = json.loads((out / "manifest.json").read_text())
    assert info["status"] == "interrupted" and info["runs"] == 1
    assert_clean(out)


def test_ctrl_c_in_a_process_pool_stops_the_sweep_and_keeps_its_parts(tmp_path):
    """Slow by nature: a sweep process and its two pool workers, each importing the package,
    run until a part is written."""
    out = tmp_path / "sweep"
    args = [
        "sweep", "--out", str(out), "--vary", "mass2=0.5:1.5:40", "--controllers", "mpc_n1",
        "--duration", "1", "--executor", "processes", "--workers", "2", "--worst", "0",
        "--no-plots",
    ]  # fmt: skip
    proc = start(*args)
    wait_for("a finished part", lambda: any((out / "parts").glob("task-*.parquet")))
    os.killpg(proc.pid, signal.SIGINT)  # what a terminal's Ctrl-C does: the whole group
    _, err = proc.communicate(timeout=TIMEOUT)
    assert proc.returncode == 130, err
    assert one_line(err).startswith("twolink sweep: interrupted after "), err
    info = json.loads((out / "manifest.json").read_text())
    assert info["status"] == "interrupted"
    assert 1 <= info["tasks"]["done"] < info["tasks"]["total"]
    with pytest.raises(ProcessLookupError):  # the workers are gone too
        for _ in range(100):
            os.killpg(proc.pid, 0)
            time.sleep(0.05)


# -- concurrent runs into one folder -------------------------------------------------------------


def test_a_second_run_into_a_busy_folder_is_refused(tmp_path):
    """Slow by nature: the folder is held by another process, which must be running."""
    out = tmp_path / "busy"
    first = start("simulate", "--out", str(out), "--duration", "600")
    read_stderr_until(first, "simulating:")
    (second,) = cases_here(["simulate", "--out", str(out), "--duration", "0.2"])
    first.send_signal(signal.SIGINT)
    first.communicate(timeout=TIMEOUT)
    assert second["rc"] == 2 and "is in use by another run" in second["stderr"]
    assert first.returncode == 130 and status(out) == "interrupted"
    assert_clean(out)


# -- the listening address -----------------------------------------------------------------------


def _listening(port: int) -> set[str]:
    """The local addresses listening on TCP ``port`` (from /proc/net/tcp and tcp6)."""
    found = set()
    for table in ("/proc/net/tcp", "/proc/net/tcp6"):
        with contextlib.suppress(OSError):
            for line in Path(table).read_text().splitlines()[1:]:
                local, state = line.split()[1], line.split()[3]
                address, hex_port = local.split(":")
                if state == "0A" and int(hex_port, 16) == port:
                    found.add(socket.inet_ntop(
                        socket.AF_INET if len(address) == 8 else socket.AF_INET6,
                        bytes.fromhex(address)[::-1] if len(address) == 8
                        else b"".join(bytes.fromhex(address[i:i + 8])[::-1]
                                      for i in range(0, 32, 8)),
                    ))  # fmt: skip
    return found


@pytest.mark.parametrize(("bind", "expected"), [(None, "127.0.0.1"), ("0.0.0.0", "0.0.0.0")])
def test_serve_listens_on_loopback_unless_bind_opens_it(tmp_path, bind, expected):
    grpc, web = free_port(), free_port()
    extra = [] if bind is None else ["--bind", bind]
    proc = start(
        "simulate", "--out", str(tmp_path / "run"), "--duration", "0.2", "--serve", "--headless",
        "--grpc-port", str(grpc), "--web-port", str(web), *extra,
    )  # fmt: skip
    try:
        assert proc.stdout is not None
        seen = ""
        while "serving the recording" not in seen:
            line = proc.stdout.readline()
            assert line, proc.communicate()[1]
            seen += line
        assert _listening(grpc) == {expected} and _listening(web) == {expected}
    finally:
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=TIMEOUT)
    assert proc.returncode == 0 and "stopped serving" in err
    assert ("warning: --bind" in err) == (bind is not None)
    wait_for("the server to close", lambda: not _listening(grpc))


# -- a relative --model, read from another folder --------------------------------------------------


def test_a_relative_model_is_stored_resolved(tmp_path, monkeypatch):
    (tmp_path / "a").mkdir()
    (tmp_path / "b").mkdir()
    model = Path(__file__).parents[1] / "models" / "twolink.xml"
    (tmp_path / "a" / "arm.xml").write_bytes(model.read_bytes())
    monkeypatch.chdir(tmp_path / "a")
    (r,) = cases_here(["simulate", "--model", "arm.xml", "--duration", "0.2", "--out", "run"])
    assert r["rc"] == 0, r
    info = json.loads((tmp_path / "a" / "run" / "manifest.json").read_text())
    assert info["parameters"]["model_path"] == str(tmp_path / "a" / "arm.xml")
    monkeypatch.chdir(tmp_path / "b")
    manifest = str(tmp_path / "a" / "run" / "manifest.json")
    (again,) = cases_here(["simulate", "--replay", manifest, "--out", "r2"])
    assert again["rc"] == 0, again
    assert status(tmp_path / "b" / "r2") == "complete"


# -- one rule for every folder: never mix or delete another command's run ------------------------


SWEEP_SMALL = ["sweep", "--vary", "mass2=1,1.5", "--controllers", "one_step", "--duration", "0.2",
               "--executor", "local", "--worst", "0"]  # fmt: skip


def test_a_folder_of_another_kind_is_refused_untouched(tmp_path):
    from twolink_mj.cli.main import main

    run_dir, sweep_dir, notes = tmp_path / "simulate", tmp_path / "mc", tmp_path / "notes"
    simulate_here(run_dir, "--duration", "0.3")
    with contextlib.redirect_stdout(None), contextlib.redirect_stderr(None):
        assert main([*SWEEP_SMALL, "--out", str(sweep_dir)]) == 0
    notes.mkdir()
    (notes / "a.txt").write_text("mine")
    before = {d: snapshot(d) for d in (run_dir, sweep_dir, notes)}
    results = cases_here(
        [*SWEEP_SMALL, "--out", str(run_dir)],  # deleted the simulate run before
        ["simulate", "--duration", "0.3", "--out", str(sweep_dir)],  # mixed into it
        ["compare", "--quick", "--out", str(sweep_dir)],
        ["reproduce-paper", "--out", str(run_dir)],
        ["simulate", "--duration", "0.3", "--out", str(notes)],
        ["render", str(run_dir), "--output", str(sweep_dir / "v.mp4")],
    )
    holds = ["a simulate run", "a sweep", "a sweep", "a simulate run", "not a twolink run (a.txt)",
             "a sweep"]  # fmt: skip
    for r, what in zip(results, holds, strict=True):
        assert r["rc"] == 2, r
        line = one_line(r["stderr"])
        assert what in line, line
    for r in results[:5]:
        assert "pass --overwrite to replace what it holds" in r["stderr"]
    assert "give a path in RUN_DIR" in results[5]["stderr"]
    assert {d: snapshot(d) for d in before} == before


def test_overwrite_replaces_another_kind_of_run_and_nothing_is_left_of_it(tmp_path):
    from twolink_mj.cli.main import main

    run_dir, sweep_dir = tmp_path / "simulate", tmp_path / "mc"
    simulate_here(run_dir, "--duration", "0.3")
    (run_dir / "stray.txt").write_text("not listed in the manifest")
    with contextlib.redirect_stdout(None), contextlib.redirect_stderr(None):
        assert main([*SWEEP_SMALL, "--out", str(sweep_dir)]) == 0
    results = cases_here(
        [*SWEEP_SMALL, "--out", str(run_dir), "--overwrite"],
        ["simulate", "--duration", "0.3", "--out", str(sweep_dir), "--overwrite"],
    )
    assert [r["rc"] for r in results] == [0, 0], results
    info = json.loads((run_dir / "manifest.json").read_text())
    assert info["kind"] == "sweep" and info["status"] == "complete"
    assert not (run_dir / "trajectory.npz").exists() and not (run_dir / "stray.txt").exists()
    assert_clean(run_dir, ignore={"parts", "sweep.json"})
    info = json.loads((sweep_dir / "manifest.json").read_text())
    assert info["kind"] == "simulate" and info["status"] == "complete"
    assert_clean(sweep_dir)  # no parts/, plots/, sweep.json or summary.md left beside it


def test_replay_without_out_writes_a_new_folder_beside_the_run(tmp_path, complete_run, monkeypatch):
    run_dir = copy_of(complete_run, tmp_path / "run")
    before = snapshot(run_dir)
    monkeypatch.chdir(tmp_path)
    results = cases_here(*[["simulate", "--replay", str(run_dir / "manifest.json")]] * 2)
    for r, name in zip(results, ("run-replay", "run-replay-2"), strict=True):
        assert r["rc"] == 0, r
        assert f"the replay goes into a new folder, {tmp_path / name}" in r["stderr"]
        assert status(tmp_path / name) == "complete"
        assert_clean(tmp_path / name)
        replayed = np.load(tmp_path / name / "trajectory.npz")
        assert np.array_equal(replayed["q"], np.load(run_dir / "trajectory.npz")["q"])
    assert snapshot(run_dir) == before  # the replayed run is never replaced


# -- a refused MUJOCO_GL: exit 2, its message, no folder ---------------------------------------


@pytest.mark.parametrize(
    ("backend", "extra", "message"),
    [
        ("glfw", {}, "there is no display"),
        ("osmesa", {"NO_OSMESA": "1"}, "MUJOCO_GL='osmesa'"),
    ],
)
def test_a_refused_mujoco_gl_leaves_no_folder(tmp_path, backend, extra, message):
    """Slow by nature: MuJoCo reads MUJOCO_GL once, at import, and a second refused glfw
    start in one process aborts (libc++'s recursive static initialization): three processes."""
    env = {k: v for k, v in ENV.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    env.update(extra, MUJOCO_GL=backend, FAULT="none:")
    saved = simulate_here(tmp_path / "saved", "--duration", "0.2")
    argvs = [
        ["simulate", "--video", "--duration", "0.2", "--out", str(tmp_path / "sim" / "run")],
        ["render", str(saved), "--output", str(tmp_path / "render" / "v.mp4")],
        ["reproduce-paper", "--video", "--out", str(tmp_path / "paper")],
    ]
    for argv in argvs:
        r = subprocess.run(
            [sys.executable, "-c", HARNESS, *argv], env=env, capture_output=True, text=True,
            timeout=TIMEOUT,
        )  # fmt: skip
        assert r.returncode == 2, r.stderr
        line = one_line(r.stderr)
        assert message in line and "could not start OpenGL rendering" in line, line
    assert sorted(p.name for p in tmp_path.iterdir()) == ["saved"]  # not even an empty folder
    assert not (saved / "video.mp4").exists()


# -- signals from the first line of main: while the command still loads --------------------------


def _handles_sigterm(pid: int) -> bool:
    """True once the process catches SIGTERM (``SigCgt`` in /proc): twolink's handler is in."""
    try:
        status_text = Path(f"/proc/{pid}/status").read_text()
    except OSError:
        return False
    caught = next(line for line in status_text.splitlines() if line.startswith("SigCgt:"))
    return bool(int(caught.split()[1], 16) >> (signal.SIGTERM - 1) & 1)


@pytest.mark.parametrize(("sig", "code"), [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_a_signal_while_the_command_loads_is_one_line(tmp_path, sig, code):
    """The handler goes in first, about 0.1-0.3 s after start; the command's imports and the
    parse (1-3 s) follow, inside main's try. The signal is sent the moment it is in."""
    commands = [
        ["simulate", "--out", str(tmp_path / "s")],
        ["compare", "--quick", "--out", str(tmp_path / "c")],
        [*SWEEP_SMALL, "--out", str(tmp_path / "w")],
        ["reproduce-paper", "--out", str(tmp_path / "p")],
        ["render", str(tmp_path / "none")],
        ["view", str(tmp_path / "none")],
    ]
    for argv in commands:
        proc = start(*argv)
        wait_for(
            "the signal handler", lambda p=proc: _handles_sigterm(p.pid) or p.poll() is not None
        )
        proc.send_signal(sig)
        _, err = proc.communicate(timeout=TIMEOUT)
        assert proc.returncode == code, (argv[0], err)
        assert one_line(err) == f"twolink {argv[0]}: interrupted", err
    assert list(tmp_path.iterdir()) == []


def test_an_interrupt_a_native_module_caught_still_exits_with_the_signals_code(tmp_path):
    """Under ``python -m``, CPython ends a process by SIGINT when a KeyboardInterrupt went
    unhandled through its last PyRun_String, even one the caller then caught (mujoco's pybind11
    init, interrupted while it loads: seen as exit -2 for a SIGTERM under load). A
    sitecustomize sets that flag the same way; the SIGTERM still ends the command with 143."""
    site = tmp_path / "site"
    site.mkdir()
    # CPython clears the flag at every PyRun_String (mujoco's import calls it again), so it is
    # set last: by an exit handler, registered once the main module runs.
    (site / "sitecustomize.py").write_text(
        "import atexit, ctypes, io, sys\n"
        "def set_flag():\n"
        "    err, sys.stderr = sys.stderr, io.StringIO()\n"
        "    ctypes.pythonapi.PyRun_SimpleString(b'raise KeyboardInterrupt')\n"
        "    sys.stderr = err\n"
        "class Register:\n"
        "    def find_spec(self, name, path=None, target=None):\n"
        "        if name == 'twolink_mj.cli.main':\n"
        "            atexit.register(set_flag)\n"
        "sys.meta_path.insert(0, Register())\n"
    )
    proc = start(
        "simulate", "--out", str(tmp_path / "s"), "--duration", "60",
        PYTHONPATH=os.pathsep.join([str(site), *filter(None, [ENV.get("PYTHONPATH")])]),
    )  # fmt: skip
    wait_for("the signal handler", lambda: _handles_sigterm(proc.pid) or proc.poll() is not None)
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=TIMEOUT)
    assert proc.returncode == 143, err
    assert one_line(err) == "twolink simulate: interrupted", err


# -- locks that cannot strand a folder -----------------------------------------------------------


def test_a_lock_file_left_behind_never_refuses_the_folder(tmp_path, complete_run):
    out = copy_of(complete_run, tmp_path / "run")
    # What a SIGKILL, an OOM kill or a container restart leaves: a lock file naming a pid that
    # now belongs to another live process (pid 1, this test's parent), and its staging folder.
    for pid in (1, os.getppid()):
        (out / ".twolink.lock").write_text(str(pid))
        (out / f".staging-{pid}").mkdir()
        (out / f".staging-{pid}" / "trajectory.npz").write_bytes(b"half")
        (r,) = cases_here(["simulate", "--out", str(out), "--duration", "0.3", "--w0", "8"])
        assert r["rc"] == 0, r
        assert status(out) == "complete"
        assert_clean(out)  # the lock released, the stale staging folder gone


def test_a_held_lock_names_the_lock_file_its_pid_and_the_fix(tmp_path, complete_run):
    out = copy_of(complete_run, tmp_path / "run")
    before = snapshot(out)
    with output_lock(out):  # held by this process, as a running command holds it
        (r,) = cases((["simulate", "--out", str(out), "--duration", "0.3"], None))
    assert r["rc"] == 2, r
    line = one_line(r["stderr"])
    assert f"pid {os.getpid()} holds '{out / '.twolink.lock'}'" in line, line
    assert "wait for it to end, or stop it, or choose another --out" in line
    assert snapshot(out) == before


# -- quiet failure paths ---------------------------------------------------------------------------


def test_a_closed_stdout_ends_quietly_with_the_run_complete(tmp_path):
    out = tmp_path / "run"
    proc = start("simulate", "--out", str(out), "--duration", "0.3")
    assert proc.stdout is not None
    proc.stdout.close()  # `| head -1` after its line: every write now fails with EPIPE
    _, err = proc.communicate(timeout=TIMEOUT)
    assert proc.returncode == 141, err  # 128 + SIGPIPE, as a shell reports a closed pipe
    assert "Traceback" not in err and "Exception ignored" not in err and "Broken" not in err, err
    assert status(out) == "complete"
    assert_clean(out)


def test_the_python_api_takes_str_paths(tmp_path, monkeypatch):
    from twolink_mj.experiments.catalog.controllers import CompareSettings
    from twolink_mj.experiments.catalog.maneuvers import MANEUVERS
    from twolink_mj.experiments.sweep.runner import SweepSpec, run_sweep
    from twolink_mj.experiments.sweep.space import parse_axis
    from twolink_mj.experiments.sweep.task import SweepSettings
    from twolink_mj.runs.config import RunConfig, execute
    from twolink_mj.runs.folder import load_trajectory, read_run, save_trajectory, write_run

    monkeypatch.chdir(tmp_path)
    result = execute(RunConfig(duration=0.2))
    assert save_trajectory("x.npz", result.trajectory) == Path("x.npz")
    assert np.array_equal(load_trajectory("x.npz").q, result.trajectory.q)
    Path("run").mkdir()
    with output_lock("run"):
        write_run("run", result)
    assert np.array_equal(read_run("run").trajectory.q, result.trajectory.q)
    spec = SweepSpec(
        axes=(parse_axis("mass2=1,1.5"),), controllers=("one_step",), limits=(None,), samples=1,
        settings=SweepSettings(maneuver=MANEUVERS["paper"], compare=CompareSettings(duration=0.2)),
    )  # fmt: skip
    Path("out").mkdir()
    outcome = run_sweep(spec, "out", results_dir="out")
    assert outcome.complete and outcome.table.num_rows == 2
    assert Path("out/results.parquet").is_file() and Path("out/sweep.json").is_file()


class _Pair:
    def reset(self, t0, q, qdot):
        self.calls = 0

    def control(self, t, q1, q2, w1, w2):
        self.calls += 1
        return (0.0, 0.0)


class _One(_Pair):
    def control(self, t, q1, q2, w1, w2):
        self.calls += 1
        return (0.0,)


class _Drifting(_Pair):
    def control(self, t, q1, q2, w1, w2):
        self.calls += 1
        return (0.0, 0.0) if self.calls < 5 else (0.0,)


class _NoReset:
    def control(self, t, q1, q2, w1, w2):
        return (0.0, 0.0)


def test_a_bad_controller_or_initial_state_is_a_config_error_at_the_first_bad_call():
    from twolink_mj.errors import ConfigError
    from twolink_mj.plant.mjcf import load_model
    from twolink_mj.sim.closed_loop import simulate
    from twolink_mj.sim.trajectory import InitialState

    model, start_state = load_model(), InitialState((0.0, 0.0))
    for controller, calls in ((_One(), 1), (_Drifting(), 5)):
        with pytest.raises(ConfigError, match=r"returned \(0\.0,\).*must return \(tau1, tau2\)"):
            simulate(model, controller, start_state, duration=0.1, target=(0.0, 0.0))
        assert controller.calls == calls  # raised at the first bad call, not after the run
    with pytest.raises(ConfigError, match="_NoReset has no reset method; a controller needs"):
        simulate(model, _NoReset(), start_state, duration=0.1, target=(0.0, 0.0))
    with pytest.raises(ConfigError, match=r"initial = \(0\.0, 0\.0\) must be an InitialState"):
        simulate(model, _Pair(), (0.0, 0.0), duration=0.1, target=(0.0, 0.0))


def test_a_video_rendered_into_its_run_goes_with_the_run(tmp_path):
    from twolink_mj.cli.main import main

    out = simulate_here(tmp_path / "run", "--duration", "0.2")
    with contextlib.redirect_stdout(None), contextlib.redirect_stderr(None):
        assert main(["render", str(out), "--fps", "5", "--resolution", "64x48"]) == 0
    assert "video.mp4" in json.loads((out / "manifest.json").read_text())["files"]
    assert_clean(out)
    simulate_here(out, "--duration", "0.2", "--w0", "8")  # a rerun: the old video is not its
    assert not (out / "video.mp4").exists()
    assert_clean(out)


def test_a_forked_worker_of_a_killed_run_does_not_hold_its_folder(tmp_path, complete_run):
    out = copy_of(complete_run, tmp_path / "run")
    child_pid = tmp_path / "child.pid"
    # A run that forks a worker (a sweep's process pool) and is then SIGKILLed: the worker lives on.
    script = (
        "import os, signal, sys, time\n"
        "from twolink_mj.runs.staging import output_lock\n"
        f"with output_lock({str(out)!r}):\n"
        "    pid = os.fork()\n"
        "    if pid == 0:\n"
        "        time.sleep(60)\n"
        "        os._exit(0)\n"
        f"    open({str(child_pid)!r}, 'w').write(str(pid))\n"
        "    os.kill(os.getpid(), signal.SIGKILL)\n"
    )
    r = subprocess.run([sys.executable, "-c", script], env=ENV, timeout=TIMEOUT)
    assert r.returncode == -signal.SIGKILL
    worker = int(child_pid.read_text())
    try:
        assert (out / ".twolink.lock").exists()  # left behind, its worker still alive
        (second,) = cases_here(["simulate", "--out", str(out), "--duration", "0.3"])
        assert second["rc"] == 0, second
        assert status(out) == "complete"
        assert_clean(out)
    finally:
        os.kill(worker, signal.SIGKILL)
