"""Ports handed out one after the other are distinct and free."""

import socket

from hw.ports import LOOPBACK, free_port


def test_successive_ports_are_distinct_and_bindable() -> None:
    ports = [free_port() for _ in range(50)]
    assert len(set(ports)) == 50
    with socket.socket() as s:
        s.bind((LOOPBACK, ports[-1]))
