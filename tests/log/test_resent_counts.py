"""Re-sent packets and WAYPOINTS datagrams counted as packets, the same way by `info`,
`diff` and `compare`: a WAYPOINTS datagram of ten waypoints is one packet (not one and
nine re-sends), and a re-sent POSE (the Timestamp of the one before) is left out of the
decoded topics' rates and of compare's samples, as it is of the raw topics'."""

from __future__ import annotations

from pathlib import Path

import pytest

from airobots.codecs import MState, Pose, Waypoint, Waypoints
from airobots.flows.diff import diff_logs
from airobots.log.flight import load_flight
from airobots.log.info import log_info
from airobots.log.reader import open_log
from airobots.recorder.flight_recorder import FlightRecorder, RecorderConfig
from airobots.viewers.compare import compare_flight

T0_NS = 1_765_000_000_000_000_000
STEP_NS = 1_111_111  # lockstep: 9x faster than the 10 ms period
STEPS = 500
WAYPOINT_LIST = tuple(Waypoint(i, float(i), 0.0, -1.0, 0.0, 0.0) for i in range(10))


def _flight(path: Path, lists_at: tuple[int, ...], empty_at: tuple[int, ...] = ()) -> Path:
    """POSE and MSTATE at 100 Hz of sim time, every tenth period sent three times; a list
    of ten waypoints (one WAYPOINTS datagram) at each step of `lists_at`, an empty list
    (what the simulator sends back before any) at each of `empty_at`."""
    with FlightRecorder(path, RecorderConfig(batch_max=64)) as rec:
        for k in range(STEPS):
            t = T0_NS + k * STEP_NS
            if k in lists_at:
                rec.record("in", Waypoints(WAYPOINT_LIST, k * 100).pack(), time_ns=t)
            if k in empty_at:
                rec.record("in", Waypoints((), k * 100).pack(), time_ns=t)
            for c in range(3 if k % 10 == 0 else 1):
                tc = t + 10 * c + 1
                rec.record("out", Pose(0.01 * k, 0, -1, 0, 0, 0, k * 100).pack(), time_ns=tc)
                rec.record("out", MState(0.1, 0, 0.2, 0, 0, 0, 0, k * 100).pack(), time_ns=tc + 1)
    return path


@pytest.fixture(scope="module")
def logs(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path, Path]:
    d = tmp_path_factory.mktemp("resent")
    a, b = _flight(d / "a.mcap", (0, 200, 400)), _flight(d / "b.mcap", (0, 200))
    return a, b, _flight(d / "c.mcap", (0, 200, 400), empty_at=(100, 300))


def test_info_counts_waypoints_datagrams_and_leaves_re_sends_out_of_decoded_rates(
    logs: tuple[Path, Path, Path],
) -> None:
    with open_log(logs[2]) as log:
        by = {c.topic: c for c in log_info(log).channels}
    wp = by["/raw/in/WAYPOINTS"]
    assert (wp.count, wp.repeated, wp.clock) == (5, 0, "sim")  # empty lists on the clock too
    assert wp.rate_mean_hz == pytest.approx(1.0)  # every 1 s of sim time
    for topic in ("/raw/out/POSE", "/airobots/POSE", "/vehicle/pose", "/airobots/MSTATE"):
        c = by[topic]
        assert (c.count, c.repeated) == (STEPS + 100, 100), topic
        assert c.rate_mean_hz == pytest.approx(100.0, rel=1e-3), topic
        assert c.rate_max_hz == pytest.approx(100.0, abs=1.0), topic
    tf = by["/tf"]  # a POSE and an MSTATE each: both re-sent
    assert (tf.count, tf.repeated) == (2 * (STEPS + 100), 200)


def test_diff_counts_waypoints_datagrams(logs: tuple[Path, Path, Path]) -> None:
    report = diff_logs(str(logs[0]), str(logs[1]))
    wp = report.channel("in/WAYPOINTS")
    assert (wp.count_a, wp.count_b, wp.only_a, wp.only_b) == (3, 2, 1, 0)
    assert [(u.side, u.index) for u in wp.unpaired] == [("A", 2)]
    assert any("in/WAYPOINTS: 3 vs 2 packets, 1 only in A" in line for line in report.lines())
    assert report.channel("out/POSE").count_a == STEPS + 100  # every datagram, re-sent too


def test_compare_leaves_re_sent_samples_out(logs: tuple[Path, Path, Path]) -> None:
    flight = load_flight(logs[0], images=False)
    report, series = compare_flight(flight, None)
    assert report.samples == STEPS
    assert len(series.time_ns) == len(series.log_ns) == STEPS
    assert report.duration_s == pytest.approx((STEPS - 1) / 100)
