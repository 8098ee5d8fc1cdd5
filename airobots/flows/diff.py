"""`airobots diff`: what differs between two logs, per channel and per field.

A channel is one packet type in one direction (a raw topic, `/raw/out/POSE`); both
logs are read once, side by side (`FlightLog.channel_batches`).
A packet of a channel in A is compared with the packet of B of the same Timestamp
(unwrapped; the n-th of that Timestamp with the n-th, so a re-sent packet pairs with
its own re-send and shifts nothing); a packet with none is named as only in A or B.
When the senders' clocks are offset (the same flight re-stamped, two runs started at
different times), B's Timestamps are first shifted by the offset that pairs the first
packets of the channel (`_clock_offset`), which the report names; the `timestamp` field
then shows it, compared like an angle, wrapped to the Timestamp's width. Every valid
datagram takes part, an empty WAYPOINTS list too (one record of count 0).
Each field
(physical units, as decoded) gets its largest absolute difference, its mean
difference B - A (a constant offset shows as mean = max), and the first
index and time where it goes past its tolerance. `log_time_s`, the receive
time from the first packet both logs hold (not from each log's start: a recording
started later shifts nothing), is compared like a field, so a change of lag shows.
Angles (`*_rad`) are compared wrapped to (-pi, pi].
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Callable, Iterator, Mapping
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from airobots.codecs import PacketType, record_dtype
from airobots.codecs.facts import PACKET_FACTS
from airobots.errors import LogError
from airobots.log import layout
from airobots.log.pieces import FlightSpec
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
    only_a: int = 0  # packets of A with no packet of the same Timestamp in B
    only_b: int = 0
    unpaired: tuple[Unpaired, ...] = ()  # the first few of each side, by name
    clock_offset_s: float = 0.0  # B's Timestamps minus A's, taken off B's before pairing
    # the span of a 16-bit Timestamp (6.5536 s): the offset is known only modulo it, and
    # given in (-span/2, span/2] as the `timestamp` field's B - A is
    clock_modulo_s: float | None = None

    @property
    def differs(self) -> bool:
        """Counts, pairs or any field differ."""
        return (
            self.count_a != self.count_b
            or bool(self.only_a or self.only_b)
            or any(f.differing for f in self.fields)
        )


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
            out.append(f"  {c.channel}: {counts}{_unpaired_text(c)}")
            if c.clock_offset_s:
                modulo = "" if c.clock_modulo_s is None else f", modulo {c.clock_modulo_s:.4f} s"
                out.append(
                    f"    paired with B's Timestamps {c.clock_offset_s:+.4f} s off A's{modulo} "
                    "(another clock start)"
                )
            for u in c.unpaired:
                out.append(
                    f"    only in {u.side}: #{u.index} (Timestamp {u.timestamp_s:.4f} s, "
                    f"t={u.log_time_s:.3f} s)"
                )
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


def _unpaired_text(c: ChannelDiff) -> str:
    parts = [f"{n} only in {side}" for n, side in ((c.only_a, "A"), (c.only_b, "B")) if n]
    return f", {', '.join(parts)} (no packet of the same Timestamp)" if parts else ""


def _channels(log: FlightLog) -> dict[str, tuple[str, str]]:
    out = {}
    for topic in log.raw_topics():
        parsed = layout.parse_raw_topic(topic)
        if parsed is not None:
            out[f"{parsed[0]}/{parsed[1]}"] = parsed
    return out


# how far (sender clock, 1e-4 s ticks) one log may be past a packet of the other before
# that packet is settled as unpaired: re-sent and reordered datagrams sit well inside it
PAIR_HORIZON_TICKS = 20_000
_OCC_BITS = 16  # a key is (unwrapped ticks << _OCC_BITS) | occurrence of that Timestamp
_EXAMPLES = 5  # unpaired packets named per channel and side
# a channel's clock offset is found on its first packets in both logs: offsets that put one
# of A's first few on one of B's first few are tried on the first ALIGN_WINDOW
ALIGN_WINDOW = 64
_ALIGN_CANDIDATES = 8
_ALIGN_HOLD = 16 * ALIGN_WINDOW  # packets of a channel held at most while the other log lags
# packets of a channel held at most while one log waits for the other to reach its first
# Timestamps (a recording started later on the same clock): 160 s at 100 Hz
_ALIGN_REACH = 256 * ALIGN_WINDOW
# a payload found more often than this in the other log (an idle joystick) tells no offset
_ALIGN_COMMON = 4 * ALIGN_WINDOW


def _matches(a: np.ndarray, b: np.ndarray, offset: int) -> tuple[np.ndarray, np.ndarray]:
    """Places in `a` and `b` of the Timestamps that pair once `offset` is added to A's."""
    order = np.argsort(b, kind="stable")
    sb = b[order]
    pos = np.minimum(np.searchsorted(sb, a + offset), len(sb) - 1)
    hit = sb[pos] == a + offset
    return np.flatnonzero(hit), order[pos[hit]]


