"""`airobots diff`: what differs between two logs, per channel and per field.

A channel is one packet type in one direction (a raw topic, `/raw/out/POSE`); both
logs are read once, side by side (`FlightLog.channel_batches`).
The k-th packet of a channel in A is compared with the k-th in B; each field
(physical units, as decoded) gets its largest absolute difference, its mean
difference B - A (a constant offset shows as mean = max), and the first
index and time where it goes past its tolerance. `log_time_s`, the receive
time from each log's first message, is compared like a field, so a time
shift shows too. Angles (`*_rad`) are compared wrapped to (-pi, pi].
"""

from __future__ import annotations

import os
from collections import deque
from collections.abc import Iterator, Mapping
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from airobots.codecs import PacketType, record_dtype
from airobots.errors import LogError
from airobots.log import layout
from airobots.log.reader import FlightLog, PacketArrays, open_log
from airobots.models.frames import wrap_angle

LOG_TIME_FIELD = "log_time_s"


@dataclass(frozen=True)
class FieldDiff:
    """One field of one channel."""

    field: str
    max_abs: float
    mean: float  # B - A
    differing: int  # packets past the tolerance
    first_index: int | None
    first_time_s: float | None  # A's log time (from its start) of the first differing packet
    a_value: float | None  # the values there
    b_value: float | None


@dataclass(frozen=True)
class ChannelDiff:
    """One channel (packet type and direction)."""

    channel: str
    count_a: int
    count_b: int
    fields: tuple[FieldDiff, ...]

    @property
    def differs(self) -> bool:
        """Counts or any field differ."""
        return self.count_a != self.count_b or any(f.differing for f in self.fields)


@dataclass(frozen=True)
class DiffReport:
    """Every channel of two logs."""

    a: str
    b: str
    channels: tuple[ChannelDiff, ...]
    tolerances: Mapping[str, float]

    @property
    def identical(self) -> bool:
        """True when no channel differs past its tolerances."""
        return not any(c.differs for c in self.channels)

    def channel(self, name: str) -> ChannelDiff:
        """The diff of one channel, e.g. 'out/POSE'."""
        for c in self.channels:
            if c.channel == name:
                return c
        raise KeyError(name)

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready."""
        d = asdict(self)
        d["identical"] = self.identical
        d["tolerances"] = dict(self.tolerances)
        return d

    def lines(self, all_fields: bool = False) -> list[str]:
        """The human summary: only what differs unless `all_fields`."""
        a, b = Path(self.a).name, Path(self.b).name
        if self.identical and not all_fields:
            return [f"{a} vs {b}: no difference ({len(self.channels)} channels)"]
        out = [f"{a} vs {b}:"]
        for c in self.channels:
            if not (c.differs or all_fields):
                continue
            counts = (
                f"{c.count_a} packets"
                if c.count_a == c.count_b
                else f"{c.count_a} vs {c.count_b} packets"
            )
            out.append(f"  {c.channel}: {counts}")
            for f in c.fields:
                if not (f.differing or all_fields):
                    continue
                where = ""
                if f.first_index is not None:
                    where = (
                        f", first at #{f.first_index} (t={f.first_time_s:.3f} s: "
                        f"{f.a_value:.6g} vs {f.b_value:.6g})"
                    )
                out.append(
                    f"    {f.field}: max |B-A| {f.max_abs:.6g}, mean B-A {f.mean:.6g}, "
                    f"{f.differing} differ{where}"
                )
        return out


def _channels(log: FlightLog) -> dict[str, tuple[str, str]]:
    out = {}
    for topic in log.raw_topics():
        parsed = layout.parse_raw_topic(topic)
        if parsed is not None:
            out[f"{parsed[0]}/{parsed[1]}"] = parsed
    return out


class _Side:
    """One log's channel batches as they stream past, queued per channel until the
    other log's packets of the same channel arrive."""

    def __init__(
        self, log: FlightLog, wanted: set[tuple[str, str]], counts: dict[tuple[str, str], int]
    ) -> None:
        self.batches = log.channel_batches()
        self.wanted = wanted  # channels the other log has too: the others are only counted
        self.queues: dict[tuple[str, str], deque[PacketArrays]] = {}
        self.counts = counts
        self.done = False

    def pull(self) -> None:
        batch = next(self.batches, None)
        if batch is None:
            self.done = True
            return
        for key, arrays in batch.items():
            self.counts[key] = self.counts.get(key, 0) + len(arrays)
            if key in self.wanted and len(arrays):
                self.queues.setdefault(key, deque()).append(arrays)


def _paired_channels(
    la: FlightLog,
    lb: FlightLog,
    both: set[tuple[str, str]],
    counts: tuple[dict[tuple[str, str], int], dict[tuple[str, str], int]],
) -> Iterator[tuple[tuple[str, str], PacketArrays, PacketArrays]]:
    """Per channel of both logs, the k-th packet of A beside the k-th of B, in equal-length
    slices of their columnar batches; one pass over each log, side by side, so only what
    one log is ahead of the other is held (a few batches, whatever the flight's length).
    `counts` end as each log's packets per channel."""
    a, b = _Side(la, both, counts[0]), _Side(lb, both, counts[1])
    while not (a.done and b.done):
        for side in (a, b):
            if not side.done:
                side.pull()
        for key in list(a.queues):
            qa, qb = a.queues[key], b.queues.get(key)
            while qa and qb:
                pa, pb = qa[0], qb[0]
                n = min(len(pa), len(pb))
                yield key, _part(pa, 0, n), _part(pb, 0, n)
                _advance(qa, n)
                _advance(qb, n)


