"""`airobots replay`: the .rrd read back and checked against the log it came from."""

from __future__ import annotations

import socket
import subprocess
import sys
from collections import Counter
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner
from rerun.chunk import RrdReader
from viewer_logs import FRAME_EVERY, HEIGHT, OFFSET_EAST_M, PERIOD_NS, T0_NS, WIDTH, write_flight

from airobots.codecs import PacketType
from airobots.log.flight import load_flight
from airobots.log.reader import open_log
from airobots.log.timebase import unwrap_ticks
from airobots.viewers.replay import replay_live
from airobots_cli.main import cli

RERUN = str(Path(sys.executable).with_name("rerun"))


def rows_by_entity(rrd: Path) -> tuple[Counter[str], dict[str, set[str]]]:
    """Rows on the timelines per entity, and the timelines each entity has."""
    rows: Counter[str] = Counter()
    timelines: dict[str, set[str]] = {}
    for chunk in RrdReader(str(rrd)).stream():
        if chunk.is_static:
            continue
        rows[chunk.entity_path] += chunk.num_rows
        timelines.setdefault(chunk.entity_path, set()).update(chunk.timeline_names)
    return rows, timelines


@pytest.fixture(scope="module")
def flight_log(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict[str, int]]:
    path = tmp_path_factory.mktemp("replay") / "flight.mcap"
    return path, write_flight(path)


@pytest.mark.slow
def test_rrd_verifies_and_matches_the_log(
    flight_log: tuple[Path, dict[str, int]], tmp_path: Path
) -> None:
    log, counts = flight_log
    rrd = tmp_path / "flight.rrd"
    res = CliRunner().invoke(cli, ["replay", str(log), "--save", str(rrd), "-q"])
    assert res.exit_code == 0, res.output
    verify = subprocess.run([RERUN, "rrd", "verify", str(rrd)], capture_output=True, text=True)
    assert verify.returncode == 0, verify.stderr
    stats = subprocess.run([RERUN, "rrd", "stats", str(rrd)], capture_output=True, text=True)
    assert stats.returncode == 0, stats.stderr
    for entity in ("/world/vehicle", "/camera/left", "/plots/wrench/force", "/events"):
        assert entity in stats.stdout
    with open_log(log) as flight:
        n = {t: c.message_count for t, c in flight.channels.items()}
    assert n["/raw/out/POSE"] == counts["POSE"]
    rows, timelines = rows_by_entity(rrd)
    expected = {
        "/world/vehicle": n["/raw/out/POSE"],
        "/plots/pose/position": n["/raw/out/POSE"],
        "/plots/error/cross_track": n["/raw/out/POSE"],
        "/plots/error/time_aligned": n["/raw/out/POSE"],
        "/world/vehicle/end_effector": n["/raw/out/MSTATE"],
        "/world/vehicle/ee_force": n["/raw/out/MSTATE"],
        "/plots/mstate/force": n["/raw/out/MSTATE"],
        "/plots/wrench/force": n["/raw/in/WRENCH"],
        "/plots/wrench/torque": n["/raw/in/WRENCH"],
        "/plots/cinputs": n["/raw/in/CINPUTS"],
        "/plots/joystick/axes": n["/raw/in/JOYSTICK"],
        "/plots/joystick/buttons": n["/raw/in/JOYSTICK"],
        "/plots/omega": n["/raw/out/OMEGA"],
        "/plots/minputs": n["/raw/in/MINPUTS"],
        "/camera/left": n["/camera/left/image"],
        "/events": n["/events"],
        "/world/plan/setpoint": 1,  # the plan point at 5 s lies past the last POSE (4.99 s)
    }
    assert n["/camera/left/image"] == counts["frames"]
    assert {e: rows[e] for e in expected} == expected
    for entity in expected:
        assert timelines[entity] == {"sim_time", "log_time"}, entity


def test_sim_time_is_the_packet_timestamp(flight_log: tuple[Path, dict[str, int]]) -> None:
    log, counts = flight_log
    flight = load_flight(log)
    pose = flight.channel(PacketType.POSE)
    assert pose is not None
    # POSE k carries k * 100 ticks (k * 10 ms) and arrives at T0 + k * 10 ms + 4 ns
    np.testing.assert_array_equal(pose.sim_ns, np.arange(counts["POSE"]) * PERIOD_NS)
    np.testing.assert_array_equal(pose.time_ns - pose.sim_ns, T0_NS + 4)
    images = flight.images["left"]
    assert len(images) == counts["frames"]
    assert (images.width, images.height, images.encoding) == (16, 12, "rgba8")
    assert images.time_ns[1] - images.time_ns[0] == FRAME_EVERY * PERIOD_NS


