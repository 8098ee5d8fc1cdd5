"""Small UDP helpers shared by every endpoint (loopback by default)."""

from __future__ import annotations

import random
import socket
from dataclasses import fields

from airobots.codecs.ports import DEFAULT_HOST, DEFAULT_PORTS
from airobots.errors import AirobotsError

RECV_BUFFER_BYTES = 4 * 1024 * 1024  # room for camera bursts at 20 Hz


def bind_udp(
    port: int,
    host: str = DEFAULT_HOST,
    *,
    blocking: bool = False,
    rcvbuf_bytes: int = RECV_BUFFER_BYTES,
) -> socket.socket:
    """A UDP socket bound to host:port (port 0 picks a free one), large receive buffer."""
    family = socket.AF_INET6 if ":" in host else socket.AF_INET
    sock = socket.socket(family, socket.SOCK_DGRAM)
    try:
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, rcvbuf_bytes)
        sock.bind((host, port))
    except OSError:
        sock.close()
        raise
    sock.setblocking(blocking)
    return sock


def send_socket(host: str = DEFAULT_HOST) -> socket.socket:
    """An unbound UDP socket for sending to `host`'s family."""
    family = socket.AF_INET6 if ":" in host else socket.AF_INET
    sock = socket.socket(family, socket.SOCK_DGRAM)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, RECV_BUFFER_BYTES)
    return sock


def free_udp_port(host: str = DEFAULT_HOST) -> int:
    """A UDP port free right now on host (for tests and side-by-side runs)."""
    with bind_udp(0, host) as sock:
        return int(sock.getsockname()[1])


def free_port_offset(start: int = 1000, stop: int = 50000, step: int = 100) -> int:
    """An offset at which all seven PROTOCOL.md ports are free on 127.0.0.1 now.

    For tests, benches and the demo, so that set-ups run side by side; tries
    offsets from a pseudo-random start so parallel runs rarely collide.
    """
    span = (stop - start) // step
    first = random.randrange(span)
    for i in range(span):
        offset = start + ((first + i) % span) * step
        ports = DEFAULT_PORTS.with_offset(offset)
        held: list[socket.socket] = []
        try:
            for f in fields(ports):
                sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
                held.append(sock)
                sock.bind((DEFAULT_HOST, getattr(ports, f.name)))
        except OSError:
            continue
        finally:
            for sock in held:
                sock.close()
        return offset
    raise AirobotsError(f"no port offset in {start}..{stop} has all seven ports free")
