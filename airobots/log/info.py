"""`airobots info`: what a flight log holds, computed from its messages, in one streaming pass.

Rates, gaps, rejections and incomplete frames are recomputed from the
records rather than trusted from a summary the recorder wrote at the end, so
a recovered log reports the same way as a cleanly closed one.

Two clocks (see `airobots.log.flight`): log time, when each datagram was
received, and sim time, the sender's own Timestamp (simulation time in a
simulated flight). A lockstep flight runs many times faster than real time and
an imported one was written long after it flew, so rates, gaps and the flight's
duration are given in sim time wherever the log has it (a channel's own
Timestamps, a decoded topic its datagram's, else the latest POSE's sim minus
log offset), with the log-time rate beside; every figure names its clock. The
log-time duration is the datagrams' span (what the recorder reports).

Memory is bounded whatever the flight's length: a chunk at a time, per channel
the counts of its last RATE_WINDOW_S seconds (the seconds before them folded
into their least and greatest), a histogram of intervals and the intervals
longer than GAP_MIN_NS.
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import numpy.typing as npt

from airobots.codecs import (
    Batch,
    FrameAssembler,
    ImageFragment,
    PacketType,
    Waypoints,
    decode,
    decode_batch,
)
from airobots.codecs.facts import PACKET_FACTS
from airobots.errors import PacketError
from airobots.log import layout, schemas
from airobots.log.raw_datagrams import PARSES_PER_MESSAGE
from airobots.log.reader import FlightLog
from airobots.log.resent import fresh_mask
from airobots.log.timebase import RESTART_BACK_NS, TickClock

GAP_FACTOR = 5.0  # an interval this many times the median period is a gap
GAP_MIN_NS = 50_000_000  # and at least this long
SIM, LOG = "sim", "log"
_BINS_PER_OCTAVE = 256  # interval histogram: the median within 0.3 %
_OCTAVES = 48  # 1 ns .. 3 days
PENDING_INTERVALS = 16384  # intervals histogrammed at once: few numpy calls, bounded memory
PENDING_BATCHES = 64
# rejected datagrams after a topic's last accepted one, waiting for the next accepted one
# (their sim time is interpolated between the two); past this many (a sender rejected for
# minutes) they take the last offset, as at the end of the log: bounded memory
AWAITING_MAX = 16384
# seconds whose message counts a rate counter keeps; older ones are folded into the min
# and max (a sender's clock jitters by milliseconds: a message this far behind its
# channel's newest counts in the mean but in no 1 s window; a clock set back by more than
# RESTART_BACK_NS is joined on, below). Every
# second of the flight kept cost 8 B a counter: 1.3 MB of a 30-minute flight's info
RATE_WINDOW_S = 64
# long intervals (> GAP_MIN_NS) a rate counter holds before it drops those under half the
# gap limit of the median so far: a 10 Hz channel's every interval is one (16 B a message:
# ~3 MB an hour of a stereo flight's). A gap is then missed only where the median later
# falls to under half of what it was (a channel that speeds up five-fold for the rest of
# the flight), where the intervals before would all be gaps
LONG_MAX = 4096
# sent in bursts: a frame's IMAGE fragments back to back, at the camera's rate, so their
# intervals (within a burst, between bursts) have no period; the decoded /airobots/IMAGE
# has no gaps either (no entry in _DERIVED)
BURSTY = frozenset({PacketType.IMAGE})
IntArray = npt.NDArray[np.int64]
BoolArray = npt.NDArray[np.bool_]


@dataclass(frozen=True)
class ChannelStats:
    """Counts and rates of one channel. Rates in Hz over 1 s windows of `clock`."""

    topic: str
    schema: str
    count: int
    rate_min_hz: float
    rate_mean_hz: float
    rate_max_hz: float
    # (start s from log start in log time, length s in `clock`); None: not computed (a
    # topic of no packet type: UNKNOWN datagrams, events)
    gaps: list[tuple[float, float]] | None
    clock: str = LOG  # 'sim' (the sender's clock) or 'log' (receive time)
    rate_log_hz: float = 0.0  # mean rate in log time
    repeated: int = 0  # packets with the Timestamp of the one before (re-sent), not in rates


@dataclass
class LogInfo:
    """Everything `airobots info` prints."""

    path: str
    duration_s: float  # log time: the first datagram to the last
    start_ns: int
    end_ns: int
    messages: int
    datagrams: int
    channels: list[ChannelStats] = field(default_factory=list)
    rejections: dict[str, int] = field(default_factory=dict)
    frames_complete: int = 0
    frames_incomplete: int = 0
    metadata: dict[str, dict[str, str]] = field(default_factory=dict)
    attachments: dict[str, int] = field(default_factory=dict)  # name -> bytes
    sim_duration_s: float | None = None  # first to last POSE, sim time; None without POSE
    files: list[str] = field(default_factory=list)  # the pieces of a split flight
    # where the POSE clock stepped back (a simulator restarted under one recording, a
    # clock set back): (start s from log start in log time, step s in sim time, < 0); the
    # sim duration and every rate add the segments up
    sim_restarts: list[tuple[float, float]] = field(default_factory=list)

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready form (`sim_restarts` only where the clock restarted: a log without
        restarts prints as it did)."""
        out = self._as_dict()
        if self.sim_restarts:
            out["sim_restarts"] = [
                {"start_s": s, "start_clock": LOG, "step_s": d, "step_clock": SIM}
                for s, d in self.sim_restarts
            ]
            out["sim_segments"] = len(self.sim_restarts) + 1
        return out

    def _as_dict(self) -> dict[str, Any]:
        return {
            "path": self.path,
            "files": list(self.files),
            "duration_s": self.duration_s,
            "duration_clock": LOG,  # MCAP log time: when each datagram was received
            "sim_duration_s": self.sim_duration_s,
            "sim_duration_clock": SIM,  # the POSE Timestamps: simulation time
            "start_ns": self.start_ns,
            "end_ns": self.end_ns,
            "messages": self.messages,
            "datagrams": self.datagrams,
            "channels": [
                {
                    "topic": c.topic,
                    "schema": c.schema,
                    "count": c.count,
                    "clock": c.clock,
                    "rate_hz": {"min": c.rate_min_hz, "mean": c.rate_mean_hz, "max": c.rate_max_hz},
                    "rate_log_hz": c.rate_log_hz,
                    "repeated": c.repeated,
                    "gaps": None
                    if c.gaps is None
                    else [
                        {"start_s": s, "start_clock": LOG, "length_s": d, "length_clock": c.clock}
                        for s, d in c.gaps
                    ],
                }
                for c in self.channels
            ],
            "rejections": dict(self.rejections),
            "frames": {"complete": self.frames_complete, "incomplete": self.frames_incomplete},
            "metadata": self.metadata,
            "attachments": dict(self.attachments),
        }


