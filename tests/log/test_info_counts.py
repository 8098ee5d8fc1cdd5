"""`info` counts what the recorder counted: every datagram and its rejection reason, the
untyped ones (`/raw/<dir>/UNKNOWN`) too; the gaps of a packet on every topic of it; log
time as the datagrams' span; a file of zeros after the magic called damaged at once."""

from __future__ import annotations

import json
import random
import struct
import time
from pathlib import Path

import pytest
from click.testing import CliRunner

from airobots.codecs import MState, Pose, Wrench
from airobots.errors import LogError
from airobots.log.info import log_info
from airobots.log.reader import open_log
from airobots.log.recover import recover
from airobots.recorder.events import INFO
from airobots.recorder.flight_recorder import FlightRecorder, RecorderConfig
from airobots_cli.main import cli

T0_NS = 1_765_000_000_000_000_000
PERIOD_NS = 10_000_000


def _junk(rng: random.Random) -> bytes:
    """A datagram as a fuzzer sends it: random bytes, a third with a plausible length."""
    d = bytes(rng.getrandbits(8) for _ in range(rng.randint(0, 80)))
    if rng.random() < 1 / 3 and len(d) >= 8:
        d = struct.pack("<I", len(d)) + d[4:]
    return d


def _fuzzed(path: Path, periods: int = 300) -> dict[str, int]:
    """POSE at 100 Hz both ways of junk beside it; the recorder's own counts."""
    rng = random.Random(1)
    with FlightRecorder(path, RecorderConfig(batch_max=64)) as rec:
        for k in range(periods):
            t = T0_NS + k * PERIOD_NS
            rec.record("out", Pose(0.01 * k, 0, -1, 0, 0, 0, k * 100).pack(), time_ns=t)
            rec.record("in", b"\x01\x02\x03", time_ns=t + 1)  # short
            rec.record("in", struct.pack("<II", 100, 565) + bytes(36), time_ns=t + 2)
            rec.record("in", struct.pack("<II", 20, 999) + bytes(12), time_ns=t + 3)
            for j in range(3):
                rec.record("in", _junk(rng), time_ns=t + 4 + j)
    stats = rec.stats
    return {"datagrams": stats.datagrams, **stats.rejected}


def test_every_datagram_and_rejection_is_counted(tmp_path: Path) -> None:
    path = tmp_path / "fuzzed.mcap"
    want = _fuzzed(path)
    with open_log(path) as log:
        info = log_info(log)
    assert info.datagrams == want.pop("datagrams") == 300 * 7
    assert info.rejections == want
    assert want.get("unknown_type", 0) >= 300 and want.get("short", 0) >= 300
    by = {c.topic: c for c in info.channels}
    unknown = by["/raw/in/UNKNOWN"]
    # no Timestamps, no POSE offset borrowed: log time only, no gaps to compute
    assert unknown.clock == "log" and unknown.gaps is None
    assert unknown.rate_mean_hz == pytest.approx(unknown.rate_log_hz)
    assert unknown.rate_mean_hz < 700  # at most 6 a period (195803 Hz "sim" before)
    # dump --bad-only lists as many as info counts
    bad = CliRunner().invoke(cli, ["dump", "--bad-only", "--format", "csv", str(path)])
    assert bad.exit_code == 0, bad.output
    assert len(bad.output.splitlines()) - 1 == sum(info.rejections.values())


def _hole_flight(path: Path, with_pose: bool = True) -> Path:
    """POSE, MSTATE and WRENCH at 100 Hz, written 9x faster than real time, with one sim
    second missing; events far before and after the datagrams."""
    with FlightRecorder(path, RecorderConfig(batch_max=64)) as rec:
        rec.log_event(T0_NS - 100 * 10**9, INFO, "test", "long before")
        for k in range(1000):
            if 400 <= k < 500:
                continue
            t = T0_NS + k * 1_111_111
            if with_pose:
                rec.record("out", Pose(0.01 * k, 0, -1, 0, 0, 0, k * 100).pack(), time_ns=t)
                rec.record("out", MState(0.1, 0, 0.2, 0, 0, 0, 0, k * 100).pack(), time_ns=t + 1)
            rec.record("in", Wrench(0, 0, -17.6, 0, 0, 0, 0, k * 100).pack(), time_ns=t + 2)
        rec.log_event(T0_NS + 1000 * 10**9, INFO, "test", "long after")
    return path


@pytest.mark.parametrize("with_pose", [True, False])
def test_every_topic_of_a_packet_has_its_gaps(tmp_path: Path, with_pose: bool) -> None:
    with open_log(_hole_flight(tmp_path / "hole.mcap", with_pose)) as log:
        info = log_info(log)
    by = {c.topic: c for c in info.channels}
    families = [["/raw/in/WRENCH", "/airobots/WRENCH"]]
    if with_pose:
        families += [
            ["/raw/out/POSE", "/airobots/POSE", "/vehicle/pose"],
            ["/raw/out/MSTATE", "/airobots/MSTATE", "/end_effector/pose"],
        ]
    for topics in families:
        raw = by[topics[0]]
        assert raw.clock == "sim" and len(raw.gaps or []) == 1
        assert raw.gaps[0][1] == pytest.approx(1.01)  # type: ignore[index]
        for topic in topics[1:]:
            c = by[topic]
            assert (c.clock, c.gaps) == (raw.clock, raw.gaps), topic
            assert c.rate_mean_hz == pytest.approx(raw.rate_mean_hz), topic
    if with_pose:  # both packets' transforms: the hole in both is a hole in it
        assert [g[1] for g in by["/tf"].gaps or []] == pytest.approx([1.01], abs=1e-3)
    assert by["/events"].gaps is None


