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
