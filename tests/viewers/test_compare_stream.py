"""compare's streamed report against the straightforward whole-array one, number for number
(to the last bit: the JSON compared as text), on the golden logs, the demo flight and
constructed flights whose waypoints, contact segments and phases cross many windows."""

from __future__ import annotations

import itertools
import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from airobots.codecs import MState, PacketType, Pose, Waypoint, Waypoints
from airobots.log.flight import load_flight
from airobots.models import block_stats
from airobots.recorder.events import INFO
from airobots.recorder.flight_recorder import FlightRecorder
from airobots.viewers import compare_stream
from airobots.viewers.compare import Comparison, approaches_in_order, compare_flight
from airobots.viewers.compare_stream import WaypointsInOrder, compare_log
from airobots.viewers.plan import load_plan

GOLDEN = Path(__file__).resolve().parents[1] / "golden"
T0_NS = 1_765_000_000_000_000_000
PERIOD_NS = 10_000_000
# tiny windows: every figure crosses many window edges (0.37 s: not a multiple of a period)
WINDOWS_S = (60.0, 0.37)


def _whole(path: Path) -> Comparison:
    """The report over the whole flight's arrays, as compare computed it before streaming."""
    flight = load_flight(path, images=False)
    return compare_flight(flight, load_plan(flight))[0]


def _text(c: Comparison) -> str:
    return json.dumps(c.as_dict(), indent=2)


@pytest.fixture()
def streamed_only(monkeypatch: pytest.MonkeyPatch) -> None:
    """No fallback to whole arrays: the stream itself must give the numbers."""

    def refuse(*_: object) -> None:
        raise AssertionError("the stream fell back to whole arrays")

    monkeypatch.setattr(compare_stream, "compare_flight", refuse)


@pytest.mark.parametrize("window_s", WINDOWS_S)
@pytest.mark.parametrize("name", ["cinputs", "contact", "hover", "joystick", "waypoints"])
def test_golden_logs_stream_to_the_whole_array_report(
    name: str, window_s: float, streamed_only: None
) -> None:
    path = GOLDEN / f"{name}.mcap"
    expected = _text(_whole(path))
    streamed, _ = compare_log(path, window_s=window_s)
    assert _text(streamed) == expected


@pytest.mark.parametrize("window_s", WINDOWS_S)
def test_the_demo_flight_streams_to_the_whole_array_report(
    demo_flight: Path, window_s: float, streamed_only: None
) -> None:
    path = demo_flight / "flight.mcap"
    expected = _whole(path)
    # the demo's report has every part: waypoints, contact, the slide, the time-aligned error
    assert expected.waypoints and expected.contact_segments and expected.slide_force
    assert expected.error_kind == "time-aligned"
    streamed, _ = compare_log(path, window_s=window_s)
    assert _text(streamed) == _text(expected)


def _pos(k: int) -> tuple[float, float, float]:
    """Out and back along north, five times, a loop east on the middle ones, sinking: a
    waypoint passed on the first leg, one approached ever closer and never reached (so the
    next ones' search restarts many times, across windows)."""
    s = k * 0.01
    north = 2.0 * abs(math.sin(0.25 * s))
    east = 0.6 * max(0.0, math.sin(0.1 * (s - 20.0))) if s > 20.0 else 0.0
    return north, east, -1.0 - 0.3 * max(0.0, 1.0 - s / 60.0)  # down 0.3 m over a minute


def _force(k: int) -> float:
    """Touches: long presses, presses split by gaps shorter than CONTACT_GAP_S, bounces
    shorter than CONTACT_MIN_S."""
    phase = k % 700
    if phase < 150 or 170 <= phase < 260:  # a 20-sample gap (0.2 s): one merged segment
        return 1.5 + 0.3 * math.sin(0.1 * k)
    if 400 <= phase < 415:  # a 0.15 s bounce: no segment
        return 0.8
    return 0.05 if phase % 3 else 0.0