def test_log_time_is_the_datagrams_span(tmp_path: Path) -> None:
    """What `record` and `import` say; events outside it (an importer's start and end
    marks) do not stretch it."""
    path = _hole_flight(tmp_path / "hole.mcap")
    with open_log(path) as log:
        info = log_info(log)
        messages_s = log.duration_s
    assert info.duration_s == pytest.approx(999 * 1_111_111e-9 + 2e-9, abs=1e-9)
    assert messages_s > 1000
    text = CliRunner().invoke(cli, ["info", str(path)]).output
    assert f"{info.duration_s:.3f} s of log time (9.990 s of sim time)" in text
    assert f"over {messages_s:.3f} s" in text


def test_text_has_the_log_rate_beside_and_dashes_for_no_gaps(tmp_path: Path) -> None:
    path = _hole_flight(tmp_path / "hole.mcap")
    res = CliRunner().invoke(cli, ["info", str(path)])
    assert res.exit_code == 0, res.output
    lines = res.output.splitlines()
    header = next(line for line in lines if line.startswith("topic"))
    assert header.split()[-3:] == ["log", "Hz", "gaps"]
    pose = next(line for line in lines if line.startswith("/raw/out/POSE "))
    *_, clock, log_hz, gaps = pose.split()
    assert (clock, gaps) == ("sim", "1") and 800 < float(log_hz) < 1000  # 9x 100 Hz
    events = next(line for line in lines if line.startswith("/events "))
    assert events.split()[-1] == "-"
    doc = json.loads(CliRunner().invoke(cli, ["info", "--json", str(path)]).output)
    chans = {c["topic"]: c for c in doc["channels"]}
    assert float(log_hz) == pytest.approx(chans["/raw/out/POSE"]["rate_log_hz"], abs=0.05)
    assert chans["/events"]["gaps"] is None


def _zeros_after_magic(path: Path, source: Path, size: int) -> Path:
    with open(source, "rb") as f:
        magic = f.read(8)
    with open(path, "wb") as f:
        f.write(magic)
        f.truncate(size)  # sparse: no disk
    return path


def test_zeros_after_the_magic_are_damage_at_byte_8_at_once(tmp_path: Path) -> None:
    good = _hole_flight(tmp_path / "good.mcap")
    z = _zeros_after_magic(tmp_path / "z.mcap", good, 400 * 2**20)
    began = time.monotonic()
    with pytest.raises(LogError, match=r"damaged at byte 8 \(opcode 0"):
        open_log(z)
    res = CliRunner().invoke(cli, ["info", str(z)])
    assert res.exit_code == 2 and "damaged at byte 8" in res.output
    assert len(res.output.strip().splitlines()) == 1
    report = recover(z, tmp_path / "zr.mcap")
    assert (report.messages, report.good_bytes) == (0, 8)
    assert "opcode 0" in report.stopped_by
    # walking the zeros nine bytes a record took minutes for 400 MB; loose for a busy machine
    assert time.monotonic() - began < 30


def test_recover_keeps_what_comes_before_the_zeros(tmp_path: Path) -> None:
    good = _hole_flight(tmp_path / "good.mcap")
    with open_log(good) as log, log._pieces[0].opened() as piece:
        messages = log.message_count
        last = max(c.offset + c.length for c in piece.summary.chunks)
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(good.read_bytes()[:last])
    with open(cut, "r+b") as f:
        f.truncate(last + 2**20)
    with pytest.raises(LogError, match=f"damaged at byte {last}"):
        open_log(cut)
    report = recover(cut, tmp_path / "fixed.mcap")
    assert report.messages == messages and report.good_bytes == last
    assert "opcode 0" in report.stopped_by


@pytest.mark.parametrize("head", [b"\x41", b"\x01"])  # an unknown opcode; a header too long
def test_random_bytes_after_the_magic_are_damage_at_byte_8(tmp_path: Path, head: bytes) -> None:
    good = _hole_flight(tmp_path / "good.mcap")
    noise = random.Random(4).randbytes(5000)
    g = tmp_path / "g.mcap"
    g.write_bytes(good.read_bytes()[:8] + head + b"\xff" * 8 + noise)  # length past the end
    res = CliRunner().invoke(cli, ["info", str(g)])
    assert res.exit_code == 2 and "damaged at byte 8" in res.output, res.output
    assert len(res.output.strip().splitlines()) == 1
    res = CliRunner().invoke(cli, ["dump", str(g)])
    assert res.exit_code == 2 and "damaged at byte 8" in res.output, res.output


def test_a_header_cut_off_is_an_empty_log_not_damage(tmp_path: Path) -> None:
    good = _hole_flight(tmp_path / "good.mcap")
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(good.read_bytes()[:12])  # the recorder killed inside its header
    with open_log(cut, warn=None) as log:
        assert log.message_count == 0
