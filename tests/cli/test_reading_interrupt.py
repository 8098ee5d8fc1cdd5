"""Ctrl-C in a reading command (`info`, `dump`, `compare`, `replay`, `check`): one line on
stderr naming it, exit 130 (as `record` and `sim` end on SIGINT), no traceback; a real
process and a real SIGINT, sent once it has the log open."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).parents[2]
LOG = ROOT / "tests" / "golden" / "contact.mcap"  # ~1 s to read: room to interrupt it


def _has_open(pid: int, path: Path) -> bool:
    fds = Path(f"/proc/{pid}/fd")
    try:
        return any(os.path.realpath(fd) == str(path.resolve()) for fd in fds.iterdir())
    except OSError:  # it exited, or a descriptor closed under us
        return False


def _interrupt(args: list[str], stdout: int) -> subprocess.CompletedProcess[str]:
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    proc = subprocess.Popen(
        [sys.executable, "-m", "airobots_cli", *args],
        stdout=stdout,
        stderr=subprocess.PIPE,
        text=True,
        env=env,
    )
    deadline = time.monotonic() + 120  # imports on a loaded machine
    while not _has_open(proc.pid, LOG):
        assert proc.poll() is None, proc.communicate()
        assert time.monotonic() < deadline, "never opened the log"
        time.sleep(0.002)
    proc.send_signal(signal.SIGINT)
    out, err = proc.communicate(timeout=120)
    return subprocess.CompletedProcess(proc.args, proc.returncode, out, err)


@pytest.mark.skipif(not Path("/proc/self/fd").is_dir(), reason="needs /proc (Linux)")
@pytest.mark.parametrize(
    "args",
    [
        ["info", str(LOG)],
        ["compare", str(LOG)],
        ["check", str(LOG)],
        ["replay", str(LOG), "--save", "OUT"],
    ],
    ids=lambda a: a[0],
)
def test_ctrl_c_in_a_reading_command_is_one_line_and_130(tmp_path: Path, args: list[str]) -> None:
    out = tmp_path / "out.rrd"
    args = [str(out) if a == "OUT" else a for a in args]
    res = _interrupt(args, subprocess.DEVNULL)
    assert res.returncode == 130, res.stderr
    assert "Traceback" not in res.stderr
    assert res.stderr.splitlines() == [f"airobots {args[0]}: interrupted (Ctrl-C)"]
    assert not out.exists()  # an output it was writing is not left half-written under its name


@pytest.mark.skipif(not Path("/proc/self/fd").is_dir(), reason="needs /proc (Linux)")
def test_ctrl_c_in_dump_blocked_on_its_reader_is_one_line_and_130() -> None:
    """`dump` into a pipe nobody reads: blocked in a write (deterministic), interrupted."""
    res = _interrupt(["dump", "--format", "csv", str(LOG)], subprocess.PIPE)
    assert res.returncode == 130, res.stderr
    assert res.stderr.splitlines() == ["airobots dump: interrupted (Ctrl-C)"]
