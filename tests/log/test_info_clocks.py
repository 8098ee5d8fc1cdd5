"""`info` in the flight's own clock: a lockstep flight flown 9x faster than real time, or an
imported one, reports POSE at its 100 Hz, not at the rate it was written."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from airobots.codecs import MState, Omega, Pose
from airobots.log.info import GAP_MIN_NS, RateCounter, log_info
from airobots.log.reader import open_log
from airobots.recorder.flight_recorder import FlightRecorder, RecorderConfig
from airobots_cli.main import cli

T0_NS = 1_765_000_000_000_000_000
WALL_STEP_NS = 1_111_111  # 9x faster than the 10 ms period


def _fast_flight(path: Path, steps: int = 1500, hole: range = range(600, 700)) -> Path:
    """POSE, OMEGA (16-bit, wraps every 6.55 s) and MSTATE at 100 Hz of sim time, written
    at 900 Hz of log time; one second of sim time missing."""
    with FlightRecorder(path, RecorderConfig(batch_max=64)) as rec:
        for k in range(steps):
            if k in hole:
                continue
            t = T0_NS + k * WALL_STEP_NS
            tick = k * 100
            rec.record("out", Pose(0.01 * k, 0, -1, 0, 0, 0, tick).pack(), time_ns=t)
            rec.record("out", Omega(512, 512, 512, tick % 65536).pack(), time_ns=t + 1)
            rec.record("out", MState(0.1, 0, 0.2, 0, 0, 0, 0, tick).pack(), time_ns=t + 2)
    return path


def test_rates_and_gaps_in_sim_time(tmp_path: Path) -> None:
    with open_log(_fast_flight(tmp_path / "fast.mcap")) as log:
        info = log_info(log)
    by = {c.topic: c for c in info.channels}
    for topic in ("/raw/out/POSE", "/raw/out/OMEGA", "/raw/out/MSTATE", "/vehicle/pose"):
        c = by[topic]
        assert c.clock == "sim", topic
        assert c.rate_mean_hz == pytest.approx(1399 / 14.99, rel=1e-3), topic  # over the span
        assert c.rate_max_hz == pytest.approx(100.0, abs=1.0), topic
        assert c.rate_log_hz == pytest.approx(900.0, rel=0.08), topic
    pose = by["/raw/out/POSE"]
    assert pose.rate_min_hz == 0.0  # the second missing from the sim clock
    [(start_s, length_s)] = pose.gaps
    assert length_s == pytest.approx(1.01, abs=1e-6)  # sim time
    assert start_s == pytest.approx(599 * WALL_STEP_NS / 1e9, abs=1e-5)  # where, in log time
    assert info.sim_duration_s == pytest.approx(14.99, abs=1e-9)
    assert info.duration_s == pytest.approx(1499 * WALL_STEP_NS / 1e9 + 2e-9, abs=1e-6)
    assert [g[1] for g in by["/raw/out/OMEGA"].gaps] == pytest.approx([1.01])  # across wraps


def test_info_json_and_text_name_the_clocks(tmp_path: Path) -> None:
    path = _fast_flight(tmp_path / "fast.mcap", steps=300, hole=range(0))
    result = CliRunner().invoke(cli, ["info", "--json", str(path)])
    assert result.exit_code == 0, result.output
    out = json.loads(result.output)
    assert (out["duration_clock"], out["sim_duration_clock"]) == ("log", "sim")
    pose = next(c for c in out["channels"] if c["topic"] == "/raw/out/POSE")
    assert pose["clock"] == "sim" and pose["rate_hz"]["mean"] == pytest.approx(100.0)
    text = CliRunner().invoke(cli, ["info", str(path)]).output
    assert "s of log time (2.990 s of sim time)" in text


def test_rate_counter_streams_as_one_batch() -> None:
    rng = np.random.default_rng(7)
    t = np.cumsum(rng.integers(5_000_000, 15_000_000, 5000)).astype(np.int64)
    t[2000:] += 400_000_000  # one gap
    whole, parts = RateCounter(), RateCounter()
    whole.add(t)
    for piece in np.array_split(t, [1, 2, 777, 1999, 2000, 2001, 4000]):
        parts.add(piece)
    assert parts.count == whole.count == 5000
    assert parts.rates() == whole.rates()
    assert parts.gaps(0) == whole.gaps(0) == [(t[1999] / 1e9, (t[2000] - t[1999]) / 1e9)]
    assert parts.median_interval_ns() == pytest.approx(
        float(np.median(np.diff(t[t > 0]))), rel=0.01
    )
    assert GAP_MIN_NS < 400_000_000


def test_re_sent_packets_are_counted_apart_from_the_rates(tmp_path: Path) -> None:
    """A lockstep re-send repeats the period's telemetry: POSE stays at 100 Hz, and the
    repeats are counted, in the JSON and the text."""
    path = tmp_path / "resent.mcap"
    with FlightRecorder(path, RecorderConfig(batch_max=64)) as rec:
        for k in range(500):
            t = T0_NS + k * WALL_STEP_NS
            copies = 3 if k % 10 == 0 else 1  # every tenth period sent three times
            for c in range(copies):
                rec.record("out", Pose(0.01 * k, 0, -1, 0, 0, 0, k * 100).pack(), time_ns=t + c)
    with open_log(path) as log:
        info = log_info(log)
    pose = next(c for c in info.channels if c.topic == "/raw/out/POSE")
    assert pose.count == 600 and pose.repeated == 100
    assert pose.rate_max_hz == pytest.approx(100.0, abs=1.0)
    assert pose.rate_mean_hz == pytest.approx(100.0, rel=1e-3)
    res = CliRunner().invoke(cli, ["info", str(path)])
    assert res.exit_code == 0 and "100 re-sent" in res.output
    doc = json.loads(CliRunner().invoke(cli, ["info", str(path), "--json"]).output)
    assert next(c for c in doc["channels"] if c["topic"] == "/raw/out/POSE")["repeated"] == 100
