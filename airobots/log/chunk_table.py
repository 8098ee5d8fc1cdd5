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
        columns = [np.frombuffer(a, dtype=np.uint64) if len(a) else _EMPTY_U64 for a in self._u64]
        set_id = np.frombuffer(self._set_id, np.uint32) if len(self) else _EMPTY_U32
        map_len = np.frombuffer(self._map_len, np.uint32) if len(self) else _EMPTY_U32
        offset = columns[2]
        if len(offset) > 1 and bool((offset[1:] < offset[:-1]).any()):
            order = np.argsort(offset, kind="stable")
            columns = [c[order] for c in columns]
            set_id, map_len = set_id[order], map_len[order]
        start, end, offset, length, map_at = columns
        return ChunkTable(
            start, end, offset, length, set_id, map_at, map_len, tuple(self._sets), self._buf
        )


_EMPTY_U64 = np.empty(0, np.uint64)
_EMPTY_U32 = np.empty(0, np.uint32)


class ChunkTable:
    """The chunks of an MCAP file in file order, one row each (numpy columns): the span of
    their messages' log times (ns), where their records lie, the number of their channel
    set in `sets` (shared: a flight has a few), and where the file holds their ChunkIndex
    record's message index offsets map. `table[i]` is row i as a ChunkRef, its map read
    from the file; iterating builds one at a time."""

    __slots__ = (
        "_buf",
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
        start_ns: np.ndarray,
        end_ns: np.ndarray,
        offset: np.ndarray,
        length: np.ndarray,
        set_id: np.ndarray,
        map_at: np.ndarray,
        map_len: np.ndarray,
        sets: tuple[frozenset[int], ...],
        buf: mmap.mmap | bytes | None,
    ) -> None:
        self.start_ns, self.end_ns = start_ns, end_ns  # uint64
        self.offset, self.length = offset, length  # uint64
        self.set_id = set_id  # uint32, into `sets`
        self.map_at, self.map_len = map_at, map_len  # uint64, uint32; 0 length: no map
        self.sets = sets
        self._buf = buf  # the mapped file the maps are read from

    @classmethod
    def empty(cls) -> ChunkTable:
        """No chunks."""
        return ChunkTableBuilder().build()

    def __len__(self) -> int:
        return len(self.offset)

    def __getitem__(self, i: int) -> ChunkRef:
        n = len(self.offset)
        if i < 0:
            i += n
        if not 0 <= i < n:
            raise IndexError(f"chunk {i} of {n}")
        index_map = b""
        size = int(self.map_len[i])
        if size and self._buf is not None:
            at = int(self.map_at[i])
            index_map = bytes(self._buf[at : at + size])
        return ChunkRef(
            int(self.start_ns[i]),
            int(self.end_ns[i]),
            int(self.offset[i]),
            int(self.length[i]),
            self.sets[int(self.set_id[i])],
            index_map,
        )

    def __iter__(self) -> Iterator[ChunkRef]:
        for i in range(len(self.offset)):
            yield self[i]

    @property
    def nbytes(self) -> int:
        """The bytes its columns hold (the channel sets aside)."""
        columns = (self.start_ns, self.end_ns, self.offset, self.length, self.set_id)
        return sum(c.nbytes for c in (*columns, self.map_at, self.map_len))

    def map_span(self, i: int) -> tuple[int, int]:
        """Where row i's message index offsets map lies in the file, [start, end) (0, 0:
        it has none)."""
        at = int(self.map_at[i])
        return at, at + int(self.map_len[i])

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