class RateCounter:
    """One channel's times on one clock, fed batch by batch (ns, in order): the count, the
    messages in each whole second from the first, the interval histogram, long intervals.

    A batch is queued and the queue counted in one numpy pass (the figures of batches
    counted one by one: `add` over the whole is `add` over its parts), so a stereo
    flight's chunks of ten messages a channel cost a list append each, not a dozen numpy
    calls; `count`, `first` and `last` are kept at once."""

    def __init__(self, gaps: bool = True) -> None:
        self._keep_long = gaps  # False: gaps() is never asked (bursts, untyped datagrams)
        self.count = 0
        self.first: int | None = None
        self.last: int | None = None  # on the joined clock (below), once counted
        # a clock that steps back (a sender restarted, `timebase.RESTART_BACK_NS`) is
        # joined: each segment goes on one median interval after the last, so rates and
        # spans add the segments up instead of counting them on top of each other
        self.raw_last: int | None = None  # the last time as given
        self._shift = 0  # added to the times of the current segment
        self._joined_ns = 0  # the intervals laid between segments (not in the span)
        self.restarts: list[tuple[int, int]] = []  # (log ns of a segment's first, step ns)
        self._per_second = np.zeros(0, np.int64)  # seconds _base.. from the first, counts
        self._base = 0
        self._folded: tuple[int, int] | None = None  # (min, max) count of seconds < _base
        self._hist = np.zeros(_BINS_PER_OCTAVE * _OCTAVES + 1, np.int64)
        self._long_at: list[IntArray] = []  # log time of the message before a long interval
        self._long_ns: list[IntArray] = []
        self._long_n = 0
        self._long_max = LONG_MAX
        self._counted_last: int | None = None  # the last time counted (queue aside)
        self._counted_raw: int | None = None  # and as it was given
        self._prev_log = 0  # log time of the last message, for a long interval at a batch edge
        self._pending_dt: list[IntArray] = []
        self._pending_n = 0
        self._queued: list[tuple[IntArray, IntArray]] = []  # (times, log times) not counted
        self._queued_n = 0

    def _histogram(self) -> None:
        if not self._pending_dt:
            return
        dt = np.concatenate(self._pending_dt)
        self._pending_dt, self._pending_n = [], 0
        bins = np.zeros(len(dt), np.int64)
        pos = dt > 0
        bins[pos] = 1 + np.minimum(
            (np.log2(dt[pos]) * _BINS_PER_OCTAVE).astype(np.int64), len(self._hist) - 2
        )
        self._hist += np.bincount(bins, minlength=len(self._hist))

    def add(self, t: IntArray, log_ns: IntArray | None = None) -> None:
        """A batch of times (ns) and, for gaps, the same messages' log times."""
        if not len(t):
            return
        if self.first is None:
            self.first = int(t[0])
        self.raw_last = int(t[-1])
        self._queued.append((t, log_ns if log_ns is not None else t))
        self._queued_n += len(t)
        self.count += len(t)
        # a bound on what waits: a 100 Hz channel brings ~50 times a chunk, so a count of
        # 65,536 alone held 11 minutes of small arrays
        if self._queued_n >= PENDING_INTERVALS or len(self._queued) >= PENDING_BATCHES:
            self._count_queued()

    def _joined(self, t: IntArray, at: IntArray) -> IntArray:
        """Queued times (as given) on the joined clock: a new segment wherever they step
        back by more than RESTART_BACK_NS, laid one median interval after the one before,
        each restart noted (a few numpy calls for many batches: the queue at once)."""
        raw_prev = self._counted_raw
        self._counted_raw = int(t[-1])
        raw_dt = np.diff(t, prepend=t[:1] if raw_prev is None else raw_prev)
        back = np.flatnonzero(raw_dt < -RESTART_BACK_NS)
        if not len(back):
            return t + self._shift if self._shift else t
        # the queue's own intervals are exact (the histogram's median is a bin's centre)
        forward = raw_dt[raw_dt > 0]
        step = int(np.median(forward)) if len(forward) else round(self.median_interval_ns())
        out = t + self._shift
        for k in back.tolist():
            before = int(out[k - 1]) if k > 0 else self._counted_last
            assert before is not None
            self._shift = before + step - int(t[k])
            out[k:] = t[k:] + self._shift
            self._joined_ns += step
            self.restarts.append((int(at[k]), int(raw_dt[k])))
        return out

    def span_ns(self) -> int:
        """First to last time (ns), each segment's span added up (restarts joined)."""
        self._count_queued()
        if self.first is None or self.last is None:
            return 0
        return self.last - self.first - self._joined_ns

    def _count_queued(self) -> None:
        """Count the queued batches as one (their times and log times concatenated)."""
        if not self._queued:
            return
        if len(self._queued) == 1:
            t, at = self._queued[0]
        else:
            t = np.concatenate([q[0] for q in self._queued])
            at = np.concatenate([q[1] for q in self._queued])
        self._queued, self._queued_n = [], 0
        assert self.first is not None
        t = self._joined(t, at)
        sec = np.maximum((t - self.first) // 1_000_000_000, 0) - self._base
        counts = np.bincount(sec[sec >= 0])  # a second folded already: no window
        if len(counts) > len(self._per_second):
            self._per_second = np.concatenate(
                [self._per_second, np.zeros(len(counts) - len(self._per_second), np.int64)]
            )
        self._per_second[: len(counts)] += counts
        self._fold(len(self._per_second) - RATE_WINDOW_S)
        last = self._counted_last
        prev = t[:1] if last is None else np.asarray([last], np.int64)
        dt = np.diff(np.concatenate([prev, t]))[0 if last is not None else 1 :]
        dt = np.maximum(dt, 0)
        self._pending_dt.append(dt)  # histogrammed many batches at once (few numpy calls)
        self._pending_n += len(dt)
        if self._pending_n >= PENDING_INTERVALS or len(self._pending_dt) >= PENDING_BATCHES:
            self._histogram()
        long = np.flatnonzero(dt > GAP_MIN_NS) if self._keep_long else dt[:0]
        if len(long):
            offset = 0 if last is not None else 1  # dt[i] ends at message i (+1)
            before = long + offset - 1
            self._long_at.append(
                np.where(before >= 0, at[np.maximum(before, 0)], self._prev_log).astype(np.int64)
            )
            self._long_ns.append(dt[long])
            self._long_n += len(long)
            if self._long_n > self._long_max:
                self._prune_long()
        self._counted_last = self.last = int(t[-1])
        self._prev_log = int(at[-1])

    def _fold(self, n: int) -> None:
        """The oldest `n` seconds' counts into the folded min and max."""
        if n <= 0:
            return
        done = self._per_second[:n]
        lo, hi = int(done.min()), int(done.max())
        if self._folded is not None:
            lo, hi = min(lo, self._folded[0]), max(hi, self._folded[1])
        self._folded = lo, hi
        self._per_second = self._per_second[n:].copy()
        self._base += n

    def rates(self) -> tuple[float, float, float]:
        """(min, mean, max) rate in Hz: mean over the span, min and max over the whole
        1 s windows between the first message and the last."""
        self._count_queued()
        if self.count < 2 or self.first is None or self.last is None:
            return 0.0, 0.0, 0.0
        span = (self.last - self.first) / 1e9
        mean = (self.count - 1) / span if span > 0 else 0.0
        whole = int(span)
        if whole < 1:
            return mean, mean, mean
        counts = self._per_second[: max(whole - self._base, 0)]
        lo, hi = self._folded if self._folded is not None else (int(counts[0]), int(counts[0]))
        if len(counts):
            lo, hi = min(lo, int(counts.min())), max(hi, int(counts.max()))
        # windows count whole messages; keep min <= mean <= max for a fractional mean
        return min(float(lo), mean), mean, max(float(hi), mean)

    def _prune_long(self) -> None:
        """Drop the long intervals under half the gap limit of the median so far (they
        are gaps at the end only if the median halves); room for twice those kept."""
        self._histogram()
        limit = max(GAP_FACTOR * self._median_counted_ns() / 2, GAP_MIN_NS)
        at, dt = np.concatenate(self._long_at), np.concatenate(self._long_ns)
        keep = dt > limit
        self._long_at, self._long_ns = [at[keep]], [dt[keep]]
        self._long_n = int(np.count_nonzero(keep))
        self._long_max = max(LONG_MAX, 2 * self._long_n)

    def median_interval_ns(self) -> float:
        """The median interval, from the histogram (within 0.3 %)."""
        self._count_queued()
        self._histogram()
        return self._median_counted_ns()

    def _median_counted_ns(self) -> float:
        """The median of the intervals histogrammed so far."""
        total = int(self._hist.sum())
        if not total:
            return 0.0
        b = int(np.searchsorted(np.cumsum(self._hist), (total + 1) // 2))
        return 0.0 if b == 0 else float(2.0 ** ((b - 1 + 0.5) / _BINS_PER_OCTAVE))

    def gaps(self, start_ns: int) -> list[tuple[float, float]]:
        """Intervals longer than GAP_FACTOR times the median and GAP_MIN_NS: (start s after
        `start_ns` in log time, length s on this counter's clock)."""
        self._count_queued()
        if self.count < 3 or not self._long_ns:
            return []
        limit = max(GAP_FACTOR * self.median_interval_ns(), GAP_MIN_NS)
        at, dt = np.concatenate(self._long_at), np.concatenate(self._long_ns)
        return [
            ((int(a) - start_ns) / 1e9, int(d) / 1e9)
            for a, d in zip(at, dt, strict=True)
            if d > limit
        ]


class _Channel:
    """The two clocks of one topic while the log streams past."""

    def __init__(self, topic: str) -> None:
        self.topic = topic
        parsed = layout.parse_raw_topic(topic)
        self.raw = parsed is not None  # datagrams, of a packet type or of none (UNKNOWN)
        name = parsed[1] if parsed is not None else ""
        self.ptype = PacketType[name] if name in PacketType.__members__ else None
        self.ticks = TickClock(PACKET_FACTS[self.ptype].width) if self.ptype else None
        self.derived = () if self.raw else _DERIVED.get(topic, ())  # the packets it comes from
        self.log = RateCounter(self.of_packets)
        self.sim = RateCounter(self.of_packets)
        self.held: list[IntArray] = []  # log times waiting for the first POSE's offset
        # the last accepted datagram's (log, sim) ns: the clock of the rejected ones after it
        self.last_valid: tuple[IntArray, IntArray] = (np.zeros(0, np.int64),) * 2
        # log times of rejected datagrams after the last accepted one: placed when the next
        # accepted one is read (a later chunk or decode window), between the two
        self.awaiting: IntArray = np.zeros(0, np.int64)
        self.repeated = 0  # packets re-sent with the Timestamp of the one before

    @property
    def of_packets(self) -> bool:
        """A topic of periodic packets (a type's datagrams, or what was decoded from them):
        its gaps are computed; an untyped datagram, an event or a burst of fragments has no
        period to miss."""
        return (self.ptype is not None and self.ptype not in BURSTY) or bool(self.derived)


# the decoded topics the recorder writes beside a datagram of these types (same log time)
_DERIVED: dict[str, tuple[PacketType, ...]] = {
    layout.TOPIC_VEHICLE_POSE: (PacketType.POSE,),
    layout.TOPIC_EE_POSE: (PacketType.MSTATE,),
    layout.TOPIC_TF: (PacketType.POSE, PacketType.MSTATE),
} | {layout.decoded_topic(p): (p,) for p in PacketType if p != PacketType.IMAGE}


class _Twins:
    """The datagrams of this chunk and the one before, by type, for the decoded messages
    written beside them (the same log time, the same chunk or the next: the recorder writes
    them right after the datagram). A decoded message takes its datagram's sim time, so a
    decoded topic has its raw twin's rates and gaps; one beside a re-sent datagram is left
    out as that datagram is."""

    def __init__(self) -> None:
        self.now: dict[PacketType, list[tuple[IntArray, IntArray]]] = {}  # fresh: log, sim
        self.before: dict[PacketType, list[tuple[IntArray, IntArray]]] = {}
        self.resent_now: dict[PacketType, list[IntArray]] = {}
        self.resent_before: dict[PacketType, list[IntArray]] = {}

    def next_chunk(self) -> None:
        self.before, self.now = self.now, {}
        self.resent_before, self.resent_now = self.resent_now, {}

    def note(self, ptype: PacketType, log_ns: IntArray, sim_ns: IntArray, fresh: BoolArray) -> None:
        """A batch of valid datagrams of `ptype`: their log and sim times, which are fresh."""
        if len(log_ns):
            self.now.setdefault(ptype, []).append((log_ns[fresh], sim_ns[fresh]))
            self.resent_now.setdefault(ptype, []).append(log_ns[~fresh])

    def lookup(
        self, ptypes: tuple[PacketType, ...], log_ns: IntArray
    ) -> tuple[IntArray, BoolArray, BoolArray]:
        """(sim ns, found, fresh) for decoded messages of those types at `log_ns`: the sim
        time of the fresh datagram at the same log time where one is found (else 0), and
        False in `fresh` for one written beside a re-sent datagram."""
        n = len(log_ns)
        resent = [
            t for p in ptypes for d in (self.resent_now, self.resent_before) for t in d.get(p, ())
        ]
        fresh = ~np.isin(log_ns, np.concatenate(resent)) if resent else np.ones(n, bool)
        pairs = [x for p in ptypes for d in (self.now, self.before) for x in d.get(p, ())]
        if not pairs or not n:
            return np.zeros(n, np.int64), np.zeros(n, bool), fresh
        logs = np.concatenate([a for a, _ in pairs])
        sims = np.concatenate([b for _, b in pairs])
        if not len(logs):
            return np.zeros(n, np.int64), np.zeros(n, bool), fresh
        order = np.argsort(logs, kind="stable")
        logs, sims = logs[order], sims[order]
        at = np.minimum(np.searchsorted(logs, log_ns), len(logs) - 1)
        found = (logs[at] == log_ns) & fresh
        return np.where(found, sims[at], 0), found, fresh


def _sorted(times: list[int]) -> IntArray:
    t = np.asarray(times, dtype=np.int64)
    return t if len(t) < 2 or bool(np.all(t[1:] >= t[:-1])) else np.sort(t)


class _Datagrams:
    """The valid datagrams of one raw topic in one chunk, parsed: their log times, bytes
    (IMAGE: the fragments' Timestamps instead) and where their bytes start among the
    window's of their type (None: not decoded in bulk)."""

    __slots__ = ("at", "data", "image_ticks", "rejected", "times")

    def __init__(self) -> None:
        self.times: list[int] = []
        self.rejected: list[int] = []  # log times of the rejected ones, no Timestamp to trust
        self.data: list[bytes] = []
        self.image_ticks: list[int] = []
        self.at: int | None = None


class _Parser:
    """The RawDatagram parse of every datagram, in the log's order: rejections counted,
    IMAGE fragments fed to the frame assembler; each fixed-size type's bytes gathered
    over a window of chunks for one decode_batch call (a row decodes on its own, so a
    call over many chunks gives each chunk's rows as its own call did)."""

    def __init__(self) -> None:
        self.raw_cls: Any = schemas.message_class(schemas.RAW_DATAGRAM)
        self.msg: Any = self.raw_cls()
        self.rejections: dict[str, int] = {}
        self.assembler = FrameAssembler()
        self.datagrams = 0
        self.pending: dict[PacketType, list[bytes]] = {}
        self.pending_rows = 0

    def parse(self, ch: _Channel, times: list[int], payloads: Iterable[memoryview]) -> _Datagrams:
        out = _Datagrams()
        raw_cls, rejections = self.raw_cls, self.rejections
        msg: Any = self.msg
        for t, payload in zip(times, payloads, strict=True):
            self.datagrams += 1
            if self.datagrams % PARSES_PER_MESSAGE == 0:
                msg = self.msg = raw_cls()  # its arena only grows (see the reader)
            msg.ParseFromString(payload)
            if not msg.valid:
                rejections[msg.reject_reason] = rejections.get(msg.reject_reason, 0) + 1
                out.rejected.append(t)
                continue
            if ch.ptype == PacketType.IMAGE:  # decoded once, for the frames and the clock
                try:
                    fragment = ImageFragment.unpack(msg.data)
                except PacketError:
                    out.rejected.append(t)
                    continue
                self.assembler.feed(fragment)
                out.image_ticks.append(fragment.timestamp)
                out.times.append(t)
                continue
            out.times.append(t)
            out.data.append(msg.data)
        if ch.ptype is not None and ch.ptype not in (PacketType.IMAGE, PacketType.WAYPOINTS):
            rows = self.pending.setdefault(ch.ptype, [])
            out.at = len(rows)
            rows.extend(out.data)
            self.pending_rows += len(out.data)
        return out

    def decode(self) -> dict[PacketType, Batch]:
        """The window's datagrams of each type decoded (one call a type); a new window."""
        batches = {p: decode_batch(p, rows) for p, rows in self.pending.items()}
        self.pending, self.pending_rows = {}, 0
        return batches


DECODE_WINDOW = 64  # chunks whose datagrams are decoded at once: ~6 s of a stereo flight
DECODE_ROWS = 16384  # or fewer, when they bring this many datagrams (bounded memory)

_ChunkRead = list[tuple[str, list[int], _Datagrams | None]]


def _read_windows(
    log: FlightLog, chans: dict[str, _Channel], parser: _Parser, pose_topic: str
) -> Iterator[tuple[list[_ChunkRead], dict[PacketType, Batch]]]:
    """Windows of DECODE_WINDOW chunks: per chunk, its topics in the order they are counted
    (POSE first, the clock; the other datagrams; then what was decoded from them) with
    their log times and parsed datagrams, and the window's decoded batches. A chunk's
    payloads are parsed as it comes (no view of it outlives its turn)."""
    window: list[_ChunkRead] = []
    for chunk in log.chunks():
        read: _ChunkRead = []
        for topic in sorted(
            chunk, key=lambda t: (t != pose_topic, not t.startswith(layout.RAW_PREFIX))
        ):
            part = chunk[topic]
            ch = chans[topic]
            parsed = parser.parse(ch, part.times, part.payloads) if ch.raw else None
            read.append((topic, part.times, parsed))
        del chunk
        window.append(read)
        if len(window) >= DECODE_WINDOW or parser.pending_rows >= DECODE_ROWS:
            yield window, parser.decode()
            window = []
    if window:
        yield window, parser.decode()


def log_info(log: FlightLog) -> LogInfo:
    """Compute the `info` figures of an open log (reads it once, a chunk at a time)."""
    parser = _Parser()
    first_dg: int | None = None  # log times of the first and last datagram
    last_dg: int | None = None
    chans = {t: _Channel(t) for t in log.channels}
    pose_topic = layout.raw_topic(layout.OUT, PacketType.POSE.name)
    has_pose = pose_topic in log.channels
    pose_log: IntArray = np.zeros(0, np.int64)  # this chunk's POSE, for the offset
    pose_sim: IntArray = np.zeros(0, np.int64)
    twins = _Twins()
    # a chunk of frames alone (the recorder's bulk chunks) holds no datagram a decoded
    # message is written beside: the telemetry chunks on either side of it are neighbours
    bulk = {t for t in log.channels if layout.is_bulk_topic(t)}
    for window, batches in _read_windows(log, chans, parser, pose_topic):
        for read in window:
            if not bulk or any(topic not in bulk for topic, _, _ in read):
                twins.next_chunk()
            for topic, times, parsed in read:
                ch = chans[topic]
                log_ns = _sorted(times)
                ch.log.add(log_ns)
                if parsed is None:
                    sim_ns, found, keep = twins.lookup(ch.derived, log_ns)
                    ch.repeated += int(len(keep) - np.count_nonzero(keep))
                    _add_decoded(ch, log_ns, sim_ns, found, keep, pose_log, pose_sim, has_pose)
                    continue
                if len(log_ns):
                    first = int(log_ns[0])
                    first_dg = first if first_dg is None else min(first_dg, first)
                    last = int(log_ns[-1])
                    last_dg = last if last_dg is None else max(last_dg, last)
                if ch.ptype is None:  # no packet type (UNKNOWN): no Timestamps, log time only
                    continue
                valid_t = parsed.times
                if ch.ptype == PacketType.IMAGE:
                    t_valid = np.asarray(valid_t, dtype=np.int64)
                    ticks = np.asarray(parsed.image_ticks, dtype=np.int64)
                elif ch.ptype == PacketType.WAYPOINTS:  # a few a flight; an empty list: none
                    t_valid, ticks = _waypoints_ticks(valid_t, parsed.data)
                else:
                    assert parsed.at is not None
                    batch = batches[ch.ptype]
                    a, b = np.searchsorted(batch.index, [parsed.at, parsed.at + len(valid_t)])
                    t_valid = np.asarray(valid_t, dtype=np.int64)[batch.index[a:b] - parsed.at]
                    ticks = batch.records["timestamp"][a:b]
                assert ch.ticks is not None
                sim_ns = ch.ticks.ns(ticks)
                order = np.argsort(t_valid, kind="stable")
                if ch.ptype != PacketType.IMAGE and len(order):
                    # a re-send: counted apart, so rates and gaps are the sender's (an IMAGE
                    # frame's fragments share their Timestamp)
                    fresh = fresh_mask(sim_ns[order], ch.sim.raw_last)
                    ch.repeated += int(len(fresh) - np.count_nonzero(fresh))
                    twins.note(ch.ptype, t_valid[order], sim_ns[order], fresh)
                    order = order[fresh]
                at_log, at_sim = t_valid[order], sim_ns[order]
                if parsed.rejected or ch.held or len(ch.awaiting):
                    at_log, at_sim = _with_rejected(
                        ch,
                        np.asarray(parsed.rejected, np.int64),
                        at_log,
                        at_sim,
                        pose_log,
                        pose_sim,
                    )
                if len(order):
                    ch.last_valid = (t_valid[order][-1:], sim_ns[order][-1:])
                ch.sim.add(at_sim, at_log)
                if len(ch.awaiting) > AWAITING_MAX:  # no accepted one for this long
                    _place_awaiting(ch)
                if topic == pose_topic and len(t_valid):
                    keep_l, keep_s = pose_log[-1:], pose_sim[-1:]
                    pose_log = np.concatenate([keep_l, t_valid[order]])
                    pose_sim = np.concatenate([keep_s, sim_ns[order]])
                    for other in chans.values():  # what came before the first POSE
                        if other.held:
                            held, other.held = other.held, []
                            for h in held:
                                _add_mapped(other, h, pose_log, pose_sim, True)
    for ch in chans.values():  # rejected after the last accepted one: its offset
        _place_awaiting(ch)
    rejections, assembler, datagrams = parser.rejections, parser.assembler, parser.datagrams
    pose = chans.get(pose_topic)
    sim_span = None
    restarts: list[tuple[float, float]] = []
    if pose is not None and pose.sim.count and pose.sim.first is not None:
        sim_span = pose.sim.span_ns() / 1e9
        restarts = [((a - log.start_ns) / 1e9, step / 1e9) for a, step in pose.sim.restarts]
    # log time is when datagrams were received (what `record` and `import` report): an
    # importer's events at the source's first and last timestamp are not the flight's
    span_s = log.duration_s if first_dg is None or last_dg is None else (last_dg - first_dg) / 1e9
    info = LogInfo(
        path=str(log.path),
        duration_s=span_s,
        start_ns=log.start_ns,
        end_ns=log.end_ns,
        messages=log.message_count,
        datagrams=datagrams,
        rejections=rejections,
        frames_complete=assembler.frames_completed,
        frames_incomplete=assembler.frames_dropped + assembler.incomplete,
        metadata=log.metadata,
        attachments={name: len(a.data) for name, a in log.attachments.items()},
        sim_duration_s=sim_span,
        sim_restarts=restarts,
        files=[str(p) for p in log.paths] if len(log.paths) > 1 else [],
    )
    for topic in sorted(chans):
        ch = chans[topic]
        on_sim = ch.sim.count >= max(2, ch.log.count // 2)  # valid packets, or mapped by POSE
        counter = ch.sim if on_sim else ch.log
        lo, mean, hi = counter.rates()
        info.channels.append(
            ChannelStats(
                topic,
                log.channels[topic].schema_name,
                ch.log.count,
                lo,
                mean,
                hi,
                counter.gaps(log.start_ns) if ch.of_packets else None,
                SIM if on_sim else LOG,
                ch.log.rates()[1],
                ch.repeated,
            )
        )
    return info


def _waypoints_ticks(times: list[int], data: list[bytes]) -> tuple[IntArray, IntArray]:
    """(log times, Timestamps) of WAYPOINTS datagrams, one each (a list decodes to a record
    per waypoint, and an empty one to none)."""
    t_out, ticks = [], []
    for t, d in zip(times, data, strict=True):
        try:
            packet = decode(d)
        except PacketError:
            continue
        if isinstance(packet, Waypoints):
            t_out.append(t)
            ticks.append(packet.timestamp)
    return np.asarray(t_out, dtype=np.int64), np.asarray(ticks, dtype=np.int64)


def _with_rejected(
    ch: _Channel,
    rejected: IntArray,
    log_ns: IntArray,
    sim_ns: IntArray,
    pose_log: IntArray,
    pose_sim: IntArray,
) -> tuple[IntArray, IntArray]:
    """(log ns, sim ns) of a raw batch's accepted datagrams and its rejected ones, in log
    order: a rejected datagram (bad CRC, ...) has no Timestamp to trust, so it takes the
    sim minus log offset of the channel's accepted datagrams about it (interpolated), else
    the POSE's; held (`ch.held`) until either comes. One after the channel's last accepted
    datagram waits (`ch.awaiting`) for the next: the last one's offset alone would put it a
    stall of arrivals later in sim time, a gap the sender never made. So the rate counts
    every datagram on the topic, as its count does."""
    own_log = np.concatenate([ch.last_valid[0], log_ns])
    own_sim = np.concatenate([ch.last_valid[1], sim_ns])
    if ch.held or len(ch.awaiting):
        rejected = np.sort(np.concatenate([*ch.held, ch.awaiting, rejected]))
        ch.held, ch.awaiting = [], rejected[:0]
    if len(own_log):
        later = rejected > own_log[-1]
        ch.awaiting, rejected = rejected[later], rejected[~later]
        mapped = rejected + _pose_offset(rejected, own_log, own_sim)
    elif len(pose_log):
        mapped = rejected + _pose_offset(rejected, pose_log, pose_sim)
    else:
        ch.held.append(rejected)
        return log_ns, sim_ns
    if not len(rejected):
        return log_ns, sim_ns
    all_log = np.concatenate([log_ns, rejected])
    order = np.argsort(all_log, kind="stable")
    return all_log[order], np.concatenate([sim_ns, mapped])[order]


def _place_awaiting(ch: _Channel) -> None:
    """The rejected datagrams after the channel's last accepted one counted at its offset
    (the end of the log; or too many waiting)."""
    if not len(ch.awaiting):
        return
    waiting, ch.awaiting = ch.awaiting, ch.awaiting[:0]
    offset = int(ch.last_valid[1][-1] - ch.last_valid[0][-1])
    ch.sim.add(waiting + offset, waiting)


def _add_mapped(
    ch: _Channel, log_ns: IntArray, pose_log: IntArray, pose_sim: IntArray, has_pose: bool
) -> None:
    """A topic without Timestamps of its own: its log times shifted by the POSE's sim minus
    log offset (interpolated between poses, held at the ends); held until a POSE comes."""
    if not has_pose or not len(log_ns):
        return
    if not len(pose_log):
        ch.held.append(log_ns)
        return
    ch.sim.add(log_ns + _pose_offset(log_ns, pose_log, pose_sim), log_ns)


def _add_decoded(
    ch: _Channel,
    log_ns: IntArray,
    sim_ns: IntArray,
    found: BoolArray,
    keep: BoolArray,
    pose_log: IntArray,
    pose_sim: IntArray,
    has_pose: bool,
) -> None:
    """A batch of a topic written beside datagrams: at the sim times of its datagrams where
    found, the others through the POSE offset (`_add_mapped`); re-sent ones (`keep` False)
    left out."""
    rest = keep & ~found
    if not rest.any():
        ch.sim.add(sim_ns[found], log_ns[found])
        return
    if not found.any():
        _add_mapped(ch, log_ns[rest], pose_log, pose_sim, has_pose)
        return
    at_log, at_sim = log_ns[found], sim_ns[found]
    if has_pose and len(pose_log):
        mapped = log_ns[rest]
        at_log = np.concatenate([at_log, mapped])
        at_sim = np.concatenate([at_sim, mapped + _pose_offset(mapped, pose_log, pose_sim)])
        order = np.argsort(at_log, kind="stable")
        at_log, at_sim = at_log[order], at_sim[order]
    elif has_pose:
        ch.held.append(log_ns[rest])
    ch.sim.add(at_sim, at_log)


def _pose_offset(log_ns: IntArray, pose_log: IntArray, pose_sim: IntArray) -> IntArray:
    """The POSE sim minus log offset at `log_ns` (interpolated between poses, held at the
    ends), ns; or any channel's, given its (log, sim) times."""
    offset = np.interp(
        (log_ns - pose_log[0]).astype(np.float64),
        (pose_log - pose_log[0]).astype(np.float64),
        (pose_sim - pose_log).astype(np.float64),
    )
    return np.round(offset).astype(np.int64)
