"""The one time base of a flight log: every sample on the simulation clock (ns).

A packet's Timestamp is its sender's clock in 1e-4 s ticks, wrapped at 2^16
(JOYSTICK, CINPUTS, OMEGA, MINPUTS: every 6.5536 s) or 2^32. Two steps put
each sample on the flight's clock:

1. Unwrap the ticks against the channel's own sequence (a step back by more
   than half the range is a wrap), so a continuous stream stays monotonic.
2. Anchor the result to POSE, the clock of the flight: the sim-minus-log
   offset of the latest POSE at each sample's log (receive) time says where
   the sample should sit; the channel is shifted by the whole number of wrap
   periods that puts it there, separately for each stretch between gaps in
   which a whole wrap could hide. The offset is taken at that moment, not as
   one median over the flight, because it drifts whenever the simulator does
   not run at real time (lockstep at any speed, pauses, imports).

A channel whose clock is not the flight's (a joypad stamping its own
monotonic clock) stays more than `FOREIGN_CLOCK_NS` off its anchor after the
shift; its samples are placed at their receive time mapped through POSE.
Samples with no Timestamp (events) take the same mapping, clipped to the
span of the POSE samples. Camera frames take their IMAGE Timestamp, unwrapped
per camera (`ImageClock`), with the POSE mapping only where a log lacks the
IMAGE fragments.

A sender's clock that steps back by more than RESTART_BACK_NS (restarted, set back) is
left as it is here (a replay's `sim_time` lays its segments over each other);
`segment_starts` finds the segments and `segments_span_ns` adds their spans up, for the
durations `info` and `compare` report.
"""

from __future__ import annotations

import itertools
import struct
from collections.abc import Callable, Hashable, Mapping
from dataclasses import dataclass
from typing import Generic, TypeVar

import numpy as np
import numpy.typing as npt

from airobots.codecs.timestamps import TICK_NS, TimestampUnwrapper
from airobots.log.resent import fresh_mask

IntArray = npt.NDArray[np.int64]
K = TypeVar("K", bound=Hashable)
FOREIGN_CLOCK_NS = 1_000_000_000  # a channel further than 1 s from POSE runs its own clock
# a sender's clock that steps back further than this (arrival order) restarted or was set
# back (a simulator restarted under one recording, a clock stepped back): a new segment of
# the flight, not an overlap; a re-ordered datagram or a jitter of milliseconds is not one
RESTART_BACK_NS = 1_000_000_000
IMAGE_TYPE = 606  # PROTOCOL.md: IMAGE fragments
_IMAGE_HEADER = 44  # Length .. Timestamp, the bytes read from a fragment
_IMAGE_WORDS = struct.Struct("<11I")  # one C call a fragment (numpy took ~5 us)


def wrap_period_ns(bits: int) -> int:
    """How long a `bits`-wide Timestamp takes to wrap, in ns (6.5536 s for 16 bits)."""
    return (1 << bits) * TICK_NS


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


def segment_starts(sim_ns: npt.ArrayLike) -> IntArray:
    """Indices (arrival order) where a sender's clock steps back by more than
    RESTART_BACK_NS: each starts a new segment of the flight (empty: one segment)."""
    t = np.asarray(sim_ns, dtype=np.int64)
    return np.flatnonzero(np.diff(t) < -RESTART_BACK_NS) + 1


def segments_span_ns(sim_ns: npt.ArrayLike) -> int:
    """The flight's duration on a sender's clock (ns, arrival order): the sum of each
    segment's span (`segment_starts`), so a clock that restarts adds its runs up rather
    than laying them on top of each other; a clock without restarts: last minus first."""
    t = np.asarray(sim_ns, dtype=np.int64)
    if not len(t):
        return 0
    edges = [0, *segment_starts(t).tolist(), len(t)]
    return sum(int(t[b - 1]) - int(t[a]) for a, b in itertools.pairwise(edges))


def clock_restarts(log_ns: npt.ArrayLike, sim_ns: npt.ArrayLike) -> list[tuple[int, int]]:
    """(log time ns of a segment's first sample, how far the clock stepped back there, ns,
    < 0) at each of `segment_starts`, for samples in arrival order."""
    log = np.asarray(log_ns, dtype=np.int64)
    sim = np.asarray(sim_ns, dtype=np.int64)
    return [(int(log[k]), int(sim[k] - sim[k - 1])) for k in segment_starts(sim).tolist()]


