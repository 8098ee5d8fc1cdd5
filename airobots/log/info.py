"""`airobots info`: what a flight log holds, computed from its messages.

Rates, gaps, rejections and incomplete frames are recomputed from the
records rather than trusted from a summary the recorder wrote at the end, so
a recovered log reports the same way as a cleanly closed one.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from airobots.codecs import FrameAssembler, PacketType
from airobots.log import layout
from airobots.log.reader import FlightLog

GAP_FACTOR = 5.0  # an interval this many times the median period is a gap
GAP_MIN_NS = 50_000_000  # and at least this long


@dataclass(frozen=True)
class ChannelStats:
    """Counts and rates of one channel. Rates in Hz over 1 s windows."""

    topic: str
    schema: str
    count: int
    rate_min_hz: float
    rate_mean_hz: float
    rate_max_hz: float
    gaps: list[tuple[float, float]]  # (start s from log start, length s)


@dataclass
class LogInfo:
    """Everything `airobots info` prints."""

    path: str
    duration_s: float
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

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready form."""
        return {
            "path": self.path,
            "duration_s": self.duration_s,
            "duration_clock": "log",  # MCAP log time: when each datagram was received
            "start_ns": self.start_ns,
            "end_ns": self.end_ns,
            "messages": self.messages,
            "datagrams": self.datagrams,
            "channels": [
                {
                    "topic": c.topic,
                    "schema": c.schema,
                    "count": c.count,
                    "rate_hz": {"min": c.rate_min_hz, "mean": c.rate_mean_hz, "max": c.rate_max_hz},
                    "gaps": [{"start_s": s, "length_s": d} for s, d in c.gaps],
                }
                for c in self.channels
            ],
            "rejections": dict(self.rejections),
            "frames": {"complete": self.frames_complete, "incomplete": self.frames_incomplete},
            "metadata": self.metadata,
            "attachments": dict(self.attachments),
        }


def channel_rates(times_ns: np.ndarray, start_ns: int, end_ns: int) -> tuple[float, float, float]:
    """(min, mean, max) message rate in Hz: mean over the channel's span, min and
    max over the whole 1 s windows between its first and last message."""
    n = len(times_ns)
    if n < 2:
        return 0.0, 0.0, 0.0
    span = (times_ns[-1] - times_ns[0]) / 1e9
    mean = (n - 1) / span if span > 0 else 0.0
    whole = int(span)
    if whole < 1:
        return mean, mean, mean
    edges = times_ns[0] + np.arange(whole + 1, dtype=np.int64) * 1_000_000_000
    counts = np.diff(np.searchsorted(times_ns, edges, side="left"))
    # windows count whole messages; keep min <= mean <= max for a fractional mean
    return min(float(counts.min()), mean), mean, max(float(counts.max()), mean)


def channel_gaps(times_ns: np.ndarray, start_ns: int) -> list[tuple[float, float]]:
    """Intervals longer than GAP_FACTOR times the median period (and GAP_MIN_NS)."""
    if len(times_ns) < 3:
        return []
    dt = np.diff(times_ns)
    limit = max(GAP_FACTOR * float(np.median(dt)), GAP_MIN_NS)
    where = np.flatnonzero(dt > limit)
    return [((int(times_ns[i]) - start_ns) / 1e9, int(dt[i]) / 1e9) for i in where]


def log_info(log: FlightLog) -> LogInfo:
    """Compute the `info` figures of an open log (reads it once)."""
    times = log.message_times()
    rejections: dict[str, int] = {}
    assembler = FrameAssembler()
    datagrams = 0
    for dg in log.datagrams():
        datagrams += 1
        if not dg.valid:
            rejections[dg.reject_reason] = rejections.get(dg.reject_reason, 0) + 1
        elif dg.packet_type == PacketType.IMAGE.name:
            assembler.feed_datagram(dg.data)
    info = LogInfo(
        path=str(log.path),
        duration_s=log.duration_s,
        start_ns=log.start_ns,
        end_ns=log.end_ns,
        messages=log.message_count,
        datagrams=datagrams,
        rejections=rejections,
        frames_complete=assembler.frames_completed,
        frames_incomplete=assembler.frames_dropped + assembler.incomplete,
        metadata=log.metadata,
        attachments={name: len(a.data) for name, a in log.attachments.items()},
    )
    for topic in sorted(times):
        arr = times[topic]
        lo, mean, hi = channel_rates(arr, log.start_ns, log.end_ns)
        info.channels.append(
            ChannelStats(
                topic,
                log.channels[topic].schema_name,
                len(arr),
                lo,
                mean,
                hi,
                channel_gaps(arr, log.start_ns) if topic.startswith(layout.RAW_PREFIX) else [],
            )
        )
    return info
