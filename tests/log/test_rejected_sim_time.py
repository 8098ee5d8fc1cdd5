"""The sim time of a rejected datagram (no Timestamp to trust): its channel's sim minus log
offset interpolated between the accepted datagrams before and after it, in `info` (rates,
gaps) and in `dump --sim-time`, also when the one after it is in a later chunk and the
arrivals stalled in between; `-` in dump when the log has no clock to give."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from click.testing import CliRunner

from airobots.codecs import Pose, Wrench
from airobots.log.info import log_info
from airobots.log.reader import open_log
from airobots.recorder.flight_recorder import FlightRecorder, RecorderConfig
from airobots_cli.main import cli

T0_NS = 1_765_000_000_000_000_000
STEP_NS = 2_500_000  # 100 Hz of sim time sent 4x faster than real time
TICKS = 100  # 10 ms of sim time a datagram (0.1 ms ticks)
STALL_AT = 201  # a rejected one (odd), after a 125 ms stall of arrivals
STALL_NS = 125_000_000
N = 400


def _log_ns(k: int) -> int:
    return T0_NS + k * STEP_NS + (STALL_NS if k >= STALL_AT else 0)


def _stalled_flight(path: Path, with_pose: bool) -> Path:
    """WRENCH at 100 Hz of sim time, every other one with a bad CRC; the arrivals stall for
    125 ms before datagram STALL_AT (rejected), which ends its chunk (the recorder flushes
    in the silence), so the next accepted one is read in the next chunk."""
    with FlightRecorder(path, RecorderConfig(batch_max=64)) as rec:
        for k in range(N):
            t = _log_ns(k)
            if with_pose:
                rec.record("out", Pose(0, 0, -1, 0, 0, 0, k * TICKS).pack(), time_ns=t)
            wrench = bytearray(Wrench(0, 0, 0, 0, 0, 0, 0, k * TICKS).pack())
            if k % 2:
                wrench[-1] ^= 0xFF  # the CRC
            rec.record("in", bytes(wrench), time_ns=t + 5)
            if k == STALL_AT:
                rec.flush()
    return path


@pytest.mark.parametrize("with_pose", [False, True])
def test_no_sim_gap_where_only_the_arrivals_stalled(tmp_path: Path, with_pose: bool) -> None:
    """The accepted datagrams about the stalled one are 20 ms apart in sim time: no gap on
    /raw/in/WRENCH (it reported one of 0.1275 s: the rejected one at its log time plus the
    offset of the accepted one before the stall); the rates and counts as they were."""
    path = _stalled_flight(tmp_path / "stall.mcap", with_pose)
    with open_log(path) as log:
        info = log_info(log)
    by = {c.topic: c for c in info.channels}
    raw, decoded = by["/raw/in/WRENCH"], by["/airobots/WRENCH"]
    assert info.rejections == {"bad_crc": N // 2}
    assert raw.count == N and raw.clock == "sim"
    assert raw.gaps == []
    assert raw.rate_mean_hz == pytest.approx(100.0, rel=0.01)
    assert decoded.gaps == [] and decoded.rate_mean_hz == pytest.approx(50.0, rel=0.01)
    doc = json.loads(CliRunner().invoke(cli, ["info", "--json", str(path)]).output)
    wrench = next(c for c in doc["channels"] if c["topic"] == "/raw/in/WRENCH")
    assert wrench["gaps"] == []


def test_rejected_after_the_last_accepted_one_takes_its_offset(tmp_path: Path) -> None:
    """At the end of the log no accepted datagram follows: the last one's offset; counted."""
    path = tmp_path / "tail.mcap"
    with FlightRecorder(path, RecorderConfig(batch_max=64)) as rec:
        for k in range(200):
            wrench = bytearray(Wrench(0, 0, 0, 0, 0, 0, 0, k * TICKS).pack())
            if k >= 100:
                wrench[-1] ^= 0xFF  # the sender's CRC breaks half way, for good
            rec.record("in", bytes(wrench), time_ns=T0_NS + k * STEP_NS)
            if k % 30 == 0:
                rec.flush()
    with open_log(path) as log:
        info = log_info(log)
    raw = next(c for c in info.channels if c.topic == "/raw/in/WRENCH")
    assert raw.count == 200 and raw.clock == "sim"
    # 99 accepted intervals of 10 ms, then 100 of 2.5 ms (the log's pace, at the last offset)
    assert raw.rate_mean_hz == pytest.approx(199 / (0.99 + 100 * 0.0025), rel=1e-6)
    assert raw.gaps == []