@dataclass(frozen=True)
class Anchor:
    """The flight's clock: the POSE samples' log (receive) and sim times, ns, log order."""

    log_ns: IntArray
    sim_ns: IntArray

    def __post_init__(self) -> None:
        if len(self.log_ns) != len(self.sim_ns) or not len(self.log_ns):
            raise ValueError("an anchor needs as many sim as log times, and at least one")

    @property
    def start_ns(self) -> int:
        """The first POSE sim time (ns): where the flight starts."""
        return int(self.sim_ns.min())

    @property
    def end_ns(self) -> int:
        """The last POSE sim time (ns): where the flight ends."""
        return int(self.sim_ns.max())

    def offset_at(self, log_ns: npt.ArrayLike) -> IntArray:
        """Sim minus log time (ns) of the latest POSE received at or before each log time
        (the first POSE's for earlier times)."""
        t = np.asarray(log_ns, dtype=np.int64)
        k = np.clip(np.searchsorted(self.log_ns, t, side="right") - 1, 0, len(self.log_ns) - 1)
        return (self.sim_ns - self.log_ns)[k]

    def sim_at(self, log_ns: npt.ArrayLike, clip: bool = True) -> IntArray:
        """Sim time (ns) of samples received at `log_ns`, through the POSE offset of that
        moment; `clip` keeps them inside the span of the POSE samples."""
        t = np.asarray(log_ns, dtype=np.int64)
        sim = t + self.offset_at(t)
        return np.clip(sim, self.start_ns, self.end_ns) if clip else sim

    def log_at(self, sim_ns: npt.ArrayLike) -> IntArray:
        """Log time (ns) at sim times: the inverse of `sim_at`, through the offset of the
        latest POSE at or before each sim time."""
        t = np.asarray(sim_ns, dtype=np.int64)
        order = np.argsort(self.sim_ns, kind="stable")
        sims = self.sim_ns[order]
        k = np.clip(np.searchsorted(sims, t, side="right") - 1, 0, len(sims) - 1)
        return t - (self.sim_ns - self.log_ns)[order][k]


def anchor_of(log_ns: npt.ArrayLike, sim_ns: npt.ArrayLike) -> Anchor | None:
    """The anchor of a POSE channel's times (ns), None when it has no samples."""
    log = np.asarray(log_ns, dtype=np.int64)
    sim = np.asarray(sim_ns, dtype=np.int64)
    return Anchor(log, sim) if len(log) else None


