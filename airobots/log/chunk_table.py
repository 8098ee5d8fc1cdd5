"""The chunk index of an MCAP file as a compact table: ~46 B a chunk, not a Python object.

An hour of stereo is 36,001 chunks, a day 860,000; as objects (four ints, a shared channel
set, the chunk's (channel, MessageIndex offset) pairs as bytes) they held ~0.45 kB each, 17 MB
for the hour, 400 MB for the day. Here each chunk is a row of numpy columns (time span,
where it lies, its channel set's number) and its message index offsets stay in the mapped
file, in its ChunkIndex record, read when the chunk is visited: a `ChunkRef` is built for the
chunk a reader is on, never for all of them.
"""

from __future__ import annotations

import mmap
import struct
from array import array
from collections.abc import Iterator
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

# a ChunkIndex record's start: message start and end time, chunk offset and length, and the
# byte length of its map of (channel, MessageIndex offset) pairs, which follows
CHUNK_INDEX_HEAD = struct.Struct("<QQQQI")
_INDEX_PAIR = struct.Struct("<HQ")
_U64_END = 1 << 64


@dataclass(frozen=True, slots=True)
class ChunkRef:
    """Where one chunk lies and what time span its messages cover (ns): the chunk a reader
    is on, built from its `ChunkTable` row. Its message index offsets stay packed as the
    summary holds them."""

    start_ns: int
    end_ns: int
    offset: int
    length: int
    channels: frozenset[int]  # empty: not known (a file without chunk indexes), any
    index_map: bytes = b""  # (u16 channel, u64 offset of its MessageIndex record) pairs

    @property
    def index_offsets(self) -> dict[int, int]:
        """Channel -> file offset of its MessageIndex record."""
        return dict(_INDEX_PAIR.iter_unpack(self.index_map))


@lru_cache(maxsize=64)
def _pairs(count: int) -> struct.Struct:
    """`count` (channel, offset) pairs in one struct call."""
    return struct.Struct("<" + "HQ" * count)


def map_channels(buf: bytes | mmap.mmap, at: int, length: int) -> tuple[int, ...]:
    """The channel ids of the (u16 channel, u64 offset) map of `length` bytes at `at`."""
    count = length // _INDEX_PAIR.size
    if count <= 64:
        return _pairs(count).unpack_from(buf, at)[0::2]
    return tuple(cid for cid, _ in _INDEX_PAIR.iter_unpack(buf[at : at + length]))


class ChunkTableBuilder:
    """Rows appended in the order records are found (compact arrays, no object a chunk);
    `build` sorts them by file offset."""

    def __init__(self, buf: mmap.mmap | bytes | None = None) -> None:
        self._buf = buf
        self._u64 = [array("Q") for _ in range(5)]  # start, end, offset, length, map_at
        self._set_id = array("I")
        self._map_len = array("I")
        self._set_of: dict[tuple[int, ...] | frozenset[int], int] = {}
        self._sets: list[frozenset[int]] = []

    def __len__(self) -> int:
        return len(self._set_id)

    def _set(self, key: tuple[int, ...] | frozenset[int]) -> int:
        sid = self._set_of.get(key)
        if sid is None:
            channels = frozenset(key)
            # two orders of one set share its number too
            sid = self._set_of.get(channels)
            if sid is None:
                sid = len(self._sets)
                self._sets.append(channels)
                self._set_of[channels] = sid
            self._set_of[key] = sid
        return sid

    def add(
        self,
        start_ns: int,
        end_ns: int,
        offset: int,
        length: int,
        channels: tuple[int, ...] | frozenset[int],
        map_at: int = 0,
        map_len: int = 0,
    ) -> None:
        """One chunk: its span (ns), record offset and length, channels, and where in the
        file its ChunkIndex's message index offsets map lies (0, 0: none)."""
        start, end, at, size, maps = self._u64
        start.append(start_ns)
        end.append(end_ns)
        at.append(offset)
        size.append(length)
        maps.append(map_at)
        self._set_id.append(self._set(channels))
        self._map_len.append(map_len)

    def build(self) -> ChunkTable:
        """The table, rows in file order."""
        n = len(self)
        wide = np.empty((n, len(self._u64)), np.uint64)
        for k, column in enumerate(self._u64):
            if n:
                wide[:, k] = np.frombuffer(column, np.uint64)
        narrow = np.empty((n, 2), np.uint32)
        for k, column in enumerate((self._set_id, self._map_len)):
            if n:
                narrow[:, k] = np.frombuffer(column, np.uint32)
        offset = wide[:, 2]
        if n > 1 and bool((offset[1:] < offset[:-1]).any()):
            order = np.argsort(offset, kind="stable")
            wide, narrow = wide[order], narrow[order]
        return ChunkTable(wide, narrow, tuple(self._sets), self._buf)


