"""A rate counter (`airobots info`'s per-channel figures) holds a window of the flight: the
last RATE_WINDOW_S seconds' counts and the long intervals that may still be gaps, whatever
the flight's length, and gives the figures of the whole flight."""

from __future__ import annotations

import gc
import tracemalloc

import numpy as np
import pytest

from airobots.log import info


def _rate_counter_times(minutes: int, period_ns: int) -> np.ndarray:
    """A channel on the sender's clock with jitter (out of order at times), a 3 s silence
    in the second minute (the least window: 0) and a burst of 25 in the fifth (the
    greatest), both long folded by the end of a long flight."""
    rng = np.random.default_rng(3)
    t = np.arange(minutes * 60_000_000_000 // period_ns, dtype=np.int64) * period_ns
    t += rng.integers(-period_ns // 30, period_ns // 30, len(t))
    t = t[(t < 90_000_000_000) | (t >= 93_000_000_000)]
    burst = 300_500_000_000 + np.arange(25, dtype=np.int64) * 1_000_000
    return np.sort(np.concatenate([t, burst]))


def _windows(t: np.ndarray) -> tuple[float, float]:
    """(min, max) messages over the whole seconds from the first to the last, by bincount."""
    counts = np.bincount((t - t[0]) // 1_000_000_000)[: int((t[-1] - t[0]) / 1e9)]
    return float(counts.min()), float(counts.max())


# (period, growth allowed from 10 minutes to 2 hours): at 100 Hz no interval is long, and
# a counter that kept every second held 8 B a second more (57 kB); at 10 Hz every interval
# is longer than GAP_MIN_NS, and one that kept them held 16 B a message more (1.1 MB),
# where the pruned list holds up to LONG_MAX of them (64 kB) whatever the length
@pytest.mark.parametrize(("period_ns", "max_growth"), [(10_000_000, 8_000), (100_000_000, 160_000)])
def test_a_rate_counter_keeps_a_window_of_seconds(period_ns: int, max_growth: int) -> None:
    """A rate counter's min and max are over every whole second of the flight and its gaps
    over every interval, but it keeps only the last RATE_WINDOW_S seconds' counts and the
    intervals that may still be gaps: two hours hold what ten minutes do."""
    held = {}
    rate_hz = 1e9 / period_ns
    for minutes in (10, 120):
        t = _rate_counter_times(minutes, period_ns)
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
        silence = int(np.flatnonzero(np.diff(t) > 2_000_000_000)[0])
        assert gaps == [(t[silence] / 1e9, (t[silence + 1] - t[silence]) / 1e9)]
        assert (lo, hi) == _windows(np.sort(t))
        assert lo == 0.0 and hi >= rate_hz + 25  # the silence and the burst, early on
        assert mean == pytest.approx(rate_hz, rel=0.01)
    assert held[120] - held[10] < max_growth, held
