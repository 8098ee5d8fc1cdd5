"""`airobots dump --sim-time`: each packet's sim time by the log's one time base."""

from __future__ import annotations

import json
from pathlib import Path

from click.testing import CliRunner

from airobots.codecs import Omega, Pose, Wrench
from airobots.recorder.flight_recorder import FlightRecorder, RecorderConfig
from airobots_cli.main import cli

T0_NS = 1_765_000_000_000_000_000
WALL_STEP_NS = 2_000_000  # lockstep at 5x real time
FIRST = 2500  # the log starts 25 s into the flight: OMEGA's 16 bits have wrapped 3 times


def _flight(path: Path, steps: int = 300) -> Path:
    with FlightRecorder(path, RecorderConfig(batch_max=64)) as rec:
        for k in range(FIRST, FIRST + steps):
            t = T0_NS + (k - FIRST) * WALL_STEP_NS
            tick = k * 100
            rec.record("in", Wrench(0, 0, -10, 0, 0, 0, 0, tick - 100).pack(), time_ns=t)
            rec.record("out", Pose(0.01 * k, 0, -1, 0, 0, 0, tick).pack(), time_ns=t + 1000)
            rec.record("out", Omega(512, 512, 512, tick % 65536).pack(), time_ns=t + 2000)
        rec.record("in", b"\x01\x02\x03", time_ns=t + 3000)  # a rejected datagram
    return path


def test_every_packet_on_the_pose_clock(tmp_path: Path) -> None:
    log = _flight(tmp_path / "f.mcap")
    res = CliRunner().invoke(cli, ["dump", str(log), "--sim-time", "--format", "json"])
    assert res.exit_code == 0, res.output
    rows = [json.loads(line) for line in res.output.splitlines()]
    by_type: dict[str, list[float]] = {}
    for r in rows:
        by_type.setdefault(r["type"], []).append(r["sim_s"])
    expected = [k / 100 for k in range(FIRST, FIRST + 300)]
    assert by_type["POSE"] == expected
    assert by_type["OMEGA"] == expected  # 16 bits, wrapped: on POSE's clock all the same
    assert by_type["WRENCH"] == [(k - 1) / 100 for k in range(FIRST, FIRST + 300)]
    # a datagram with no Timestamp to read: its receive time through POSE (the last one)
    assert by_type["UNKNOWN"] == [expected[-1]]
    # a filtered dump keeps the times: POSE is read for the anchor, not listed
    res = CliRunner().invoke(
        cli,
        ["dump", str(log), "--sim-time", "--type", "OMEGA", "--format", "csv", "--end", "0.1"],
    )
    assert res.exit_code == 0, res.output
    header, *lines = res.output.splitlines()
    assert header.split(",")[:3] == ["t_s", "sim_s", "time_ns"]
    assert [float(line.split(",")[1]) for line in lines] == expected[: len(lines)]
    assert all(",OMEGA," in line for line in lines) and len(lines) == 50
    text = CliRunner().invoke(
        cli, ["dump", str(log), "--sim-time", "--type", "OMEGA", "--end", "0.001"]
    )
    assert text.exit_code == 0 and " sim     25.0000 out OMEGA" in text.output
    plain = CliRunner().invoke(cli, ["dump", str(log), "--format", "json", "--end", "0"])
    assert "sim_s" not in plain.output  # only when asked: it reads the log twice
