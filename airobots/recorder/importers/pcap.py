"""pcap and pcapng captures (tcpdump, Wireshark) -> recorder, UDP datagrams only.

dpkt reads the file formats and Ethernet (with VLAN tags); the other link
layers (BSD loopback, Linux cooked SLL and SLL2, raw IP) and the IPv4/IPv6
headers are parsed here, because only their payload offsets matter.
Fragmented IPv4 and IPv6 datagrams are reassembled.

Times: pcapng and nanosecond pcap files keep exact ns; microsecond pcap
files are exact to the microsecond.
"""

from __future__ import annotations

import ipaddress
import struct
from collections.abc import Iterator
from decimal import Decimal
from pathlib import Path
from typing import Any

import dpkt

from airobots.errors import LogError
from airobots.recorder.flight_recorder import FlightRecorder
from airobots.recorder.importers import ImportReport, log_time_ok

DLT_NULL = 0
DLT_EN10MB = 1
DLT_RAW = 12  # some BSDs
DLT_RAW_ALT = 14
DLT_LOOP = 108
DLT_LINKTYPE_RAW = 101
DLT_LINUX_SLL = 113
DLT_IPV4 = 228
DLT_IPV6 = 229
DLT_LINUX_SLL2 = 276

ETH_IPV4 = 0x0800
ETH_IPV6 = 0x86DD
UDP = 17
IPV6_FRAGMENT = 44
IPV6_EXTENSIONS = {
    0,
    43,
    60,
    135,
    139,
    140,
}  # hop-by-hop, routing, destination, mobility, HIP, shim6

Packet = tuple[int, bytes]  # (time ns, link-layer frame)


def _pcapng_packets(reader: Any) -> Iterator[tuple[int, bytes]]:
    """(time ns, frame) of a pcapng file, times exact: dpkt's own iterator
    turns them into float seconds, which rounds nanoseconds away."""
    f = reader._Reader__f
    le = reader._Reader__le
    divisor = int(reader._divisor)
    offset_ns = int(reader._tsoffset) * 1_000_000_000
    head = struct.Struct("<II" if le else ">II")
    while True:
        buf = f.read(8)
        if len(buf) < 8:
            return
        blk_type, blk_len = head.unpack(buf)
        buf += f.read(blk_len - 8)
        if len(buf) < blk_len:
            raise ValueError("pcapng block cut short")
        if blk_type == dpkt.pcapng.PCAPNG_BT_EPB:
            epb = (
                dpkt.pcapng.EnhancedPacketBlockLE(buf)
                if le
                else dpkt.pcapng.EnhancedPacketBlock(buf)
            )
            ticks = (epb.ts_high << 32) | epb.ts_low
            yield offset_ns + ticks * 1_000_000_000 // divisor, bytes(epb.pkt_data)
        elif blk_type == dpkt.pcapng.PCAPNG_BT_PB:
            pb = dpkt.pcapng.PacketBlockLE(buf) if le else dpkt.pcapng.PacketBlock(buf)
            ticks = (pb.ts_high << 32) | pb.ts_low
            yield offset_ns + ticks * 1_000_000_000 // divisor, bytes(pb.pkt_data)


def _pcap_packets(reader: Any) -> Iterator[tuple[int, bytes]]:
    """(time ns, frame) of a pcap file: exact for nanosecond files, microseconds otherwise."""
    for ts, frame in reader:
        if isinstance(ts, Decimal):
            yield int(ts * 1_000_000_000), bytes(frame)
        else:
            yield round(ts * 1e6) * 1000, bytes(frame)


