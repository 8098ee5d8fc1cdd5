"""compare on a flown flight holds a window, not the flight (issue 20): the ground station's
REFERENCE (a packet a period, the plan's timed reference) is read beside POSE instead of
kept whole by the plan pass, and the cross-track distance to a long plan (a patrol's many
laps) works in blocks of a few MB. Flights synthesised as `test_bounded_memory.py` does
(tracemalloc's peak, numpy's buffers included, the summary's chunk index aside), with the
station's plan (WAYPOINTS) and REFERENCE as `airobots gs` publishes them."""

from __future__ import annotations

import gc
import math
import tracemalloc
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from airobots.codecs import MState, Pose, Reference, Waypoint, Waypoints, phase_code
from airobots.log.mcap_out import ChunkPolicy
from airobots.log.reader import open_log
from airobots.models import block_stats
from airobots.models import trajectory as tr
from airobots.recorder.flight_recorder import FlightRecorder, RecorderConfig

PERIOD_NS = 10_000_000
T0_NS = 1_765_000_000_000_000_000
SHORT_S, LONG_S = 9.0, 45.0
# measured 4 B a period; the plan pass that kept REFERENCE whole (its records, both
# clocks, the plan's times and positions) measured 149
MAX_BYTES_PER_PERIOD = 25


def _write(path: Path, seconds: float) -> Path:
    """A flight with the station's plan and a REFERENCE a period, received a period after
    its POSE; chunks of 0.1 s."""
    config = RecorderConfig(chunk=ChunkPolicy(max_age_ns=100_000_000))
    with FlightRecorder(path, config, force=True) as rec:
        wps = (Waypoint(1, 0.0, 0.0, -1.0, 0.0, 0.0), Waypoint(2, 0.5, 0.0, -1.0, 0.0, 0.0))
        rec.record("in", Waypoints(wps, 0).pack(), time_ns=T0_NS)
        for k in range(int(seconds * 100)):
            t = T0_NS + k * PERIOD_NS
            north = 0.5 * math.sin(0.2 * k * 0.01)
            rec.record("out", Pose(north, 0.0, -1.0, 0.0, 0.0, 0.0, k * 100).pack(), time_ns=t)
            rec.record("out", MState(0.12, 0, 0, 0, 1.5, 0, 0, k * 100).pack(), time_ns=t + 1)
            phase = phase_code("slide") if (k // 300) % 2 else phase_code("waypoint 1")
            ref = Reference(north + 0.01, 0.0, -1.0, 0.0, phase, k * 100)
            rec.record("in", ref.pack(), time_ns=t + PERIOD_NS + 2)
    return path


@pytest.fixture(scope="module")
def flights(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    root = tmp_path_factory.mktemp("reference")
    return _write(root / "short.mcap", SHORT_S), _write(root / "long.mcap", LONG_S)


def _peak(run: Callable[[], object]) -> int:
    tracemalloc.start()
    try:
        tracemalloc.reset_peak()
        base = tracemalloc.get_traced_memory()[0]
        run()
        return tracemalloc.get_traced_memory()[1] - base
    finally:
        tracemalloc.stop()


def _summary_bytes(path: Path) -> int:
    tracemalloc.start()
    try:
        base = tracemalloc.get_traced_memory()[0]
        with open_log(path):
            return tracemalloc.get_traced_memory()[0] - base
    finally:
        tracemalloc.stop()


def test_compare_streams_the_reference(
    flights: tuple[Path, Path], monkeypatch: pytest.MonkeyPatch
) -> None:
    from airobots.viewers import compare_stream
    from airobots.viewers.compare_stream import compare_log

    monkeypatch.setattr(block_stats, "BLOCK", 64)

    def refuse(*_: object) -> None:
        raise AssertionError("the stream fell back to whole arrays")

    monkeypatch.setattr(compare_stream, "compare_flight", refuse)

    def run(path: Path) -> Callable[[], object]:
        def go() -> object:
            report, _ = compare_log(path, window_s=0.5)
            n = round((SHORT_S if path.stem == "short" else LONG_S) * 100)
            assert report.samples == n and report.error_kind == "time-aligned"
            assert report.timed_samples == n
            assert report.slide_force is not None and report.slide_force.samples > 0
            return report

        return go

    short, long = flights
    run(long)()  # warm: imports, caches, free lists
    gc.disable()
    try:
        peak_short = _peak(run(short)) - _summary_bytes(short)
        peak_long = _peak(run(long)) - _summary_bytes(long)
    finally:
        gc.enable()
    per_period = (peak_long - peak_short) / ((LONG_S - SHORT_S) * 100)
    assert per_period < MAX_BYTES_PER_PERIOD, (
        f"compare with REFERENCE: peak {peak_short / 1e6:.2f} MB for the short flight, "
        f"{peak_long / 1e6:.2f} MB for the 5x longer one: {per_period:.0f} B a period"
    )


# a window of 6000 POSE samples against a 330-vertex plan (a 30-minute patrol's laps):
# measured ~7 MB; blocks of 1M point-segment pairs took 126 MB
MAX_CROSS_TRACK_BYTES = 16_000_000


def test_the_cross_track_distance_to_a_long_plan_works_in_small_blocks() -> None:
    rng = np.random.default_rng(5)
    points, path = rng.normal(size=(6000, 3)), rng.normal(size=(330, 3))
    tr.cross_track_m(points[:10], path)  # warm
    peak = _peak(lambda: tr.cross_track_m(points, path))
    assert peak < MAX_CROSS_TRACK_BYTES, f"cross_track_m: {peak / 1e6:.1f} MB at its peak"
