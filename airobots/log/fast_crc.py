"""CRC-32 (the zlib polynomial MCAP uses) at several GB/s: ISA-L's carry-less multiply
kernels where the `isal` package is installed, else zlib's (about 1 GB/s). Every chunk
a reader decompresses and every chunk the recorder writes goes through it, so on a
long flight with cameras it costs as much as zstd unless it is fast."""

from __future__ import annotations

try:
    from isal.isal_zlib import crc32
except ImportError:  # pragma: no cover - isal is a dependency; zlib gives the same values
    from zlib import crc32

__all__ = ["crc32"]
