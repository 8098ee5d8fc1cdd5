"""Traffic statistics: per-type counts and rates, rejections by reason."""

from __future__ import annotations

from dataclasses import dataclass

from airobots.codecs.dispatch import decode
from airobots.codecs.packets import Packet
from airobots.codecs.rejects import RejectCounter
from airobots.errors import PacketError


@dataclass
class TypeStats:
    """Counts of one packet type."""

    count: int = 0
    bytes: int = 0
    first_ns: int = 0
    last_ns: int = 0

    def rate_hz(self) -> float:
        """Mean rate between the first and the last packet (0 for fewer than two)."""
        span = self.last_ns - self.first_ns
        return (self.count - 1) * 1e9 / span if self.count > 1 and span > 0 else 0.0


class TrafficStats:
    """Decodes and counts every datagram fed to it."""

    def __init__(self) -> None:
        self.by_type: dict[str, TypeStats] = {}
        self.rejects = RejectCounter()
        self.datagrams = 0

    def feed(self, data: bytes, time_ns: int) -> tuple[Packet | None, PacketError | None]:
        """Decode one datagram received at `time_ns`; returns (packet, None) or (None, error)."""
        self.datagrams += 1
        try:
            packet = decode(data)
        except PacketError as err:
            self.rejects.add(err.reason)
            return None, err
        stats = self.by_type.get(packet.TYPE.name)
        if stats is None:
            stats = self.by_type[packet.TYPE.name] = TypeStats(first_ns=time_ns)
        stats.count += 1
        stats.bytes += len(data)
        stats.last_ns = time_ns
        return packet, None

    def summary(self) -> dict[str, object]:
        """JSON-ready summary."""
        return {
            "datagrams": self.datagrams,
            "types": {
                name: {"count": s.count, "bytes": s.bytes, "rate_hz": round(s.rate_hz(), 3)}
                for name, s in sorted(self.by_type.items())
            },
            "rejected": self.rejects.as_dict(),
        }

    def table(self) -> str:
        """A text table of counts, rates and rejections."""
        lines = [f"{'type':<10} {'count':>8} {'rate Hz':>9} {'bytes':>10}"]
        for name, s in sorted(self.by_type.items()):
            lines.append(f"{name:<10} {s.count:>8} {s.rate_hz():>9.2f} {s.bytes:>10}")
        if self.rejects.total:
            lines.append(f"rejected {self.rejects.total}:")
            for reason, n in self.rejects.as_dict().items():
                lines.append(f"  {reason:<16} {n:>8}")
        else:
            lines.append("rejected 0")
        return "\n".join(lines)
