"""The rerun server: listening on the address asked for, ended by ``stop``, refused when taken."""

from __future__ import annotations

import socket
from urllib.parse import quote

import pytest
from rerun_io import free_port, listening

from twolink_mj.errors import TwolinkError
from twolink_mj.viz.rerun_server import start_server


def test_the_server_listens_on_both_ports_until_stopped():
    grpc, web = free_port(), free_port()
    server = start_server(grpc_port=grpc, web_port=web)
    try:
        assert listening(grpc) and listening(web)
        assert server.url == f"rerun+http://127.0.0.1:{grpc}/proxy"
        assert server.web_url == f"http://127.0.0.1:{web}/?url={quote(server.url, safe='')}"
    finally:
        server.stop()
    assert server.process.poll() is not None
    assert not listening(grpc) and not listening(web)


def test_a_taken_port_is_a_twolink_error():
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        with pytest.raises(TwolinkError, match="the rerun server did not"):
            start_server(grpc_port=taken.getsockname()[1], web_port=free_port())
