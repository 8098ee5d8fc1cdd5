"""`airobots gs` against `airobots sim`, two processes on real UDP, in lockstep."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from airobots.net import free_port_offset

pytestmark = pytest.mark.slow

AIROBOTS = str(Path(sys.executable).parent / "airobots")


def test_gs_autopilot_flies_the_mission_against_the_sim_process(tmp_path: Path) -> None:
    offset = str(free_port_offset())
    stats_file = tmp_path / "sim.json"
    sim = subprocess.Popen(
        [AIROBOTS, "sim", "--lockstep", "--port-offset", offset, "--stats-json", str(stats_file)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    # the station's 30 s for a first telemetry starts once the simulator listens (its
    # start-up, pybullet's import, takes seconds on a loaded machine)
    assert sim.stderr is not None
    while "simulator lockstep on" not in (line := sim.stderr.readline()):
        assert line, "the simulator ended before it listened"
    try:
        gs = subprocess.run(
            [
                AIROBOTS,
                "gs",
                "--autopilot",
                "--lockstep",
                "--port-offset",
                offset,
                "--output",
                "cinputs",
                "--stats-json",
                "-",
            ],
            capture_output=True,
            text=True,
            timeout=180,
        )
    finally:
        sim.terminate()
        sim.communicate(timeout=30)
    assert gs.returncode == 0, gs.stderr
    lines = gs.stdout.strip().splitlines()
    assert "mission inspection" in lines[0]
    assert any("landing -> idle" in line for line in lines)
    stats = json.loads(lines[-1])
    # one command per period, and one per re-send (a slow step on a loaded machine)
    assert stats["sent"]["CINPUTS"] == stats["steps"] + stats["resends"]
    assert stats["aborted"] is None
    assert stats["received"]["POSE"] == stats["steps"] + stats["duplicates"]
    assert stats["steps"] > 3000
    assert stats["rejected"] == {} and stats["missing_mstate"] == 0
    sim_stats = json.loads(stats_file.read_text())
    assert sim_stats["received"]["CINPUTS"] >= stats["steps"]


def test_gs_reports_a_busy_port_in_one_line() -> None:
    import socket

    offset = free_port_offset()
    blocker = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    blocker.bind(("127.0.0.1", 9010 + offset))
    try:
        out = subprocess.run(
            [AIROBOTS, "gs", "--port-offset", str(offset), "--duration", "0.1"],
            capture_output=True,
            text=True,
            timeout=60,
        )
    finally:
        blocker.close()
    assert out.returncode == 1
    assert "cannot listen for joystick" in out.stderr and "Traceback" not in out.stderr
