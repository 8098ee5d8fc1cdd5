"""A lockstep flight (sim time 9x faster than log time) exported to ROS 2 and imported back
keeps the simulator's clock: the bag's header stamps are receive times, and the import takes
each POSE's Timestamp from `/airobots/packets/POSE`, so `info` shows 100 Hz and the same sim
duration as the original."""

from __future__ import annotations

from pathlib import Path

import pytest

from airobots.codecs import Pose
from airobots.log.info import log_info
from airobots.log.reader import open_log
from airobots.recorder.exporters.ros2 import export_ros2
from airobots.recorder.flight_recorder import FlightRecorder, RecorderConfig
from airobots.recorder.importers import import_file

T0_NS = 1_765_000_000_000_000_000
WALL_STEP_NS = 1_111_111  # 9x faster than the 10 ms period
STEPS = 400


def _lockstep(path: Path) -> Path:
    with FlightRecorder(path, RecorderConfig(batch_max=64)) as rec:
        for k in range(STEPS):
            pose = Pose(0.01 * k, 0, -1, 0, 0, 0.001 * k, 1_000 + 100 * k)
            rec.record("out", pose.pack(), time_ns=T0_NS + k * WALL_STEP_NS)
    return path


def _pose_figures(path: Path) -> tuple[float | None, float, float]:
    with open_log(path) as log:
        info = log_info(log)
    [pose] = [c for c in info.channels if c.topic == "/raw/out/POSE"]
    assert pose.clock == "sim"
    return info.sim_duration_s, pose.rate_mean_hz, pose.rate_max_hz


@pytest.mark.parametrize("time_base", ["log", "sim"])
def test_the_round_trip_keeps_the_sim_clock(tmp_path: Path, time_base: str) -> None:
    src = _lockstep(tmp_path / "lockstep.mcap")
    export_ros2(src, tmp_path / "bag", time_base=time_base)
    import_file(tmp_path / "bag", tmp_path / "back.mcap")
    sim_s, mean_hz, max_hz = _pose_figures(tmp_path / "back.mcap")
    assert sim_s == pytest.approx((STEPS - 1) / 100, abs=1e-9)
    assert (mean_hz, max_hz) == pytest.approx((100.0, 100.0), abs=1e-6)
    assert (sim_s, mean_hz, max_hz) == _pose_figures(src)
    with open_log(src) as a, open_log(tmp_path / "back.mcap") as b:
        pa, pb = a.packets("POSE"), b.packets("POSE")
        assert (pa.records["timestamp"] == pb.records["timestamp"]).all()
        if time_base == "log":  # the header stamps: the receive times, kept as log time
            assert (pa.time_ns == pb.time_ns).all()