def _payloads(p: _Pending) -> list[bytes]:
    """Each packet's fields but its Timestamp, as bytes: equal bytes, the same packet."""
    rec = p.arrays.records
    names = [n for n in (rec.dtype.names or ()) if n != "timestamp"]
    if not names:
        return [b""] * len(rec)
    packed = np.empty(len(rec), [(n, rec.dtype[n]) for n in names])
    for n in names:
        packed[n] = rec[n]
    raw, size = packed.tobytes(), packed.dtype.itemsize
    return [raw[i : i + size] for i in range(0, len(raw), size)]


def _exact_offsets(pa: _Pending, pb: _Pending, span: int, reach: int) -> dict[int, Counter[int]]:
    """Per offset modulo `span` (B's Timestamp minus A's, raw), the unwrapped offsets of
    the packets of one log's first ALIGN_WINDOW with a packet of the same payload there
    among the other log's first `reach` (either log may have started later): one count
    per packet and offset."""
    found: dict[int, Counter[int]] = {}
    for win, other, sign in ((pb, pa, 1), (pa, pb, -1)):
        places: dict[bytes, list[int]] = {}
        for i, payload in enumerate(_payloads(other)[:reach]):
            places.setdefault(payload, []).append(i)
        for j, payload in enumerate(_payloads(win)[:ALIGN_WINDOW]):
            where = places.get(payload)
            if where is None or len(where) > _ALIGN_COMMON:
                continue
            d = sign * (int(win.ticks[j]) - other.ticks[np.asarray(where)])  # B - A
            for r, k in zip(*np.unique(d % span, return_index=True), strict=True):
                found.setdefault(int(r), Counter())[int(d[k])] += 1
    return found


def _tick_pairs(pa: _Pending, pb: _Pending, r: int, span: int, reach: int) -> Counter[int]:
    """The unwrapped offsets of the packets of either log's first ALIGN_WINDOW whose
    Timestamp, `r` off (modulo `span`), is one of the other log's first `reach`."""
    found: Counter[int] = Counter()
    for win, other, sign in ((pb, pa, 1), (pa, pb, -1)):
        w, o = win.ticks[:ALIGN_WINDOW], other.ticks[:reach]
        ia, ib = _matches(np.mod(w - sign * r, span), np.mod(o, span), 0)
        found.update((sign * (w[ia] - o[ib])).tolist())
    return found


def _clock_offset(
    pa: _Pending, pb: _Pending, start_a_ns: int, start_b_ns: int, prior: int | None = None
) -> int:
    """B's clock minus A's on one channel (ticks, unwrapped), from both logs' first
    packets of it and all the other log's held (the same clock's recording may start
    later); `prior`, the offset of the sender's clock found on another channel.

    First the same packets: the offset (modulo the Timestamp's span) that finds the most
    of either log's first packets, byte for byte but the Timestamp, in the other log;
    of equal ones `prior`, then 0 (B's packets exist in A unshifted), then a single one.
    Else `prior` when half the first packets pair by Timestamp with the other log's held
    that far off: the sender's clock, another flight. Else the first packets decide
    (`_offset_of_first`: with no packet in common, a later start on the same clock and
    another clock start look alike)."""
    if not len(pa) or not len(pb):
        return 0
    span = PACKET_FACTS[pa.arrays.ptype].timestamp_span
    need = (min(len(pa), len(pb), ALIGN_WINDOW) + 1) // 2
    r0 = 0 if prior is None else prior % span
    exact = _exact_offset(pa, pb, prior, max(len(pa), len(pb)))
    if exact is not None:
        return exact
    if prior is not None:
        pairs = _tick_pairs(pa, pb, r0, span, max(len(pa), len(pb)))
        if pairs.total() >= need:
            return pairs.most_common(1)[0][0]
    return _offset_of_first(pa, pb, start_a_ns, start_b_ns)


