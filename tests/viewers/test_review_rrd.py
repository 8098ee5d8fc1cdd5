"""Post-flight review you can trust, read back from the .rrd: every series inside the flight on
`sim_time`, camera frames in order at their IMAGE timestamps, and `compare` on the demo."""

from __future__ import annotations

import json
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pyarrow as pa
import pytest
from click.testing import CliRunner
from rerun.chunk import RrdReader

from airobots.codecs import Wrench
from airobots.codecs.ports import DEFAULT_PORTS
from airobots.codecs.timestamps import TICK_NS
from airobots.log import layout
from airobots.log.reader import open_log
from airobots.net import free_port_offset
from airobots.viewers.replay import replay_file
from airobots_cli.main import cli

PERIOD_NS = 10_000_000
CAMERA_STEPS = 60  # 0.6 s: 12 stereo frames a camera at 20 Hz, 6 operator frames at 10 Hz


def sim_times(rrd: Path) -> dict[str, np.ndarray]:
    """Every entity's `sim_time` values (ns) in the recording, sorted."""
    out: dict[str, list[np.ndarray]] = {}
    for chunk in RrdReader(str(rrd)).stream():
        if chunk.is_static or "sim_time" not in chunk.timeline_names:
            continue
        batch = chunk.to_record_batch()
        col = batch.column(batch.schema.get_field_index("sim_time"))
        out.setdefault(chunk.entity_path, []).append(np.asarray(col.cast(pa.int64())))
    return {k: np.sort(np.concatenate(v)) for k, v in out.items()}


def assert_inside_the_flight(times: dict[str, np.ndarray]) -> None:
    """Every series lies inside the flight: from the step that produced the first POSE (one
    period before it) to the last POSE."""
    pose = times["/world/vehicle"]
    start, end = int(pose[0]) - PERIOD_NS, int(pose[-1])
    outside = {
        e: (int(t[0]) / 1e9, int(t[-1]) / 1e9)
        for e, t in times.items()
        if int(t[0]) < start or int(t[-1]) > end
    }
    assert not outside, f"flight {start / 1e9}..{end / 1e9} s; outside it: {outside}"


def fly_with_cameras(log_path: Path, steps: int) -> None:
    """`airobots sim --lockstep --cameras --record` driven step by step from a socket that
    stamps its WRENCH with a clock of its own (a step count from 50000; a new Timestamp
    each step, or the simulator takes it for a re-send): a lockstep log with camera frames."""
    offset = free_port_offset()
    ports = DEFAULT_PORTS.with_offset(offset)
    sim = subprocess.Popen(
        [sys.executable, "-m", "airobots_cli", "sim", "--lockstep", "--cameras",
         "--render-in", "inline", "--record", str(log_path), "--port-offset", str(offset),
         "--duration", str(steps / 100)],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    try:
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as gs:
            gs.bind(("127.0.0.1", ports.telemetry))
            gs.settimeout(0.5)
            deadline = time.monotonic() + 240

            def hover(step: int) -> bytes:
                return Wrench(0, 0, -10, 0, 0, 0, 0, 50_000 + step).pack()

            gs.sendto(hover(0), ("127.0.0.1", ports.vehicle))
            answered = 0
            while answered < steps and time.monotonic() < deadline:
                try:
                    data, _ = gs.recvfrom(65535)
                except TimeoutError:  # the simulator was still starting: knock again
                    gs.sendto(hover(answered), ("127.0.0.1", ports.vehicle))
                    continue
                if data[4:6] == (601).to_bytes(2, "little"):  # a POSE: the step is done
                    answered += 1
                    if answered < steps:
                        gs.sendto(hover(answered), ("127.0.0.1", ports.vehicle))
        _, err = sim.communicate(timeout=120)
    finally:
        sim.kill()
    assert sim.returncode == 0, err


@pytest.mark.slow
def test_lockstep_camera_log_on_one_clock(tmp_path: Path) -> None:
    log = tmp_path / "cams.mcap"
    fly_with_cameras(log, CAMERA_STEPS)
    rrd = tmp_path / "cams.rrd"
    replay_file(log, rrd)
    times = sim_times(rrd)
    assert_inside_the_flight(times)
    # each camera's frames: all of them, in order, at their IMAGE timestamps
    stamped: dict[str, list[int]] = {}
    with open_log(log) as flight:
        for _, frame in flight.frames():
            name = layout.camera_name(frame.camera)
            stamped.setdefault(name, []).append(frame.timestamp * TICK_NS)
    assert {k: len(v) for k, v in stamped.items()} == {
        "left": CAMERA_STEPS // 5,
        "right": CAMERA_STEPS // 5,
        "operator": CAMERA_STEPS // 10,
    }
    for name, expected in stamped.items():
        got = times[f"/camera/{name}"]
        np.testing.assert_array_equal(got, np.asarray(expected, dtype=np.int64))
        assert (np.diff(got) > 0).all()


@pytest.fixture(scope="module")
def demo_dir(demo_flight: Path) -> Path:
    return demo_flight  # the session's one demo flight (tests/conftest.py)


@pytest.mark.slow
def test_demo_replay_every_series_inside_the_flight(demo_dir: Path) -> None:
    times = sim_times(demo_dir / "flight.rrd")
    assert_inside_the_flight(times)
    # the 16-bit channel that sat 19.66 s late with a median offset
    np.testing.assert_array_equal(times["/plots/omega"], times["/world/vehicle"])
    for entity in ("/plots/force/measured", "/plots/force/commanded", "/plots/force/target"):
        assert entity in times


@pytest.mark.slow
def test_demo_compare_json(demo_dir: Path) -> None:
    res = CliRunner().invoke(cli, ["compare", str(demo_dir / "flight.mcap"), "--json", "-q"])
    assert res.exit_code == 0, res.output
    report = json.loads(res.output)
    assert report["error_kind"] == "time-aligned"
    assert report["timed_samples"] > 0.9 * report["samples"]
    assert report["timed_max_m"] < 0.2
    reached = [w["reached_at_s"] for w in report["waypoints"]]
    labels = [w["label"] for w in report["waypoints"]]
    assert labels == ["wp 1", "wp 2", "wp 3", "contact 1", "wp 4"]
    assert all(r is not None for r in reached) and reached == sorted(reached)
    assert reached[-1] > reached[-2]  # wp 4 after the contact, not on the climb
    (segment,) = report["contact_segments"]  # one slide
    assert segment["end_s"] - segment["start_s"] > 5.0
    assert segment["force"]["max_n"] > 1.9
    assert abs(report["slide_force"]["mean_n"] - 2.0) < 0.1  # the mission's target
