"""The one clock abstraction: integer nanoseconds, simulated or monotonic.

The simulator, the recorder and replay all read time through a `Clock`; wall
time only paces. `SimClock` is advanced explicitly (lockstep, tests, replay),
`MonotonicClock` follows `time.monotonic_ns` from a zero at creation.
"""

from __future__ import annotations

import time
from typing import Protocol

NS_PER_S = 1_000_000_000


class Clock(Protocol):
    def now_ns(self) -> int:
        """Current time in ns since the clock's epoch."""
        ...


class SimClock:
    """A clock that moves only when told to."""

    def __init__(self, start_ns: int = 0) -> None:
        self._now_ns = start_ns

    def now_ns(self) -> int:
        """Current simulated time in ns."""
        return self._now_ns

    def advance(self, dt_ns: int) -> int:
        """Move forward by `dt_ns` (>= 0) and return the new time in ns."""
        if dt_ns < 0:
            raise ValueError(f"a clock cannot go back: dt_ns={dt_ns}")
        self._now_ns += dt_ns
        return self._now_ns

    def reset(self, start_ns: int = 0) -> None:
        """Set the time back to `start_ns`."""
        self._now_ns = start_ns


class MonotonicClock:
    """Monotonic wall time in ns since creation (never jumps with NTP)."""

    def __init__(self) -> None:
        self._epoch_ns = time.monotonic_ns()

    def now_ns(self) -> int:
        """ns since this clock was created."""
        return time.monotonic_ns() - self._epoch_ns


def wall_time_ns() -> int:
    """UTC wall time in ns, for log_time stamps in recordings."""
    return time.time_ns()
