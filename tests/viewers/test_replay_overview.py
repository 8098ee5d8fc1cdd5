"""Replay's first pass in bounded memory: POSE's clock kept where its offset changes
(`_PoseClock`) maps times as the whole POSE channel does, and the close-up's contact
samples (`_Look`) stay bounded on a long contact."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from airobots.codecs import PacketType, record_dtype
from airobots.log.flight import Channel, Flight
from airobots.log.timebase import TICK_NS, Anchor
from airobots.viewers import replay
from airobots.viewers.replay import _Clock, _Look, _PoseClock, _Unordered

PERIOD_TICKS = 100  # 10 ms


def _pose(log_ns: np.ndarray, ticks: np.ndarray, north_m: np.ndarray | None = None) -> Channel:
    records = np.zeros(len(log_ns), dtype=record_dtype(PacketType.POSE))
    records["timestamp"] = ticks
    if north_m is not None:
        records["x_m"] = north_m
    return Channel(PacketType.POSE, log_ns, ticks.astype(np.int64) * TICK_NS, records)


def _windows(ch: Channel, size: int) -> list[Channel]:
    return [
        Channel(
            ch.ptype, ch.time_ns[a : a + size], ch.sim_ns[a : a + size], ch.records[a : a + size]
        )
        for a in range(0, len(ch), size)
    ]


def _clock_of(ch: Channel, window: int) -> _PoseClock:
    clock = _PoseClock()
    for part in _windows(ch, window):
        clock.add(part)
    return clock


def _assert_same_lookups(whole: Channel, kept: Channel) -> None:
    a = _Clock(Anchor(whole.time_ns, whole.sim_ns), False)
    b = _Clock(Anchor(kept.time_ns, kept.sim_ns), False)
    lo, hi = int(whole.time_ns[0]) - 10**8, int(whole.time_ns[-1]) + 10**8
    probe = np.r_[np.linspace(lo, hi, 5003).astype(np.int64), whole.time_ns, whole.sim_ns]
    assert np.array_equal(a.sim_of(probe), b.sim_of(probe))
    assert np.array_equal(a.log_of(probe), b.log_of(probe))
    assert np.array_equal(a.inside(probe), b.inside(probe))
    # and as timebase.Anchor's own look-ups
    assert np.array_equal(a.log_of(probe), Anchor(whole.time_ns, whole.sim_ns).log_at(probe))
    assert np.array_equal(a.sim_of(probe), Anchor(whole.time_ns, whole.sim_ns).sim_at(probe))


def test_a_steady_clock_is_a_few_samples_and_maps_as_the_whole() -> None:
    n = 5000
    ticks = np.arange(n, dtype=np.int64) * PERIOD_TICKS
    log = 10**15 + ticks * TICK_NS + 200_000
    log[2000:] += 3_000_000  # the link's delay steps once
    whole = _pose(log, ticks)
    kept = _clock_of(whole, 700).channel()
    assert kept is not None
    assert len(kept) <= 4 + 2 * (n // 700 + 1)  # both sides of the step, each window's last
    _assert_same_lookups(whole, kept)


def test_a_jittery_clock_with_resent_samples_maps_as_the_whole() -> None:
    rng = np.random.default_rng(7)
    n = 3000
    ticks = np.arange(n, dtype=np.int64) * PERIOD_TICKS
    log = 10**15 + ticks * TICK_NS + rng.integers(0, 3, n) * 1_000_000  # runs of equal delays
    # a re-sent POSE: the same Timestamp again, received later
    ticks = np.insert(ticks, 1500, ticks[1499])
    log = np.insert(log, 1500, log[1499] + 500_000)
    log = np.maximum.accumulate(log)
    whole = _pose(log, ticks)
    kept = _clock_of(whole, 333).channel()
    assert kept is not None and len(kept) < len(whole)
    _assert_same_lookups(whole, kept)


def test_a_clock_that_steps_back_is_refused() -> None:
    ticks = np.r_[np.arange(100), np.arange(50)].astype(np.int64) * PERIOD_TICKS
    log = 10**15 + np.arange(150, dtype=np.int64) * 10_000_000
    with pytest.raises(_Unordered):
        _clock_of(_pose(log, ticks), 40)


def _contact_flight(north_m: np.ndarray) -> Flight:
    n = len(north_m)
    ticks = np.arange(n, dtype=np.int64) * PERIOD_TICKS
    log = ticks * TICK_NS + 200_000
    ms = np.zeros(n, dtype=record_dtype(PacketType.MSTATE))
    ms["fx_n"] = 2.0
    ms["timestamp"] = ticks
    channels = {
        (PacketType.POSE, "out"): _pose(log, ticks, north_m),
        (PacketType.MSTATE, "out"): Channel(PacketType.MSTATE, log, ticks * TICK_NS, ms),
    }
    return Flight(Path(), 0, int(log[-1]), channels, {}, [], [], {}, {})


def test_a_long_contact_keeps_an_even_subset(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(replay, "CONTACT_POSES_KEPT", 64)
    north = np.linspace(0.0, 1.0, 1001)
    look = _Look.of(_contact_flight(north))
    assert 32 <= look._n <= 64  # bounded, and not thinned past half
    kept = np.concatenate(look._kept)[:, 0]
    steps = np.diff(kept)
    assert np.allclose(steps, steps[0])  # every stride-th contact sample
    flight = _contact_flight(north)
    tip = look.tool_at_contact(flight.vehicle())
    monkeypatch.setattr(replay, "CONTACT_POSES_KEPT", 1 << 14)
    exact = _Look.of(flight)
    assert exact._n == len(north)  # under the bound: every contact sample, as before
    whole = exact.tool_at_contact(flight.vehicle())
    assert tip is not None and whole is not None
    assert abs(float(tip[0][0] - whole[0][0])) < 0.01 and np.array_equal(tip[1], whole[1])