def channel_sim_ns(
    ticks: npt.ArrayLike, bits: int, log_ns: npt.ArrayLike, anchor: Anchor | None
) -> IntArray:
    """Sim times (ns) of one channel's samples: wire `ticks` (arrival order) unwrapped
    against the channel's own sequence, then shifted by whole wrap periods onto `anchor`
    stretch by stretch; a channel on a clock of its own gets its receive times mapped
    through `anchor`. Without an anchor the unwrapped ticks are returned."""
    own = unwrap_ticks(ticks, bits)
    if anchor is None or not len(own):
        return own
    log = np.asarray(log_ns, dtype=np.int64)
    expected = anchor.sim_at(log, clip=False)
    period = wrap_period_ns(bits)
    # a gap of half a period or more (on either clock) may hide a wrap: a new stretch
    gaps = (np.abs(np.diff(expected)) >= period // 2) | (np.abs(np.diff(own)) >= period // 2)
    starts = np.concatenate([[0], np.flatnonzero(gaps) + 1, [len(own)]])
    out = own.copy()
    for a, b in itertools.pairwise(int(s) for s in starts):
        k = np.round(np.median((expected[a:b] - own[a:b]) / period))
        out[a:b] = own[a:b] + int(k) * period
    if np.median(np.abs(expected - out)) > FOREIGN_CLOCK_NS:
        return anchor.sim_at(log)
    return out


def sim_clocks(
    series: Mapping[K, tuple[IntArray, npt.ArrayLike, int]], reference: K | None
) -> dict[K, IntArray]:
    """Per channel key: (log times ns, wire ticks, timestamp bits) -> sim times (ns): the
    `reference` channel (POSE) unwrapped, every other one by `channel_sim_ns` against it."""
    if reference is None or reference not in series:
        return {k: unwrap_ticks(ticks, bits) for k, (_, ticks, bits) in series.items()}
    ref_log, ref_ticks, ref_bits = series[reference]
    ref_sim = unwrap_ticks(ref_ticks, ref_bits)
    anchor = anchor_of(ref_log, ref_sim)
    return {
        k: ref_sim if k == reference else channel_sim_ns(ticks, bits, log, anchor)
        for k, (log, ticks, bits) in series.items()
    }


def image_header(datagram: bytes | memoryview) -> tuple[int, int, int] | None:
    """(camera, frame seq, timestamp ticks) of an IMAGE fragment's header, None when the
    bytes are no IMAGE fragment (a frame that assembled has only whole fragments)."""
    if len(datagram) < _IMAGE_HEADER:
        return None
    head = _IMAGE_WORDS.unpack_from(datagram)
    if head[0] != len(datagram) or head[1] != IMAGE_TYPE:
        return None
    return head[2], head[3], head[10]


class ImageClock:
    """Sim times of camera frames as a log is read in order: each frame at the IMAGE
    Timestamp of the fragment that completed it (unwrapped per camera), else at its log
    time plus the offset of the latest POSE."""

    def __init__(self, name_of: Callable[[int], str] = str) -> None:
        self._name_of = name_of  # an IMAGE Camera id -> the name frames are asked by
        self._pose = TimestampUnwrapper(32)
        self._pose_offset_ns: int | None = None
        self._cameras: dict[str, TimestampUnwrapper] = {}
        self._latest: dict[tuple[str, int], int] = {}  # (camera, log time) -> sim ns

    def pose(self, log_ns: int, ticks: int) -> None:
        """A POSE received at `log_ns` with Timestamp `ticks`."""
        self._pose_offset_ns = self._pose.unwrap_ns(ticks) - log_ns

    def fragment(self, log_ns: int, datagram: bytes | memoryview) -> None:
        """An IMAGE fragment received at `log_ns` (the recorder writes an assembled frame at
        the log time of the fragment that completed it)."""
        head = image_header(datagram)
        if head is None:
            return
        camera = self._name_of(head[0])
        ticks = head[2]
        unwrap = self._cameras.setdefault(camera, TimestampUnwrapper(32))
        if len(self._latest) > 4096:  # frames are matched within a chunk or two
            self._latest.clear()
        self._latest[(camera, log_ns)] = unwrap.unwrap_ns(ticks)

    def sim_of(self, camera: str, log_ns: int) -> int:
        """Sim time (ns) of camera `camera`'s frame written at `log_ns`."""
        stamped = self._latest.get((camera, log_ns))
        if stamped is not None:
            return stamped
        return log_ns + (self._pose_offset_ns or 0)


class PoseAnchoredClock(Generic[K]):
    """The one time base read in a single pass, arrival order, O(1) memory (check's
    re-flight pairing): each channel unwrapped against its own sequence, then moved by
    whole wrap periods onto POSE's clock at that moment (the latest POSE's sim time plus
    the log time since), so a 16-bit channel first heard late, or silent past a wrap,
    lands on its step. `sim_clocks` is the whole-series form (medians over stretches)."""

    def __init__(self, bits: Mapping[K, int], pose: K) -> None:
        self._unwrap = {k: TimestampUnwrapper(b) for k, b in bits.items()}
        self._period = {k: wrap_period_ns(b) for k, b in bits.items()}
        self._pose_key = pose
        self._pose: tuple[int, int] | None = None  # the latest POSE: (sim ns, log ns)

    def sim_ns(self, key: K, ticks: int, log_ns: int) -> int:
        """The next packet of channel `key`: wire `ticks`, received at `log_ns`."""
        own = self._unwrap[key].unwrap_ticks(ticks) * TICK_NS
        if key == self._pose_key:
            self._pose = (own, log_ns)
            return own
        if self._pose is None:
            return own
        expected = self._pose[0] + (log_ns - self._pose[1])
        period = self._period[key]
        return own + round((expected - own) / period) * period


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


def wire_ticks(data: bytes | memoryview, ptype: int, bits: int) -> int | None:
    """A valid datagram's Timestamp (ticks): the field before the CRC (an IMAGE fragment's
    header field); None when the bytes are too short to hold one."""
    if ptype == IMAGE_TYPE:
        head = image_header(data)
        return None if head is None else head[2]
    width = bits // 8
    if len(data) < 2 * width + 4:
        return None
    end = len(data) - width
    return int.from_bytes(bytes(data[end - width : end]), "little")


class DatagramClock:
    """The sim time of every datagram of a log, read in arrival order, by the one time base
    (`sim_clocks`: each channel unwrapped and anchored to POSE). Built from a first pass
    over the same datagrams (`add`), then asked in the same order (`sim_ns`).

    A datagram without a Timestamp to trust (rejected: bad CRC, wrong length, ...) is placed
    as `info` places it: at its receive time plus the sim minus log offset of its channel's
    accepted datagrams (re-sent ones aside), interpolated between the ones before and after
    it (the first's or the last's beyond them), so an arrival stall around it makes no sim
    gap; a channel with none through POSE; a log without POSE: no sim time (None)."""

    POSE_KEY = ("POSE", "out")

    def __init__(self, widths: Mapping[str, tuple[int, int]]) -> None:
        self._widths = widths  # type name -> (type id, timestamp bits)
        self._log: dict[tuple[str, str], list[int]] = {}
        self._ticks: dict[tuple[str, str], list[int]] = {}
        self._sim: dict[tuple[str, str], IntArray] = {}
        self._next: dict[tuple[str, str], int] = {}
        # per channel, its fresh accepted datagrams' log times (sorted) and sim - log offsets
        self._offsets: dict[tuple[str, str], tuple[IntArray, IntArray]] = {}
        self._anchor: Anchor | None = None

    def _ticks_of(self, packet_type: str, data: bytes, valid: bool) -> int | None:
        facts = self._widths.get(packet_type)
        return None if facts is None or not valid else wire_ticks(data, *facts)

    def add(self, log_ns: int, direction: str, packet_type: str, data: bytes, valid: bool) -> None:
        """First pass: one datagram."""
        ticks = self._ticks_of(packet_type, data, valid)
        if ticks is None:
            return
        key = (packet_type, direction)
        self._log.setdefault(key, []).append(log_ns)
        self._ticks.setdefault(key, []).append(ticks)

    def finish(self) -> None:
        """Between the passes: every channel on the flight's clock."""
        series = {
            k: (np.asarray(t, np.int64), np.asarray(self._ticks[k], np.int64), self._bits(k))
            for k, t in self._log.items()
        }
        ref = self.POSE_KEY if self.POSE_KEY in series else None
        self._sim = sim_clocks(series, ref)
        if ref is not None:
            self._anchor = anchor_of(series[ref][0], self._sim[ref])
        for k, (log, _, _) in series.items():
            sim = self._sim[k]
            fresh = fresh_mask(sim)
            order = np.argsort(log[fresh], kind="stable")
            self._offsets[k] = (log[fresh][order], (sim - log)[fresh][order])
        self._log, self._ticks = {}, {}
        self._next = dict.fromkeys(self._sim, 0)

    def _bits(self, key: tuple[str, str]) -> int:
        return self._widths[key[0]][1]

    def sim_ns(
        self, log_ns: int, direction: str, packet_type: str, data: bytes, valid: bool
    ) -> int | None:
        """Second pass: the sim time (ns) of the next datagram, in the first pass's order; one
        without a Timestamp (rejected) by its channel's accepted neighbours, else (none, or
        of no known type) at its receive time through POSE; None without either."""
        key = (packet_type, direction)
        if self._ticks_of(packet_type, data, valid) is not None and key in self._sim:
            k = self._next[key]
            self._next[key] = k + 1
            return int(self._sim[key][k])
        own = self._offsets.get(key)
        if own is not None and len(own[0]):
            return log_ns + _offset_between(own[0], own[1], log_ns)
        if self._anchor is None:
            return None
        return int(self._anchor.sim_at(np.asarray([log_ns]))[0])


def _offset_between(log_ns: IntArray, offset_ns: IntArray, at_ns: int) -> int:
    """The offset (ns) at `at_ns`, linear between the samples (`log_ns` sorted) about it, the
    first's or the last's beyond them; in integers (offsets of epoch log times are ~1e18)."""
    k = int(np.searchsorted(log_ns, at_ns, side="right"))
    if k == 0:
        return int(offset_ns[0])
    if k == len(log_ns):
        return int(offset_ns[-1])
    t0, t1 = int(log_ns[k - 1]), int(log_ns[k])
    o0, o1 = int(offset_ns[k - 1]), int(offset_ns[k])
    return o0 + round((o1 - o0) * (at_ns - t0) / (t1 - t0)) if t1 > t0 else o1
