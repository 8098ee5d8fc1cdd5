"""pcap/pcapng import from captures built byte by byte: link layers, IPv4/IPv6, fragments."""

from __future__ import annotations

import struct

import pytest
from rec_helpers import flight

from airobots.errors import LogError
from airobots.log.reader import open_log
from airobots.recorder.importers import IMPORTERS, import_file

T0_S = 1_765_000_000


def _csum(data: bytes) -> int:
    if len(data) % 2:
        data += b"\0"
    total = sum(struct.unpack(f"!{len(data) // 2}H", data))
    while total >> 16:
        total = (total & 0xFFFF) + (total >> 16)
    return ~total & 0xFFFF


def udp(sport: int, dport: int, payload: bytes) -> bytes:
    return struct.pack("!HHHH", sport, dport, 8 + len(payload), 0) + payload


def ipv4(src: str, dst: str, body: bytes, ident: int = 1, flags_frag: int = 0) -> bytes:
    head = struct.pack(
        "!BBHHHBBH4s4s",
        0x45,
        0,
        20 + len(body),
        ident,
        flags_frag,
        64,
        17,
        0,
        bytes(map(int, src.split("."))),
        bytes(map(int, dst.split("."))),
    )
    head = head[:10] + struct.pack("!H", _csum(head)) + head[12:]
    return head + body


def ipv6(body: bytes, nxt: int = 17) -> bytes:
    src = b"\0" * 15 + b"\1"  # ::1
    return struct.pack("!IHBB16s16s", 6 << 28, len(body), nxt, 64, src, src) + body


def ethernet(ethertype: int, payload: bytes, vlan: bool = False) -> bytes:
    macs = b"\x02\0\0\0\0\1" + b"\x02\0\0\0\0\2"
    if vlan:
        return macs + struct.pack("!HHH", 0x8100, 7, ethertype) + payload
    return macs + struct.pack("!H", ethertype) + payload


def pcap(linktype: int, frames: list[tuple[int, bytes]], nano: bool = False) -> bytes:
    magic = 0xA1B23C4D if nano else 0xA1B2C3D4
    out = struct.pack("<IHHiIII", magic, 2, 4, 0, 0, 65535, linktype)
    for t_ns, frame in frames:
        sec, rest = divmod(t_ns, 1_000_000_000)
        frac = rest if nano else rest // 1000
        out += struct.pack("<IIII", sec, frac, len(frame), len(frame)) + frame
    return out


def pcapng(linktype: int, frames: list[tuple[int, bytes]]) -> bytes:
    def block(btype: int, body: bytes) -> bytes:
        body += b"\0" * (-len(body) % 4)
        n = 12 + len(body)
        return struct.pack("<II", btype, n) + body + struct.pack("<I", n)

    out = block(0x0A0D0D0A, struct.pack("<IHHq", 0x1A2B3C4D, 1, 0, -1))
    tsresol = (
        struct.pack("<HHB", 9, 1, 9) + b"\0\0\0" + struct.pack("<HH", 0, 0)
    )  # ns, end of options
    out += block(1, struct.pack("<HHI", linktype, 0, 65535) + tsresol)
    for t_ns, frame in frames:
        epb = (
            struct.pack("<IIIII", 0, t_ns >> 32, t_ns & 0xFFFFFFFF, len(frame), len(frame)) + frame
        )
        out += block(6, epb)
    return out


def _payloads(n: int = 40):
    return [(item[4], item[1]) for item in flight(n)][:n]


def _import(tmp_path, name: str, blob: bytes):
    src = tmp_path / name
    src.write_bytes(blob)
    report, _rec = import_file(src, tmp_path / "out.mcap")
    with open_log(tmp_path / "out.mcap") as log:
        got = list(log.datagrams())
    return report, got


LINKS = {
    "null_ipv4": (0, lambda p: struct.pack("<I", 2) + ipv4("127.0.0.1", "127.0.0.1", p)),
    "loop_ipv4": (108, lambda p: struct.pack(">I", 2) + ipv4("127.0.0.1", "127.0.0.1", p)),
    "null_ipv6": (0, lambda p: struct.pack("<I", 30) + ipv6(p)),
    "ethernet_ipv4": (1, lambda p: ethernet(0x0800, ipv4("10.0.0.1", "10.0.0.2", p))),
    "ethernet_vlan_ipv6": (1, lambda p: ethernet(0x86DD, ipv6(p), vlan=True)),
    "sll_ipv4": (
        113,
        lambda p: (
            struct.pack("!HHH8sH", 0, 772, 6, b"\0" * 8, 0x0800) + ipv4("127.0.0.1", "127.0.0.1", p)
        ),
    ),
    "sll2_ipv6": (
        276,
        lambda p: struct.pack("!HHIHBB8s", 0x86DD, 0, 1, 772, 0, 6, b"\0" * 8) + ipv6(p),
    ),
    "raw_ipv4": (101, lambda p: ipv4("127.0.0.1", "127.0.0.1", p)),
    "raw_ipv6": (101, lambda p: ipv6(p)),
}


