"""The child process that decompresses MCAP chunks for a reader (`log.inflater`), and the
zstd decompression into a given buffer that both share.

Run as a script (`python -P inflate_child.py FD SLOTS IN_BYTES OUT_BYTES`), never
imported by the child through `airobots.log`: that package's imports take 0.3 s of CPU,
and a replay starts one child per window. So this module needs only the standard
library and the compression packages. FD is a shared-memory file of SLOTS slots, each
IN_BYTES for a chunk record the reader copies in, then OUT_BYTES for its records. Jobs
(slot, record length) come on stdin, results (status, records length) go to stdout, one
at a time and in order; EOF on stdin (the reader closed or died) ends the child.
"""

from __future__ import annotations

import mmap
import os
import struct
import sys
from collections.abc import Callable

JOB = struct.Struct("<IQ")  # slot, length of the chunk record in its input area
RESULT = struct.Struct("<IQ")  # status, length of the records in the slot's output area
READY, DONE, FAILED = 0, 1, 2  # FAILED: the reader decompresses the chunk itself
_CHUNK_HEAD = struct.Struct("<BQQQQI")  # opcode, length, message start, end, size, crc
_U32 = struct.Struct("<I")
_U64 = struct.Struct("<Q")
_OP_CHUNK = 0x06


def zstd_into(data: bytes | memoryview, out: memoryview) -> int:
    """Decompress the zstd frame `data` into `out` (at most its length); the bytes
    written, or -1 if the frame holds more than `out` takes."""
    import zstandard

    # a fresh context per call: contexts are not thread-safe
    reader = zstandard.ZstdDecompressor().stream_reader(data)
    n, size = 0, len(out)
    while n < size:
        got = reader.readinto(out[n:])
        if not got:
            break
        n += got
    if reader.read(1):
        return -1
    return n


def _crc32() -> Callable[[memoryview], int]:
    try:  # as airobots.log.fast_crc, which this cannot import (see above)
        from isal.isal_zlib import crc32
    except ImportError:  # pragma: no cover - isal is a dependency; zlib gives the same values
        from zlib import crc32
    return crc32


def _inflate(
    slot: memoryview, raw_length: int, in_bytes: int, crc32: Callable[[memoryview], int]
) -> int:
    """Decompress the chunk record at the start of `slot` into its output area, CRC
    checked: the records' length, or -1 for anything the reader must look at itself (no
    chunk record, damage, a compression or size this does not serve)."""
    raw = slot[:raw_length]
    opcode, _, _, _, size, crc = _CHUNK_HEAD.unpack_from(raw)
    if opcode != _OP_CHUNK or size > len(slot) - in_bytes:
        return -1
    pos = _CHUNK_HEAD.size
    (name_len,) = _U32.unpack_from(raw, pos)
    compression = bytes(raw[pos + 4 : pos + 4 + name_len])
    pos += 4 + name_len
    (length,) = _U64.unpack_from(raw, pos)
    data = raw[pos + 8 : pos + 8 + length]
    out = slot[in_bytes : in_bytes + size]
    if compression == b"zstd":
        if zstd_into(data, out) != size:
            return -1
    elif compression == b"":
        if len(data) != size:
            return -1
        out[:] = data
    else:  # lz4 chunks are rare (the recorder writes zstd): the reader's own path
        return -1
    if crc and crc32(out) != crc:
        return -1
    return size


def _read_exactly(fd: int, n: int) -> bytes:
    out = b""
    while len(out) < n:
        got = os.read(fd, n - len(out))
        if not got:
            return b""
        out += got
    return out


def serve(fd: int, slots: int, in_bytes: int, out_bytes: int) -> None:
    """Answer the reader's jobs until its end of the job pipe closes."""
    slot_bytes = in_bytes + out_bytes
    crc32 = _crc32()
    if hasattr(os, "SCHED_BATCH"):
        # never preempt the reader when a job wakes this: on a busy machine the child
        # otherwise ran on the reader's core, in turn with it (a 5-minute stereo read spent
        # 1.5 s preempted); on a quiet one it gets the other core at once
        os.sched_setscheduler(0, os.SCHED_BATCH, os.sched_param(0))
    with mmap.mmap(fd, slots * slot_bytes) as shm, memoryview(shm) as view:
        os.write(1, RESULT.pack(READY, 0))
        while job := _read_exactly(0, JOB.size):
            slot, raw_length = JOB.unpack(job)
            at = slot * slot_bytes
            try:
                n = _inflate(view[at : at + slot_bytes], raw_length, in_bytes, crc32)
            except Exception:  # ZstdError, struct.error, ...: the reader says what it is
                n = -1
            status = DONE if n >= 0 else FAILED
            try:
                os.write(1, RESULT.pack(status, max(n, 0)))
            except OSError:  # the reader is gone
                return


if __name__ == "__main__":
    serve(*(int(arg) for arg in sys.argv[1:5]))
