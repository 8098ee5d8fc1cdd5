"""`airobots demo` cut mid-flight (Ctrl-C to its process group, or SIGKILL) keeps the
earlier demo's files as they were and leaves the flight so far in `flight.partial.mcap`."""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from airobots.log.reader import open_log

AIROBOTS = str(Path(sys.executable).parent / "airobots")
GOLDEN = Path(__file__).parents[1] / "golden"


def _earlier_demo(folder: Path) -> dict[str, str]:
    """A folder as an earlier demo left it (its summary.json written last); the digests."""
    folder.mkdir()
    shutil.copyfile(GOLDEN / "hover.mcap", folder / "flight.mcap")
    summary = {"mission": "m", "mode": "lockstep", "sim_time_s": 42.8, "outputs": {}}
    (folder / "summary.json").write_text(json.dumps(summary))
    (folder / "trace.npz").write_bytes(b"earlier trace")
    return {p.name: hashlib.sha256(p.read_bytes()).hexdigest() for p in folder.iterdir()}


def _start_and_wait_for_flight(folder: Path) -> subprocess.Popen[str]:
    proc = subprocess.Popen(
        [AIROBOTS, "demo", "--no-replay", "--out", str(folder)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        process_group=0,  # a terminal's Ctrl-C: SIGINT to the whole group
    )
    side = folder / "flight.partial.mcap"
    deadline = time.monotonic() + 120  # loose: a loaded machine
    while time.monotonic() < deadline and proc.poll() is None:
        if side.is_file() and side.stat().st_size > 200_000:  # chunks of the flight on disk
            return proc
        time.sleep(0.1)
    proc.kill()
    pytest.fail(f"the demo never flew: {proc.communicate()}")


def _wait_closed(side: Path) -> None:
    """The recorder's child closes the file after its parent is gone: wait for its summary."""
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline:
        with open_log(side, warn=None) as log:
            if log.complete:
                return
        time.sleep(0.2)
    pytest.fail(f"{side} never closed")


def _assert_earlier_kept(folder: Path, before: dict[str, str]) -> None:
    after = {name: hashlib.sha256((folder / name).read_bytes()).hexdigest() for name in before}
    assert after == before
    assert sorted(p.name for p in folder.iterdir()) == sorted([*before, "flight.partial.mcap"])
    with open_log(folder / "flight.partial.mcap", warn=None) as log:
        assert log.complete and len(log.packets("POSE", "out")) > 100


@pytest.mark.slow
def test_ctrl_c_keeps_the_earlier_demo_and_says_where_the_partial_log_is(tmp_path: Path) -> None:
    folder = tmp_path / "d"
    before = _earlier_demo(folder)
    proc = _start_and_wait_for_flight(folder)
    os.killpg(proc.pid, signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    assert "Traceback" not in err
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1 and "interrupted" in lines[0], err
    assert str(folder / "flight.partial.mcap") in lines[0]
    _wait_closed(folder / "flight.partial.mcap")
    _assert_earlier_kept(folder, before)
    # a folder of an earlier demo still: the next demo is not refused for it
    again = subprocess.run(
        [AIROBOTS, "demo", "--no-replay", "--out", str(folder)],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert again.returncode == 0, again.stderr
    with open_log(folder / "flight.mcap", warn=None) as log:
        assert log.complete and log.duration_s > 30  # the whole mission this time
    assert (folder / "flight.partial.mcap").is_file()  # the cut flight is kept beside it


@pytest.mark.slow
def test_sigkill_keeps_the_earlier_demo_and_the_partial_log_closes(tmp_path: Path) -> None:
    folder = tmp_path / "d"
    before = _earlier_demo(folder)
    proc = _start_and_wait_for_flight(folder)
    proc.kill()
    proc.communicate(timeout=60)
    _wait_closed(folder / "flight.partial.mcap")
    _assert_earlier_kept(folder, before)
