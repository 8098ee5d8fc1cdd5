"""`airobots diff`: what differs between two logs, per channel and per field.

A channel is one packet type in one direction (a raw topic, `/raw/out/POSE`).
The k-th packet of a channel in A is compared with the k-th in B; each field
(physical units, as decoded) gets its largest absolute difference, its mean
difference B - A (a constant offset shows as mean = max), and the first
index and time where it goes past its tolerance. `log_time_s`, the receive
time from each log's first message, is compared like a field, so a time
shift shows too. Angles (`*_rad`) are compared wrapped to (-pi, pi].
"""

from __future__ import annotations

import os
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


def _batches(log: FlightLog, direction: str, type_name: str) -> Iterator[PacketArrays]:
    if type_name not in PacketType.__members__:
        return iter(())
    return log.packet_batches(PacketType[type_name], direction)


def _paired(
    ia: Iterator[PacketArrays], ib: Iterator[PacketArrays], counts: list[int]
) -> Iterator[tuple[PacketArrays, PacketArrays]]:
    """The k-th packet of A beside the k-th of B, in equal-length slices of their columnar
    batches (a few batches in memory, whatever the flight's length); `counts` ends as
    [packets of A, packets of B]."""
    sides: list[list[Any]] = [[ia, None, 0], [ib, None, 0]]  # iterator, batch, position

    def refill(side: list[Any], k: int) -> bool:
        while side[1] is None or side[2] >= len(side[1]):
            batch = next(side[0], None)
            if batch is None:
                return False
            side[1], side[2] = batch, 0
            counts[k] += len(batch)
        return True

    while refill(sides[0], 0) and refill(sides[1], 1):
        (_, pa, ka), (_, pb, kb) = sides
        n = min(len(pa) - ka, len(pb) - kb)
        yield _part(pa, ka, n), _part(pb, kb, n)
        sides[0][2] += n
        sides[1][2] += n
    for k, side in enumerate(sides):  # what the other log does not have: counted only
        for batch in side[0]:
            counts[k] += len(batch)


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
        results: list[ChannelDiff] = []
        for name in sorted(set(ca) | set(cb)):
            direction, type_name = ca.get(name) or cb[name]
            counts = [0, 0]
            ia = _batches(la, direction, type_name) if name in ca else iter(())
            ib = _batches(lb, direction, type_name) if name in cb else iter(())
            accs: list[_FieldAcc] | None = None
            for pa, pb in _paired(ia, ib, counts):
                ta = (pa.time_ns - la.start_ns) / 1e9
                tb = (pb.time_ns - lb.start_ns) / 1e9
                if accs is None:
                    names = [n for n in (pa.records.dtype.names or ()) if n != "timestamp"]
                    accs = [
                        _FieldAcc(f, tol.get(f"{name}:{f}", tol.get(f, default_tolerance)))
                        for f in (*names, "timestamp", LOG_TIME_FIELD)
                    ]
                for acc in accs:
                    if acc.name == LOG_TIME_FIELD:
                        acc.add(ta, tb, ta)
                    else:
                        acc.add(pa.records[acc.name], pb.records[acc.name], ta)
            count_a, count_b = counts
            fields: list[FieldDiff] = []
            if accs is not None:
                fields = [acc.result() for acc in accs]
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
