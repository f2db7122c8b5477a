"""A ``rerun --serve-web`` child process that hosts runs for viewers (gRPC and the web viewer).

The rerun SDK's own ``serve_grpc`` listens on every interface; the ``rerun`` CLI takes
``--bind``, so :func:`start_server` runs it, listening on 127.0.0.1 unless asked otherwise.
"""

from __future__ import annotations

import dataclasses
import os
import socket
import subprocess
import time
from pathlib import Path
from urllib.parse import quote

from twolink_mj.errors import TwolinkError

__all__ = ["SERVER_START_TIMEOUT", "RecordingServer", "listening", "start_server"]


SERVER_START_TIMEOUT = 15.0
"""How long the rerun server may take to listen [s]."""


@dataclasses.dataclass
class RecordingServer:
    """A ``rerun --serve-web`` process hosting one run (gRPC and the web viewer).

    Attributes:
        url: the gRPC URL viewers connect to.
        web_url: the web viewer's URL, already pointed at ``url``.
        process: the server; :meth:`stop` ends it.
    """

    url: str
    web_url: str
    process: subprocess.Popen[bytes]

    def stop(self) -> None:
        """End the server (SIGTERM, then SIGKILL after 5 s)."""
        if self.process.poll() is None:
            self.process.terminate()
            try:
                self.process.wait(timeout=5)
            except subprocess.TimeoutExpired:
                self.process.kill()
                self.process.wait()


def _rerun_binary() -> str:
    """The ``rerun`` executable itself, as ``rerun_cli`` finds it (``RERUN_CLI_PATH`` first).

    ``python -m rerun`` is a wrapper whose child would outlive a terminate.
    """
    if "RERUN_CLI_PATH" in os.environ:
        return os.environ["RERUN_CLI_PATH"]
    import rerun_cli

    bare = Path(rerun_cli.__file__).with_name("rerun")
    return str(bare) if bare.exists() else "rerun"


def listening(host: str, port: int, *, timeout: float = 0.5) -> bool:
    """Whether something accepts a TCP connection at ``host:port`` within ``timeout`` [s]."""
    try:
        with socket.create_connection((host, port), timeout=timeout):
            return True
    except OSError:
        return False


def start_server(*, grpc_port: int, web_port: int, bind: str = "127.0.0.1") -> RecordingServer:
    """Start a gRPC server and a web viewer, listening on ``bind`` only, for runs to stream into.

    The rerun SDK's own ``serve_grpc`` always listens on every interface, so the server is the
    ``rerun`` CLI (``--serve-web --bind``) in a child process. It keeps what it was sent, so a
    viewer that connects later sees everything from the start.

    Returns:
        The server, listening; call :meth:`RecordingServer.stop` when done.

    Raises:
        TwolinkError: the server did not start in time.
    """
    host = "127.0.0.1" if bind in ("0.0.0.0", "::", "") else bind  # noqa: S104 - a comparison
    shown = f"[{host}]" if ":" in host else host
    process = subprocess.Popen(
        [
            _rerun_binary(), "--serve-web", "--bind", bind,
            "--port", str(grpc_port), "--web-viewer-port", str(web_port),
        ],
        stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
    )  # fmt: skip
    url = f"rerun+http://{shown}:{grpc_port}/proxy"
    server = RecordingServer(url, f"http://{shown}:{web_port}/?url={quote(url, safe='')}", process)
    try:
        deadline = time.monotonic() + SERVER_START_TIMEOUT
        while not (listening(host, grpc_port) and listening(host, web_port)):
            if process.poll() is not None:
                err = process.stderr.read().decode(errors="replace") if process.stderr else ""
                last = (err.strip().splitlines() or ["no message"])[-1]
                raise TwolinkError(f"the rerun server did not start on {bind}: {last}")
            if time.monotonic() > deadline:
                raise TwolinkError(
                    f"the rerun server did not listen on {bind}:{grpc_port} within "
                    f"{SERVER_START_TIMEOUT:g} s"
                )
            time.sleep(0.05)
    except BaseException:
        server.stop()
        raise
    return server
