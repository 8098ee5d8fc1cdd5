"""`airobots sim` as a user runs it: --print-vehicle, errors, lockstep and real time."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time
from pathlib import Path

from click.testing import CliRunner
from sim_helpers import Client, wrench

from airobots.codecs import DEFAULT_PORTS
from airobots.models.vehicle import load_vehicle
from airobots.net import free_port_offset
from airobots_cli.main import cli

AIROBOTS = [sys.executable, "-m", "airobots_cli"]


def test_print_vehicle_prints_the_effective_file_that_loads_back(tmp_path: Path) -> None:
    user = tmp_path / "heavy.toml"
    user.write_text("[body]\nmass_kg = 2.0\n")
    result = CliRunner().invoke(cli, ["sim", "--vehicle", str(user), "--print-vehicle"])
    assert result.exit_code == 0, result.output
    effective = tmp_path / "effective.toml"
    effective.write_text(result.output)
    assert load_vehicle(effective) == load_vehicle(user)
    assert load_vehicle(effective).body.mass_kg == 2.0
    assert load_vehicle(effective).aero == load_vehicle().aero


def test_unknown_vehicle_key_is_one_error_line(tmp_path: Path) -> None:
    bad = tmp_path / "bad.toml"
    bad.write_text("[body]\nmas_kg = 2.0\n")
    result = CliRunner().invoke(cli, ["sim", "--vehicle", str(bad), "--print-vehicle"])
    assert result.exit_code == 1
    lines = result.output.strip().splitlines()
    assert len(lines) == 1 and "body.mas_kg" in lines[0] and lines[0].startswith("error:")


def test_a_negative_spin_is_one_error_line() -> None:
    result = CliRunner().invoke(cli, ["sim", "--lockstep", "--spin-us", "-1"])
    assert result.exit_code == 2
    assert "--spin-us" in result.output


def test_lockstep_subprocess_runs_for_its_duration_and_writes_stats(tmp_path: Path) -> None:
    offset = free_port_offset()
    stats_file = tmp_path / "stats.json"
    proc = subprocess.Popen(
        [
            *AIROBOTS,
            "sim",
            "--lockstep",
            "--duration",
            "0.05",
            "--port-offset",
            str(offset),
            "--stats-json",
            str(stats_file),
        ],
        stderr=subprocess.PIPE,
        text=True,
    )
    client = Client(DEFAULT_PORTS.with_offset(offset))
    try:
        # the simulator needs a moment to bind; resend the first command until it answers
        sock = client.rx[client.ports.telemetry]
        sock.settimeout(0.2)
        for _ in range(100):
            client.send_vehicle(b"junk")
            client.send_vehicle(wrench(ts=1))
            try:
                sock.recv(65536)
                break
            except TimeoutError:
                continue
        sock.settimeout(5.0)
        # the answered WRENCH was the first step; the others were not bound yet or answered
        for k in range(2, 10):
            client.send_vehicle(wrench(ts=k))
        _, stderr = proc.communicate(timeout=30)
    finally:
        client.close()
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 0, stderr
    stats = json.loads(stats_file.read_text())
    assert stats["steps"] == 5  # 0.05 s of simulated time, then it stops by itself
    assert (
        stats["sent"]["POSE"] == 5 and stats["sent"]["OMEGA"] == 5 and stats["sent"]["MSTATE"] == 5
    )
    assert stats["rejected"].get("length_mismatch", 0) >= 1  # b"junk"
    assert "received:" in stderr and "rejected:" in stderr and "worst step" in stderr


def test_lockstep_closing_line_times_the_flight_from_the_first_command(tmp_path: Path) -> None:
    offset = free_port_offset()
    stats_file = tmp_path / "stats.json"
    cmd = ["sim", "--lockstep", "--duration", "0.05", "--port-offset", str(offset)]
    proc = subprocess.Popen(
        [*AIROBOTS, *cmd, "--stats-json", str(stats_file)], stderr=subprocess.PIPE, text=True
    )
    client = Client(DEFAULT_PORTS.with_offset(offset))
    try:
        while "simulator lockstep on" not in (line := proc.stderr.readline()):
            assert line, "the simulator ended before it listened"
        time.sleep(1.5)  # the ground station is late: no part of the flight
        for k in range(1, 6):
            client.step(wrench(ts=k))
        _, stderr = proc.communicate(timeout=30)
    finally:
        client.close()
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 0, stderr
    stats = json.loads(stats_file.read_text())
    assert stats["wall_time_s"] >= 1.5  # the whole run, the wait included
    assert 0 < stats["stepping_wall_s"] < stats["wall_time_s"] - 1.4
    line = next(x for x in stderr.splitlines() if "simulated 0.05 s in" in x)
    assert f"in {stats['stepping_wall_s']:.2f} s from the first command to the last step" in line
    assert f"({stats['wall_time_s']:.2f} s running)" in line


def test_sigterm_stops_the_real_time_simulator_cleanly(tmp_path: Path) -> None:
    offset = free_port_offset()
    proc = subprocess.Popen(
        [*AIROBOTS, "sim", "--port-offset", str(offset), "--stats-json", str(tmp_path / "s.json")],
        stderr=subprocess.PIPE,
        text=True,
    )
    client = Client(DEFAULT_PORTS.with_offset(offset))
    try:
        sock = client.rx[client.ports.telemetry]
        sock.settimeout(20.0)
        sock.recv(65536)  # it is running: POSE at 100 Hz
        time.sleep(0.2)
        proc.send_signal(signal.SIGTERM)
        _, stderr = proc.communicate(timeout=10)
    finally:
        client.close()
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 0, stderr
    assert "sent:" in stderr and "POSE" in stderr
    stats = json.loads((tmp_path / "s.json").read_text())
    assert stats["sent"]["POSE"] >= 10 and stats["watchdog_trips"] >= 0
