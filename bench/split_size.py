"""`--split-size` accuracy: how far each piece lands from the size asked.

Re-records a flight's datagrams (its raw channels, in arrival order, at their receive
times, so the batches are the ones a live recording makes) with `split_bytes` at several
sizes and prints, per size, the pieces' worst deviation from it (the last piece, which
holds what was left, aside) [within 2 %].

Run: .venv/bin/python bench/split_size.py LOG [MB ...]   (default 0.1 0.2 0.5 1 2)
"""

from __future__ import annotations

import os
import sys
import tempfile
from pathlib import Path

from airobots.log.reader import open_log
from airobots.recorder.flight_recorder import FlightRecorder, RecorderConfig


def main() -> None:
    log_path = sys.argv[1]
    sizes_mb = [float(a) for a in sys.argv[2:]] or [0.1, 0.2, 0.5, 1.0, 2.0]
    with open_log(log_path) as log:
        items = [(d.direction, d.data, d.src, d.dst, d.receive_time_ns) for d in log.datagrams()]
    print(f"{log_path}: {len(items)} datagrams, {os.path.getsize(log_path)} B")
    for mb in sizes_mb:
        target = int(mb * 1e6)
        with tempfile.TemporaryDirectory() as tmp:
            rec = FlightRecorder(Path(tmp) / "s.mcap", RecorderConfig(split_bytes=target))
            for direction, data, src, dst, t in items:
                rec.record(direction, data, src, dst, t)
            stats = rec.close()
            sizes = [os.path.getsize(f) for f in stats.files]
        whole = sizes[:-1]
        worst = max((abs(s - target) / target for s in whole), default=0.0)
        spread = f"{min(whole)}..{max(whole)} B" if whole else "-"
        print(f"  {mb:5.2f} MB: {len(sizes)} pieces, {spread}, worst {100 * worst:.2f} %")


if __name__ == "__main__":
    main()
