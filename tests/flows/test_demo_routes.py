"""The demo's direct route writes the datagrams the UDP route writes (issue 23).

`airobots demo` calls the simulator and the ground station directly by
default; `--udp` runs them over real sockets on 127.0.0.1. Both must log the
same channels and, channel by channel, the same datagram bytes (only the
receive times and the port numbers differ).
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from mcap.reader import make_reader

from airobots.flows.demo import fly_demo


def _payload(body: bytes) -> bytes:
    """Field 1 (`data`, the datagram) of an airobots.RawDatagram protobuf message."""
    assert body[0] == 0x0A  # field 1, length-delimited
    n, shift, i = 0, 0, 1
    while True:
        c = body[i]
        i += 1
        n |= (c & 0x7F) << shift
        shift += 7
        if c < 0x80:
            return body[i : i + n]


def _raw(path: Path) -> dict[str, list[bytes]]:
    """Each raw topic's datagrams, a re-send dropped: over UDP a ground station that waits
    past --resend-ms (a loaded machine) sends its command again, byte for byte, and the
    simulator answers with that step's telemetry again; no step repeats its bytes else."""
    out: dict[str, list[bytes]] = {}
    with path.open("rb") as f:
        for _, channel, message in make_reader(f).iter_messages(log_time_order=True):
            if channel.topic.startswith("/raw/"):
                seen = out.setdefault(channel.topic, [])
                data = _payload(message.data)
                if not seen or seen[-1] != data:
                    seen.append(data)
    return out


@pytest.mark.slow
def test_direct_and_udp_routes_log_the_same_datagrams(tmp_path: Path, demo_flight: Path) -> None:
    # the direct route: the session's demo flight (tests/conftest.py), its summary as written
    direct = json.loads((demo_flight / "summary.json").read_text())
    udp = fly_demo(tmp_path / "udp", "wrench", "eeforce", False, False, replay=False, udp=True)
    assert direct["mode"] == "lockstep" and udp["mode"] == "lockstep over UDP"
    assert direct["flight_time_s"] == udp["flight_time_s"]
    a = _raw(Path(direct["outputs"]["log"]))
    b = _raw(Path(udp["outputs"]["log"]))
    assert sorted(a) == sorted(b)
    for topic, packets in a.items():
        n = min(len(packets), len(b[topic]))
        # the UDP simulator may step once more on the last command before it stops
        assert abs(len(packets) - len(b[topic])) <= 1, topic
        assert n > 20 and packets[:n] == b[topic][:n], topic
