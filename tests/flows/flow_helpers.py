"""Helpers of the flows tests: copy a log with edits, free UDP ports."""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from pathlib import Path

from airobots.log.reader import Datagram, open_log
from airobots.recorder.flight_recorder import FlightRecorder, RecorderConfig

GOLDEN = Path(__file__).resolve().parents[1] / "golden"

# an edit returns the datagrams to write in place of one (none: drop it)
Edit = Callable[[int, Datagram], list[Datagram]]


def wrench_first(dgs: list[Datagram]) -> list[Datagram]:
    """Every EEFORCE followed by its WRENCH swapped, arrival times kept in place (a `reorder`)."""
    out = list(dgs)
    for i in range(len(out) - 1):
        a, b = out[i], out[i + 1]
        if a.packet_type == "EEFORCE" and b.packet_type == "WRENCH":
            out[i] = dataclasses.replace(b, receive_time_ns=a.receive_time_ns)
            out[i + 1] = dataclasses.replace(a, receive_time_ns=b.receive_time_ns)
    return out


def keep(index: int, dg: Datagram) -> list[Datagram]:
    """The identity edit."""
    return [dg]


def copy_log(
    src: Path,
    dst: Path,
    edit: Edit = keep,
    attachments: bool = True,
    reorder: Callable[[list[Datagram]], list[Datagram]] | None = None,
    metadata: dict[str, str] | None = None,
    replace_files: dict[str, bytes] | None = None,
) -> Path:
    """Write `src`'s datagrams (edited, optionally reordered) and files into a new log `dst`."""
    tmp = dst.parent / f"{dst.stem}_files"
    tmp.mkdir(exist_ok=True)
    with open_log(src) as log:
        meta = dict(log.metadata.get("airobots", {})) | dict(metadata or {})
        dgs = list(log.datagrams())
        files = []
        if attachments:
            for att in log.attachments.values():
                p = tmp / att.name
                p.write_bytes((replace_files or {}).get(att.name, att.data))
                files.append(p)
    out: list[Datagram] = []
    for i, dg in enumerate(dgs):
        out.extend(edit(i, dg))
    if reorder is not None:
        out = reorder(out)
    with FlightRecorder(
        dst, RecorderConfig(decoded=False), metadata=meta, attachments=files
    ) as rec:
        for dg in out:
            rec.record(dg.direction, dg.data, dg.src, dg.dst, dg.receive_time_ns)
    return dst
