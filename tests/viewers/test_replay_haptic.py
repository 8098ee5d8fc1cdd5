"""HAPTIC and HAPTICDEV recorded raw and decoded, then replayed: the .rrd read back."""

from __future__ import annotations

from collections import Counter
from pathlib import Path

import numpy as np
from click.testing import CliRunner
from rerun.chunk import RrdReader

from airobots.codecs import Haptic, HapticDev, MState, PacketType, Pose
from airobots.log.reader import open_log
from airobots.recorder.flight_recorder import FlightRecorder
from airobots_cli.main import cli

T0_NS = 1_765_000_000_000_000_000
STEPS = 200


def _write(path: Path) -> None:
    with FlightRecorder(path) as rec:
        for k in range(STEPS):
            t, ts = T0_NS + k * 10_000_000, k * 100
            fx = 2.0 if 50 <= k < 150 else 0.0
            rec.record("out", Pose(0.0, 0.0, -1.0, 0.0, 0.0, 0.0, ts).pack(), time_ns=t + 1)
            rec.record("out", MState(0.12, 0.0, 0.0, 0.0, fx, 0.0, 0.0, ts).pack(), time_ns=t + 2)
            rec.record("out", Haptic(-fx, 0.0, 0.0, int(fx > 0), ts).pack(), time_ns=t + 3)
            handle = HapticDev(0.0001 * k, 0.0, -0.0001 * k, 1 if k > 180 else 0, ts)
            rec.record("in", handle.pack(), time_ns=t + 4)


def test_haptic_channels_are_recorded_and_replayed(tmp_path: Path) -> None:
    log = tmp_path / "haptic.mcap"
    _write(log)
    with open_log(log) as flight:
        n = {t: c.message_count for t, c in flight.channels.items()}
        assert n["/raw/out/HAPTIC"] == n["/airobots/HAPTIC"] == STEPS
        assert n["/raw/in/HAPTICDEV"] == n["/airobots/HAPTICDEV"] == STEPS
        haptic = flight.packets(PacketType.HAPTIC).records
        assert np.array_equal(haptic["contact"], [int(50 <= k < 150) for k in range(STEPS)])
        assert flight.packets(PacketType.HAPTICDEV).records["buttons"].sum() == STEPS - 181
    rrd = tmp_path / "haptic.rrd"
    res = CliRunner().invoke(cli, ["replay", str(log), "--save", str(rrd), "-q"])
    assert res.exit_code == 0, res.output
    rows: Counter[str] = Counter()
    static: set[str] = set()
    for chunk in RrdReader(str(rrd)).stream():
        if chunk.is_static:
            static.add(chunk.entity_path)
        else:
            rows[chunk.entity_path] += chunk.num_rows
    for entity in (
        "/world/vehicle/haptic_force",
        "/world/vehicle/haptic_handle",
        "/plots/haptic/force",
        "/plots/hapticdev/position",
        "/plots/hapticdev/buttons",
    ):
        assert rows[entity] == STEPS, entity
    assert "/world/vehicle/haptic_handle/path" in static
    dump = CliRunner().invoke(cli, ["dump", str(log), "--type", "HAPTIC"])
    assert dump.exit_code == 0, dump.output
    assert "fx_n=-2 N fy_n=0 N fz_n=0 N contact=1 timestamp=5000" in dump.output
    info = CliRunner().invoke(cli, ["info", str(log)])
    assert info.exit_code == 0 and "HAPTICDEV" in info.output
