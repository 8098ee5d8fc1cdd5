"""RecorderProcess: the same log as a FlightRecorder in this process, written by a child."""

from __future__ import annotations

from pathlib import Path

import pytest
from mcap.reader import make_reader

from airobots.codecs import Pose, Wrench
from airobots.errors import LogError
from airobots.recorder.flight_recorder import FlightRecorder
from airobots.recorder.offload import BATCH_CALLS, RecorderProcess

SRC, DST = ("127.0.0.1", 47000), ("127.0.0.1", 9020)


def _feed(recorder: FlightRecorder | RecorderProcess, periods: int) -> None:
    for k in range(periods):
        t = 1_000_000_000 + k * 10_000_000
        recorder.record("in", Wrench(0.1 * k, 0.0, -17.0, 0.0, 0.0, 0.0, 0, k).pack(), SRC, DST, t)
        pose = Pose(0.001 * k, 0.0, -1.0, 0.0, 0.0, 0.01 * k, k)
        recorder.record("out", pose.pack(), DST, SRC, t + 1000)
        if k % 100 == 0:
            recorder.log_event(t + 2000, 2, "phase", f"phase {k}")
            # one the simulator refused (another source port): kept raw, marked, not decoded
            foreign = Wrench(0.0, 0.0, -40.0, 0.0, 0.0, 0.0, 0, k).pack()
            recorder.record("in", foreign, ("127.0.0.1", 47001), DST, t + 3000, "foreign_source")
    recorder.attach("plan.csv", "text/csv", b"t,x\n0,0\n", 5)


def _messages(path: Path) -> list[tuple[str, int, bytes]]:
    with path.open("rb") as f:
        reader = make_reader(f)
        out = [(c.topic, m.log_time, m.data) for _, c, m in reader.iter_messages()]
    return sorted(out)


def test_the_child_writes_the_same_messages(tmp_path: Path) -> None:
    here, there = tmp_path / "here.mcap", tmp_path / "there.mcap"
    meta = {"mode": "test"}
    periods = 3 * BATCH_CALLS // 2 + 7  # several batches and a partial one
    with FlightRecorder(here, metadata=meta) as rec:
        _feed(rec, periods)
    child = RecorderProcess(there, metadata=meta)
    _feed(child, periods)
    stats = child.close()
    foreign = len(range(0, periods, 100))
    assert stats.datagrams == 2 * periods + foreign
    assert stats.rejected == {"foreign_source": foreign}
    a, b = _messages(here), _messages(there)
    assert len(a) > 4 * periods and a == b


def test_a_log_that_cannot_be_opened_is_a_log_error(tmp_path: Path) -> None:
    blocker = tmp_path / "file"
    blocker.write_text("x")
    with pytest.raises(LogError):
        RecorderProcess(blocker / "sub" / "flight.mcap")
