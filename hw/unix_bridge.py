"""The embedded bench's CAN bridge on a Unix domain socket, for this user only.

The software bench and the bench client are separate processes on one ``virtual`` bus; a
bridge process holds that bus and relays frames to each of them. python-can-remote's server
does that over TCP, where every local user (and any web page the operator opens: it has no
Origin check) may connect, forge commands and read files through its trace page (a path
traversal). This bridge speaks the same protocol — python-can-remote's own classes, a
WebSocket carrying ``can.binary+json.v1`` — over an ``AF_UNIX`` socket instead:

* the socket lives in a fresh 0700 directory inside the per-user private temporary folder
  (``host.private_tmp``), so no other user can even reach it (``EACCES`` at ``connect``);
* the server also checks the peer's uid (``SO_PEERCRED``) and closes any other user's
  connection unanswered, should the directory ever be opened up;
* it serves one thing only: a WebSocket upgrade on ``/``. No web page, no file is served; a
  request with an ``Origin`` header (a browser's) or anything but the upgrade gets a 403;
* the client's bus request may only choose ``can_filters``: the bus (``virtual`` channel 0)
  and its bit rate are the server's.

``python -m hw.unix_bridge --socket PATH`` runs the server; ``UnixBridgeBus`` is the client
side, opened by ``hw.bus.open_bus`` for the interface name ``unix`` (channel: the socket path).
"""

from __future__ import annotations

import argparse
import base64
import http.client
import logging
import os
import socket
import struct
import sys
from collections.abc import Sequence
from email.message import Message
from http.server import BaseHTTPRequestHandler
from socketserver import ThreadingMixIn, UnixStreamServer
from typing import Any

import can
from can_remote.client import RemoteBus, RemoteClientProtocol
from can_remote.server import RemoteServerProtocol
from can_remote.websocket import WebSocket, get_accept_key

__all__ = ["BridgeServer", "UnixBridgeBus", "main", "refusal"]

PROTOCOLS = ("can.binary+json.v1", "can.json.v1")
CLIENT_KEYS = frozenset({"can_filters"})
"""The only bus options a client may ask for; the rest is the server's."""
HANDSHAKE_TIMEOUT_S = 5.0
logger = logging.getLogger("hw.unix_bridge")


def peer_uid(sock: socket.socket) -> int | None:
    """The uid of the process at the other end of a Unix socket (None where unknown)."""
    opt = getattr(socket, "SO_PEERCRED", None)
    if opt is None:
        return None  # not Linux: the 0700 directory is the only gate
    _pid, uid, _gid = struct.unpack("3i", sock.getsockopt(socket.SOL_SOCKET, opt, 12))
    return int(uid)


def refusal(path: str, headers: Message) -> str | None:
    """Why a request is refused (None: a WebSocket upgrade on ``/`` from a non-browser)."""
    if headers.get("Origin") is not None:
        return "requests from a web page (Origin header) are refused"
    if headers.get("Upgrade", "").lower() != "websocket":
        return "only a WebSocket upgrade is served here (no web page)"
    if path != "/":
        return "only / is served"
    if not headers.get("Sec-WebSocket-Key"):
        return "no Sec-WebSocket-Key"
    return None


class _BenchProtocol(RemoteServerProtocol):
    """python-can-remote's server protocol, with the client's bus request screened."""

    _screened = False

    def recv(self, timeout: float | None = None) -> Any:
        event = super().recv(timeout)
        if not self._screened:
            self._screened = True
            if isinstance(event, dict) and isinstance(event.get("payload"), dict):
                asked = event["payload"].get("config")
                asked = asked if isinstance(asked, dict) else {}
                event["payload"]["config"] = {k: v for k, v in asked.items() if k in CLIENT_KEYS}
        return event