def _write(path: Path, steps: int, step_back_at: int | None = None) -> Path:
    rec = FlightRecorder(path)
    wps = (
        Waypoint(1, 1.0, 0.0, -1.3, 0.0, 0.0),  # on the first leg out
        Waypoint(2, 2.3, 0.0, -1.0, 0.0, 0.0),  # never within 0.1 m: its closest moves on
        Waypoint(3, 0.5, 0.0, -1.0, 0.0, 0.0),  # looked for after 2's closest approach
        Waypoint(4, 1.8, 0.55, -1.0, 0.0, 0.0),
    )
    rec.record("out", Waypoints(wps, 0).pack(), time_ns=T0_NS)
    for k in range(steps):
        t = T0_NS + k * PERIOD_NS
        tick = k * 100 if step_back_at is None or k < step_back_at else (k - 200) * 100
        x, y, z = _pos(k)
        rec.record("out", Pose(x, y, z, 0.0, 0.0, 0.01 * k, tick).pack(), time_ns=t + 4)
        rec.record("out", MState(0.12, 0, 0, 0, _force(k), 0, 0, tick).pack(), time_ns=t + 6)
        if k % 500 == 0:  # mission phases, the slide every other one
            phase = "slide" if (k // 500) % 2 else "approach"
            rec.log_event(t + 5, INFO, "phase", f"{phase} at {tick * 100_000} ns")
    rec.close()
    return path


@pytest.fixture(scope="module")
def long_flight(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return _write(tmp_path_factory.mktemp("stream") / "long.mcap", 6000)


@pytest.mark.parametrize("window_s", [*WINDOWS_S, 0.05, 1.3])
def test_waypoints_contacts_and_phases_across_windows(
    long_flight: Path, window_s: float, streamed_only: None
) -> None:
    expected = _whole(long_flight)
    # the flight exercises what the stream has to carry from window to window
    wps = expected.waypoints
    assert len(wps) == 4 and wps[0].reached_at_s is not None and wps[1].reached_at_s is None
    assert wps[2].closest_at_s is not None and wps[1].closest_at_s is not None
    assert wps[2].closest_at_s >= wps[1].closest_at_s
    assert len(expected.contact_segments) >= 8
    assert expected.slide_force is not None and expected.slide_force.samples > 0
    streamed, _ = compare_log(long_flight, window_s=window_s)
    assert _text(streamed) == _text(expected)


@pytest.mark.parametrize("window_s", [60.0, 0.37])
def test_figures_summed_in_many_blocks_stream_to_the_whole_array_report(
    long_flight: Path, window_s: float, streamed_only: None, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Blocks of 97 samples (6000 POSE, ~2000 touching, 12 segments): the stream and the
    whole arrays sum the same blocks, bit for bit, and stay within rounding of the report
    summed in one block (numpy's whole-array figures)."""
    one_block = _whole(long_flight)
    monkeypatch.setattr(block_stats, "BLOCK", 97)
    expected = _whole(long_flight)
    streamed, _ = compare_log(long_flight, window_s=window_s)
    assert _text(streamed) == _text(expected)
    assert _text(expected) != _text(one_block)  # the blocks change some last digits

    def close(a: Any, b: Any, at: str) -> None:
        if isinstance(a, dict):
            assert a.keys() == b.keys(), at
            for k in a:
                close(a[k], b[k], f"{at}.{k}")
        elif isinstance(a, list):
            assert len(a) == len(b), at
            for i, (x, y) in enumerate(zip(a, b, strict=True)):
                close(x, y, f"{at}[{i}]")
        elif isinstance(a, float):
            assert a == pytest.approx(b, rel=1e-12, abs=1e-15), at
        else:
            assert a == b, at

    close(expected.as_dict(), one_block.as_dict(), "report")


def test_a_clock_that_steps_back_is_compared_on_whole_arrays(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    path = _write(tmp_path / "reset.mcap", 1500, step_back_at=900)
    pose = load_flight(path, images=False).channel(PacketType.POSE)
    assert pose is not None and bool(np.any(np.diff(pose.sim_ns) <= 0))
    calls = []

    def whole(*args: Any) -> Any:
        calls.append(args)
        return compare_flight(*args)

    monkeypatch.setattr(compare_stream, "compare_flight", whole)
    streamed, _ = compare_log(path, window_s=0.37)
    assert len(calls) == 1  # the waypoint search in time order needs a clock that goes on
    assert _text(streamed) == _text(_whole(path))


@pytest.mark.parametrize("seed", range(40))
def test_the_waypoint_search_in_pieces_is_the_whole_flights(seed: int) -> None:
    """Random walks near random waypoints (some on the walk, reached; some beside it, their
    closest approach moving on), cut in random pieces: the running search gives what
    `approaches_in_order` gives over the whole."""
    rng = np.random.default_rng(seed)
    n = int(rng.integers(1, 800))
    t = T0_NS + np.cumsum(rng.integers(1, 3, n)) * PERIOD_NS
    pos = np.cumsum(rng.normal(0.0, 0.03, (n, 3)), axis=0)
    k = int(rng.integers(0, 7))
    on_walk = pos[rng.integers(0, n, k)] + rng.normal(0.0, 0.05, (k, 3))
    beside = rng.normal(0.0, 0.5, (int(rng.integers(0, 4)), 3))
    waypoints = rng.permutation(np.vstack([on_walk, beside]))
    radius = float(rng.choice([0.02, 0.1, 0.3]))
    expected = approaches_in_order(t, pos, waypoints, radius)
    search = WaypointsInOrder(waypoints, radius)
    cuts = np.sort(rng.integers(0, n + 1, int(rng.integers(0, 12))))
    for a, b in itertools.pairwise([0, *cuts.tolist(), n]):
        search.add(t[a:b], pos[a:b])
    assert search.approaches() == expected
