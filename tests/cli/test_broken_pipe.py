"""A closed stdout (`airobots diff A B | head`) ends every printing command quietly, as a
Unix tool does: exit 0, no error line, no traceback."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from airobots.codecs import Wrench

GOLDEN = Path(__file__).resolve().parents[1] / "golden"
HOVER = GOLDEN / "hover.mcap"
JOYSTICK = GOLDEN / "joystick.mcap"
AIROBOTS = [sys.executable, "-m", "airobots_cli"]


def _closed_stdout(args: list[str], cwd: Path) -> subprocess.CompletedProcess[str]:
    """Run with a stdout whose reader is gone before the first write: every write fails
    (EPIPE; Python ignores SIGPIPE), whatever the output's size."""
    read_end, write_end = os.pipe()
    os.close(read_end)
    try:
        return subprocess.run(
            [*AIROBOTS, *args],
            stdout=write_end,
            stderr=subprocess.PIPE,
            stdin=subprocess.DEVNULL,
            text=True,
            timeout=120,
            cwd=cwd,
        )
    finally:
        os.close(write_end)


@pytest.mark.parametrize(
    "args",
    [
        ["diff", str(HOVER), str(JOYSTICK)],  # differs: would exit 1
        ["diff", str(HOVER), str(HOVER)],
        ["dump", str(HOVER)],
        ["info", str(HOVER)],
        ["info", "--json", str(HOVER)],
        ["decode", Wrench(0.0, 0.0, -9.81, 0.0, 0.0, 0.0, 0, 1).pack().hex()],
    ],
    ids=lambda a: " ".join(Path(x).name[:12] for x in a[:3]),
)
def test_a_closed_stdout_ends_quietly(args: list[str], tmp_path: Path) -> None:
    run = _closed_stdout(args, tmp_path)
    assert run.returncode == 0, run.stderr
    assert run.stderr == "", run.stderr