@pytest.mark.parametrize("link", sorted(LINKS))
@pytest.mark.parametrize("fmt", ["pcap", "pcap_nano", "pcapng"])
def test_link_layers_and_formats(tmp_path, link, fmt):
    linktype, wrap = LINKS[link]
    items = _payloads()
    frames = [(t, wrap(udp(40001, 9020, data))) for t, data in items]
    frames.insert(3, (items[2][0] + 1, wrap(b"\x08\x00" * 2)))  # a UDP header cut short
    if fmt == "pcapng":
        blob, name = pcapng(linktype, frames), "c.pcapng"
    else:
        blob, name = pcap(linktype, frames, nano=fmt == "pcap_nano"), "c.pcap"
    report, got = _import(tmp_path, name, blob)
    assert [d.data for d in got] == [data for _, data in items]
    assert report.datagrams == len(items) and report.frames_read == len(frames)
    assert {d.dst[1] for d in got} == {9020} and {d.src[1] for d in got} == {40001}
    if fmt == "pcap":
        assert [d.receive_time_ns for d in got] == [t // 1000 * 1000 for t, _ in items]
    else:
        assert [d.receive_time_ns for d in got] == [t for t, _ in items]
    if "ipv6" in link:
        assert got[0].src[0] == "::1"


def test_ipv4_fragments_are_reassembled(tmp_path):
    payload = bytes(range(256)) * 12  # 3072 B: a large datagram, like an IMAGE fragment
    segment = udp(40001, 9040, payload)
    first, second = segment[:1480], segment[1480:]
    frames = [
        (
            T0_S * 10**9,
            ethernet(0x0800, ipv4("10.0.0.1", "10.0.0.2", first, ident=7, flags_frag=0x2000)),
        ),
        (
            T0_S * 10**9 + 10,
            ethernet(0x0800, ipv4("10.0.0.1", "10.0.0.2", second, ident=7, flags_frag=1480 // 8)),
        ),
        (
            T0_S * 10**9 + 20,
            ethernet(
                0x0800, ipv4("10.0.0.1", "10.0.0.2", segment[:800], ident=8, flags_frag=0x2000)
            ),
        ),
    ]
    report, got = _import(tmp_path, "c.pcap", pcap(1, frames, nano=True))
    assert [d.data for d in got] == [payload]
    assert got[0].receive_time_ns == T0_S * 10**9 + 10
    assert report.skipped.get("incomplete_fragments") == 1


def test_ipv6_fragments_are_reassembled(tmp_path):
    payload = b"\xab" * 2000
    segment = udp(40001, 9040, payload)
    a, b = segment[:1232], segment[1232:]
    frag_a = struct.pack("!BBHI", 17, 0, 0 | 1, 99) + a
    frag_b = struct.pack("!BBHI", 17, 0, 1232, 99) + b
    frames = [
        (1, struct.pack("<I", 30) + ipv6(frag_a, nxt=44)),
        (2, struct.pack("<I", 30) + ipv6(frag_b, nxt=44)),
    ]
    _, got = _import(tmp_path, "c.pcap", pcap(0, frames, nano=True))
    assert [d.data for d in got] == [payload]


def test_tcp_and_arp_are_skipped(tmp_path):
    tcp_packet = ipv4("10.0.0.1", "10.0.0.2", b"\0" * 20)
    tcp_packet = tcp_packet[:9] + b"\x06" + tcp_packet[10:]
    frames = [(1, ethernet(0x0800, tcp_packet)), (2, ethernet(0x0806, b"\0" * 28))]
    # nothing usable: one error saying what was skipped, and no empty log left behind
    with pytest.raises(
        LogError, match=r"no usable datagram in 2 frames \(skipped not_ip=1, not_udp=1\)"
    ):
        _import(tmp_path, "c.pcap", pcap(1, frames))
    assert not (tmp_path / "out.mcap").exists()


def test_unknown_extension_and_garbage(tmp_path):
    (tmp_path / "x.bin").write_bytes(b"abc")
    with pytest.raises(LogError, match="unknown extension"):
        import_file(tmp_path / "x.bin", tmp_path / "o.mcap")
    (tmp_path / "x.pcap").write_bytes(b"definitely not a capture file")
    with pytest.raises(LogError, match="not a pcap"):
        import_file(tmp_path / "x.pcap", tmp_path / "o.mcap")
    assert {".pcap", ".pcapng"} <= set(IMPORTERS)


def test_port_filter(tmp_path):
    from airobots.recorder.flight_recorder import RecorderConfig

    items = _payloads(10)
    frames = [
        (t, ipv4("127.0.0.1", "127.0.0.1", udp(40001, 9020 + (k % 2), d)))
        for k, (t, d) in enumerate(items)
    ]
    (tmp_path / "c.pcap").write_bytes(pcap(101, frames))
    report, _rec = import_file(
        tmp_path / "c.pcap", tmp_path / "o.mcap", RecorderConfig(ports=frozenset({9021}))
    )
    with open_log(tmp_path / "o.mcap") as log:
        got = [d.data for d in log.datagrams()]
    assert got == [d for k, (_, d) in enumerate(items) if k % 2]
    assert report.skipped == {"other_port": 5}
