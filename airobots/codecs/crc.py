"""CRC-16/CCITT-FALSE, the checksum that ends every packet.

poly 0x1021, init 0xFFFF, no reflection, xorout 0; check value of b"123456789"
is 0x29B1. `binascii.crc_hqx` is exactly this CRC, in C.
"""

from __future__ import annotations

import binascii

import numpy as np

CRC_INIT = 0xFFFF
CRC_CHECK_VALUE = 0x29B1


def crc16(data: bytes | bytearray | memoryview) -> int:
    """CRC-16/CCITT-FALSE of `data`."""
    return binascii.crc_hqx(data, CRC_INIT)


def _table() -> np.ndarray:
    table = np.zeros(256, dtype=np.uint16)
    for byte in range(256):
        crc = byte << 8
        for _ in range(8):
            crc = ((crc << 1) ^ 0x1021) if crc & 0x8000 else (crc << 1)
        table[byte] = crc & 0xFFFF
    return table


_TABLE = _table()


def _table16(table8: np.ndarray) -> np.ndarray:
    # Two table steps fused: the register after shifting in a 16-bit word w
    # from zero is T8[T8[w >> 8] >> 8 ^ (w & 0xFF)] ^ (T8[w >> 8] << 8).
    words = np.arange(65536, dtype=np.uint32)
    first = table8[words >> 8].astype(np.uint32)
    second = table8[((first >> 8) ^ (words & 0xFF)) & 0xFF].astype(np.uint32)
    return (((first << 8) & 0xFFFF) ^ second).astype(np.uint16)


_TABLE16 = _table16(_TABLE)


def crc16_rows(rows: np.ndarray) -> np.ndarray:
    """CRC of every row of a (N, L) uint8 array, as (N,) uint16.

    Serial along a row but vectorised across rows: L/2 numpy gathers (a
    16-bit table) for N packets, which is what makes batch decoding of whole
    logs fast.
    """
    if rows.ndim != 2:
        raise ValueError(f"expected a 2-D byte array, got shape {rows.shape}")
    n, length = rows.shape
    crc = np.full(n, CRC_INIT, dtype=np.uint16)
    if length % 2:
        # one leading byte through the 8-bit table, the rest in 16-bit words
        idx = (crc >> np.uint16(8)) ^ rows[:, 0].astype(np.uint16)
        crc = (crc << np.uint16(8)) ^ _TABLE[idx]
        rows = rows[:, 1:]
        length -= 1
    # column-major big-endian words: each step reads one contiguous column
    words = np.ascontiguousarray(rows).view(">u2").T.astype(np.uint16, order="C")
    for col in range(length // 2):
        crc = _TABLE16[crc ^ words[col]]
    return crc
