"""`airobots sim --lockstep --record` beside `airobots gs --lockstep`: both closing lines
count periods and say what they count; the simulator's one more is the kick's step, and
its count is the recorded flight's POSE steps."""

from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

import pytest

from airobots.codecs import decode
from airobots.log.reader import open_log
from airobots.net import free_port_offset

AIROBOTS = str(Path(sys.executable).parent / "airobots")


@pytest.mark.slow
def test_sim_and_gs_count_the_same_periods(tmp_path: Path) -> None:
    offset = str(free_port_offset())
    log = tmp_path / "ls.mcap"
    sim = subprocess.Popen(
        [AIROBOTS, "sim", "--lockstep", "--port-offset", offset, "--record", str(log)],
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
            [
                AIROBOTS,
                "gs",
                "--lockstep",
                "--port-offset",
                offset,
                "--duration",
                "0.5",
                "--stats-json",
                "-",
            ],
            capture_output=True,
            text=True,
            timeout=180,
        )
    finally:
        sim.terminate()
        _, sim_err = sim.communicate(timeout=60)
    assert gs.returncode == 0, gs.stderr
    stats = json.loads(gs.stdout.strip().splitlines()[-1])
    gs_line = gs.stderr.strip().splitlines()[-1]
    m = re.fullmatch(
        r"ground station: (\d+) periods \(each a POSE answered with a command\); "
        r"the lockstep simulator counts (\d+), its first for the kick",
        gs_line,
    )
    assert m, gs_line
    gs_periods, gs_says_sim = int(m[1]), int(m[2])
    assert gs_periods == stats["steps"] >= 50
    sim_line = next(line for line in sim_err.splitlines() if " periods " in line)
    m = re.match(r"(\d+) periods \(one a new command, the ground station's kick first\)", sim_line)
    assert m, sim_line
    sim_periods = int(m[1])
    assert sim_periods == gs_says_sim == gs_periods + 1
    # what the simulator counted is the flight the recorder holds: one POSE step a period
    with open_log(log, warn=None) as flight:
        stamps = {
            decode(d.data).timestamp  # type: ignore[attr-defined]
            for d in flight.datagrams(["POSE"])
            if d.direction == "out" and d.valid
        }
    assert len(stamps) == sim_periods
