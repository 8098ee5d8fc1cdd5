"""`airobots dump`: a packet-level listing of a log, in arrival order, one line a packet."""

from __future__ import annotations

import csv
import io
import json
import math
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from typing import Any

from airobots.codecs import PACKET_FACTS, PacketType, decode
from airobots.codecs.text import format_packet, packet_to_json
from airobots.errors import LogError, PacketError
from airobots.log import layout
from airobots.log.reader import Datagram, FlightLog
from airobots.log.timebase import DatagramClock

FORMATS = ("text", "json", "csv")
CSV_COLUMNS = (
    "t_s",
    "time_ns",
    "direction",
    "type",
    "size",
    "src",
    "dst",
    "valid",
    "reason",
    "fields",
    "hex",
)


@dataclass(frozen=True)
class DumpFilter:
    """Which datagrams to list. Times in s from the start of the log."""

    types: tuple[str, ...] | None = None
    direction: str | None = None
    start_s: float | None = None
    end_s: float | None = None
    bad_only: bool = False

    def __post_init__(self) -> None:
        if self.direction is not None and self.direction not in layout.DIRECTIONS:
            raise LogError(f"direction must be 'in' or 'out', got {self.direction!r}")
        known = {t.name for t in PacketType} | {layout.UNKNOWN_TYPE}
        for name in self.types or ():
            if name not in known:
                raise LogError(
                    f"unknown packet type {name!r}; expected one of {', '.join(sorted(known))}"
                )
        for label, value in (("--start", self.start_s), ("--end", self.end_s)):
            if value is not None and not math.isfinite(value):
                raise LogError(f"{label} must be a finite time in s, got {value}")
        if self.start_s is not None and self.end_s is not None and self.end_s < self.start_s:
            raise LogError(f"--end ({self.end_s} s) is before --start ({self.start_s} s)")


def select(log: FlightLog, flt: DumpFilter) -> Iterator[Datagram]:
    """The datagrams of `log` that pass `flt`, in arrival order."""
    start_ns = None if flt.start_s is None else log.start_ns + round(flt.start_s * 1e9)
    end_ns = None if flt.end_s is None else log.start_ns + round(flt.end_s * 1e9) + 1
    for dg in log.datagrams(flt.types, flt.direction, start_ns, end_ns):
        if flt.bad_only and dg.valid:
            continue
        yield dg


def _with_pose(log: FlightLog, flt: DumpFilter) -> Iterator[Datagram]:
    """The datagrams of `flt`'s window and types, both directions, POSE among them."""
    start_ns = None if flt.start_s is None else log.start_ns + round(flt.start_s * 1e9)
    end_ns = None if flt.end_s is None else log.start_ns + round(flt.end_s * 1e9) + 1
    types = None if flt.types is None else (*flt.types, PacketType.POSE.name)
    return log.datagrams(types, None, start_ns, end_ns)


def sim_clock(log: FlightLog, flt: DumpFilter) -> DatagramClock:
    """The sim time of each datagram `select(log, flt)` yields, by the log's one time base
    (`timebase.sim_clocks`): a first pass over the same window, POSE included (the anchor)."""
    widths = {t.name: (int(t), f.width) for t, f in PACKET_FACTS.items()}
    clock = DatagramClock(widths)
    for dg in _with_pose(log, flt):
        clock.add(dg.receive_time_ns, dg.direction, dg.packet_type, dg.data, dg.valid)
    clock.finish()
    return clock


def rows_of(log: FlightLog, flt: DumpFilter, with_hex: bool, sim: bool) -> Iterator[dict[str, Any]]:
    """The rows of `select(log, flt)`; with `sim`, each with its sim time (`sim_s`)."""
    if not sim:
        for dg in select(log, flt):
            yield row(dg, log.start_ns, with_hex)
        return
    clock = sim_clock(log, flt)
    # the first pass's datagrams again, in its order: the clock answers each in turn
    for dg in _with_pose(log, flt):
        sim_ns = clock.sim_ns(dg.receive_time_ns, dg.direction, dg.packet_type, dg.data, dg.valid)
        if flt.types is not None and dg.packet_type not in flt.types:
            continue
        if flt.direction is not None and dg.direction != flt.direction:
            continue
        if flt.bad_only and dg.valid:
            continue
        yield row(dg, log.start_ns, with_hex, sim=True, sim_ns=sim_ns)


def _addr(a: tuple[str, int]) -> str:
    host, port = a
    return f"[{host}]:{port}" if ":" in host else f"{host}:{port}"


def row(
    dg: Datagram, t0_ns: int, with_hex: bool, sim: bool = False, sim_ns: int | None = None
) -> dict[str, Any]:
    """One datagram as a flat dict (decoded fields when valid); with `sim`, its sim time
    `sim_s` (s; None when the log has none to give: `DatagramClock`)."""
    fields: Any = None
    text = ""
    if dg.valid:
        try:
            packet = decode(dg.data)
            fields = packet_to_json(packet)["fields"]
            text = format_packet(packet).split(" ", 1)[1] if " " in format_packet(packet) else ""
        except PacketError as err:  # recorded valid by another codec version
            text = f"now rejected: {err.reason}"
    out: dict[str, Any] = {
        "t_s": (dg.receive_time_ns - t0_ns) / 1e9,
        "time_ns": dg.receive_time_ns,
        "direction": dg.direction,
        "type": dg.packet_type,
        "size": len(dg.data),
        "src": _addr(dg.src),
        "dst": _addr(dg.dst),
        "valid": dg.valid,
        "reason": dg.reject_reason,
        "fields": fields,
        "_text": text,
    }
    if sim:
        out["sim_s"] = None if sim_ns is None else sim_ns / 1e9
    if with_hex:
        out["hex"] = dg.data.hex()
    return out


def format_rows(
    rows: Iterable[dict[str, Any]], fmt: str, with_hex: bool, sim: bool = False
) -> Iterator[str]:
    """Lines of text, JSON objects or CSV (with a header line); `sim`: the rows' sim times
    (a `sim_s` column after `t_s`, text 'sim <s>'; none to give: text '-', JSON null, CSV
    empty)."""
    if fmt not in FORMATS:
        raise LogError(f"format must be one of {', '.join(FORMATS)}, got {fmt!r}")
    if fmt == "csv":
        cols = [c for c in CSV_COLUMNS if with_hex or c != "hex"]
        if sim:
            cols.insert(1, "sim_s")
        yield ",".join(cols)
        for r in rows:
            buf = io.StringIO()
            values = dict(r)
            values["fields"] = (
                json.dumps(r["fields"], separators=(",", ":")) if r["fields"] is not None else ""
            )
            csv.writer(buf, lineterminator="").writerow([values.get(c, "") for c in cols])
            yield buf.getvalue()
        return
    for r in rows:
        if fmt == "json":
            yield json.dumps(
                {k: v for k, v in r.items() if not k.startswith("_")}, separators=(",", ":")
            )
            continue
        status = "ok" if r["valid"] else f"REJECTED {r['reason']}"
        sim_text = ""
        if "sim_s" in r:  # None: the log has no clock for it
            sim_text = " sim " + ("-" if r["sim_s"] is None else f"{r['sim_s']:.4f}").rjust(11)
        line = (
            f"{r['t_s']:12.6f}{sim_text} {r['direction']:<3} {r['type']:<9} {r['size']:5d} B "
            f"{r['src']} -> {r['dst']} {status}"
        )
        if r["_text"]:
            line += f" {r['_text']}"
        if with_hex:
            line += f" hex={r['hex']}"
        yield line