class _Handler(BaseHTTPRequestHandler):
    protocol_version = "HTTP/1.1"
    server_version = "xilbench-bench-bridge"
    timeout = HANDSHAKE_TIMEOUT_S  # an idle connection does not hold a thread for ever
    server: BridgeServer

    def address_string(self) -> str:
        return "local peer"  # a Unix socket's client address is empty: nothing to index

    def log_message(self, format: str, *args: Any) -> None:  # noqa: A002 (the base's name)
        logger.info("%s", format % args)

    def do_GET(self) -> None:
        why = refusal(self.path, self.headers)
        if why is not None:
            self.close_connection = True
            self.send_error(403, why)
            return
        offered = [p.strip() for p in self.headers.get("Sec-WebSocket-Protocol", "").split(",")]
        chosen = PROTOCOLS[0] if PROTOCOLS[0] in offered else PROTOCOLS[1]
        self.send_response(101)
        self.send_header("Upgrade", "websocket")
        self.send_header("Connection", "Upgrade")
        self.send_header("Sec-WebSocket-Accept", get_accept_key(self.headers["Sec-WebSocket-Key"]))
        self.send_header("Sec-WebSocket-Protocol", chosen)
        self.end_headers()
        self.wfile.flush()
        self.close_connection = True
        self.request.settimeout(None)
        try:
            protocol = _BenchProtocol(
                self.server.config, WebSocket(None, chosen, sock=self.request)
            )
        except Exception as err:  # a malformed bus request ends this connection only
            logger.info("closing a connection: %r", err)
            return
        protocol.run()


class BridgeServer(ThreadingMixIn, UnixStreamServer):
    """Relays one ``virtual`` bus to every client of the socket at ``path`` (this uid only)."""

    daemon_threads = True

    def __init__(self, path: str, config: dict[str, Any]) -> None:
        self.config = config
        old = os.umask(0o177)  # the socket file 0600 from the start, not after a chmod
        try:
            super().__init__(path, _Handler)
        finally:
            os.umask(old)

    def verify_request(self, request: Any, client_address: Any) -> bool:
        uid = peer_uid(request)
        if uid is None or uid == os.getuid():
            return True
        logger.warning("refused a connection from uid %d (only uid %d may)", uid, os.getuid())
        return False


def _handshake(sock: socket.socket, path: str) -> str:
    """The WebSocket upgrade over ``sock``; returns the protocol the server chose."""
    key = base64.b64encode(os.urandom(16)).decode()
    request = (
        "GET / HTTP/1.1\r\nHost: localhost\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n"
        f"Sec-WebSocket-Key: {key}\r\nSec-WebSocket-Version: 13\r\n"
        f"Sec-WebSocket-Protocol: {','.join(PROTOCOLS)}\r\n\r\n"
    )
    sock.sendall(request.encode("ascii"))
    # The server sends nothing after the 101 until our bus request: no frame is buffered here.
    response = http.client.HTTPResponse(sock)
    try:
        response.begin()
        status, reason = response.status, response.reason
        protocol = response.getheader("Sec-WebSocket-Protocol", "")
        accept = response.getheader("Sec-WebSocket-Accept")
    finally:
        response.close()  # its file object only: the socket stays open for the WebSocket
    if status != 101:
        raise ConnectionError(f"bridge at {path} refused: {status} {reason}")
    if accept != get_accept_key(key) or protocol not in PROTOCOLS:
        raise ConnectionError(f"bridge at {path} answered an invalid WebSocket handshake")
    return protocol


class UnixBridgeBus(RemoteBus):
    """python-can-remote's client bus, connected over the bridge's Unix socket."""

    def __init__(self, channel: str, **config: Any) -> None:
        sock = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
        try:
            sock.settimeout(HANDSHAKE_TIMEOUT_S)
            sock.connect(channel)
            protocol = _handshake(sock, channel)
            sock.settimeout(None)
            websocket = WebSocket(None, protocol, sock=sock)
            websocket.mask = True  # a client masks its frames (RFC 6455)
            websocket.url = f"unix:{channel}"
            self.remote_protocol = RemoteClientProtocol(config, websocket)
        except BaseException:
            sock.close()
            raise
        self.socket = sock
        self.channel_info = self.remote_protocol.channel_info
        self.channel = channel
        can.BusABC.__init__(self, channel)


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m hw.unix_bridge", description=__doc__)
    parser.add_argument("--socket", required=True, help="path of the socket (in a 0700 folder)")
    parser.add_argument("--bitrate", type=int, default=500_000, help="bit/s")
    args = parser.parse_args(argv)
    logging.basicConfig(format="%(asctime)s %(name)s: %(message)s", level=logging.INFO)
    config = {"interface": "virtual", "channel": "0", "bitrate": args.bitrate}
    try:
        server = BridgeServer(args.socket, config)
    except OSError as err:
        print(f"bench bridge: error: cannot listen on {args.socket}: {err}", file=sys.stderr)
        return 2
    logger.info("listening on %s", args.socket)
    with server:
        server.serve_forever()
    return 0


if __name__ == "__main__":
    sys.exit(main())
