"""The user's pipeline: `airobots sim --lockstep --record`, then `airobots check` on its log."""

from __future__ import annotations

import re
import socket
import subprocess
import sys
from importlib import resources
from pathlib import Path

import pytest

from airobots.codecs import DEFAULT_PORTS, EEForce, Wrench
from airobots.net import free_port_offset

AIROBOTS = str(Path(sys.executable).parent / "airobots")
STEPS = 80

pytestmark = pytest.mark.slow


def _fly(tmp: Path) -> Path:
    """80 lockstep steps of a 2 kg vehicle (not the default 1.8 kg) recorded by the simulator."""
    offset = free_port_offset()
    ports = DEFAULT_PORTS.with_offset(offset)
    vehicle = tmp / "two_kg.toml"
    vehicle.write_text("[body]\nmass_kg = 2.0\n", encoding="utf-8")
    log = tmp / "sim.mcap"
    rx = {}
    for name in ("telemetry", "mstate"):
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        s.bind(("127.0.0.1", getattr(ports, name)))
        s.settimeout(20)
        rx[name] = s
    args = ["--lockstep", "--port-offset", str(offset), "--vehicle", str(vehicle)]
    sim = subprocess.Popen(
        [AIROBOTS, "sim", *args, "--record", str(log), "--duration", str(STEPS / 100)],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
    )
    assert sim.stderr is not None
    try:
        while "simulator lockstep on" not in (line := sim.stderr.readline()):
            assert line, "the simulator ended before it listened"
        tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        for k in range(STEPS):
            tx.sendto(EEForce(0.3, 0.0, 0.0, 0.0, k).pack(), ("127.0.0.1", ports.manipulator))
            w = Wrench(0.0, 0.0, -26.0, 0.002 * (k % 7), 0.0, 0.0, 8 if k == 3 else 0, k)
            tx.sendto(w.pack(), ("127.0.0.1", ports.vehicle))
            rx["telemetry"].recvfrom(65535)
            rx["telemetry"].recvfrom(65535)
            rx["mstate"].recvfrom(65535)
        tx.close()
        sim.communicate(timeout=30)
    finally:
        if sim.poll() is None:
            sim.kill()
            sim.wait()
        for s in rx.values():
            s.close()
    return log


def test_check_flies_the_recorded_vehicle_not_the_default(tmp_path: Path) -> None:
    log = _fly(tmp_path)
    own = subprocess.run(
        [AIROBOTS, "check", str(log), "--exact"], capture_output=True, text=True, timeout=120
    )
    assert own.returncode == 0, own.stdout + own.stderr
    assert "vehicle from attachment vehicle.toml" in own.stdout
    with resources.as_file(resources.files("airobots") / "data" / "vehicle" / "dfmav.toml") as p:
        default = subprocess.run(
            [AIROBOTS, "check", str(log), "--vehicle", str(p)],
            capture_output=True,
            text=True,
            timeout=120,
        )
    assert default.returncode == 1, default.stdout + default.stderr
    # the lighter default body climbs faster: its pitch rate or its position shows it first
    assert re.search(r"first divergence: (POSE|OMEGA) at 0\.\d\d s", default.stdout)