def test_unwrap_16_bit_ticks() -> None:
    ticks = [65000, 65500, 200, 700, 65000, 100]
    ns = unwrap_ticks(ticks, 16)
    assert (ns // 100_000).tolist() == [65000, 65500, 65736, 66236, 130536, 131172]


def test_crop_start_end(flight_log: tuple[Path, dict[str, int]], tmp_path: Path) -> None:
    log, _ = flight_log
    rrd = tmp_path / "crop.rrd"
    res = CliRunner().invoke(
        cli, ["replay", str(log), "--save", str(rrd), "--start", "1", "--end", "2", "-q"]
    )
    assert res.exit_code == 0, res.output
    rows, _ = rows_by_entity(rrd)
    # steps 100..199: the POSE of step k arrives at T0 + k * 10 ms + 4 ns
    assert rows["/world/vehicle"] == 100
    assert rows["/camera/left"] == 10


def test_serve_binds_loopback_only(flight_log: tuple[Path, dict[str, int]]) -> None:
    log, _ = flight_log
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    rec, (_, _, stats), uri = replay_live(log, "serve", port)
    try:
        assert str(port) in uri and stats.rows["/world/vehicle"] == 500
        listening = _listening_addresses(port)
        assert listening == {"127.0.0.1"}, listening
    finally:
        rec.disconnect()


def _listening_addresses(port: int) -> set[str]:
    """IPv4 and IPv6 addresses with a socket listening on `port`, from /proc/net."""
    found = set()
    for table, v6 in (("/proc/net/tcp", False), ("/proc/net/tcp6", True)):
        try:
            lines = Path(table).read_text().splitlines()[1:]
        except OSError:
            continue
        for line in lines:
            local, state = line.split()[1], line.split()[3]
            addr, port_hex = local.split(":")
            if state != "0A" or int(port_hex, 16) != port:  # 0A = LISTEN
                continue
            if v6:
                found.add("::" if int(addr, 16) == 0 else addr)
            else:
                found.add(socket.inet_ntoa(bytes.fromhex(addr)[::-1]))
    return found


def test_rrd_holds_the_pixels_and_the_z_up_pose(
    flight_log: tuple[Path, dict[str, int]], tmp_path: Path
) -> None:
    log, _ = flight_log
    rrd = tmp_path / "values.rrd"
    res = CliRunner().invoke(cli, ["replay", str(log), "--save", str(rrd), "-q"])
    assert res.exit_code == 0, res.output
    first: dict[str, object] = {}
    for chunk in RrdReader(str(rrd)).stream():
        if chunk.is_static or chunk.entity_path in first:
            continue
        batch = chunk.to_record_batch()
        if chunk.entity_path == "/camera/left":
            cell = batch.column("Image:buffer")[0].values[0]
            first["/camera/left"] = bytes(cell.values.to_numpy(zero_copy_only=False))
        elif chunk.entity_path == "/world/vehicle":
            first["/world/vehicle"] = batch.column("Transform3D:translation")[0].as_py()[0]
    # the frames' pattern, as written (tests/viewers/viewer_logs.py)
    pattern = (np.arange(WIDTH * HEIGHT * 4) % 251).astype(np.uint8).tobytes()
    assert first["/camera/left"] == pattern
    # NED (0, 0.2, -1) in the z-up NWU world: (0, -0.2, 1)
    assert first["/world/vehicle"] == pytest.approx([0.0, -OFFSET_EAST_M, 1.0], abs=1e-6)


def test_golden_contact_flight_scene_and_rows(golden_dir: Path, tmp_path: Path) -> None:
    log = golden_dir / "contact.mcap"
    rrd = tmp_path / "contact.rrd"
    res = CliRunner().invoke(cli, ["replay", str(log), "--save", str(rrd), "-q"])
    assert res.exit_code == 0, res.output
    assert "mission golden_mission.toml" in res.output
    rows, _ = rows_by_entity(rrd)
    with open_log(log) as flight:
        n = {t: c.message_count for t, c in flight.channels.items()}
    assert rows["/world/vehicle"] == n["/raw/out/POSE"]
    assert rows["/world/vehicle/ee_force"] == n["/raw/out/MSTATE"]
    assert rows["/plots/eeforce"] == n["/raw/in/EEFORCE"]
    boxes = None
    for chunk in RrdReader(str(rrd)).stream():
        if chunk.is_static and chunk.entity_path == "/world/scene/boxes":
            batch = chunk.to_record_batch()
            boxes = batch.column("Boxes3D:centers")[0].as_py()
    # the attached scene's mockup wall, centre NED (1.05, 0, -1.25), in the z-up world
    assert boxes == [pytest.approx([1.05, 0.0, 1.25])]
