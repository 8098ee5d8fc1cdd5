"""`airobots gs` ends with a few readable lines on stdout; what it counted, in full, goes
as JSON to `--stats-json PATH` (or stdout's last line with '-'), never over a file
without --force."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest
from click.testing import CliRunner

from airobots.net import free_port_offset
from airobots_cli.main import cli

AIROBOTS = str(Path(sys.executable).parent / "airobots")


@pytest.mark.slow
def test_stdout_has_a_summary_and_the_file_the_json(tmp_path: Path) -> None:
    offset = str(free_port_offset())
    stats_file = tmp_path / "gs.json"
    sim = subprocess.Popen(
        [AIROBOTS, "sim", "--lockstep", "--port-offset", offset],
        stdout=subprocess.DEVNULL,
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
            [AIROBOTS, "gs", "--lockstep", "--port-offset", offset, "--duration", "0.5",
             "--stats-json", str(stats_file)],
            capture_output=True, text=True, timeout=180,
        )  # fmt: skip
    finally:
        sim.terminate()
        sim.communicate(timeout=60)
    assert gs.returncode == 0, gs.stderr
    lines = gs.stdout.strip().splitlines()
    assert len(lines) <= 8 and len(gs.stdout) < 2000, gs.stdout  # no 20 kB JSON
    assert not any(line.lstrip().startswith("{") for line in lines), gs.stdout
    stats = json.loads(stats_file.read_text())
    assert stats["steps"] >= 50
    received = next(line for line in lines if line.startswith("received: "))
    assert f"POSE {stats['received']['POSE']}" in received
    assert any(line.startswith("sent: ") for line in lines)
    assert f"re-sent {stats['resends']}, duplicates {stats['duplicates']}" in gs.stdout


def test_an_existing_stats_file_is_refused_before_flying(tmp_path: Path) -> None:
    stats_file = tmp_path / "gs.json"
    stats_file.write_text("keep me\n")
    offset = str(free_port_offset())
    result = CliRunner().invoke(
        cli, ["gs", "--port-offset", offset, "--duration", "0", "--stats-json", str(stats_file)]
    )
    assert result.exit_code == 1, result.output
    (line,) = result.output.strip().splitlines()
    assert line.startswith("error:") and "--force" in line
    assert stats_file.read_text() == "keep me\n"