class ChunkTable:
    """The chunks of an MCAP file in file order, one row each (numpy columns): the span of
    their messages' log times (ns), where their records lie, the number of their channel
    set in `sets` (shared: a flight has a few), and where the file holds their ChunkIndex
    record's message index offsets map. `table[i]` is row i as a ChunkRef, its map read
    from the file; iterating builds one at a time."""

    __slots__ = (
        "_buf",
        "_narrow",
        "_wide",
        "end_ns",
        "length",
        "map_at",
        "map_len",
        "offset",
        "set_id",
        "sets",
        "start_ns",
    )

    def __init__(
        self,
        wide: np.ndarray,
        narrow: np.ndarray,
        sets: tuple[frozenset[int], ...],
        buf: mmap.mmap | bytes | None,
    ) -> None:
        # a row's fields in two reads (`tolist`), not one numpy scalar each: a visit's cost
        self._wide, self._narrow = wide, narrow  # (n, 5) uint64, (n, 2) uint32
        self.start_ns, self.end_ns = wide[:, 0], wide[:, 1]  # uint64 column views
        self.offset, self.length, self.map_at = wide[:, 2], wide[:, 3], wide[:, 4]
        self.set_id, self.map_len = narrow[:, 0], narrow[:, 1]  # uint32: into `sets`; 0: no map
        self.sets = sets
        self._buf = buf  # the mapped file the maps are read from

    def __len__(self) -> int:
        return len(self._wide)

    def __getitem__(self, i: int) -> ChunkRef:
        return self.visit(i)[0]

    def visit(self, i: int) -> tuple[ChunkRef, int]:
        """Row i as a ChunkRef, and where its message index offsets map (`index_map`, read
        from the file) lies in the file."""
        n = len(self._wide)
        if not -n <= i < n:
            raise IndexError(f"chunk {i} of {n}")
        start_ns, end_ns, offset, length, at = self._wide[i].tolist()
        set_id, size = self._narrow[i].tolist()
        buf = self._buf
        index_map = bytes(buf[at : at + size]) if size and buf is not None else b""
        return ChunkRef(start_ns, end_ns, offset, length, self.sets[set_id], index_map), at

    def __iter__(self) -> Iterator[ChunkRef]:
        for i in range(len(self._wide)):
            yield self[i]

    @property
    def nbytes(self) -> int:
        """The bytes its columns hold (the channel sets aside)."""
        return int(self._wide.nbytes + self._narrow.nbytes)

    def select(self, channel_ids: set[int], start_ns: int | None, end_ns: int | None) -> np.ndarray:
        """The rows (int64, in file order) of the chunks that may hold messages of these
        channels with start_ns <= log time < end_ns: a chunk of unknown channels may."""
        lo = max(start_ns, 0) if start_ns is not None else 0
        hi = end_ns if end_ns is not None else _U64_END
        if hi <= 0 or lo >= _U64_END:
            return np.empty(0, np.int64)
        wanted = np.array([not s or bool(channel_ids & s) for s in self.sets], dtype=bool)
        keep = wanted[self.set_id] if len(wanted) else np.zeros(len(self), dtype=bool)
        # uint64 scalars: times beyond int64 compare exactly
        if lo > 0:
            keep &= self.end_ns >= np.uint64(lo)
        if hi < _U64_END:
            keep &= self.start_ns < np.uint64(hi)
        return np.flatnonzero(keep).astype(np.int64, copy=False)
