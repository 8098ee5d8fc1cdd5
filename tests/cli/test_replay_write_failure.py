"""`replay` whose .rrd cannot be written (a file size limit, as a full disk) is one error line
naming the output and exit 2, no traceback, no partial file left."""

from __future__ import annotations

import resource
import subprocess
import sys
from pathlib import Path

import pytest

AIROBOTS = [sys.executable, "-m", "airobots_cli"]


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="RLIMIT_FSIZE as on Linux")
def test_a_replay_that_cannot_write_its_rrd_is_one_line_and_exit_2(
    golden_dir: Path, tmp_path: Path
) -> None:
    out = tmp_path / "flight.rrd"

    def limit() -> None:  # writes past 50 kB fail with EFBIG (Python ignores SIGXFSZ)
        resource.setrlimit(resource.RLIMIT_FSIZE, (50_000, 50_000))

    proc = subprocess.run(
        [*AIROBOTS, "replay", str(golden_dir / "contact.mcap"), "--save", str(out), "-q"],
        capture_output=True,
        text=True,
        preexec_fn=limit,
        timeout=300,
    )
    assert proc.returncode == 2, proc.stderr
    assert "Traceback" not in proc.stderr
    ours = [line for line in proc.stderr.splitlines() if line.startswith("error:")]
    assert len(ours) == 1, proc.stderr
    assert ours[0].startswith(f"error: cannot write {out}: Rerun's writer stopped (")
    assert ours[0].endswith("); is the disk full or the file too large?")
    assert list(tmp_path.iterdir()) == []  # neither the .rrd nor its side file


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="RLIMIT_FSIZE as on Linux")
def test_a_dump_that_cannot_write_its_output_names_it(golden_dir: Path, tmp_path: Path) -> None:
    out = tmp_path / "packets.txt"

    def limit() -> None:
        resource.setrlimit(resource.RLIMIT_FSIZE, (50_000, 50_000))

    proc = subprocess.run(
        [*AIROBOTS, "dump", str(golden_dir / "contact.mcap"), "-o", str(out)],
        capture_output=True,
        text=True,
        preexec_fn=limit,
        timeout=300,
    )
    assert proc.returncode == 2, proc.stderr
    assert proc.stderr.strip().splitlines() == [f"error: File too large: {out}"]
    assert list(tmp_path.iterdir()) == []
