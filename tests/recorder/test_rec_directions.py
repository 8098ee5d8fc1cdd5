"""`record`'s directions follow the port a datagram came in on, whatever is wrong with it."""

from __future__ import annotations

import binascii
import socket
import struct
import threading
import time
from pathlib import Path

from click.testing import CliRunner

from airobots.codecs import DEFAULT_PORTS, Pose, Waypoints, Wrench
from airobots.log.reader import open_log
from airobots.net import free_port_offset
from airobots.recorder.capture import RelaySpec, UdpCapture
from airobots.recorder.flight_recorder import FlightRecorder
from airobots_cli.main import cli


def _damaged_poses() -> dict[str, bytes]:
    """A POSE broken each way a receiver rejects it, by reason."""
    good = Pose(1.0, 0, 0, 0, 0, 0, 100).pack()
    bad_crc = bytearray(good)
    bad_crc[-4] ^= 1
    unknown = struct.pack("<II", 12, 9999)
    unknown += struct.pack("<I", binascii.crc_hqx(unknown, 0xFFFF))
    return {
        "valid": good,
        "bad_crc": bytes(bad_crc),
        "length_mismatch": good[:-1],
        "short": b"\x01",
        "unknown_type": unknown,
        "huge": b"\xff" * 1000,
    }


def _capture(path: Path, cap_args: dict, send) -> list:
    rec = FlightRecorder(path)
    cap = UdpCapture(rec, **cap_args)
    thread = threading.Thread(target=cap.run, daemon=True)
    thread.start()
    try:
        expected = send(cap)
        end = time.monotonic() + 10
        while cap.stats.received < expected and time.monotonic() < end:
            time.sleep(0.01)
    finally:
        cap.stop()
        thread.join(5)
        cap.close()
        rec.close()
    with open_log(path) as log:
        return list(log.datagrams())


def test_every_rejection_on_a_pose_port_is_filed_out_like_the_valid_poses(tmp_path: Path) -> None:
    bad = _damaged_poses()
    tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)

    def send(cap: UdpCapture) -> int:
        for data in bad.values():
            tx.sendto(data, cap.bound[0])
        return len(bad)

    try:
        got = _capture(tmp_path / "f.mcap", {"listen": [("127.0.0.1", 0)]}, send)
    finally:
        tx.close()
    assert [d.data for d in got] == list(bad.values())
    assert {d.direction for d in got} == {"out"}, [(d.reason, d.direction) for d in got]


def test_a_protocol_port_gives_the_direction_even_before_any_valid_datagram(
    tmp_path: Path,
) -> None:
    ports = DEFAULT_PORTS.with_offset(free_port_offset())
    plan = Waypoints((), 100).pack()  # the ground station's plan: WAYPOINTS towards the sim
    tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)

    def send(cap: UdpCapture) -> int:
        tx.sendto(b"junk", ("127.0.0.1", ports.telemetry))
        tx.sendto(Pose(1.0, 0, 0, 0, 0, 0, 100).pack()[:-1], ("127.0.0.1", ports.telemetry))
        tx.sendto(b"\x02", ("127.0.0.1", ports.manipulator))
        tx.sendto(plan, ("127.0.0.1", ports.manipulator))
        return 4

    listen = [("127.0.0.1", ports.telemetry), ("127.0.0.1", ports.manipulator)]
    try:
        got = _capture(tmp_path / "f.mcap", {"listen": listen, "ports": ports}, send)
    finally:
        tx.close()
    by_port = {(d.dst[1], d.data): d.direction for d in got}
    assert by_port == {
        (ports.telemetry, b"junk"): "out",
        (ports.telemetry, Pose(1.0, 0, 0, 0, 0, 0, 100).pack()[:-1]): "out",
        (ports.manipulator, b"\x02"): "in",
        (ports.manipulator, plan): "in",
    }


def test_a_relay_on_the_vehicle_port_files_its_replies_out_whatever_they_hold(
    tmp_path: Path,
) -> None:
    ports = DEFAULT_PORTS.with_offset(free_port_offset())
    vehicle = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    vehicle.bind(("127.0.0.1", 0))
    vehicle.settimeout(5)
    tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    command = Wrench(0, 0, -9.8, 0, 0, 0, 0, 1).pack()

    def send(cap: UdpCapture) -> int:
        tx.sendto(b"\x03", ("127.0.0.1", ports.vehicle))  # junk forwarded first: in
        tx.sendto(command, ("127.0.0.1", ports.vehicle))
        for _ in range(2):
            _, relay_back = vehicle.recvfrom(65535)
        vehicle.sendto(b"\x04", relay_back)  # junk back: out
        vehicle.sendto(Wrench(0, 0, 0, 0, 0, 0, 0, 2).pack(), relay_back)  # a WRENCH back: out
        return 4

    spec = RelaySpec(("127.0.0.1", ports.vehicle), vehicle.getsockname())
    try:
        got = _capture(tmp_path / "f.mcap", {"relays": [spec], "ports": ports}, send)
    finally:
        tx.close()
        vehicle.close()
    assert [d.direction for d in got] == ["in", "in", "out", "out"]


def test_record_port_offset_past_the_port_range_is_one_error_line(tmp_path: Path) -> None:
    out = tmp_path / "x.mcap"
    res = CliRunner().invoke(
        cli, ["record", "-o", str(out), "--listen", "1", "--port-offset", "70000"]
    )
    assert res.exit_code != 0
    assert res.output.strip().count("\n") == 0 and "70000" in res.output, res.output
    assert not out.exists()
