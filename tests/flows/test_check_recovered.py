"""`airobots check` of a log cut mid-flight: the recorder killed (SIGKILL), the log
recovered (`airobots recover`), then re-flown; the re-flight covers the recorded log's
last step, station reply included, so nothing is reported missing."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
from flow_helpers import GOLDEN

from airobots.log.reader import open_log

AIROBOTS = str(Path(sys.executable).parent / "airobots")

# the recorder's own crash path: a real FlightRecorder writing the golden flight's
# datagrams as they came, killed (SIGKILL) after the WRENCH of step CUT_S
KILLED_RECORDER = """
import os, signal, sys
from airobots.log.reader import open_log
from airobots.recorder.flight_recorder import FlightRecorder, RecorderConfig
from airobots.log.mcap_out import ChunkPolicy

src, dst, cut_ns = sys.argv[1], sys.argv[2], int(sys.argv[3])
with open_log(src) as log:
    meta = dict(log.metadata.get("airobots", {}))
    files = []
    for att in log.attachments.values():
        p = os.path.join(os.path.dirname(dst), att.name)
        open(p, "wb").write(att.data)
        files.append(p)
    rec = FlightRecorder(dst, RecorderConfig(decoded=False, chunk=ChunkPolicy(max_bytes=4000)),
                         metadata=meta, attachments=files)
    for dg in log.datagrams():
        rec.record(dg.direction, dg.data, dg.src, dg.dst, dg.receive_time_ns)
        if dg.packet_type in ("WRENCH", "CINPUTS") and dg.receive_time_ns >= cut_ns:
            break
    rec.flush()
    os.kill(os.getpid(), signal.SIGKILL)
"""


def _env() -> dict[str, str]:
    root = str(Path(__file__).resolve().parents[2])
    return {**os.environ, "PYTHONPATH": os.pathsep.join([root, os.environ.get("PYTHONPATH", "")])}


@pytest.mark.slow
@pytest.mark.parametrize("golden", ["hover", "cinputs"])
def test_check_of_a_killed_and_recovered_recording_misses_nothing(
    tmp_path: Path, golden: str
) -> None:
    src = GOLDEN / f"{golden}.mcap"
    with open_log(src) as log:
        cut_ns = log.start_ns + (log.end_ns - log.start_ns) // 2
    out = tmp_path / "cut.mcap"
    killed = subprocess.run(
        [sys.executable, "-c", KILLED_RECORDER, str(src), str(out), str(cut_ns)],
        env=_env(),
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert killed.returncode == -9, killed.stderr
    assert not out.exists() and (tmp_path / "cut.partial.mcap").is_file()
    fixed = tmp_path / "fixed.mcap"
    rec = subprocess.run(
        [AIROBOTS, "recover", str(out), "-o", str(fixed)],
        env=_env(),
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert rec.returncode == 0, rec.stderr
    with open_log(fixed, warn=None) as log:
        last = list(log.datagrams())[-3:]
    # cut mid-flight: the log ends on the station's reply to its last POSE
    assert last[-1].direction == "in" and last[-1].packet_type in ("WRENCH", "CINPUTS")
    result = subprocess.run(
        [AIROBOTS, "check", "--json", str(fixed)],
        env=_env(),
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert result.returncode == 0, result.stdout + result.stderr
    report = json.loads(result.stdout)["reports"][0]
    assert report["ok"] and report["route"] == "closed"
    channels = {c["channel"]: c for c in report["channels"]}
    assert {"POSE", "WRENCH" if golden == "hover" else "CINPUTS"} <= channels.keys()
    for name, ch in channels.items():
        assert ch["missing"] == 0, (name, ch)
        assert ch["compared"] == ch["identical"] > 0, (name, ch)
    # the steps counted are the recorded flight's, not the one flown past its end
    assert report["steps"] == channels["POSE"]["compared"]