def _exact_offset(pa: _Pending, pb: _Pending, prior: int | None, reach: int) -> int | None:
    """The offset (unwrapped) that finds the most of either log's first ALIGN_WINDOW
    packets byte for byte (but the Timestamp) among the other log's first `reach`, if
    at least a quarter of them: of equal ones `prior`, then 0, then a single one."""
    span = PACKET_FACTS[pa.arrays.ptype].timestamp_span
    need = (min(len(pa), len(pb), ALIGN_WINDOW) + 1) // 2
    r0 = 0 if prior is None else prior % span
    exact = _exact_offsets(pa, pb, span, reach)
    if not exact:
        return None
    best = max(sum(c.values()) for c in exact.values())
    top = [r for r, c in exact.items() if sum(c.values()) == best]
    pick = r0 if r0 in top else 0 if 0 in top else top[0] if len(top) == 1 else None
    if pick is None or best < (need + 1) // 2:
        return None
    return exact[pick].most_common(1)[0][0]


def _covered(pa: _Pending, pb: _Pending) -> bool:
    """Either log's held packets of a channel reach past the other's first ALIGN_WINDOW
    Timestamps, were the clocks the same (modulo the Timestamp's span): what
    `_clock_offset` needs to find a later start's packets in the earlier log."""
    span = PACKET_FACTS[pa.arrays.ptype].timestamp_span
    lead = int(pb.ticks[0] - pa.ticks[0]) % span  # how far B's first is past A's
    for held, win, late in ((pa, pb, lead), (pb, pa, (span - lead) % span)):
        window = int(win.ticks[:ALIGN_WINDOW].max() - win.ticks[0])
        if late + window <= int(held.ticks.max() - held.ticks[0]):
            return True
    return False


def _offset_of_first(pa: _Pending, pb: _Pending, start_a_ns: int, start_b_ns: int) -> int:
    """B's clock minus A's from the first packets alone (no packet of one log found in
    the other): 0 when half of them pair as they are. Else, of the offsets that put one of
    A's first few on one of B's and pair half, the one whose pairs agree most: the fewest
    pairs whose fields differ, then receive times as far into each log, then the most
    pairs, B's first on A's first; none: 0. A periodic stream pairs about as well one
    period off, so the count alone cannot tell."""
    a, b = pa.ticks[:ALIGN_WINDOW], pb.ticks[:ALIGN_WINDOW]
    if not len(a) or not len(b):
        return 0
    need = (min(len(a), len(b)) + 1) // 2
    if len(_matches(a, b, 0)[0]) >= need:
        return 0
    k = _ALIGN_CANDIDATES
    first = int(b[0] - a[0])
    found = []
    for offset in sorted({int(o) for o in (b[:k, None] - a[None, :k]).ravel()}):
        ia, ib = _matches(a, b, offset)
        if len(ia) >= need:
            found.append((offset, ia, ib))
    if not found:
        return 0
    most = max(len(ia) for _, ia, _ in found)
    ra, rb = pa.arrays.records, pb.arrays.records
    names = [n for n in (ra.dtype.names or ()) if n != "timestamp"]
    ta, tb = pa.arrays.time_ns - start_a_ns, pb.arrays.time_ns - start_b_ns

    def disagreement(item: tuple[int, np.ndarray, np.ndarray]) -> tuple[int, float, int, bool]:
        offset, ia, ib = item
        differ = np.zeros(len(ia), bool)
        for n in names:
            differ |= ra[n][ia] != rb[n][ib]
        lag = float(np.median(np.abs(tb[ib] - ta[ia])))
        return int(differ.sum()), lag, -len(ia), offset != first

    return min((f for f in found if len(f[1]) >= most - 2), key=disagreement)[0]


@dataclass(frozen=True)
class Unpaired:
    """A packet of one log with no packet of the same Timestamp (and occurrence) in the other."""

    side: str  # "A" or "B"
    index: int  # its place in its log's channel (arrival order, from 0)
    timestamp_s: float  # its Timestamp, unwrapped (sender clock, s)
    log_time_s: float  # its receive time from its log's first message


