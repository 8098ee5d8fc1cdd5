"""FlightRecorder -> MCAP -> open_log: every datagram back, decoded channels right."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest
from foxglove_schemas_protobuf.RawImage_pb2 import RawImage
from mcap.reader import make_reader
from rec_helpers import GS, SIM, T0_NS, flight

from airobots.codecs import PacketType, Wrench
from airobots.errors import LogError
from airobots.log.reader import open_log
from airobots.recorder.flight_recorder import FlightRecorder, RecorderConfig


def _record(path, items, config=None, **kw):
    rec = FlightRecorder(path, config or RecorderConfig(), **kw)
    for item in items:
        rec.record(*item)
    return rec.close()


def test_every_datagram_comes_back_once_in_order_byte_for_byte(tmp_path):
    items = flight(120, frames_every=10)
    bad = bytearray(Wrench(1, 2, 3, 0, 0, 0, 0, 5).pack())
    bad[-4] ^= 0xFF
    items.append(("in", bytes(bad), GS, SIM, items[-1][4] + 1))
    items.append(("in", b"\x00\x01", GS, SIM, items[-1][4] + 2))
    stats = _record(tmp_path / "f.mcap", items)
    assert stats.datagrams == len(items) and stats.rejected == {"bad_crc": 1, "short": 1}
    with open_log(tmp_path / "f.mcap") as log:
        got = list(log.datagrams())
        assert [(d.direction, d.data, d.src, d.dst, d.receive_time_ns) for d in got] == [
            (i[0], i[1], i[2], i[3], i[4]) for i in items
        ]
        assert [d.reject_reason for d in got if not d.valid] == ["bad_crc", "short"]
        assert got[-1].packet_type == "UNKNOWN" and got[-2].packet_type == "WRENCH"
        assert "/raw/in/WRENCH" in log.channels and "/raw/out/POSE" in log.channels


def test_packet_arrays_hold_the_sent_values(tmp_path):
    _record(tmp_path / "f.mcap", flight(50))
    with open_log(tmp_path / "f.mcap") as log:
        wrench = log.packets(PacketType.WRENCH)
        assert len(wrench) == 50
        assert wrench.records["fx_n"] == pytest.approx(0.1 * np.arange(50), abs=1e-6)
        assert np.all(wrench.records["fz_n"] == pytest.approx(-9.81, abs=1e-6))
        assert np.all(np.diff(wrench.time_ns) == 10_000_000)
        assert set(wrench.direction) == {"in"}
        pose = log.packets("pose")
        assert pose.records["x_m"] == pytest.approx(0.01 * np.arange(50), abs=1e-6)


def test_decoded_channels_carry_physical_units(tmp_path):
    _record(tmp_path / "f.mcap", flight(20))
    with open_log(tmp_path / "f.mcap") as log:
        wrenches = [m for _, _, m in log.messages(["/airobots/WRENCH"])]
        assert [w.fx_n for w in wrenches] == pytest.approx([0.1 * k for k in range(20)], abs=1e-6)
        poses = [m for _, _, m in log.messages(["/vehicle/pose"])]
        assert len(poses) == 20 and poses[0].frame_id == "world"
        # NED (x, 0.5, -1.0) -> z-up NWU (x, -0.5, 1.0)
        assert (poses[3].pose.position.y, poses[3].pose.position.z) == pytest.approx((-0.5, 1.0))
        tfs = [(m.parent_frame_id, m.child_frame_id) for _, _, m in log.messages(["/tf"])]
        assert (
            tfs.count(("world", "base_link")) == 20
            and tfs.count(("base_link", "end_effector")) == 20
        )
        ee = [m for _, _, m in log.messages(["/end_effector/pose"])]
        assert (ee[0].pose.position.x, ee[0].pose.position.z) == pytest.approx((0.1, -0.2))
        wps = [m for _, _, m in log.messages(["/airobots/WAYPOINTS"])]
        assert [w.id for w in wps[0].waypoints] == [1, 2] and wps[0].waypoints[1].x_m == 4.0
        path = next(m for _, _, m in log.messages(["/waypoints"]))
        assert [p.position.z for p in path.poses] == pytest.approx([3.0, 3.0])


def test_camera_frames_are_assembled_into_raw_images(tmp_path):
    items = flight(40, frames_every=10, width=32, height=24)
    stats = _record(tmp_path / "f.mcap", items)
    assert stats.frames == 4
    with open_log(tmp_path / "f.mcap") as log:
        images = [m for _, _, m in log.messages(["/camera/left/image"])]
        assert len(images) == 4
        img: RawImage = images[0]
        assert (img.width, img.height, img.step, img.encoding) == (32, 24, 128, "rgba8")
        expected = (np.arange(32 * 24 * 4) % 251).astype(np.uint8).tobytes()
        assert img.data == expected and img.frame_id == "camera_left"
        frames = list(log.frames())
        assert len(frames) == 4 and frames[0][1].data == expected


@pytest.mark.parametrize("fmt", ["png", "jpeg"])
def test_camera_frames_compressed_by_flag(tmp_path, fmt):
    import cv2

    _record(tmp_path / "f.mcap", flight(11, frames_every=10), RecorderConfig(image_format=fmt))
    with open_log(tmp_path / "f.mcap") as log:
        images = [m for _, _, m in log.messages(["/camera/left/image/compressed"])]
        assert len(images) == 2 and images[0].format == fmt
        bgr = cv2.imdecode(np.frombuffer(images[0].data, np.uint8), cv2.IMREAD_COLOR)
        rgba = (np.arange(32 * 24 * 4) % 251).astype(np.uint8).reshape(24, 32, 4)
        if fmt == "png":
            assert np.array_equal(bgr[:, :, ::-1], rgba[:, :, :3])
        else:
            assert bgr.shape == (24, 32, 3)


def test_events_button_edges_rejections_watchdog(tmp_path):
    items = flight(30)
    last = items[-1][4]
    # a 0.8 s silence of vehicle commands, then one more WRENCH
    items.append(("in", Wrench(0, 0, -9.81, 0, 0, 0, 0, 99).pack(), GS, SIM, last + 800_000_000))
    items.append(("in", b"\xff" * 3, GS, SIM, last + 800_000_001))
    rec = FlightRecorder(tmp_path / "f.mcap")
    for item in items:
        rec.record(*item)
    rec.log_event(last + 900_000_000, 2, "mode", "switched to automatic mode")
    rec.close()
    with open_log(tmp_path / "f.mcap") as log:
        events = log.events()
    names = [e.name for e in events]
    assert names.count("button") == 1 and "ENGINE_START" in events[names.index("button")].message
    assert "watchdog" in names and "rejected" in names and events[-1].name == "mode"
    assert [e.time_ns for e in events] == sorted(e.time_ns for e in events)


def test_metadata_and_attachments(tmp_path):
    vehicle = tmp_path / "dfmav.toml"
    vehicle.write_text("[body]\nmass_kg = 2.5\n")
    _record(
        tmp_path / "f.mcap",
        flight(3),
        metadata={"mode": "test", "software_version": "9"},
        attachments=[vehicle],
    )
    with open_log(tmp_path / "f.mcap") as log:
        assert log.metadata["airobots"]["mode"] == "test"
        att = log.attachments["dfmav.toml"]
        assert att.data == vehicle.read_bytes() and att.media_type == "application/toml"


def test_default_metadata_names_versions_and_host(tmp_path):
    _record(tmp_path / "f.mcap", flight(1))
    with open_log(tmp_path / "f.mcap") as log:
        meta = log.metadata["airobots"]
    for key in ("software_version", "protocol_version", "command_line", "host", "start_time_ns"):
        assert meta[key]


def test_include_and_exclude_patterns(tmp_path):
    cfg = RecorderConfig(include=("/raw/*", "/vehicle/*"), exclude=("/raw/out/OMEGA",))
    _record(tmp_path / "f.mcap", flight(5), cfg)
    with open_log(tmp_path / "f.mcap") as log:
        topics = set(log.channels)
    assert "/vehicle/pose" in topics and "/raw/in/WRENCH" in topics
    assert (
        "/raw/out/OMEGA" not in topics and "/airobots/WRENCH" not in topics and "/tf" not in topics
    )


def test_raw_only_mode(tmp_path):
    _record(tmp_path / "f.mcap", flight(5), RecorderConfig(decoded=False))
    with open_log(tmp_path / "f.mcap") as log:
        assert all(t.startswith("/raw/") or t == "/events" for t in log.channels)
        assert len(log.packets(PacketType.WRENCH)) == 5


def test_split_by_duration_keeps_every_datagram(tmp_path):
    items = flight(250)  # 2.5 s
    cfg = RecorderConfig(split_duration_ns=1_000_000_000, batch_max=64)
    stats = _record(tmp_path / "f.mcap", items, cfg)
    assert len(stats.files) >= 3 and stats.files[0].endswith("f_000.mcap")
    total = []
    for name in stats.files:
        with open_log(name) as log:
            total += [d.data for d in log.datagrams()]
            assert log.metadata["airobots"]["file_index"] == name[-8:-5].lstrip("0") or "0"
    assert total == [i[1] for i in items]


def test_split_by_size(tmp_path):
    stats = _record(
        tmp_path / "f.mcap", flight(300), RecorderConfig(split_bytes=20_000, batch_max=64)
    )
    assert len(stats.files) >= 2


def test_readable_by_the_plain_mcap_library(tmp_path):
    from mcap_protobuf.decoder import DecoderFactory

    _record(tmp_path / "f.mcap", flight(12, frames_every=5))
    with open(tmp_path / "f.mcap", "rb") as f:
        # classes built from the schemas stored in the file, not from ours
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        seen = {}
        for schema, channel, _, decoded in reader.iter_decoded_messages():
            seen.setdefault(channel.topic, (schema.name, decoded))
    assert seen["/vehicle/pose"][0] == "foxglove.PoseInFrame"
    assert seen["/tf"][0] == "foxglove.FrameTransform"
    assert seen["/camera/left/image"][0] == "foxglove.RawImage"
    assert seen["/events"][0] == "foxglove.Log"
    assert seen["/airobots/WRENCH"][1].fz_n == pytest.approx(-9.81)
    assert seen["/raw/in/WRENCH"][1].data == flight(1)[1][1]


def test_open_log_of_a_cut_file_reads_what_is_there_with_one_warning(tmp_path):
    _record(tmp_path / "f.mcap", flight(10))
    data = (tmp_path / "f.mcap").read_bytes()
    (tmp_path / "cut.mcap").write_bytes(data[: len(data) // 2])
    warnings: list[str] = []
    with open_log(tmp_path / "cut.mcap", warn=warnings.append) as log:  # read in place
        assert not log.complete and log.warning is not None
        got = [d.data for d in log.datagrams()]
        assert got == [i[1] for i in flight(10)[: len(got)]]
    assert len(warnings) == 1 and "no summary" in warnings[0] and "recover" in warnings[0]
    with pytest.raises(LogError, match="cannot open"):
        open_log(tmp_path / "missing.mcap")


def test_image_format_is_checked():
    with pytest.raises(LogError, match="image format"):
        RecorderConfig(image_format="gif")


def test_a_damaged_packet_stays_on_its_types_raw_channel(tmp_path):
    wrench = Wrench(1, 2, 3, 0, 0, 0, 0, 5).pack()
    items = [
        ("in", wrench + b"\x00", GS, SIM, T0_NS),  # Length says 44, datagram has 45
        (
            "in",
            b"\x0e\x00\x59\x02" + b"\x00" * 10,
            GS,
            SIM,
            T0_NS + 1,
        ),  # 16-bit word with a 32-bit id
    ]
    _record(tmp_path / "f.mcap", items)
    with open_log(tmp_path / "f.mcap") as log:
        got = list(log.datagrams())
    assert (got[0].packet_type, got[0].reject_reason) == ("WRENCH", "length_mismatch")
    assert (got[1].packet_type, got[1].reject_reason) == ("UNKNOWN", "unknown_type")


def test_split_size_pieces_are_within_5_percent_of_the_size_asked(tmp_path):
    """The summary (schemas repeated) and the chunk in progress count: before, a
    1 MB split gave 1.26 MB pieces."""
    target = 150_000
    stats = _record(
        tmp_path / "f.mcap", flight(1500, frames_every=10), RecorderConfig(split_bytes=target)
    )
    sizes = [os.path.getsize(name) for name in stats.files]
    assert len(sizes) >= 3
    for size in sizes[:-1]:  # the last piece holds what was left
        assert abs(size - target) <= 0.05 * target, sizes


@pytest.mark.parametrize("target", [200_000, 500_000])
def test_split_size_pieces_land_within_2_percent_from_0_2_mb(tmp_path, target):
    """The rotation weighs the next batch at the file's compression: it closes the piece
    when that lands nearer the size than one batch more (before: 500 kB pieces came out
    4.9 % under, the chunk in progress counted uncompressed)."""
    stats = _record(tmp_path / "f.mcap", flight(6000), RecorderConfig(split_bytes=target))
    sizes = [os.path.getsize(name) for name in stats.files]
    assert len(sizes) >= 3
    for size in sizes[:-1]:  # the last piece holds what was left
        assert abs(size - target) <= 0.02 * target, sizes


def test_a_split_series_is_replaced_only_with_force_and_then_whole(tmp_path):
    from airobots.errors import OutputError

    for i in range(5):  # an earlier, longer series
        (tmp_path / f"f_{i:03d}.mcap").write_bytes(b"old")
    cfg = RecorderConfig(split_duration_ns=1_000_000_000)
    with pytest.raises(OutputError, match="exists; give --force"):
        FlightRecorder(tmp_path / "f.mcap", cfg)
    assert all((tmp_path / f"f_{i:03d}.mcap").read_bytes() == b"old" for i in range(5))
    stats = _record(tmp_path / "f.mcap", flight(150), cfg, force=True)
    assert sorted(p.name for p in tmp_path.iterdir()) == [Path(f).name for f in stats.files]


def test_a_split_series_replaces_an_unsplit_flight_of_its_name_only_with_force(tmp_path):
    """`f.mcap` beside `f_000.mcap ...` would be read for the series by its name."""
    from airobots.errors import OutputError

    (tmp_path / "f.mcap").write_bytes(b"an earlier flight")
    cfg = RecorderConfig(split_duration_ns=1_000_000_000)
    with pytest.raises(OutputError, match="exists; give --force"):
        FlightRecorder(tmp_path / "f.mcap", cfg)
    assert (tmp_path / "f.mcap").read_bytes() == b"an earlier flight"
    stats = _record(tmp_path / "f.mcap", flight(150), cfg, force=True)
    assert not (tmp_path / "f.mcap").exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == [Path(f).name for f in stats.files]


def test_no_watchdog_events_in_lockstep(tmp_path):
    """Lockstep (watchdog_ns None): a slow step, camera frames rendering, is no silence."""
    from airobots.recorder.flight_recorder import RecorderConfig

    items = flight(30)
    last = items[-1][4]
    items.append(("in", Wrench(0, 0, -9.81, 0, 0, 0, 0, 99).pack(), GS, SIM, last + 800_000_000))
    rec = FlightRecorder(tmp_path / "f.mcap", RecorderConfig(watchdog_ns=None))
    for item in items:
        rec.record(*item)
    rec.tick(last + 2_000_000_000)  # a silence the tick would report
    rec.close()
    with open_log(tmp_path / "f.mcap") as log:
        assert "watchdog" not in [e.name for e in log.events()]
