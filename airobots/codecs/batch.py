"""Batch decoding: many datagrams of one type into a numpy structured array.

For a whole log: size, Length, Type, CRC and ranges are checked with vector
operations over all rows at once; only the rejected few go through the
single-packet decoder, to name their reason.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from airobots.codecs.crc import crc16_rows
from airobots.codecs.dispatch import PACKET_CLASSES, decode
from airobots.codecs.images import ImageFragment
from airobots.codecs.packets import FixedPacket
from airobots.codecs.types import PacketType
from airobots.codecs.waypoints import Waypoints
from airobots.errors import PacketError


@dataclass(frozen=True)
class Batch:
    """Decoded records, where each came from, and what was rejected.

    `records` has the packet's fields in physical units (counts as int64);
    `index[i]` is the position in the input of `records[i]` (for WAYPOINTS,
    one record per waypoint, so an index repeats); `rejected` counts by reason.
    """

    records: np.ndarray
    index: np.ndarray
    rejected: dict[str, int]

    def __len__(self) -> int:
        return len(self.records)


def record_dtype(ptype: PacketType) -> np.dtype:
    """The dtype of decoded records of one packet type."""
    cls = PACKET_CLASSES[ptype]
    if cls is Waypoints:
        cols = [("count", "<i8"), ("id", "<i8")]
        cols += [(n, "<f8") for n in ("x_m", "y_m", "z_m", "yaw_rad", "hold_s")]
        return np.dtype([*cols, ("timestamp", "<i8")])
    return np.dtype([(spec.name, "<f8" if spec.per_unit else "<i8") for spec in cls.WIRE])


def decode_batch(
    ptype: PacketType,
    datagrams: Sequence[bytes | bytearray | memoryview],
    empty_lists: bool = False,
) -> Batch:
    """Decode many datagrams that should all be of type `ptype`. `empty_lists`: a WAYPOINTS
    datagram without waypoints is one record of count 0 (zeros, its Timestamp), so that
    every valid datagram has a record (a reader pairing packets by Timestamp)."""
    cls = PACKET_CLASSES[ptype]
    if not issubclass(cls, FixedPacket):
        return _decode_variable(ptype, datagrams, empty_lists)
    n = len(datagrams)
    size = cls.SIZE
    sizes = np.fromiter(map(len, datagrams), dtype=np.int64, count=n)
    right_size = sizes == size
    if right_size.all():
        candidates = np.arange(n)
        buffer = b"".join(datagrams)
    else:
        candidates = np.flatnonzero(right_size)
        buffer = b"".join([datagrams[i] for i in candidates.tolist()])
    rows = np.frombuffer(buffer, dtype=np.uint8).reshape(-1, size)
    return decode_rows(ptype, rows, candidates, datagrams)


def decode_rows(
    ptype: PacketType,
    rows: np.ndarray,
    positions: np.ndarray | None = None,
    originals: Sequence[bytes | bytearray | memoryview] | None = None,
) -> Batch:
    """Decode an (N, SIZE) uint8 array of same-size datagrams of one fixed-size type.

    `positions` are the rows' places in `originals` (the whole input, to find
    and name the rejected ones); both default to the rows themselves.
    """
    cls = PACKET_CLASSES[ptype]
    if not issubclass(cls, FixedPacket):
        raise PacketError("bad_size", f"{ptype.name} has no fixed size; use decode_batch")
    if positions is None:
        positions = np.arange(len(rows))
    rows = np.ascontiguousarray(rows, dtype=np.uint8)
    word = np.dtype("<u2") if cls.WIDTH == 16 else np.dtype("<i4")
    ints = rows.view(word).reshape(len(rows), cls.SIZE // word.itemsize)
    fields_ = ints[:, 2:-1]
    good = (ints[:, 0] == cls.SIZE) & (ints[:, 1] == int(cls.TYPE))
    crc = ints[:, -1].astype(np.int64) & (0xFFFF if cls.WIDTH == 16 else 0xFFFFFFFF)
    good &= crc == crc16_rows(rows[:, : cls._CRC_OFFSET])
    # one pass over the field matrix for every range; a 32-bit unsigned value
    # past 2**31 reads negative here and fails its (non-negative) bound too
    info = np.iinfo(word)
    full_unsigned = [cls.WIDTH == 32 and (s.lo, s.hi) == (0, 0xFFFFFFFF) for s in cls.WIRE]
    lo = np.array(
        [
            int(info.min) if full else max(s.lo, int(info.min))
            for s, full in zip(cls.WIRE, full_unsigned, strict=True)
        ],
        dtype=np.int64,
    )
    hi = np.array(
        [
            int(info.max) if full else min(s.hi, int(info.max))
            for s, full in zip(cls.WIRE, full_unsigned, strict=True)
        ],
        dtype=np.int64,
    )
    checked = np.flatnonzero((lo > info.min) | (hi < info.max))
    if len(checked):
        sub = fields_[:, checked]
        good &= ((sub >= lo[checked].astype(word)) & (sub <= hi[checked].astype(word))).all(axis=1)
    rejected: dict[str, int] = {}
    total = len(originals) if originals is not None else len(rows)
    accepted = np.zeros(total, dtype=bool)
    accepted[positions[good]] = True
    for pos in np.flatnonzero(~accepted).tolist():
        data = originals[pos] if originals is not None else rows[pos].tobytes()
        try:
            decode(data)
            reason = "unknown_type"  # a valid packet, but of another type than asked for
        except PacketError as err:
            reason = err.reason
        rejected[reason] = rejected.get(reason, 0) + 1
    if not good.all():
        fields_ = fields_[good]
    # the same words read unsigned: 32-bit counts and timestamps use the whole uint32
    unsigned = fields_.view(np.uint32) if cls.WIDTH == 32 else fields_
    if not any(spec.per_unit for spec in cls.WIRE):
        # counts only (CINPUTS, JOYSTICK, OMEGA, SIMCTL): one widening copy, no float pass
        records = np.empty(len(fields_), dtype=record_dtype(ptype))
        records.view(np.int64).reshape(len(fields_), len(cls.WIRE))[...] = unsigned
        return Batch(records, positions[good], rejected)
    # One vector pass for every column: (raw - offset) / per_unit, the same
    # correctly rounded division as the single-packet decoder, straight from
    # the wire words (physical 32-bit fields are int32: _bind sees to it);
    # counts are then written back as int64 over the same 8-byte slots.
    offsets = np.array([spec.offset for spec in cls.WIRE], dtype=np.float64)
    divisors = np.array([spec.per_unit or 1 for spec in cls.WIRE], dtype=np.float64)
    values = np.empty((len(fields_), len(cls.WIRE)), dtype=np.float64)
    if offsets.any():
        np.subtract(fields_, offsets, out=values)
        np.divide(values, divisors, out=values)
    else:
        np.divide(fields_, divisors, out=values)
    as_int = values.view(np.int64)
    for j, spec in enumerate(cls.WIRE):
        if not spec.per_unit:
            as_int[:, j] = unsigned[:, j]
    records = values.view(record_dtype(ptype)).reshape(-1)
    return Batch(records, positions[good], rejected)


def _decode_variable(
    ptype: PacketType, datagrams: Sequence[bytes | bytearray | memoryview], empty_lists: bool
) -> Batch:
    rows: list[tuple[object, ...]] = []
    index: list[int] = []
    rejected: dict[str, int] = {}
    for pos, data in enumerate(datagrams):
        try:
            packet = decode(data)
        except PacketError as err:
            rejected[err.reason] = rejected.get(err.reason, 0) + 1
            continue
        if ptype != packet.TYPE:
            rejected["unknown_type"] = rejected.get("unknown_type", 0) + 1
            continue
        if isinstance(packet, Waypoints):
            if empty_lists and not packet.waypoints:
                rows.append((0, 0, 0.0, 0.0, 0.0, 0.0, 0.0, packet.timestamp))
                index.append(pos)
            for wp in packet.waypoints:
                n = len(packet.waypoints)
                rows.append(
                    (n, wp.id, wp.x_m, wp.y_m, wp.z_m, wp.yaw_rad, wp.hold_s, packet.timestamp)
                )
                index.append(pos)
        elif isinstance(packet, ImageFragment):
            rows.append(packet.raw())
            index.append(pos)
    records = (
        np.array(rows, dtype=record_dtype(ptype)) if rows else np.empty(0, record_dtype(ptype))
    )
    return Batch(records, np.array(index, dtype=np.int64), rejected)