@pytest.mark.parametrize("with_pose", [False, True])
def test_dump_gives_a_rejected_datagram_its_mapped_sim_time(
    tmp_path: Path, with_pose: bool
) -> None:
    """`dump --sim-time --bad-only`: each rejected datagram between the sim times of the
    accepted ones about it, as `info` places it (it printed the absolute log time, epoch
    seconds, without POSE; with POSE, POSE's offset, not the one info counted it at)."""
    path = _stalled_flight(tmp_path / "stall.mcap", with_pose)
    res = CliRunner().invoke(
        cli, ["dump", str(path), "--sim-time", "--bad-only", "--type", "WRENCH", "--format", "json"]
    )
    assert res.exit_code == 0, res.output
    rows = [json.loads(line) for line in res.output.splitlines()]
    assert len(rows) == N // 2 and not any(r["valid"] for r in rows)
    k_at = {_log_ns(k) + 5: k for k in range(N)}
    for r in rows:
        k = k_at[r["time_ns"]]
        assert (k - 1) / 100 < r["sim_s"] < (k + 1) / 100, (k, r["sim_s"])
    stalled = next(r for r in rows if r["time_ns"] == _log_ns(STALL_AT) + 5)
    # 127.5 of the 130 ms between its neighbours (log time): that far along their 20 ms
    assert stalled["sim_s"] == pytest.approx((STALL_AT - 1 + 2 * 127.5 / 130) / 100, abs=1e-6)
    text = CliRunner().invoke(
        cli, ["dump", str(path), "--sim-time", "--bad-only", "--type", "WRENCH", "--end", "0.006"]
    )
    assert text.exit_code == 0, text.output
    assert text.output.startswith("    0.002500 sim      0.0100 in  WRENCH")


def test_dump_prints_no_sim_time_where_the_log_has_none(tmp_path: Path) -> None:
    """Only rejected datagrams and no POSE: nothing to place them by; `-` in text, null in
    JSON, empty in CSV (not the receive time in epoch seconds)."""
    path = tmp_path / "bad.mcap"
    with FlightRecorder(path, RecorderConfig(batch_max=64)) as rec:
        for k in range(5):
            wrench = bytearray(Wrench(0, 0, 0, 0, 0, 0, 0, k * TICKS).pack())
            wrench[-1] ^= 0xFF
            rec.record("in", bytes(wrench), time_ns=T0_NS + k * STEP_NS)
        rec.record("in", b"\x01\x02\x03", time_ns=T0_NS + 5 * STEP_NS)  # of no type
    runner = CliRunner()
    text = runner.invoke(cli, ["dump", str(path), "--sim-time"])
    assert text.exit_code == 0, text.output
    lines = text.output.splitlines()
    assert len(lines) == 6
    assert all(line.split()[1:3] == ["sim", "-"] for line in lines), lines
    rows = runner.invoke(cli, ["dump", str(path), "--sim-time", "--format", "json"]).output
    assert [json.loads(line)["sim_s"] for line in rows.splitlines()] == [None] * 6
    csv = runner.invoke(cli, ["dump", str(path), "--sim-time", "--format", "csv"]).output
    assert all(line.split(",")[1] == "" for line in csv.splitlines()[1:])


def test_a_long_run_of_rejected_ones_waits_bounded(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The sender's CRC breaks for 80 datagrams (0.2 s of log time, 0.8 s of sim time) and
    comes back: interpolated, no gap; past AWAITING_MAX waiting they take the last accepted
    one's offset (bounded memory), as at the end of the log: then the sim-time gap shows."""
    path = tmp_path / "broken.mcap"
    with FlightRecorder(path, RecorderConfig(batch_max=64)) as rec:
        for k in range(200):
            wrench = bytearray(Wrench(0, 0, 0, 0, 0, 0, 0, k * TICKS).pack())
            if 100 <= k < 180:
                wrench[-1] ^= 0xFF
            rec.record("in", bytes(wrench), time_ns=T0_NS + k * STEP_NS)
            if k % 10 == 0:
                rec.flush()

    def raw_stats() -> tuple[int, list[tuple[float, float]] | None]:
        with open_log(path) as log:
            raw = next(c for c in log_info(log).channels if c.topic == "/raw/in/WRENCH")
        return raw.count, raw.gaps

    assert raw_stats() == (200, [])
    monkeypatch.setattr("airobots.log.info.AWAITING_MAX", 8)
    count, gaps = raw_stats()
    assert count == 200 and gaps is not None and len(gaps) == 1
    # placed chunk by chunk at the log's pace from 0.99 s of sim time (to 1.1675 s, k=170);
    # the last chunk's, with k=180 (1.80 s) read, between the two again (k=171: 1.71 s)
    assert gaps[0][1] == pytest.approx(1.71 - 1.1675, abs=0.0001)
