"""The shared UDP helpers."""

from __future__ import annotations

import socket
import threading
import time
from collections.abc import Iterator
from dataclasses import fields

import pytest

from airobots.codecs import DEFAULT_PORTS
from airobots.errors import AirobotsError
from airobots.net import ReadyWait, bind_udp, free_port_offset


def test_free_port_offset_has_every_port_free() -> None:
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


@pytest.fixture
def pair() -> Iterator[tuple[socket.socket, socket.socket]]:
    """A bound receiver and a sender on loopback."""
    rx = bind_udp(0)
    tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        yield rx, tx
    finally:
        rx.close()
        tx.close()


@pytest.mark.parametrize("spin_ns", [0, 2_000_000])
def test_ready_wait_returns_the_socket_a_datagram_waits_on(
    pair: tuple[socket.socket, socket.socket], spin_ns: int
) -> None:
    rx, tx = pair
    other = bind_udp(0)
    try:
        waiter = ReadyWait([other, rx], spin_ns)
        tx.sendto(b"hello", rx.getsockname())
        assert waiter.wait(1_000_000_000) == [rx]
        assert rx.recv(100) == b"hello"
    finally:
        other.close()


@pytest.mark.parametrize("spin_ns", [0, 1_000_000, 50_000_000])
def test_ready_wait_times_out_empty_and_never_early(
    pair: tuple[socket.socket, socket.socket], spin_ns: int
) -> None:
    rx, _ = pair
    waiter = ReadyWait([rx], spin_ns)
    t0 = time.monotonic()
    assert waiter.wait(20_000_000) == []  # a spin longer than the timeout stops at it
    assert time.monotonic() - t0 >= 0.02


def test_ready_wait_sees_a_datagram_that_comes_during_the_spin_or_after_it(
    pair: tuple[socket.socket, socket.socket],
) -> None:
    rx, tx = pair
    for delay_s in (0.001, 0.03):  # inside the 10 ms spin, then in the blocking part
        waiter = ReadyWait([rx], 10_000_000)
        timer = threading.Timer(delay_s, lambda: tx.sendto(b"late", rx.getsockname()))
        timer.start()
        try:
            t0 = time.monotonic()
            assert waiter.wait(2_000_000_000) == [rx]
            assert time.monotonic() - t0 < 1.0
            assert rx.recv(100) == b"late"
        finally:
            timer.join()


def test_ready_wait_backs_off_after_preempted_spins_and_recovers(
    pair: tuple[socket.socket, socket.socket],
) -> None:
    rx, _ = pair
    waiter = ReadyWait([rx], 1_000_000)
    base = ReadyWait.BACKOFF_WAITS
    waiter._after_spin(preempted=True)  # a first preemption: a short pause
    assert waiter.blocking_waits_left == base
    for _ in range(base):
        waiter.wait(0)  # blocking waits use the pause up, without spinning
    assert waiter.blocking_waits_left == 0
    waiter._after_spin(preempted=True)  # again, right after: a busy CPU, a longer pause
    assert waiter.blocking_waits_left == 4 * base
    for _ in range(10):
        waiter._after_spin(preempted=True)
    assert waiter.blocking_waits_left == ReadyWait.MAX_BACKOFF_WAITS
    for _ in range(ReadyWait.SOON_POLLS):
        waiter._after_spin(preempted=False)
    waiter._after_spin(preempted=True)  # long after the last one: short again
    assert waiter.blocking_waits_left == base
    assert waiter.preempted_spins == 13
