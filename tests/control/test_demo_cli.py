"""`airobots demo` as a new user runs it: a fresh directory, the installed command."""

from __future__ import annotations

import json
import subprocess
import sys
import time
from pathlib import Path

import pytest

pytestmark = pytest.mark.slow

AIROBOTS = str(Path(sys.executable).parent / "airobots")


def test_demo_flies_the_mission_and_writes_log_recording_and_summary(tmp_path: Path) -> None:
    start = time.monotonic()
    out = subprocess.run(
        [AIROBOTS, "demo", "--out", "demo-out"],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=120,
    )
    wall = time.monotonic() - start
    assert out.returncode == 0, out.stderr
    assert wall < 60
    for line in (
        "flight time",
        "largest distance from planned path",
        "contact force while sliding",
    ):
        assert line in out.stdout
    summary = json.loads((tmp_path / "demo-out" / "summary.json").read_text())
    assert summary["mode"] == "lockstep" and summary["output"] == "wrench"
    assert max(summary["waypoint_errors_m"]) < 0.05
    assert summary["slide_force"]["mean_n"] == pytest.approx(2.0, rel=0.1)
    assert summary["slide_force"]["lost_samples"] == 0
    assert 20 < summary["flight_time_s"] < summary["sim_time_s"]
    from airobots.flows.demo import is_demo_output

    assert is_demo_output(tmp_path / "demo-out")  # so a second demo may replace it
    outputs = summary["outputs"]
    for key in ("log", "trace", "summary"):
        assert (tmp_path / outputs[key]).is_file()
        assert outputs[key] in out.stdout
    log = tmp_path / outputs["log"]
    assert log.stat().st_size > 10_000
    if "rerun" in outputs:
        assert (tmp_path / outputs["rerun"]).stat().st_size > 10_000
    # the log reads back: `airobots info` sees the flight's packets
    info = subprocess.run(
        [AIROBOTS, "info", str(log), "--json"], capture_output=True, text=True, timeout=60
    )
    assert info.returncode == 0, info.stderr
    assert "POSE" in info.stdout and "WRENCH" in info.stdout
    # flown in lockstep many times faster than real time: POSE at its 100 Hz of sim time
    pose = next(c for c in json.loads(info.stdout)["channels"] if c["topic"] == "/raw/out/POSE")
    assert pose["clock"] == "sim"
    assert pose["rate_hz"]["mean"] == pytest.approx(100.0, rel=0.01)
    assert pose["rate_hz"]["max"] == pytest.approx(100.0, abs=1.0)
    # flown again without its replay: the first flight's .rrd does not stay beside the log
    assert "rerun" in outputs
    again = subprocess.run(
        [AIROBOTS, "demo", "--out", "demo-out", "--no-replay"],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert again.returncode == 0, again.stderr
    assert not (tmp_path / outputs["rerun"]).exists() and "earlier flight's replay" in again.stdout


def test_demo_fails_with_one_line_on_a_bad_output_directory(tmp_path: Path) -> None:
    blocker = tmp_path / "file"
    blocker.write_text("not a directory")
    out = subprocess.run(
        [AIROBOTS, "demo", "--out", str(blocker / "sub")],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert out.returncode != 0
    assert "Traceback" not in out.stderr
