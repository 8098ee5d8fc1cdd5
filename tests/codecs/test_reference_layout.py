"""REFERENCE (609) is not in PROTOCOL.md's table: docs/architecture.md gives its layout,
and it must be the one the codec packs (size, type, every field at its offset)."""

from __future__ import annotations

import re
import struct
from pathlib import Path

from airobots.codecs import PacketType, Reference, decode
from airobots.codecs.crc import crc16

DOC = Path(__file__).parents[2] / "docs" / "architecture.md"


def _doc_rows() -> dict[str, tuple[int, str]]:
    """Field name -> (offset, type) from the REFERENCE layout table."""
    text = DOC.read_text()
    table = text[text.index("| Offset | Field | Type | Unit |") :].split("\n\n")[0]
    rows: dict[str, tuple[int, str]] = {}
    for line in table.splitlines()[2:]:
        offsets, names, kind = (c.strip() for c in line.strip("|").split("|")[:3])
        for off, name in zip(offsets.split(", "), names.split(", "), strict=True):
            rows[name] = (int(off), kind)
    return rows


def test_the_documented_layout_is_the_codecs() -> None:
    rows = _doc_rows()
    assert list(rows) == ["Length", "Type", "X", "Y", "Z", "Yaw", "Phase", "Timestamp", "CRC"]
    assert re.search(r"\| 609 \| REFERENCE \| 32 \|.*\| 36 B \|", DOC.read_text())
    ref = Reference(2.0, -0.25, -1.2, 1.570796, 2816, 123456)
    data = ref.pack()
    assert len(data) == 36 and PacketType.REFERENCE == 609
    fmt = {"uint32": "<I", "int32": "<i"}
    got = {name: struct.unpack_from(fmt[kind], data, off)[0] for name, (off, kind) in rows.items()}
    assert got["Length"] == 36 and got["Type"] == 609
    micro = (got["X"], got["Y"], got["Z"], got["Yaw"])
    assert micro == (2_000_000, -250_000, -1_200_000, 1_570_796)
    assert (got["Phase"], got["Timestamp"]) == (2816, 123456)
    assert got["CRC"] == crc16(data[:32])
    assert decode(data) == ref
