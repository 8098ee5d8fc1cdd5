"""Real-time mode over loopback UDP: pacing, real-time factor, watchdog, pause."""

from __future__ import annotations

import itertools
import time

import pytest
from sim_helpers import lockstep, wrench

from airobots.codecs import Pose, SimCommand, SimCtl, decode


def _poses_for(client, seconds: float) -> list[Pose]:  # type: ignore[no-untyped-def]
    sock = client.rx[client.ports.telemetry]
    sock.settimeout(0.05)
    out: list[Pose] = []
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        try:
            pkt = decode(sock.recv(65536))
        except TimeoutError:
            continue
        if isinstance(pkt, Pose):
            out.append(pkt)
    return out


@pytest.mark.slow
@pytest.mark.alone
def test_real_time_paces_100_hz_and_the_watchdog_stops_the_engine() -> None:
    lines: list[str] = []
    realtime = {"lockstep": False, "watchdog_ns": 200_000_000}
    with lockstep(server_options=realtime, log=lines.append) as (sim, server, client):
        client.send_vehicle(wrench(fz=-5.0, ts=1))
        poses = _poses_for(client, 0.6)
        held_after = sim.vehicle_command
        client.send_vehicle(wrench(fz=-5.0, ts=2))
        _poses_for(client, 0.05)
        stats = server.stats()
    assert 50 <= len(poses) <= 70  # 0.6 s at 100 Hz
    ticks = [p.timestamp for p in poses]
    assert all(b - a == 100 for a, b in itertools.pairwise(ticks))
    assert held_after.force_frd_n == (0.0, 0.0, 0.0)  # engine off after 0.2 s of silence
    assert stats.watchdog_trips == 1
    assert any("watchdog" in line and "engine off" in line for line in lines)
    assert any("vehicle commands again" in line for line in lines)


@pytest.mark.slow
@pytest.mark.alone
def test_real_time_factor_and_pause() -> None:
    with lockstep(server_options={"lockstep": False, "realtime_factor": 2.0}) as (_, _, client):
        fast = _poses_for(client, 0.5)
        client.send_vehicle(SimCtl(SimCommand.PAUSE, 0, 0))
        time.sleep(0.05)
        _poses_for(client, 0.02)
        paused = _poses_for(client, 0.2)
        client.send_vehicle(SimCtl(SimCommand.SET_RTF, 1000, 0))
        client.send_vehicle(SimCtl(SimCommand.RESUME, 0, 0))
        normal = _poses_for(client, 0.5)
    simulated_s = (fast[-1].timestamp - fast[0].timestamp) * 1e-4
    assert simulated_s == pytest.approx(2 * 0.5, rel=0.25)  # loose: a shared 2-core machine
    assert paused == []
    assert len(normal) == pytest.approx(50, abs=12)
