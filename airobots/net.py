"""Small UDP helpers shared by every endpoint (loopback by default)."""

from __future__ import annotations

import socket

from airobots.codecs.ports import DEFAULT_HOST

RECV_BUFFER_BYTES = 4 * 1024 * 1024  # room for camera bursts at 20 Hz


def bind_udp(port: int, host: str = DEFAULT_HOST, *, blocking: bool = False) -> socket.socket:
    """A UDP socket bound to host:port (port 0 picks a free one), large receive buffer."""
    family = socket.AF_INET6 if ":" in host else socket.AF_INET
    sock = socket.socket(family, socket.SOCK_DGRAM)
    try:
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, RECV_BUFFER_BYTES)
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
