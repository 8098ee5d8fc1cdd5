"""The shared UDP helpers."""

from __future__ import annotations

import socket
from dataclasses import fields

import pytest

from airobots.codecs import DEFAULT_PORTS
from airobots.errors import AirobotsError
from airobots.net import free_port_offset


def test_free_port_offset_has_all_seven_ports_free() -> None:
    offset = free_port_offset()
    ports = DEFAULT_PORTS.with_offset(offset)
    held = []
    try:
        for f in fields(ports):
            sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            held.append(sock)
            sock.bind(("127.0.0.1", getattr(ports, f.name)))
    finally:
        for sock in held:
            sock.close()


def test_free_port_offset_says_when_none_is_free() -> None:
    offset = free_port_offset()
    blocker = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    blocker.bind(("127.0.0.1", DEFAULT_PORTS.image + offset))
    try:
        with pytest.raises(AirobotsError, match="no port offset"):
            free_port_offset(start=offset, stop=offset + 1, step=1)
    finally:
        blocker.close()