def _open(path: Path) -> tuple[Any, int, Iterator[tuple[int, bytes]]]:
    """(reader, link type, packets)."""
    f = open(path, "rb")  # noqa: SIM115 - closed by the caller through reader
    head = f.read(4)
    f.seek(0)
    try:
        if head == b"\x0a\x0d\x0d\x0a":
            reader: Any = dpkt.pcapng.Reader(f)
            packets = _pcapng_packets(reader)
        else:
            reader = dpkt.pcap.Reader(f)
            packets = _pcap_packets(reader)
    except (ValueError, dpkt.dpkt.Error) as err:
        f.close()
        raise LogError(f"{path.name} is not a pcap or pcapng capture: {err}") from err
    return reader, int(reader.datalink()), packets


def _network_payload(linktype: int, frame: bytes) -> tuple[int, bytes] | None:
    """(ethertype, network-layer bytes) of a link-layer frame, None if not IP."""
    if linktype in (DLT_NULL, DLT_LOOP):
        if len(frame) < 4:
            return None
        family = struct.unpack("<I" if linktype == DLT_NULL else ">I", frame[:4])[0]
        if family == 2:
            return ETH_IPV4, frame[4:]
        if family in (10, 24, 28, 30):  # AF_INET6 on Linux, BSDs, macOS
            return ETH_IPV6, frame[4:]
        # pcap of the other byte order
        family = struct.unpack(">I" if linktype == DLT_NULL else "<I", frame[:4])[0]
        if family == 2:
            return ETH_IPV4, frame[4:]
        if family in (10, 24, 28, 30):
            return ETH_IPV6, frame[4:]
        return None
    if linktype == DLT_EN10MB:
        try:
            eth = dpkt.ethernet.Ethernet(frame)
        except (dpkt.dpkt.Error, struct.error):
            return None
        data = eth.data
        payload = bytes(data) if not isinstance(data, bytes) else data
        tags = getattr(eth, "vlan_tags", None)
        return int(tags[-1].type if tags else eth.type), payload
    if linktype == DLT_LINUX_SLL:
        if len(frame) < 16:
            return None
        return struct.unpack(">H", frame[14:16])[0], frame[16:]
    if linktype == DLT_LINUX_SLL2:
        if len(frame) < 20:
            return None
        return struct.unpack(">H", frame[0:2])[0], frame[20:]
    if linktype in (DLT_RAW, DLT_RAW_ALT, DLT_LINKTYPE_RAW, DLT_IPV4, DLT_IPV6):
        if not frame:
            return None
        version = frame[0] >> 4
        return (ETH_IPV4 if version == 4 else ETH_IPV6 if version == 6 else 0), frame
    return None


class _Reassembler:
    """IPv4 and IPv6 fragment reassembly (no overlap handling: captures of our own traffic)."""

    def __init__(self) -> None:
        self._parts: dict[tuple[Any, ...], dict[int, bytes]] = {}
        self._total: dict[tuple[Any, ...], int] = {}

    def add(self, key: tuple[Any, ...], offset: int, more: bool, data: bytes) -> bytes | None:
        parts = self._parts.setdefault(key, {})
        parts[offset] = data
        if not more:
            self._total[key] = offset + len(data)
        total = self._total.get(key)
        if total is None:
            return None
        have = 0
        for off in sorted(parts):
            if off != have:
                return None
            have += len(parts[off])
        if have < total:
            return None
        del self._parts[key]
        del self._total[key]
        return b"".join(parts[o] for o in sorted(parts))

    @property
    def pending(self) -> int:
        return len(self._parts)


def _udp_of_ipv4(
    ip: bytes, frags: _Reassembler, report: ImportReport
) -> tuple[str, str, bytes] | None:
    """(src host, dst host, UDP segment) of an IPv4 packet, reassembled if fragmented."""
    if len(ip) < 20:
        report.skip("short_ip")
        return None
    ihl = (ip[0] & 0x0F) * 4
    total = struct.unpack(">H", ip[2:4])[0]
    ident, flags_frag = struct.unpack(">HH", ip[4:8])
    proto = ip[9]
    src = str(ipaddress.IPv4Address(ip[12:16]))
    dst = str(ipaddress.IPv4Address(ip[16:20]))
    if proto != UDP:
        report.skip("not_udp")
        return None
    body = ip[ihl:total] if total else ip[ihl:]
    more = bool(flags_frag & 0x2000)
    offset = (flags_frag & 0x1FFF) * 8
    if more or offset:
        whole = frags.add((4, src, dst, ident), offset, more, body)
        if whole is None:
            return None
        body = whole
    return src, dst, body


