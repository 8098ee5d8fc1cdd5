"""Live capture over loopback: listen and relay record every datagram once, in order, exactly."""

from __future__ import annotations

import socket
import threading
import time

import pytest

from airobots.codecs import Omega, Pose, Wrench
from airobots.errors import LogError
from airobots.log.reader import open_log
from airobots.recorder.capture import RelaySpec, UdpCapture
from airobots.recorder.flight_recorder import FlightRecorder


def _wait_for(predicate, timeout_s=5.0):
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(0.005)
    return False


def test_listen_records_every_datagram_once_in_order(tmp_path):
    rec = FlightRecorder(tmp_path / "f.mcap")
    cap = UdpCapture(rec, listen=[("127.0.0.1", 0), ("127.0.0.1", 0)])
    (_, port_a), (_, port_b) = cap.bound
    thread = threading.Thread(target=cap.run, daemon=True)
    thread.start()
    tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sent = {port_a: [], port_b: []}
    for k in range(400):
        port = port_a if k % 2 else port_b
        data = (
            Wrench(0.001 * k, 0, -9.8, 0, 0, 0, 0, k).pack()
            if k % 2
            else Pose(k, 0, 0, 0, 0, 0, k).pack()
        )
        if k % 97 == 0:
            data = b"junk%d" % k  # rejected, but recorded
        tx.sendto(data, ("127.0.0.1", port))
        sent[port].append(data)
        if k % 50 == 0:
            time.sleep(0.002)  # a burst no bigger than the socket buffer
    assert _wait_for(lambda: cap.stats.received == 400)
    cap.stop()
    thread.join(5)
    cap.close()
    rec.close()
    tx.close()
    with open_log(tmp_path / "f.mcap") as log:
        got = list(log.datagrams())
    assert len(got) == 400
    for port, datagrams in sent.items():
        assert [d.data for d in got if d.dst[1] == port] == datagrams
    src_port = {d.src[1] for d in got}
    assert len(src_port) == 1
    assert {d.direction for d in got if d.packet_type == "POSE"} == {"out"}
    assert {d.direction for d in got if d.packet_type == "WRENCH"} == {"in"}


def test_relay_delivers_and_records_both_directions(tmp_path):
    vehicle = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    vehicle.bind(("127.0.0.1", 0))
    vehicle.settimeout(5)
    vehicle_addr = vehicle.getsockname()
    delivered: list[bytes] = []

    def serve(n):
        for k in range(n):
            data, addr = vehicle.recvfrom(65535)
            delivered.append(data)
            vehicle.sendto(Pose(0.0, 0.0, -1.0, 0.0, 0.0, 0.0, k).pack(), addr)  # the reply

    n = 300
    server = threading.Thread(target=serve, args=(n,), daemon=True)
    server.start()
    rec = FlightRecorder(tmp_path / "f.mcap")
    cap = UdpCapture(rec, relays=[RelaySpec(("127.0.0.1", 0), vehicle_addr)])
    front = cap.bound[0]
    loop = threading.Thread(target=cap.run, daemon=True)
    loop.start()
    gs = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    gs.settimeout(5)
    sent, replies = [], []
    for k in range(n):
        data = Wrench(0.01 * k, 0, -9.8, 0, 0, 0, 0, k).pack()
        gs.sendto(data, front)
        sent.append(data)
        reply, addr = gs.recvfrom(65535)
        assert addr == front  # replies come back from the port the client talks to
        replies.append(reply)
    server.join(5)
    cap.stop()
    loop.join(5)
    cap.close()
    rec.close()
    gs.close()
    vehicle.close()
    assert delivered == sent
    assert replies == [Pose(0.0, 0.0, -1.0, 0.0, 0.0, 0.0, k).pack() for k in range(n)]
    assert cap.stats.forwarded == n and cap.stats.replies == n
    with open_log(tmp_path / "f.mcap") as log:
        got = list(log.datagrams())
    assert [d.data for d in got if d.direction == "in"] == sent
    assert [d.data for d in got if d.direction == "out"] == replies
    # strictly alternating: each command before its reply
    assert [d.packet_type for d in got] == ["WRENCH", "POSE"] * n
    assert all(d.dst == vehicle_addr for d in got if d.direction == "in")


def test_kernel_drops_are_counted_when_the_socket_overflows(tmp_path):
    rec = FlightRecorder(tmp_path / "f.mcap")
    cap = UdpCapture(rec, listen=[("127.0.0.1", 0)])
    port = cap.bound[0][1]
    tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    data = Wrench(0, 0, -9.8, 0, 0, 0, 0, 1).pack()
    sent = 40_000  # far more than the receive buffer holds while nobody reads
    for _ in range(sent):
        tx.sendto(data, ("127.0.0.1", port))
    tx.close()
    cap.run(duration_s=0.5)
    tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    tx.sendto(data, ("127.0.0.1", port))  # the drop count rides on the next datagram
    tx.close()
    cap.run(duration_s=0.2)
    cap.close()
    rec.close()
    assert cap.stats.kernel_drops > 0
    assert cap.stats.received + cap.stats.kernel_drops == sent + 1


def test_listen_on_ipv6_loopback(tmp_path):
    if not socket.has_ipv6:
        pytest.skip("no IPv6")
    rec = FlightRecorder(tmp_path / "f.mcap")
    try:
        cap = UdpCapture(rec, listen=[("::1", 0)])
    except LogError as err:  # no ::1 on this host
        rec.close()
        pytest.skip(f"cannot bind ::1: {err}")
    port = cap.bound[0][1]
    tx = socket.socket(socket.AF_INET6, socket.SOCK_DGRAM)
    sent = [Omega(512, 512, k, k).pack() for k in range(20)]
    for data in sent:
        tx.sendto(data, ("::1", port))
    tx.close()
    cap.run(duration_s=0.3)
    cap.close()
    rec.close()
    with open_log(tmp_path / "f.mcap") as log:
        got = list(log.datagrams())
    assert [d.data for d in got] == sent and got[0].src[0] == "::1" and got[0].dst == ("::1", port)


def test_kernel_drops_counts_what_a_full_buffer_lost() -> None:
    """Datagrams dropped after the last one read are counted too (SO_MEMINFO)."""
    import socket
    import sys

    import pytest

    from airobots.net import bind_udp
    from airobots.recorder.capture import KernelDrops

    if not sys.platform.startswith("linux"):
        pytest.skip("the kernel reports drops on Linux")
    sock = bind_udp(0, rcvbuf_bytes=64 << 10)
    KernelDrops.enable(sock)
    port = sock.getsockname()[1]
    sent = 5000
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as tx:
        for _ in range(sent):
            tx.sendto(b"x" * 44, ("127.0.0.1", port))
    drops, got = KernelDrops(), 0
    while True:
        try:
            drops.recv(sock)
        except BlockingIOError:
            break
        got += 1
    drops.settle(sock)
    sock.close()
    assert drops.total > 0 and got + drops.total == sent
