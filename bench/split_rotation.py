"""What recording costs the caller's thread (the simulator's loop with `sim --record`),
unsplit and split, and how often one `record()` call holds it past the ground station's
30 ms re-send: a rotation's close (summary, fsync, rename) and the fsyncs run in the
recorder's closer thread [no call past 30 ms from a rotation; a rotation well under 1 ms].

Re-records a flight's datagrams (raw channels, arrival order, receive times) into a
temporary folder on the same disk as the log, and prints per setting: pieces, the total
time in `record()`, its median and 99th percentile, the worst call, calls past 30 ms,
and the median and worst time of the calls that rotated.

Run: .venv/bin/python bench/split_rotation.py LOG [SETTING ...]
     SETTING: none, size:MB or duration:S (default none size:0.1 size:1 duration:0.05)
"""

from __future__ import annotations

import statistics
import sys
import tempfile
import time
from pathlib import Path

from airobots.log.reader import open_log
from airobots.recorder.flight_recorder import FlightRecorder, RecorderConfig

RESEND_NS = 30_000_000


def _config(setting: str) -> RecorderConfig:
    kind, _, value = setting.partition(":")
    if kind == "size":
        return RecorderConfig(split_bytes=int(float(value) * 1e6))
    if kind == "duration":
        return RecorderConfig(split_duration_ns=round(float(value) * 1e9))
    return RecorderConfig()


def main() -> None:
    log_path = sys.argv[1]
    settings = sys.argv[2:] or ["none", "size:0.1", "size:1", "duration:0.05"]
    with open_log(log_path) as log:
        items = [(d.direction, d.data, d.src, d.dst, d.receive_time_ns) for d in log.datagrams()]
    print(f"{log_path}: {len(items)} datagrams")
    folder = Path(log_path).resolve().parent
    for setting in settings:
        with tempfile.TemporaryDirectory(dir=folder) as tmp:
            rec = FlightRecorder(Path(tmp) / "f.mcap", _config(setting))
            calls: list[int] = []
            rotations: list[int] = []
            for item in items:
                files = len(rec.stats.files)
                start = time.perf_counter_ns()
                rec.record(*item)
                took = time.perf_counter_ns() - start
                calls.append(took)
                if len(rec.stats.files) != files:
                    rotations.append(took)
            start = time.perf_counter_ns()
            stats = rec.close()
            close_ms = (time.perf_counter_ns() - start) / 1e6
        calls.sort()
        rot = (
            f"rotations median {statistics.median(rotations) / 1e6:.2f} ms, "
            f"worst {max(rotations) / 1e6:.1f} ms"
            if rotations
            else "no rotation"
        )
        print(
            f"{setting:>14}: {len(stats.files)} files, record() {sum(calls) / 1e6:.0f} ms total, "
            f"median {calls[len(calls) // 2] / 1e3:.0f} us, p99 "
            f"{calls[len(calls) * 99 // 100] / 1e3:.0f} us, worst {calls[-1] / 1e6:.1f} ms, "
            f"{sum(c > RESEND_NS for c in calls)} past 30 ms; {rot}; close {close_ms:.0f} ms"
        )


if __name__ == "__main__":
    main()