class _Keys:
    """One channel of one log: each packet's key, its Timestamp unwrapped (ticks) and the
    how-many-th packet of that Timestamp it is, so that a re-sent packet (the Timestamp of
    the one before) or a reordered one does not shift the pairs after it. Streaming: the
    wrap count and the recent Timestamps' counts carry from batch to batch."""

    def __init__(self, bits: int) -> None:
        self.span, self.half = 1 << bits, 1 << (bits - 1)
        self.last_raw: int | None = None
        self.wraps = 0
        self.carry_u = np.zeros(0, np.int64)  # recent unwrapped Timestamps and their counts
        self.carry_n = np.zeros(0, np.int64)
        self.seen = 0  # packets so far
        self.max_u = -1

    def keys(self, ticks: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(keys, unwrapped ticks) of the next packets (arrival order)."""
        t = ticks.astype(np.int64)
        n = len(t)
        prev = np.concatenate([[t[0] if self.last_raw is None else self.last_raw], t[:-1]])
        step = t - prev  # each packet taken nearest to the one before: a late one is no wrap
        wraps = self.wraps + np.cumsum((step < -self.half).astype(np.int64) - (step > self.half))
        u = t + wraps * self.span
        self.last_raw, self.wraps = int(t[-1]), int(wraps[-1])
        order = np.argsort(u, kind="stable")
        us = u[order]
        starts = np.concatenate([[True], us[1:] != us[:-1]])
        run = np.cumsum(starts) - 1
        run_start = np.flatnonzero(starts)
        uniq = us[starts]
        counts = np.diff(np.concatenate([run_start, [n]]))
        pos = np.minimum(np.searchsorted(self.carry_u, uniq), max(len(self.carry_u) - 1, 0))
        hit = (self.carry_u[pos] == uniq) if len(self.carry_u) else np.zeros(len(uniq), bool)
        base = np.where(hit, self.carry_n[pos] if len(self.carry_n) else 0, 0)
        occ = np.empty(n, np.int64)
        occ[order] = np.arange(n) - run_start[run] + base[run]
        self.max_u = max(self.max_u, int(u.max()))
        # carry the counts of the Timestamps a later packet may still repeat: the batch's
        # (sorted, unique) over the older ones it does not hold
        old = np.ones(len(self.carry_u), bool)
        old[pos[hit]] = False
        merged_u = np.concatenate([self.carry_u[old], uniq])
        merged_n = np.concatenate([self.carry_n[old], base + counts])
        keep = merged_u >= self.max_u - PAIR_HORIZON_TICKS
        srt = np.argsort(merged_u[keep], kind="stable")
        self.carry_u, self.carry_n = merged_u[keep][srt], merged_n[keep][srt]
        return (u << _OCC_BITS) | np.minimum(occ, (1 << _OCC_BITS) - 1), u


@dataclass
class _Pending:
    """Packets of one channel of one log not paired yet: keys, unwrapped ticks, places."""

    keys: np.ndarray
    ticks: np.ndarray
    index: np.ndarray
    arrays: PacketArrays

    def take(self, sel: np.ndarray | slice) -> _Pending:
        return _Pending(self.keys[sel], self.ticks[sel], self.index[sel], _take(self.arrays, sel))

    def head(self, k: int) -> PacketArrays:
        return _take(self.arrays, slice(0, k))  # views, no copy

    def after(self, k: int) -> _Pending:
        return self.take(slice(k, None))

    def __len__(self) -> int:
        return len(self.keys)


def _take(p: PacketArrays, sel: np.ndarray | slice) -> PacketArrays:
    return PacketArrays(p.ptype, p.time_ns[sel], p.records[sel], p.direction[sel])


def _concat(a: _Pending | None, b: _Pending) -> _Pending:
    if a is None or not len(a):
        return b
    pa, pb = a.arrays, b.arrays
    return _Pending(
        np.concatenate([a.keys, b.keys]),
        np.concatenate([a.ticks, b.ticks]),
        np.concatenate([a.index, b.index]),
        PacketArrays(
            pa.ptype,
            np.concatenate([pa.time_ns, pb.time_ns]),
            np.concatenate([pa.records, pb.records]),
            np.concatenate([pa.direction, pb.direction]),
        ),
    )


def _datagram_places(p: PacketArrays) -> np.ndarray:
    """Each record's datagram, from 0: a WAYPOINTS datagram holds `count` records in a row."""
    if p.ptype != PacketType.WAYPOINTS:
        return np.arange(len(p), dtype=np.int64)
    places = np.empty(len(p), np.int64)
    counts = p.records["count"].tolist()
    i = k = 0
    while i < len(counts):  # a few lists a flight: a loop is cheap
        n = max(int(counts[i]), 1)
        places[i : i + n] = k
        i, k = i + n, k + 1
    return places


class _Side:
    """One log's channel batches as they stream past, keyed, held per channel until the
    other log's packets of the same Timestamp arrive (or it has gone past them)."""

    def __init__(
        self, log: FlightLog, wanted: set[tuple[str, str]], counts: dict[tuple[str, str], int]
    ) -> None:
        self.batches = log.channel_batches()
        self.wanted = wanted  # channels the other log has too: the others are only counted
        self.keyers: dict[tuple[str, str], _Keys] = {}
        self.pending: dict[tuple[str, str], _Pending] = {}
        self.counts = counts
        self.done = False
        # per channel, the offset (ticks) taken off this log's Timestamps to pair them with
        # the other's (`_clock_offset`); a channel not in it is not aligned yet
        self.shift: dict[tuple[str, str], int] = {}

    def pull(self) -> None:
        batch = next(self.batches, None)
        if batch is None:
            self.done = True
            return
        for key, arrays in batch.items():
            seen = self.counts.get(key, 0)
            self.counts[key] = seen + arrays.packets  # datagrams (WAYPOINTS: several records)
            if key not in self.wanted or not len(arrays):
                continue
            keyer = self.keyers.get(key)
            if keyer is None:
                keyer = self.keyers[key] = _Keys(PACKET_FACTS[arrays.ptype].width)
            keys, ticks = keyer.keys(arrays.records["timestamp"])
            shift = self.shift.get(key, 0)
            if shift:
                keys, ticks = keys - (shift << _OCC_BITS), ticks - shift
            index = seen + _datagram_places(arrays)
            self.pending[key] = _concat(self.pending.get(key), _Pending(keys, ticks, index, arrays))

    def horizon(self, key: tuple[str, str]) -> float:
        """Below this Timestamp (ticks) a packet of the other log can no longer be paired."""
        if self.done:
            return float("inf")
        keyer = self.keyers.get(key)
        if keyer is None:
            return -1.0
        return float(keyer.max_u - self.shift.get(key, 0) - PAIR_HORIZON_TICKS)

    def align(self, key: tuple[str, str], shift: int) -> None:
        """From now on, take `shift` ticks off this log's Timestamps on channel `key`."""
        self.shift[key] = shift
        pend = self.pending.get(key)
        if shift and pend is not None:
            pend.keys = pend.keys - (shift << _OCC_BITS)
            pend.ticks = pend.ticks - shift


def _width(key: tuple[str, str]) -> int:
    """The Timestamp width (bits) of a channel (direction, packet type name)."""
    return PACKET_FACTS[PacketType[key[1]]].width


def _decide_offset(
    a: _Side,
    b: _Side,
    key: tuple[str, str],
    finished: bool,
    clock: dict[str, tuple[int, int]],
    start_a_ns: int,
    start_b_ns: int,
) -> int | None:
    """The clock offset of channel `key` once both logs hold enough of it to tell
    (`_clock_offset`), None before: ALIGN_WINDOW of each (or all a log has), and, for a
    recording started later on the same clock, the other log's packets up to its first
    (`_covered`), holding at most _ALIGN_REACH. `clock` holds per direction (one sender,
    one clock) the width and offset found so far: the prior of its other channels."""
    pa, pb = a.pending.get(key), b.pending.get(key)
    na, nb = len(pa or ()), len(pb or ())
    first = (na >= ALIGN_WINDOW or a.done) and (nb >= ALIGN_WINDOW or b.done)
    if pa is None or pb is None or not (na and nb):
        return 0 if first or finished else None
    most = max(na, nb)
    full = finished or most >= _ALIGN_REACH  # no more waiting
    # or one log far ahead on a channel the other has barely begun
    if not (first or full or most >= _ALIGN_HOLD):
        return None
    bits = _width(key)
    if not full and bits < 32:  # the sender clock's whole offset first, if it has one
        for other in b.wanted:
            if other[0] == key[0] and _width(other) == 32 and other not in b.shift:
                return None
    width, prior_of_clock = clock.get(key[0], (0, 0))
    prior = prior_of_clock if width >= bits else None
    if full or _covered(pa, pb):
        offset = _clock_offset(pa, pb, start_a_ns, start_b_ns, prior)
    else:  # a later start is not reached yet: only the first packets' own pairs decide
        quick = _exact_offset(pa, pb, prior, ALIGN_WINDOW)
        if quick is None:
            return None
        offset = quick
    if bits >= width:  # the sender's clock, as well as this channel can tell it
        clock[key[0]] = (bits, offset)
    return offset


def _paired_channels(
    la: FlightLog,
    lb: FlightLog,
    both: set[tuple[str, str]],
    counts: tuple[dict[tuple[str, str], int], dict[tuple[str, str], int]],
    unpaired: Callable[[tuple[str, str], str, _Pending, int], None],
    offsets: dict[tuple[str, str], int],
) -> Iterator[tuple[tuple[str, str], PacketArrays, PacketArrays, np.ndarray]]:
    """Per channel of both logs, each packet of A beside the packet of B of the same
    Timestamp (and the same occurrence of it), with A's places; one pass over each log,
    side by side, so only what one log is ahead of the other is held (a few batches,
    whatever the flight's length). B's Timestamps are shifted by the channel's clock
    offset first (`_clock_offset` of the first packets, held until both logs have
    ALIGN_WINDOW of them or one has no more), which `offsets` ends holding. What has no
    pair goes to `unpaired` (with the shift taken off it); `counts` end as each log's
    packets per channel."""
    a, b = _Side(la, both, counts[0]), _Side(lb, both, counts[1])
    # per direction (one sender, one clock), the width of the channel its offset was found
    # on and that offset: the prior of its other channels
    clock: dict[str, tuple[int, int]] = {}
    while True:
        for side in (a, b):
            if not side.done:
                side.pull()
        finished = a.done and b.done
        # 32-bit channels first: their offset is the sender clock's whole, a 16-bit one's
        # only modulo 2^16
        for key in sorted(set(a.pending) | set(b.pending), key=lambda k: (-_width(k), k)):
            if key not in b.shift:
                decided = _decide_offset(a, b, key, finished, clock, la.start_ns, lb.start_ns)
                if decided is None:
                    continue  # both logs' first packets of the channel decide the offset
                b.align(key, decided)
                if decided:
                    offsets[key] = decided
            pa, pb = a.pending.get(key), b.pending.get(key)
            if pa is not None and pb is not None and len(pa) and len(pb):
                # the usual case first: both logs hold the same packets in the same order
                m = min(len(pa), len(pb))
                same = pa.keys[:m] == pb.keys[:m]
                k = m if same.all() else int(np.argmin(same))
                if k:
                    yield key, pa.head(k), pb.head(k), pa.index[:k]
                    pa, pb = pa.after(k), pb.after(k)
            if pa is not None and pb is not None and len(pa) and len(pb):
                _, ia, ib = np.intersect1d(
                    pa.keys, pb.keys, assume_unique=True, return_indices=True
                )
                if len(ia):
                    order = np.argsort(ia, kind="stable")
                    ia, ib = ia[order], ib[order]
                    yield key, _take(pa.arrays, ia), _take(pb.arrays, ib), pa.index[ia]
                    rest_a, rest_b = np.ones(len(pa), bool), np.ones(len(pb), bool)
                    rest_a[ia], rest_b[ib] = False, False
                    pa, pb = pa.take(rest_a), pb.take(rest_b)
            for side, other, pend, name in ((a, b, pa, "A"), (b, a, pb, "B")):
                if pend is None:
                    continue
                # past the other log's horizon (or all, at the end): nothing can pair it now
                gone = pend.ticks < (float("inf") if finished else other.horizon(key))
                if gone.any():
                    unpaired(key, name, pend.take(gone), side.shift.get(key, 0))
                    pend = pend.take(~gone)
                side.pending[key] = pend
        if finished:
            return


class _FieldAcc:
    """One field's differences, accumulated slice by slice."""

    def __init__(self, name: str, tolerance: float, wrap_bits: int | None = None) -> None:
        self.name, self.tolerance = name, tolerance
        self.wrap_bits = wrap_bits  # a Timestamp: B - A wrapped to (-2^(bits-1), 2^(bits-1)]
        self.n = 0
        self.max_abs = 0.0
        self.total = 0.0
        self.differing = 0
        self.first: tuple[int, float, float, float] | None = None

    def add(self, a: np.ndarray, b: np.ndarray, times_a_s: np.ndarray, index_a: np.ndarray) -> None:
        av, bv = a.astype(np.float64), b.astype(np.float64)
        d = bv - av
        if self.name.endswith("_rad"):
            d = wrap_angle(d)
        elif self.wrap_bits is not None:
            span, half = float(1 << self.wrap_bits), float(1 << (self.wrap_bits - 1))
            d = half - np.mod(half - d, span)
        if not len(d):
            return
        absd = np.abs(d)
        over = absd > self.tolerance
        if over.any():
            k = int(np.argmax(over))  # pairs come in A's order, nearly: keep the earliest
            if self.first is None or int(index_a[k]) < self.first[0]:
                self.first = (int(index_a[k]), float(times_a_s[k]), float(av[k]), float(bv[k]))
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
    a: FlightSpec,
    b: FlightSpec,
    tolerances: Mapping[str, float] | None = None,
    default_tolerance: float = 0.0,
) -> DiffReport:
    """Compare logs `a` and `b` (each a file or the set of one split flight: `log.pieces`);
    `tolerances` maps field names (or 'channel:field') to thresholds.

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
        only: dict[tuple[tuple[str, str], str], int] = {}
        examples: dict[tuple[str, str], list[Unpaired]] = {}
        starts = {"A": la.start_ns, "B": lb.start_ns}

        offsets: dict[tuple[str, str], int] = {}

        def unpaired(key: tuple[str, str], side: str, pend: _Pending, shift: int) -> None:
            # one per datagram: a WAYPOINTS datagram's records share its place
            _, first = np.unique(pend.index, return_index=True)
            pend = pend.take(np.sort(first))
            only[key, side] = only.get((key, side), 0) + len(pend)
            named = examples.setdefault(key, [])
            for i in range(min(len(pend), _EXAMPLES - sum(u.side == side for u in named))):
                named.append(
                    Unpaired(
                        side,
                        int(pend.index[i]),
                        (int(pend.ticks[i]) + shift) * 1e-4,  # its own Timestamp
                        (int(pend.arrays.time_ns[i]) - starts[side]) / 1e9,
                    )
                )

        origin: tuple[int, int] | None = None  # the first pair's receive times
        for (direction, type_name), pa, pb, index_a in _paired_channels(
            la, lb, both, counts, unpaired, offsets
        ):
            name = f"{direction}/{type_name}"
            if origin is None:
                k = int(np.argmin(pa.time_ns))
                origin = int(pa.time_ns[k]), int(pb.time_ns[k])
            ta = (pa.time_ns - la.start_ns) / 1e9
            # receive times from the first packet the logs share: a recording started
            # later on the same flight shifts none of them
            ra, rb = (pa.time_ns - origin[0]) / 1e9, (pb.time_ns - origin[1]) / 1e9
            if name not in accs:
                names = [n for n in (pa.records.dtype.names or ()) if n != "timestamp"]
                bits = PACKET_FACTS[pa.ptype].width
                accs[name] = [
                    _FieldAcc(
                        f,
                        tol.get(f"{name}:{f}", tol.get(f, default_tolerance)),
                        bits if f == "timestamp" else None,
                    )
                    for f in (*names, "timestamp", LOG_TIME_FIELD)
                ]
            for acc in accs[name]:
                if acc.name == LOG_TIME_FIELD:
                    acc.add(ra, rb, ta, index_a)
                else:
                    acc.add(pa.records[acc.name], pb.records[acc.name], ta, index_a)
        a_name, b_name = la.name, lb.name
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
        ch = (direction, type_name)
        offset, modulo = offsets.get(ch, 0), None
        if type_name in PacketType.__members__:
            bits = PACKET_FACTS[PacketType[type_name]].width
            if bits < 32:
                span, half = 1 << bits, 1 << (bits - 1)
                offset, modulo = half - (half - offset) % span, span * 1e-4
        named = sorted(examples.get(ch, []), key=lambda u: (u.side, u.index))
        results.append(
            ChannelDiff(
                name,
                count_a,
                count_b,
                tuple(fields),
                only.get((ch, "A"), 0),
                only.get((ch, "B"), 0),
                tuple(named),
                offset * 1e-4,
                modulo if offset else None,
            )
        )
    return DiffReport(a_name, b_name, tuple(results), tol | {"*": default_tolerance})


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
