"""The standard rerun flags of the commands that record: --save, --connect, --serve, --headless.

They keep the names of ``rr.script_add_args`` but not its default: with no flag the recording is
written to the output folder and no viewer is ever spawned (a headless machine has none).
``--connect`` and ``--serve`` stream the run while it runs, a chunk of rows every 0.25 s of
simulated time, in addition to the file (written as without them); a viewer opened mid-run
shows the run so far.
``--serve`` listens on 127.0.0.1 only unless ``--bind`` opens it wider (with a warning); every
flag is checked (the viewer answers, the ports are free on that address, --save names a .rrd in
a writable folder) before anything is written or any folder is made.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING

from twolink_mj.errors import ConfigError
from twolink_mj.viz.rerun_server import listening

if TYPE_CHECKING:  # rerun (through viz) is imported only when a run is streamed
    import numpy as np
    from numpy.typing import NDArray

    from twolink_mj.sim.trajectory import Trajectory
    from twolink_mj.viz.live import LiveRecording
    from twolink_mj.viz.recording import RunContent
    from twolink_mj.viz.rerun_server import RecordingServer
    from twolink_mj.viz.scene_log import ArmScene

DEFAULT_URL = "rerun+http://127.0.0.1:9876/proxy"
DEFAULT_GRPC_PORT = 9876
DEFAULT_WEB_PORT = 9090
DEFAULT_BIND = "127.0.0.1"


def add_rerun_args(parser: argparse.ArgumentParser) -> None:
    """--save, --connect, --url, --serve, --grpc-port, --web-port, --headless."""
    g = parser.add_argument_group(
        "recording (rerun); without these flags the .rrd goes into --out and no viewer is started"
    )
    g.add_argument(
        "--save",
        type=Path,
        metavar="FILE.rrd",
        default=None,
        help="write the recording here instead of OUT/run.rrd",
    )
    g.add_argument(
        "--connect",
        action="store_true",
        help="also stream the run to a running viewer (start one with `rerun`) at --url",
    )
    g.add_argument(
        "--url", default=DEFAULT_URL, help=f"viewer for --connect [default: {DEFAULT_URL}]"
    )
    g.add_argument(
        "--serve",
        action="store_true",
        help="also host the run for viewers (gRPC and a web viewer) until Ctrl-C",
    )
    g.add_argument(
        "--grpc-port",
        type=int,
        default=DEFAULT_GRPC_PORT,
        help=f"gRPC port for --serve [default: {DEFAULT_GRPC_PORT}]",
    )
    g.add_argument(
        "--web-port",
        type=int,
        default=DEFAULT_WEB_PORT,
        help=f"web viewer port for --serve [default: {DEFAULT_WEB_PORT}]",
    )
    g.add_argument(
        "--bind",
        default=DEFAULT_BIND,
        metavar="ADDRESS",
        help="address --serve listens on; 0.0.0.0 (or ::) lets anyone on the network read the "
        f"run [default: {DEFAULT_BIND}, this machine only]",
    )
    g.add_argument(
        "--headless",
        action="store_true",
        help="never open a window or a browser (with --serve: only print the address)",
    )


@dataclasses.dataclass(frozen=True)
class RecordingTargets:
    """Where a run's recording goes.

    Attributes:
        path: the ``.rrd`` file.
        connect: viewer URL to stream to, or None.
        serve: (gRPC port, web port) to host the run on, or None.
        open_browser: open the web viewer in a browser when serving.
        bind: the address --serve listens on.
    """

    path: Path
    connect: str | None = None
    serve: tuple[int, int] | None = None
    open_browser: bool = False
    bind: str = DEFAULT_BIND


def _free(port: int, bind: str) -> bool:
    import socket

    family = socket.AF_INET6 if ":" in bind else socket.AF_INET
    with socket.socket(family) as s:
        try:
            s.bind((bind, port))
        except OSError:
            return False
    return True


def recording_targets(args: argparse.Namespace, default: Path) -> RecordingTargets:
    """The targets the flags ask for, checked before any work is done.

    Raises:
        ConfigError: a --save folder that cannot be written, a --url that is not a rerun URL or
            has no viewer listening, or a --serve port that is taken.
    """
    from twolink_mj.runs.folder import check_writable

    path = default
    if args.save is not None:
        if args.save.suffix != ".rrd":
            raise ConfigError(f"--save {str(args.save)!r} must name a .rrd file")
        check_writable(args.save.parent, flag="--save")
        path = args.save
    connect = None
    if args.connect:
        from urllib.parse import urlparse

        url = urlparse(args.url)
        if url.scheme not in ("rerun", "rerun+http", "rerun+https") or url.path != "/proxy":
            raise ConfigError(
                f"--url {args.url!r} is not a rerun viewer URL; expected e.g. {DEFAULT_URL}"
            )
        port = url.port or DEFAULT_GRPC_PORT
        if not listening(url.hostname or "127.0.0.1", port, timeout=1.0):
            raise ConfigError(
                f"no rerun viewer is listening at {args.url}; start one with `rerun` "
                "(or give --url), or drop --connect"
            )
        connect = args.url
    serve = None
    bind = getattr(args, "bind", DEFAULT_BIND)
    if args.serve:
        import ipaddress
        import socket

        try:
            socket.getaddrinfo(bind, None, flags=socket.AI_NUMERICHOST)
        except (socket.gaierror, UnicodeError):
            raise ConfigError(
                f"--bind {bind!r} is not an IP address; give e.g. {DEFAULT_BIND} or 0.0.0.0"
            ) from None
        if args.grpc_port == args.web_port:
            raise ConfigError(f"--grpc-port and --web-port are both {args.grpc_port}")
        for flag in ("grpc_port", "web_port"):
            port = getattr(args, flag)
            if not 0 < port < 65536 or not _free(port, bind):
                raise ConfigError(
                    f"--{flag.replace('_', '-')} {port} is not a free port on {bind}; "
                    "choose another"
                )
        serve = (args.grpc_port, args.web_port)
        if not ipaddress.ip_address(bind).is_loopback:
            print(
                f"warning: --bind {bind}: the served run can be read by anyone who can reach "
                "this address",
                file=sys.stderr,
            )
    return RecordingTargets(
        path, connect, serve, open_browser=args.serve and not args.headless, bind=bind
    )


class LiveRun:
    """--connect and --serve, live: the run streamed chunk by chunk as it is simulated.

    Made before the run (it starts the --serve server and connects); pass :meth:`chunk` as
    ``simulate``'s ``chunk`` callback, then :meth:`finish` with the whole run, then
    :meth:`serve` (which waits for Ctrl-C with --serve); :meth:`close` in any case.

    Args:
        targets: from :func:`recording_targets`.
        scene: the plant drawn in 3D.
        ideal: the ideal loop's angles over the planned run [rad], (n, 2), or None.
    """

    def __init__(
        self, targets: RecordingTargets, scene: ArmScene, *, ideal: NDArray[np.float64] | None
    ) -> None:
        from twolink_mj.viz.blueprint import recording_blueprint
        from twolink_mj.viz.live import LiveRecording, live_stream
        from twolink_mj.viz.rerun_server import start_server

        self.targets = targets
        self.server: RecordingServer | None = None
        self.streams: list[LiveRecording] = []
        blueprint = recording_blueprint(scene=scene)
        try:
            urls = [] if targets.connect is None else [targets.connect]
            if targets.serve is not None:
                grpc_port, web_port = targets.serve
                self.server = start_server(
                    grpc_port=grpc_port, web_port=web_port, bind=targets.bind
                )
                urls.append(self.server.url)
            for url in urls:
                self.streams.append(LiveRecording(live_stream(url, blueprint), scene, ideal=ideal))
        except BaseException:
            self.close()
            raise
        if self.server is not None:
            print(
                f"streaming the run as it runs: web viewer {self.server.web_url} , native "
                f"viewer `rerun --connect {self.server.url}`",
                flush=True,
            )
            if targets.open_browser:
                import webbrowser

                webbrowser.open(self.server.web_url)

    def chunk(self, part: Trajectory) -> None:
        """Stream a chunk of rows to every viewer."""
        for stream in self.streams:
            stream.send(part)

    def finish(self, content: RunContent) -> None:
        """Send what needs the whole run (metrics, a reference path) and wait until it is taken."""
        for stream in self.streams:
            stream.finish(content)
        if self.targets.connect is not None:
            print(f"streamed the recording to {self.targets.connect}")

    def serve(self) -> None:
        """With --serve, keep hosting the run until Ctrl-C (or the server ends)."""
        if self.server is None:
            return
        try:
            print(
                f"serving the recording: web viewer {self.server.web_url} , native viewer "
                f"`rerun --connect {self.server.url}`; Ctrl-C to stop",
                flush=True,
            )
            while self.server.process.poll() is None:
                time.sleep(0.2)
            print("the rerun server stopped", file=sys.stderr)
        except KeyboardInterrupt:
            print("stopped serving", file=sys.stderr)

    def close(self) -> None:
        """Disconnect and stop the server."""
        for stream in self.streams:
            stream.close()
        if self.server is not None:
            self.server.stop()


def live_run(
    targets: RecordingTargets,
    scene: Callable[[], ArmScene],
    ideal: Callable[[], NDArray[np.float64] | None] = lambda: None,
) -> LiveRun | None:
    """A :class:`LiveRun` if --connect or --serve asks for one, else None.

    Args:
        targets: from :func:`recording_targets`.
        scene: makes the plant's scene (called only when streaming).
        ideal: makes the ideal loop's angles over the planned run [rad], (n, 2), or None.
    """
    if targets.connect is None and targets.serve is None:
        return None
    return LiveRun(targets, scene(), ideal=ideal())
