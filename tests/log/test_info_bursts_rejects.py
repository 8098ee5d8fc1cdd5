"""`info` of bursty and damaged channels: IMAGE fragments come a frame's worth at a time,
so their intervals have no period to miss (no gaps judged, as on the decoded topic); a
raw topic's rate counts every datagram on it, rejected ones too, as its count does."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from click.testing import CliRunner

from airobots.codecs import Pose, Wrench, fragment_frame
from airobots.log.info import log_info
from airobots.log.reader import open_log
from airobots.recorder.flight_recorder import FlightRecorder, RecorderConfig
from airobots_cli.main import cli

T0_NS = 1_765_000_000_000_000_000
PERIOD_NS = 10_000_000  # 100 Hz
TICKS_PER_PERIOD = 100  # 32-bit Timestamps: 0.1 ms ticks


def _camera_flight(path: Path, seconds: int = 3) -> Path:
    """POSE at 100 Hz; a stereo pair at 10 Hz, each frame 8 fragments sent within 1 ms."""
    with FlightRecorder(path, RecorderConfig(batch_max=64)) as rec:
        for k in range(100 * seconds):
            t = T0_NS + k * PERIOD_NS
            rec.record("out", Pose(0, 0, -1, 0, 0, 0, k * TICKS_PER_PERIOD).pack(), time_ns=t)
            if k % 10:
                continue
            for cam in (0, 1):
                frags = fragment_frame(cam, k // 10, 16, 16, bytes(16 * 16 * 4), k * 100, 128)
                for j, frag in enumerate(frags):
                    rec.record("out", frag.pack(), time_ns=t + 1000 + 60_000 * (cam * 8 + j))
    return path


def test_image_fragments_have_no_gap_per_frame(tmp_path: Path) -> None:
    path = _camera_flight(tmp_path / "cams.mcap")
    with open_log(path) as log:
        info = log_info(log)
    by = {c.topic: c for c in info.channels}
    raw = by["/raw/out/IMAGE"]
    assert raw.count == 30 * 2 * 8 and info.frames_complete == 60
    assert raw.gaps is None  # the decoded /airobots/IMAGE's "-" (it flagged every burst)
    assert by["/airobots/IMAGE"].gaps is None
    assert by["/raw/out/POSE"].gaps == []  # a periodic channel is still judged
    text = CliRunner().invoke(cli, ["info", str(path)])
    assert text.exit_code == 0, text.output
    assert "gap at" not in text.output
    row = next(line for line in text.output.splitlines() if line.startswith("/raw/out/IMAGE"))
    assert row.split()[-1] == "-"
    doc = json.loads(CliRunner().invoke(cli, ["info", "--json", str(path)]).output)
    image = next(c for c in doc["channels"] if c["topic"] == "/raw/out/IMAGE")
    assert image["gaps"] is None and image["count"] == 480


@pytest.mark.parametrize("with_pose", [True, False])
def test_a_raw_topics_rate_counts_its_rejected_datagrams(tmp_path: Path, with_pose: bool) -> None:
    """WRENCH at 100 Hz, every other one with a bad CRC (in a flight 4x faster than real
    time, so the sim clock is the one to count on): 100 Hz on /raw/in/WRENCH (it was 50,
    the accepted ones only), 50 Hz decoded; the rejections still counted."""
    path = tmp_path / "crc.mcap"
    with FlightRecorder(path, RecorderConfig(batch_max=64)) as rec:
        for k in range(400):
            t = T0_NS + k * PERIOD_NS // 4
            ticks = k * TICKS_PER_PERIOD
            if with_pose:
                rec.record("out", Pose(0, 0, -1, 0, 0, 0, ticks).pack(), time_ns=t)
            wrench = bytearray(Wrench(0, 0, 0, 0, 0, 0, 0, ticks).pack())
            if k % 2:
                wrench[-1] ^= 0xFF  # the CRC
            rec.record("in", bytes(wrench), time_ns=t + 5)
    with open_log(path) as log:
        info = log_info(log)
    by = {c.topic: c for c in info.channels}
    raw = by["/raw/in/WRENCH"]
    assert info.rejections == {"bad_crc": 200}
    assert raw.count == 400 and raw.clock == "sim"
    assert raw.rate_mean_hz == pytest.approx(100.0, rel=0.01)
    assert raw.rate_log_hz == pytest.approx(400.0, rel=0.01)
    assert raw.gaps == []
    decoded = by["/airobots/WRENCH"]
    assert decoded.count == 200 and decoded.rate_mean_hz == pytest.approx(50.0, rel=0.01)
