"""`airobots sim --record` on a lockstep flight; its tcpdump capture imports to the same packets."""

from __future__ import annotations

import os
import shutil
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

from airobots.codecs import DEFAULT_PORTS, PacketType, Wrench
from airobots.log.reader import open_log
from airobots.recorder.flight_recorder import RecorderConfig
from airobots.recorder.importers import import_file

AIROBOTS = str(Path(sys.executable).parent / "airobots")
STEPS = 100


def _start_tcpdump(pcap: Path) -> subprocess.Popen | None:
    tcpdump = shutil.which("tcpdump")
    if tcpdump is None:
        return None
    # plain "udp": port expressions match nothing on some VM loopbacks; ports are filtered below
    proc = subprocess.Popen(
        # -Z root: tcpdump otherwise drops to its own user, who cannot write into tmp_path;
        # --immediate-mode: packets still in the capture ring at SIGINT are otherwise lost
        [
            tcpdump,
            "-Z",
            "root",
            "-i",
            "lo",
            "-U",
            "--immediate-mode",
            "-n",
            "--time-stamp-precision=nano",
            "-w",
            str(pcap),
            "udp",
        ],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
    )
    line = proc.stderr.readline()
    if "listening" not in line:  # no permission, no loopback capture: run without it
        proc.kill()
        proc.wait()
        return None
    return proc


@pytest.fixture(scope="module")
def flown(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("sim")
    offset = 20000 + os.getpid() % 20000
    ports = DEFAULT_PORTS.with_offset(offset)
    gs = {}
    for name in ("telemetry", "mstate", "waypoints"):
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        sock.bind(("127.0.0.1", getattr(ports, name)))
        sock.settimeout(20)
        gs[name] = sock
    dump = _start_tcpdump(tmp / "flight.pcap")
    sim = subprocess.Popen(
        [
            AIROBOTS,
            "sim",
            "--lockstep",
            "--port-offset",
            str(offset),
            "--record",
            str(tmp / "sim.mcap"),
            "--duration",
            str(STEPS / 100),
        ],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
    )
    while "simulator lockstep on" not in (line := sim.stderr.readline()):
        assert line, "the simulator ended before it listened"
    tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sent = []
    for k in range(STEPS):
        data = Wrench(0.0, 0.0, -30.0, 0.0, 0.0, 0.01 * (k % 5), 8 if k == 3 else 0, k).pack()
        tx.sendto(data, ("127.0.0.1", ports.vehicle))
        sent.append(data)
        gs["telemetry"].recvfrom(65535)  # POSE
        gs["telemetry"].recvfrom(65535)  # OMEGA
        gs["mstate"].recvfrom(65535)
    sim.communicate(timeout=30)
    if dump is not None:
        time.sleep(0.2)
        dump.send_signal(signal.SIGINT)
        dump.communicate(timeout=10)
    for sock in (*gs.values(), tx):
        sock.close()
    return tmp, sent, dump is not None, (ports.joystick, ports.image)


@pytest.mark.slow
def test_sim_record_holds_both_directions_and_attachments(flown):
    tmp, sent, _, _ = flown
    with open_log(tmp / "sim.mcap") as log:
        assert [d.data for d in log.datagrams(["WRENCH"], "in")] == sent
        assert len(log.packets(PacketType.POSE)) == STEPS
        assert len(log.packets(PacketType.MSTATE)) == STEPS
        assert {"vehicle.toml", "scene.toml"} <= set(log.attachments)
        assert log.metadata["airobots"]["mode"] == "sim"
        assert "ENGINE_START" in " ".join(e.message for e in log.events())
        assert log.channels["/tf"].message_count == 2 * STEPS


@pytest.mark.slow
def test_tcpdump_capture_imports_to_the_live_packets(flown):
    tmp, _, captured, (low, high) = flown
    if not captured:
        pytest.skip("tcpdump is not installed or cannot capture on lo")
    ports = frozenset(range(low, high + 1))  # lo carries other tests' traffic too
    _report, _ = import_file(
        tmp / "flight.pcap", tmp / "imported.mcap", RecorderConfig(ports=ports)
    )
    with open_log(tmp / "sim.mcap") as live, open_log(tmp / "imported.mcap") as imported:
        a = [(d.data, d.src, d.dst, d.direction, d.valid) for d in live.datagrams()]
        b = [(d.data, d.src, d.dst, d.direction, d.valid) for d in imported.datagrams()]
    assert len(a) == 4 * STEPS + 1  # WRENCH, POSE, OMEGA, MSTATE a step; WAYPOINTS once
    assert sorted(b) == sorted(a)  # the same datagrams, once each
    # and the same order within each flow (capture and tap time them differently)
    for flow in {(x[1], x[2]) for x in a}:
        assert [x for x in a if (x[1], x[2]) == flow] == [x for x in b if (x[1], x[2]) == flow]