def _advance(queue: deque[PacketArrays], n: int) -> None:
    head = queue[0]
    if n >= len(head):
        queue.popleft()
    else:
        queue[0] = _part(head, n, len(head) - n)


def _part(p: PacketArrays, start: int, n: int) -> PacketArrays:
    return PacketArrays(
        p.ptype,
        p.time_ns[start : start + n],
        p.records[start : start + n],
        p.direction[start : start + n],
    )


class _FieldAcc:
    """One field's differences, accumulated slice by slice."""

    def __init__(self, name: str, tolerance: float) -> None:
        self.name, self.tolerance = name, tolerance
        self.n = 0
        self.max_abs = 0.0
        self.total = 0.0
        self.differing = 0
        self.first: tuple[int, float, float, float] | None = None

    def add(self, a: np.ndarray, b: np.ndarray, times_a_s: np.ndarray) -> None:
        av, bv = a.astype(np.float64), b.astype(np.float64)
        d = bv - av
        if self.name.endswith("_rad"):
            d = wrap_angle(d)
        if not len(d):
            return
        absd = np.abs(d)
        over = absd > self.tolerance
        if self.first is None and over.any():
            k = int(np.argmax(over))
            self.first = (self.n + k, float(times_a_s[k]), float(av[k]), float(bv[k]))
        self.max_abs = max(self.max_abs, float(absd.max()))
        self.total += float(d.sum())
        self.differing += int(over.sum())
        self.n += len(d)

    def result(self) -> FieldDiff:
        if not self.n:
            return FieldDiff(self.name, 0.0, 0.0, 0, None, None, None, None)
        first = self.first
        return FieldDiff(
            self.name,
            self.max_abs,
            self.total / self.n,
            self.differing,
            *((None, None, None, None) if first is None else first),
        )


def diff_logs(
    a: str | os.PathLike[str],
    b: str | os.PathLike[str],
    tolerances: Mapping[str, float] | None = None,
    default_tolerance: float = 0.0,
) -> DiffReport:
    """Compare logs `a` and `b`; `tolerances` maps field names (or 'channel:field') to thresholds.

    Raises LogError if either log is unreadable.
    """
    tol = dict(tolerances or {})
    for key, value in tol.items():
        if not value >= 0.0:
            raise LogError(f"tolerance of {key} must be >= 0, got {value}")
    with open_log(a) as la, open_log(b) as lb:
        ca, cb = _channels(la), _channels(lb)
        both = {ca[n] for n in ca if n in cb}
        counts: tuple[dict[tuple[str, str], int], dict[tuple[str, str], int]] = ({}, {})
        accs: dict[str, list[_FieldAcc]] = {}
        for (direction, type_name), pa, pb in _paired_channels(la, lb, both, counts):
            name = f"{direction}/{type_name}"
            ta = (pa.time_ns - la.start_ns) / 1e9
            tb = (pb.time_ns - lb.start_ns) / 1e9
            if name not in accs:
                names = [n for n in (pa.records.dtype.names or ()) if n != "timestamp"]
                accs[name] = [
                    _FieldAcc(f, tol.get(f"{name}:{f}", tol.get(f, default_tolerance)))
                    for f in (*names, "timestamp", LOG_TIME_FIELD)
                ]
            for acc in accs[name]:
                if acc.name == LOG_TIME_FIELD:
                    acc.add(ta, tb, ta)
                else:
                    acc.add(pa.records[acc.name], pb.records[acc.name], ta)
    results: list[ChannelDiff] = []
    for name in sorted(set(ca) | set(cb)):
        direction, type_name = ca.get(name) or cb[name]
        count_a = counts[0].get((direction, type_name), 0)
        count_b = counts[1].get((direction, type_name), 0)
        fields: list[FieldDiff] = []
        if name in accs:
            fields = [acc.result() for acc in accs[name]]
        elif name in ca and name in cb and type_name in PacketType.__members__:
            # both hold the channel, one has no valid packet: every field, none compared
            dtype_names = record_dtype(PacketType[type_name]).names or ()
            names = [n for n in dtype_names if n != "timestamp"]
            fields = [_FieldAcc(f, 0.0).result() for f in (*names, "timestamp", LOG_TIME_FIELD)]
        results.append(ChannelDiff(name, count_a, count_b, tuple(fields)))
    return DiffReport(str(a), str(b), tuple(results), tol | {"*": default_tolerance})


def parse_tolerances(items: tuple[str, ...]) -> tuple[dict[str, float], float]:
    """`--tolerance` values: 'FIELD=V', 'CHANNEL:FIELD=V' or a bare 'V' for every field."""
    per_field: dict[str, float] = {}
    default = 0.0
    for item in items:
        key, sep, value = item.rpartition("=")
        try:
            number = float(value)
        except ValueError:
            raise LogError(f"--tolerance wants FIELD=VALUE or VALUE, got {item!r}") from None
        if sep:
            per_field[key] = number
        else:
            default = number
    return per_field, default
