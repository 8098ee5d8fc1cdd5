"""`airobots sim --lockstep --record` killed while idle: every step is on disk already.

The recorder's chunks close on the log time of the datagrams it gets; a lockstep
simulator waiting for its next command gets none, so the 0.5 s flush must come from
the loop's wait (`SimServer(on_idle=recorder.tick)`).
"""

from __future__ import annotations

import itertools
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

from airobots.codecs import DEFAULT_PORTS, Wrench
from airobots.log.reader import open_log
from airobots.models.scene import load_scene
from airobots.models.vehicle import load_vehicle
from airobots.net import free_port_offset
from airobots.sim import ServerOptions, SimOptions, SimServer, Simulator

AIROBOTS = str(Path(sys.executable).parent / "airobots")
STEPS = 300
IDLE_S = 2.5  # the flush comes ~0.65 s into the silence (a 0.1 s batch, a 0.5 s chunk)


@pytest.mark.slow
def test_sigkill_of_an_idle_lockstep_recording_loses_no_step(tmp_path: Path) -> None:
    offset = free_port_offset()
    ports = DEFAULT_PORTS.with_offset(offset)
    gs = {}
    for name in ("telemetry", "mstate", "waypoints"):
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)
        sock.bind(("127.0.0.1", getattr(ports, name)))
        sock.settimeout(20)
        gs[name] = sock
    log = tmp_path / "w.mcap"
    cmd = [AIROBOTS, "sim", "--lockstep", "--port-offset", str(offset), "--record", str(log)]
    sim = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        while "simulator lockstep on" not in (line := sim.stderr.readline()):
            assert line, "the simulator ended before it listened"
        for k in range(1, STEPS + 1):
            tx.sendto(Wrench(0, 0, -17.6, 0, 0, 0, 8, k * 100).pack(), ("127.0.0.1", ports.vehicle))
            gs["telemetry"].recvfrom(65535)  # POSE
            gs["telemetry"].recvfrom(65535)  # OMEGA
        time.sleep(IDLE_S)
    finally:
        os.kill(sim.pid, signal.SIGKILL)
        sim.wait(10)
        sim.stderr.close()
        for sock in (*gs.values(), tx):
            sock.close()
    side = tmp_path / "w.partial.mcap"
    assert side.is_file() and not log.exists()
    with open_log(side) as got:
        assert len(list(got.datagrams(["WRENCH"], "in"))) == STEPS
        assert len(list(got.datagrams(["POSE"], "out"))) == STEPS


def test_the_lockstep_loop_calls_on_idle_while_no_command_comes() -> None:
    calls: list[int] = []
    sim = Simulator(load_vehicle(None), load_scene(None), SimOptions(manipulator=False))
    ports = DEFAULT_PORTS.with_offset(free_port_offset())
    server = SimServer(
        sim,
        ServerOptions(ports=ports, lockstep=True),
        on_idle=lambda: calls.append(time.monotonic_ns()),
    )
    try:
        server.start()
        time.sleep(0.6)
        server.stop()
        server.join(5.0)
    finally:
        server.close()
        sim.close()
    assert len(calls) >= 2  # every 50 ms of silence; loose for a loaded machine
    assert all(b - a >= 49_000_000 for a, b in itertools.pairwise(calls))


def test_a_paused_real_time_loop_calls_on_idle() -> None:
    from airobots.codecs import SimCommand, SimCtl

    calls: list[int] = []
    sim = Simulator(load_vehicle(None), load_scene(None), SimOptions(manipulator=False))
    ports = DEFAULT_PORTS.with_offset(free_port_offset())
    opts = ServerOptions(ports=ports, realtime_priority=False)
    server = SimServer(sim, opts, on_idle=lambda: calls.append(sim.steps))
    tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        server.start()
        tx.sendto(SimCtl(SimCommand.PAUSE, 0, 0).pack(), ("127.0.0.1", ports.vehicle))
        end = time.monotonic() + 10
        while len(calls) < 3 and time.monotonic() < end:
            time.sleep(0.05)
        server.stop()
        server.join(5.0)
    finally:
        tx.close()
        server.close()
        sim.close()
    assert len(calls) >= 3
    assert len(set(calls)) == 1  # paused: no step between the calls
