"""A sender's clock that restarts or steps back under one recording (a simulator started
again, two `airobots send` runs, a clock set back): `info` and `compare` add the segments
up (100 Hz, the sum of their spans) and name the restart, instead of counting the second
run on top of the first (200 Hz, half the duration)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from airobots.codecs import Pose
from airobots.log.info import RateCounter, log_info
from airobots.log.reader import open_log
from airobots.log.timebase import segment_starts, segments_span_ns
from airobots.recorder.flight_recorder import FlightRecorder, RecorderConfig
from airobots.viewers.compare_stream import compare_log
from airobots_cli.main import cli

T0_NS = 1_765_000_000_000_000_000
PERIOD_NS = 10_000_000  # 100 Hz on the sender's clock
RUN = 300  # 3 s a run


def _runs(path: Path, starts_ticks: tuple[int, ...], pause_ns: int = 1_500_000_000) -> Path:
    """One POSE run of RUN packets at 100 Hz (log and sim time) per start tick, written one
    after the other, `pause_ns` of log time between them."""
    t = T0_NS
    with FlightRecorder(path, RecorderConfig(batch_max=64)) as rec:
        for start in starts_ticks:
            for k in range(RUN):
                pose = Pose(0.01 * k, 0, -1, 0, 0, 0, start + 100 * k)
                rec.record("out", pose.pack(), time_ns=t)
                t += PERIOD_NS
            t += pause_ns
    return path


@pytest.mark.parametrize(
    ("starts", "step_s"),
    [((0, 0), -2.99), ((500_000, 480_000), -4.99)],  # a restart; a clock 2 s back
)
def test_info_adds_the_segments_up_and_names_the_restart(
    tmp_path: Path, starts: tuple[int, int], step_s: float
) -> None:
    path = _runs(tmp_path / "two.mcap", starts)
    with open_log(path) as log:
        info = log_info(log)
    assert info.sim_duration_s == pytest.approx(2 * 2.99, abs=1e-9)  # the sum of the spans
    for c in info.channels:
        if c.topic in ("/raw/out/POSE", "/vehicle/pose", "/airobots/POSE", "/tf"):
            assert c.clock == "sim", c.topic
            assert (c.rate_min_hz, c.rate_mean_hz, c.rate_max_hz) == pytest.approx(
                (100.0, 100.0, 100.0), abs=1e-6
            ), c.topic
            assert c.gaps == [], c.topic
    [(start_s, step)] = info.sim_restarts
    assert start_s == pytest.approx((RUN * PERIOD_NS + 1.5e9) / 1e9, abs=1e-6)  # log time
    assert step == pytest.approx(step_s, abs=1e-9)
    out = json.loads(CliRunner().invoke(cli, ["info", "--json", str(path)]).output)
    assert out["sim_segments"] == 2 and out["sim_restarts"][0]["step_clock"] == "sim"
    text = CliRunner().invoke(cli, ["info", str(path)]).output
    assert f"sim clock restarted at {start_s:.3f} s of log time" in text
    report, _ = compare_log(path)
    assert report.duration_s == pytest.approx(2 * 2.99, abs=1e-9)
    assert report.sim_segments == 2 and report.as_dict()["sim_segments"] == 2


def test_a_clock_without_restarts_reports_as_before(tmp_path: Path) -> None:
    path = _runs(tmp_path / "one.mcap", (0,))
    with open_log(path) as log:
        info = log_info(log)
    assert info.sim_restarts == [] and info.sim_duration_s == pytest.approx(2.99, abs=1e-9)
    assert "sim_restarts" not in info.as_dict() and "sim_segments" not in info.as_dict()
    report, _ = compare_log(path)
    assert "sim_segments" not in report.as_dict() and report.duration_s == pytest.approx(2.99)


def test_jitter_and_reordering_are_no_restart() -> None:
    t = np.arange(0, 2_000_000_000, PERIOD_NS, dtype=np.int64)
    t[50], t[51] = t[51], t[50]  # a re-ordered datagram
    t[100:] -= 900_000_000  # a step back under RESTART_BACK_NS: an overlap, as before
    assert not len(segment_starts(t))
    assert segments_span_ns(t) == int(t[-1] - t[0])  # last minus first, as before


def test_the_rate_counter_joins_a_restart_at_a_batch_edge() -> None:
    whole, parts = RateCounter(), RateCounter()
    t = np.concatenate([np.arange(RUN), np.arange(RUN)]).astype(np.int64) * PERIOD_NS
    whole.add(t)
    parts.add(t[:RUN])  # the restart is the first time of the second batch
    parts.add(t[RUN:])
    for c in (whole, parts):
        assert c.rates() == pytest.approx((100.0, 100.0, 100.0))
        assert c.span_ns() == 2 * (RUN - 1) * PERIOD_NS
        assert [step for _, step in c.restarts] == [-(RUN - 1) * PERIOD_NS]


def test_replay_warns_of_the_restart_and_adds_the_segments_up(tmp_path: Path) -> None:
    path = _runs(tmp_path / "two.mcap", (0, 0))
    result = CliRunner().invoke(cli, ["replay", str(path), "--save", str(tmp_path / "two.rrd")])
    assert result.exit_code == 0, result.output
    assert "warning: the sim clock restarted at 4.500 s of log time" in result.stderr
    assert "5.98 s of flight on its own clock" in result.stdout
