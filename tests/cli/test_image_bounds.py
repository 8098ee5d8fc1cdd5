"""`airobots view` and `airobots record` under crafted IMAGE datagrams: RSS, counts, restarts."""

from __future__ import annotations

import json
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "codecs"))
from test_images_hostile import crafted

from airobots.codecs import fragment_frame
from airobots.net import free_udp_port

pytestmark = pytest.mark.slow
AIROBOTS = str(Path(sys.executable).parent / "airobots")
RSS_LIMIT_KB = 200 * 1024
REPEATS = 300


def _peak_rss_kb(pid: int) -> int:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmHWM:"):
            return int(line.split()[1])
    raise AssertionError("no VmHWM")


def _hostile_traffic(port: int) -> None:
    """The issue's crafted datagrams, many times over, then a sender restart mid-stream."""
    tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    dst = ("127.0.0.1", port)
    rgba = bytes(320 * 240 * 4)
    try:
        for seq in range(1, 41):  # the old run's frames
            for f in fragment_frame(0, seq, 320, 240, rgba, seq * 500):
                tx.sendto(f.pack(), dst)
            time.sleep(0.02)  # paced, so that no receiver's socket buffer overflows
        for k in range(REPEATS):
            tx.sendto(crafted(60000, 60000, 100, seq=1000 + k, camera=1), dst)
            tx.sendto(crafted(4000, 4000, 144, seq=2000 + k, camera=1, frag_count=1100), dst)
            tx.sendto(crafted(320, 240, 100, seq=3000 + k, camera=2, frag_count=1), dst)
            if k % 10 == 0:
                time.sleep(0.005)
        for seq in range(0, 10):  # the simulator restarted: FrameSeq and time from 0
            for f in fragment_frame(0, seq, 320, 240, rgba, seq * 500):
                tx.sendto(f.pack(), dst)
            time.sleep(0.02)
    finally:
        tx.close()


def _run_under_traffic(
    args: list[str], port: int, stop: bool = False
) -> tuple[subprocess.CompletedProcess[str], int]:
    """Run `args` under the hostile traffic; its peak RSS. `stop`: SIGTERM once the traffic is
    sent (`record` then drains its backlog and closes, as at its --duration, an upper bound)."""
    proc = subprocess.Popen(args, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        assert proc.stderr is not None
        first = proc.stderr.readline()  # "listening ..." / "recording ...": bound
        assert str(port) in first, first
        _hostile_traffic(port)
        time.sleep(0.5)
        peak = _peak_rss_kb(proc.pid)
        if stop:
            proc.send_signal(signal.SIGTERM)
        out, err = proc.communicate(timeout=60)
        err = first + err
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    return subprocess.CompletedProcess(args, proc.returncode, out, err), peak


def test_view_stays_small_counts_every_bad_frame_and_follows_a_restart() -> None:
    port = free_udp_port()
    done, peak = _run_under_traffic(
        [AIROBOTS, "view", "--port", str(port), "--duration", "6", "--interval", "0"], port
    )
    assert done.returncode == 0, done.stderr
    assert "Traceback" not in done.stderr
    assert peak < RSS_LIMIT_KB, f"peak RSS {peak} kB"
    out = done.stdout
    assert "camera 0 left: 320x240, 50 frames" in out and "lost 0, 2 streams" in out
    assert f"too_large {2 * REPEATS}" in out  # 60000^2 and 4000^2 both pass the camera limit
    assert f"bad_tiling {REPEATS}" in out
    assert "stale" not in out


def test_record_stays_small_and_counts_every_bad_frame(tmp_path: Path) -> None:
    port = free_udp_port()
    log = tmp_path / "flood.mcap"
    done, peak = _run_under_traffic(
        [AIROBOTS, "record", "-o", str(log), "--listen", str(port), "--duration", "6", "--json"],
        port,
        stop=True,
    )
    assert done.returncode == 0, done.stderr
    assert "Traceback" not in done.stderr
    assert peak < RSS_LIMIT_KB, f"peak RSS {peak} kB"
    stats = json.loads(done.stdout.strip().splitlines()[-1])
    assert stats["capture"]["kernel_drops"] == 0
    assert stats["frames"] == 50  # the old run's 40 and the restarted run's 10
    rejected = stats["fragments_rejected"]
    assert rejected.get("bad_tiling") == REPEATS and "stale" not in rejected
    # without camera settings the recorder's limit is the hard ceiling: the 4000x4000
    # claims are held as partial frames, a few at a time, and evicted
    assert rejected.get("too_large") == REPEATS
    assert stats["frames_dropped_by_reason"].get("evicted", 0) >= REPEATS - 8
