"""Wire timestamps: ticks of 1e-4 s that wrap at the packet's width."""

from __future__ import annotations

TICK_NS = 100_000  # one wire tick is 1e-4 s
PERIOD_NS = 10_000_000  # PROTOCOL.md: control and telemetry at 100 Hz


def ticks_from_ns(time_ns: int, bits: int = 32) -> int:
    """Wire timestamp (wrapped to `bits`) for a time in ns."""
    return (time_ns // TICK_NS) % (1 << bits)


class TimestampUnwrapper:
    """Turns a stream of wrapped tick counts back into monotonic ns.

    A jump back by more than half the range is a wrap; a smaller step back is
    a reordered datagram and is unwrapped against the current epoch without
    moving it.
    """

    def __init__(self, bits: int) -> None:
        if bits not in (16, 32):
            raise ValueError(f"timestamps are 16 or 32 bits wide, got {bits}")
        self._range = 1 << bits
        self._half = self._range // 2
        self._wraps = 0
        self._last: int | None = None

    def unwrap_ticks(self, ticks: int) -> int:
        """Unwrapped tick count."""
        if self._last is None:
            self._last = ticks
            return ticks
        delta = ticks - self._last
        if delta < -self._half:
            self._wraps += 1
            self._last = ticks
        elif delta > self._half:
            # an old datagram from before the last wrap
            return (self._wraps - 1) * self._range + ticks
        elif delta > 0:
            self._last = ticks
        return self._wraps * self._range + ticks

    def unwrap_ns(self, ticks: int) -> int:
        """Unwrapped time in ns."""
        return self.unwrap_ticks(ticks) * TICK_NS
