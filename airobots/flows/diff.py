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
from collections.abc import Mapping
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from airobots.codecs import PacketType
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


def _arrays(log: FlightLog, direction: str, type_name: str) -> PacketArrays | None:
    if type_name not in PacketType.__members__:
        return None
    return log.packets(PacketType[type_name], direction)


def _field_diff(
    name: str,
    a: np.ndarray,
    b: np.ndarray,
    times_a_s: np.ndarray,
    tolerance: float,
) -> FieldDiff:
    n = min(len(a), len(b))
    av = a[:n].astype(np.float64)
    bv = b[:n].astype(np.float64)
    d = bv - av
    if name.endswith("_rad"):
        d = wrap_angle(d)
    if n == 0:
        return FieldDiff(name, 0.0, 0.0, 0, None, None, None, None)
    absd = np.abs(d)
    over = absd > tolerance
    k = int(np.argmax(over)) if over.any() else None
    return FieldDiff(
        name,
        float(absd.max()),
        float(d.mean()),
        int(over.sum()),
        k,
        None if k is None else float(times_a_s[k]),
        None if k is None else float(av[k]),
        None if k is None else float(bv[k]),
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
            pa = _arrays(la, direction, type_name) if name in ca else None
            pb = _arrays(lb, direction, type_name) if name in cb else None
            count_a = 0 if pa is None else len(pa)
            count_b = 0 if pb is None else len(pb)
            fields: list[FieldDiff] = []
            if pa is not None and pb is not None:
                ta = (pa.time_ns - la.start_ns) / 1e9
                tb = (pb.time_ns - lb.start_ns) / 1e9
                names = [n for n in (pa.records.dtype.names or ()) if n != "timestamp"]
                for field_name in (*names, "timestamp", LOG_TIME_FIELD):
                    if field_name == LOG_TIME_FIELD:
                        col_a, col_b = ta, tb
                    else:
                        col_a, col_b = pa.records[field_name], pb.records[field_name]
                    t = tol.get(f"{name}:{field_name}", tol.get(field_name, default_tolerance))
                    fields.append(_field_diff(field_name, col_a, col_b, ta, t))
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
