"""The relay keeps arrival order across its ports, under a flood too; fault injection drops."""

from __future__ import annotations

import socket
import sys
import threading
import time
from pathlib import Path

import pytest

from airobots.codecs import EEForce, Wrench
from airobots.log.reader import open_log
from airobots.recorder.capture import RelaySpec, UdpCapture
from airobots.recorder.flight_recorder import FlightRecorder
from airobots.recorder.relay import READS_PER_SOCKET, OrderedReader, await_live_stamps, udp_socket


def _target() -> tuple[socket.socket, tuple[str, int]]:
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 8 << 20)
    sock.bind(("127.0.0.1", 0))
    sock.settimeout(5.0)
    return sock, sock.getsockname()


def _pairs(n: int) -> list[tuple[bytes, bytes]]:
    return [
        (EEForce(0.01 * k, 0, 0, 0, k).pack(), Wrench(0, 0, -9.8, 0, 0, 0, 0, k).pack())
        for k in range(n)
    ]


def _relay_pairs(tmp_path: Path, flood: int) -> tuple[list[bytes], list[tuple[bytes, bytes]]]:
    """EEFORCE to one relay port, then WRENCH to another, both to one target socket; the
    commands queue up before the relay reads (a loaded machine), behind `flood` junk."""
    target, addr = _target()
    rec = FlightRecorder(tmp_path / "order.mcap")
    cap = UdpCapture(
        rec, relays=[RelaySpec(("127.0.0.1", 0), addr), RelaySpec(("127.0.0.1", 0), addr)]
    )
    manip, vehicle = cap.bound
    tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    junk = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    pairs = _pairs(300)
    for k, (ee, wrench) in enumerate(pairs):
        if k == 100:
            for _ in range(flood):  # garbage on the WRENCH port: it hits the read bound
                junk.sendto(b"\x00garbage", vehicle)
        tx.sendto(ee, manip)
        tx.sendto(wrench, vehicle)
    thread = threading.Thread(target=cap.run, daemon=True)
    thread.start()
    got: list[bytes] = []
    try:
        while len(got) < 2 * len(pairs) + flood:
            got.append(target.recv(65536))
    finally:
        cap.stop()
        thread.join(5)
        cap.close()
        rec.close()
        tx.close()
        junk.close()
        target.close()
    return [d for d in got if not d.startswith(b"\x00garbage")], pairs


@pytest.mark.alone
def test_a_steps_datagrams_keep_their_order_across_relay_ports(tmp_path: Path) -> None:
    got, pairs = _relay_pairs(tmp_path, flood=0)
    assert got == [d for pair in pairs for d in pair]
    with open_log(tmp_path / "order.mcap") as log:
        recorded = [d.data for d in log.datagrams()]
    assert recorded == got  # recorded in the order forwarded


@pytest.mark.alone
def test_order_holds_when_a_flood_exceeds_the_read_bound(tmp_path: Path) -> None:
    got, pairs = _relay_pairs(tmp_path, flood=3 * READS_PER_SOCKET)
    assert got == [d for pair in pairs for d in pair]


def test_drop_fraction_drops_and_counts(tmp_path: Path) -> None:
    target, addr = _target()
    rec = FlightRecorder(tmp_path / "lossy.mcap")
    cap = UdpCapture(rec, relays=[RelaySpec(("127.0.0.1", 0), addr, drop_fraction=0.25, seed=7)])
    thread = threading.Thread(target=cap.run, daemon=True)
    thread.start()
    tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        for ee, _ in _pairs(400):
            tx.sendto(ee, cap.bound[0])
            time.sleep(0.0002)
        end = time.monotonic() + 10
        while cap.stats.received < 400 and time.monotonic() < end:
            time.sleep(0.01)
    finally:
        cap.stop()
        thread.join(5)
        cap.close()
        rec.close()
        tx.close()
    target.settimeout(0.5)
    came = 0
    try:
        while True:
            target.recv(65536)
            came += 1
    except TimeoutError:
        pass
    target.close()
    s = cap.stats
    assert s.received == 400 and s.forwarded == came == 400 - s.injected_drops
    assert 60 <= s.injected_drops <= 140  # a quarter, give or take


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="SO_TIMESTAMPNS is Linux's")
def test_a_capture_opens_with_arrival_stamps_live(tmp_path: Path) -> None:
    """Linux enables receive stamps a moment after the first socket asks; datagrams that
    queue before then are stamped when read, and sort after later ones (CI saw this).
    Once a capture is open its sockets' datagrams carry their arrival time."""
    rec = FlightRecorder(tmp_path / "stamps.mcap")
    cap = UdpCapture(rec, listen=[("127.0.0.1", 0)])
    sock = udp_socket(("127.0.0.1", 0), socket.AF_INET)
    tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        assert await_live_stamps(0.0)  # already live: the capture waited for them
        sent_ns = time.time_ns()
        tx.sendto(b"x", sock.getsockname())
        time.sleep(0.05)
        read_ns = time.time_ns()
        (arrival,) = OrderedReader(clock_ns=lambda: read_ns + 1).sweep([(sock, "k")])
        assert sent_ns <= arrival.stamp_ns < read_ns - 10_000_000  # at arrival, not at read
    finally:
        tx.close()
        sock.close()
        cap.close()
        rec.close()
