"""Helpers of the ROS 2 tests: a demo-like flight with every packet type, bag readers."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path
from typing import Any

import numpy as np
from rosbags.highlevel import AnyReader

from airobots.codecs import (
    CInputs,
    MInputs,
    Omega,
    SimCtl,
    Waypoint,
    Waypoints,
    fragment_frame,
    ticks_from_ns,
)
from airobots.log.reader import open_log
from airobots.recorder.flight_recorder import FlightRecorder

GOLDEN = Path(__file__).resolve().parents[1] / "golden"
CAMERAS = {0: (8, 6), 2: (12, 9)}  # camera id -> (width, height) px


def _rgba(width: int, height: int, k: int) -> bytes:
    img = np.zeros((height, width, 4), dtype=np.uint8)
    img[..., 0] = np.arange(width, dtype=np.uint8)[None, :] * 20
    img[..., 1] = np.arange(height, dtype=np.uint8)[:, None] * 25
    img[..., 2] = (40 * k) % 256
    img[..., 3] = 255
    return img.tobytes()


def demo_flight(dst: Path, seconds: float = 2.0) -> Path:
    """The first `seconds` of the contact golden flight, with WAYPOINTS, camera frames (cut in
    small fragments), CINPUTS, MINPUTS, SIMCTL, a varying OMEGA and one damaged datagram
    added: every packet type, raw and decoded, in one small log."""
    files = dst.parent / f"{dst.stem}_files"
    files.mkdir(exist_ok=True)
    with open_log(GOLDEN / "contact.mcap") as log:
        start = log.start_ns
        dgs = [
            dg
            for dg in log.datagrams()
            if dg.receive_time_ns < start + int(seconds * 1e9) and dg.packet_type != "OMEGA"
        ]
        attachments = []
        for att in log.attachments.values():
            (files / att.name).write_bytes(att.data)
            attachments.append(files / att.name)
    extra: list[tuple[int, str, bytes]] = []
    step = 10_000_000
    for k in range(int(seconds * 100)):
        t = start + k * step + 1000
        tick = ticks_from_ns(t - start, 16)
        extra.append((t, "out", Omega(512 + k % 7, 512 - k % 5, 512 + (k % 3), tick).pack()))
        if k % 20 == 0:
            servos = [2048 + k % 100] * 8 + [3000]
            extra.append((t, "in", CInputs.from_servos(servos, tick).pack()))
            extra.append((t, "in", MInputs(0.01 * k, -0.02, 0.03, -0.001 * k, tick).pack()))
        if k % 50 == 10:
            wps = tuple(
                Waypoint(i, 1.0 + i, -0.5 * i, -1.5, 0.1 * i, 2.0) for i in range(1 + k // 50)
            )
            extra.append((t, "out", Waypoints(wps, ticks_from_ns(t - start, 32)).pack()))
        if k % 25 == 5:
            for cam, (w, h) in CAMERAS.items():
                frags = fragment_frame(cam, k, w, h, _rgba(w, h, k), ticks_from_ns(t, 32), 64)
                extra.extend((t + 10 * i, "out", f.pack()) for i, f in enumerate(frags))
    extra.append((start + 5, "in", SimCtl(4, 3, 1).pack()))
    bad = bytearray(Omega(512, 512, 512, 7).pack())
    bad[-1] ^= 0xFF  # a CRC that does not match
    extra.append((start + 15_000_000, "out", bytes(bad)))
    rows = [(dg.receive_time_ns, dg.direction, dg.data, dg.src, dg.dst) for dg in dgs]
    rows += [(t, d, data, ("127.0.0.1", 9000), ("127.0.0.1", 9030)) for t, d, data in extra]
    rows.sort(key=lambda r: r[0])
    with FlightRecorder(dst, metadata={"mode": "demo"}, attachments=attachments) as rec:
        for t, d, data, src, dst_addr in rows:
            rec.record(d, data, src, dst_addr, t)
    return dst


@dataclasses.dataclass
class Bag:
    """A bag read back with rosbags: topic -> (msgtype, count, qos), and the messages."""

    topics: dict[str, tuple[str, int, Any]]
    messages: dict[str, list[tuple[int, Any]]]


def read_bag(path: Path, topics: set[str] | None = None) -> Bag:
    """Every connection of the bag at `path`, and the deserialized messages of `topics`."""
    with AnyReader([path]) as reader:
        info = {
            c.topic: (c.msgtype, c.msgcount, c.ext.offered_qos_profiles) for c in reader.connections
        }
        wanted = [c for c in reader.connections if topics is None or c.topic in topics]
        msgs: dict[str, list[tuple[int, Any]]] = {}
        for conn, t, raw in reader.messages(connections=wanted):
            msgs.setdefault(conn.topic, []).append((t, reader.deserialize(raw, conn.msgtype)))
    return Bag(info, msgs)


# an independent statement of the conventions, not the package's own functions
P_ENU_NED = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])
M_FLU_FRD = np.diag([1.0, -1.0, -1.0])


def r_zyx(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """Rz(yaw) Ry(pitch) Rx(roll)."""
    cr, sr, cp, sp, cy, sy = (
        math.cos(roll),
        math.sin(roll),
        math.cos(pitch),
        math.sin(pitch),
        math.cos(yaw),
        math.sin(yaw),
    )
    rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    return rz @ ry @ rx


def r_quat(x: float, y: float, z: float, w: float) -> np.ndarray:
    """Rotation matrix of a unit quaternion."""
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )
