"""A rate counter (`airobots info`'s per-channel figures) holds a window of the flight: the
last RATE_WINDOW_S seconds' counts and the long intervals that may still be gaps, whatever
the flight's length, and gives the figures of the whole flight."""

from __future__ import annotations

import gc
import tracemalloc

import numpy as np
import pytest

from airobots.log import info


def _rate_counter_times(minutes: int) -> np.ndarray:
    """10 Hz on the sender's clock with millisecond jitter (out of order at times), a 3 s
    silence in the second minute (the least window: 0) and a burst in the fifth (the
    greatest), both long folded by the end of a long flight."""
    rng = np.random.default_rng(3)
    t = np.arange(minutes * 600, dtype=np.int64) * 100_000_000
    t += rng.integers(-3_000_000, 3_000_000, len(t))
    t = t[(t < 90_000_000_000) | (t >= 93_000_000_000)]
    burst = 300_500_000_000 + np.arange(25, dtype=np.int64) * 10_000_000
    return np.sort(np.concatenate([t, burst]))


def _windows(t: np.ndarray) -> tuple[float, float]:
    """(min, max) messages over the whole seconds from the first to the last, by bincount."""
    counts = np.bincount((t - t[0]) // 1_000_000_000)[: int((t[-1] - t[0]) / 1e9)]
    return float(counts.min()), float(counts.max())


def test_a_rate_counter_keeps_a_window_of_seconds() -> None:
    """A rate counter's min and max are over every whole second of the flight and its gaps
    over every interval, but it keeps only the last RATE_WINDOW_S seconds' counts and the
    intervals that may still be gaps: two hours hold what ten minutes do (every second kept
    was 8 B, and every interval of a 10 Hz channel, all longer than GAP_MIN_NS, 16 B)."""
    held = {}
    for minutes in (10, 120):
        t = _rate_counter_times(minutes)
        t[1000], t[1001] = t[1001], t[1000] + 1  # one message behind the one before
        gc.collect()
        tracemalloc.start()
        try:
            base = tracemalloc.get_traced_memory()[0]
            counter = info.RateCounter()
            for piece in np.array_split(t, len(t) // 50):
                counter.add(piece)
            lo, mean, hi = counter.rates()
            gaps = counter.gaps(0)
            held[minutes] = tracemalloc.get_traced_memory()[0] - base
        finally:
            tracemalloc.stop()
        silence = int(np.flatnonzero(np.diff(t) > 3_000_000_000)[0])
        assert gaps == [(t[silence] / 1e9, (t[silence + 1] - t[silence]) / 1e9)]
        assert (lo, hi) == _windows(np.sort(t))
        assert lo == 0.0 and hi >= 35.0  # the silence and the burst, early in the flight
        assert mean == pytest.approx(10.0, rel=0.01)
    # a counter that kept every second held 8 B a second more (52 kB here), one that kept
    # every long interval 16 B a message (1 MB)
    assert held[120] - held[10] < 8_000, held
