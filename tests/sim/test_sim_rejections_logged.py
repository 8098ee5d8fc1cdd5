"""What the simulator rejects its log records as rejected: raw kept, the reason, not decoded."""

from __future__ import annotations

import socket
from pathlib import Path

from sim_helpers import lockstep, wait_until, wrench

from airobots.codecs import EEForce, PacketType, Wrench, decode
from airobots.log import layout
from airobots.log.info import log_info
from airobots.log.reader import open_log
from airobots.recorder.flight_recorder import FlightRecorder

FOREIGN = 20


def test_commands_the_simulator_refused_are_logged_rejected(tmp_path: Path) -> None:
    path = tmp_path / "f.mcap"
    recorder = FlightRecorder(path)
    with lockstep() as (sim, server, client):
        server.endpoints.packet_tap = recorder
        for k in (1, 2):
            client.step(wrench(fz=-5.0, ts=k))
        other = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        other.bind(("127.0.0.1", 0))
        try:
            dst = ("127.0.0.1", client.ports.vehicle)
            for k in range(FOREIGN):  # well-formed, from another port of the gs host
                other.sendto(wrench(fz=-40.0, ts=100 + k).pack(), dst)
            # a valid packet on the wrong channel, from the ground station's own port
            client.send_vehicle(EEForce(1.0, 0.0, 0.0, 0.0, 7))
            expected = {"foreign_source": FOREIGN, "wrong_channel": 1}
            assert wait_until(lambda: server.stats().rejected == expected)
        finally:
            other.close()
        client.step(wrench(fz=-5.0, ts=3))
        assert sim.steps == 3
    stats = recorder.close()
    assert stats.rejected == expected

    with open_log(path) as log:
        wrenches = list(log.datagrams(["WRENCH"], "in"))
        valid = [decode(d.data) for d in wrenches if d.valid]
        assert [w.timestamp for w in valid if isinstance(w, Wrench)] == [1, 2, 3]
        refused = [d for d in wrenches if not d.valid]
        assert len(refused) == FOREIGN
        assert {d.reject_reason for d in refused} == {"foreign_source"}
        assert all(decode(d.data).fz_n == -40.0 for d in refused)  # type: ignore[union-attr]
        eeforce = [d for d in log.datagrams(["EEFORCE"], "in") if not d.valid]
        assert [d.reject_reason for d in eeforce] == ["wrong_channel"]
        topic = layout.decoded_topic(PacketType.WRENCH)
        decoded = [msg.fz_n for _, _, msg in log.messages([topic])]
        assert decoded == [-5.0, -5.0, -5.0]
        assert log_info(log).rejections == expected
        texts = [e.message for e in log.events() if e.name == "rejected"]
        assert any(t.startswith("foreign_source: WRENCH in from 127.0.0.1:") for t in texts)