def _udp_of_ipv6(
    ip: bytes, frags: _Reassembler, report: ImportReport
) -> tuple[str, str, bytes] | None:
    """(src host, dst host, UDP segment) of an IPv6 packet, through extension headers."""
    if len(ip) < 40:
        report.skip("short_ip")
        return None
    payload_len = struct.unpack(">H", ip[4:6])[0]
    nxt = ip[6]
    src = str(ipaddress.IPv6Address(ip[8:24]))
    dst = str(ipaddress.IPv6Address(ip[24:40]))
    body = ip[40 : 40 + payload_len]
    while True:
        if nxt == UDP:
            return src, dst, body
        if nxt == IPV6_FRAGMENT:
            if len(body) < 8:
                report.skip("short_ip")
                return None
            inner, off_flags, ident = (
                body[0],
                struct.unpack(">H", body[2:4])[0],
                struct.unpack(">I", body[4:8])[0],
            )
            whole = frags.add(
                (6, src, dst, ident), off_flags & 0xFFF8, bool(off_flags & 1), body[8:]
            )
            if whole is None:
                return None
            body, nxt = whole, inner
            continue
        if nxt in IPV6_EXTENSIONS and len(body) >= 2:
            ext_len = (body[1] + 1) * 8
            nxt, body = body[0], body[ext_len:]
            continue
        report.skip("not_udp")
        return None


def udp_datagrams(
    path: Path, report: ImportReport
) -> Iterator[tuple[int, str, int, str, int, bytes]]:
    """(time ns, src host, src port, dst host, dst port, payload) of every UDP datagram."""
    reader, linktype, packets = _open(path)
    frags = _Reassembler()
    try:
        for t_ns, frame in packets:
            report.frames_read += 1
            net = _network_payload(linktype, frame)
            if net is None:
                report.skip(f"link_{linktype}")
                continue
            ethertype, ip = net
            if ethertype == ETH_IPV4:
                got = _udp_of_ipv4(ip, frags, report)
            elif ethertype == ETH_IPV6:
                got = _udp_of_ipv6(ip, frags, report)
            else:
                report.skip("not_ip")
                continue
            if got is None:
                continue
            src, dst, udp = got
            if len(udp) < 8:
                report.skip("short_udp")
                continue
            sport, dport, ulen = struct.unpack(">HHH", udp[:6])
            payload = udp[8:ulen] if 8 <= ulen <= len(udp) else udp[8:]
            yield t_ns, src, sport, dst, dport, payload
    except (dpkt.dpkt.NeedData, dpkt.dpkt.UnpackError, struct.error, ValueError) as err:
        report.skip(f"truncated_capture ({err})")
    finally:
        if frags.pending:
            report.skip("incomplete_fragments", frags.pending)
        close = getattr(getattr(reader, "_Reader__f", None), "close", None)
        if close:
            close()


def import_pcap(path: Path, recorder: FlightRecorder) -> ImportReport:
    """Feed every UDP datagram of a capture to `recorder` (direction by packet
    type; the recorder's `ports` setting keeps only some)."""
    report = ImportReport(str(path), "pcapng" if path.suffix.lower() == ".pcapng" else "pcap")
    ports = recorder.config.ports
    for t, src, sport, dst, dport, payload in udp_datagrams(path, report):
        if ports and dport not in ports and sport not in ports:
            report.skip("other_port")
            continue
        if not log_time_ok(t):
            report.skip("time_out_of_range")
            continue
        recorder.record(None, payload, (src, sport), (dst, dport), t)
        report.recorded(t)
    return report
