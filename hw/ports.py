"""Loopback ports for the processes this project starts on one machine (the embedded bench's
python-can-remote server, local Zenoh nodes, the Rerun web viewer)."""

import socket
import threading
from collections import deque

LOOPBACK = "127.0.0.1"

_recent: deque[int] = deque(maxlen=256)
_lock = threading.Lock()


def free_port(host: str = LOOPBACK) -> int:
    """A TCP port on ``host`` that was free a moment ago (bind to 0 and ask the OS).

    The OS may hand the same port to two binds in a row once the first socket is closed; a
    run asks for several at once (controller, node I, node II), so a port this process was
    given recently is not given again.
    """
    with _lock:
        for _ in range(64):
            with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as sock:
                sock.bind((host, 0))
                port = int(sock.getsockname()[1])
            if port not in _recent:
                _recent.append(port)
                return port
    raise OSError(f"no free TCP port on {host} that was not handed out just before")
