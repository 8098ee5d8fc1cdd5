"""The sender's clock of each channel: wire timestamps unwrapped and anchored.

Every sample carries two clocks: the MCAP log time (receive time) and the
packet's own Timestamp (ticks of 1e-4 s, wrapped at 16 or 32 bits), which in a
simulated flight is simulation time. This module is the one place that turns
the wrapped ticks of a whole channel into ns (`sim_clocks`); per-channel
alignment policies plug in here.
"""

from __future__ import annotations

from collections.abc import Hashable, Mapping
from typing import TypeVar

import numpy as np
import numpy.typing as npt

from airobots.codecs.timestamps import TICK_NS

IntArray = npt.NDArray[np.int64]
K = TypeVar("K", bound=Hashable)


def unwrap_ticks(ticks: npt.ArrayLike, bits: int) -> IntArray:
    """Wire timestamps (ticks of 1e-4 s, wrapped at `bits`) in arrival order -> ns, monotonic
    across wraps (a step back by more than half the range is a wrap)."""
    t = np.asarray(ticks, dtype=np.int64)
    if not t.size:
        return t
    span = 1 << bits
    steps = np.diff(t)
    wraps = np.concatenate([[0], np.cumsum(steps < -(span // 2))])
    return (t + wraps * span) * TICK_NS


def align_epoch(
    sim_ns: IntArray, time_ns: IntArray, ref_sim_ns: IntArray, ref_time_ns: IntArray, bits: int
) -> IntArray:
    """Shift a 16-bit series by whole wrap periods to sit next to the 32-bit reference clock
    (`ref_*`: the vehicle's POSE); other series are returned as they are."""
    if not len(ref_sim_ns) or not len(sim_ns) or bits != 16:
        return sim_ns
    period = (1 << 16) * TICK_NS
    offset = int(np.median(ref_sim_ns - ref_time_ns))  # sim clock minus log clock
    expected = int(time_ns[0]) + offset
    k = round((expected - int(sim_ns[0])) / period)
    return sim_ns + k * period


def sim_clocks(
    series: Mapping[K, tuple[IntArray, npt.ArrayLike, int]], reference: K | None
) -> dict[K, IntArray]:
    """Per channel key: (log times ns, wire ticks, timestamp bits) -> the sender's clock in ns,
    unwrapped, the 16-bit channels anchored to the `reference` channel (32-bit)."""
    unwrapped = {k: unwrap_ticks(ticks, bits) for k, (_, ticks, bits) in series.items()}
    if reference is None or reference not in series:
        return unwrapped
    ref_sim, ref_time = unwrapped[reference], series[reference][0]
    return {
        k: align_epoch(unwrapped[k], time_ns, ref_sim, ref_time, bits)
        for k, (time_ns, _, bits) in series.items()
    }


class TickClock:
    """`unwrap_ticks` batch by batch: the wraps carried from one batch to the next, so a
    flight of any length is unwrapped a chunk at a time (streaming readers)."""

    def __init__(self, bits: int) -> None:
        self._span = 1 << bits
        self._last: int | None = None
        self._wraps = 0

    def ns(self, ticks: npt.ArrayLike) -> IntArray:
        """The next batch of wire timestamps (arrival order) -> ns."""
        t = np.asarray(ticks, dtype=np.int64)
        if not t.size:
            return t
        head = t[:1] if self._last is None else np.asarray([self._last], dtype=np.int64)
        steps = np.diff(np.concatenate([head, t]))
        wraps = self._wraps + np.cumsum(steps < -(self._span // 2))
        self._wraps, self._last = int(wraps[-1]), int(t[-1])
        return (t + wraps * self._span) * TICK_NS
