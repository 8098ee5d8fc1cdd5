"""An independent reader: the `rerun` CLI of the rerun-sdk wheel converts our MCAP to .rrd."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from rec_helpers import flight

from airobots.recorder.flight_recorder import FlightRecorder

RERUN = shutil.which("rerun", path=str(Path(sys.executable).parent)) or shutil.which("rerun")


def _run(args, env):
    return subprocess.run([RERUN, *args], capture_output=True, text=True, timeout=120, env=env)


@pytest.mark.skipif(RERUN is None, reason="rerun CLI not installed")
def test_rerun_reads_pose_as_transforms_and_frames_as_images(tmp_path):
    rec = FlightRecorder(tmp_path / "f.mcap")
    for item in flight(30, frames_every=10):
        rec.record(*item)
    rec.close()
    env = dict(os.environ, HOME=str(tmp_path))  # keep rerun's config (and analytics opt-out) here
    _run(["analytics", "disable"], env)
    info = _run(["mcap", "info", str(tmp_path / "f.mcap")], env)
    assert info.returncode == 0, info.stderr
    assert "foxglove.FrameTransform" in info.stdout and "foxglove.RawImage" in info.stdout
    check = _run(["mcap", "check", "--full", str(tmp_path / "f.mcap")], env)
    assert check.returncode == 0, check.stderr
    rows = [
        ln.split() for ln in check.stdout.splitlines() if ln.split()[-1:] and ln.split()[-1] == "—"
    ]
    assert len(rows) >= 10 and all(r[0] == "ok" for r in rows)
    conv = _run(["mcap", "convert", str(tmp_path / "f.mcap"), "-o", str(tmp_path / "f.rrd")], env)
    assert conv.returncode == 0, conv.stderr
    assert "Failed to decode" not in conv.stderr + conv.stdout
    out = _run(["rrd", "print", str(tmp_path / "f.rrd")], env)
    assert out.returncode == 0, out.stderr
    lines = out.stdout.splitlines()

    def columns(entity):
        return " ".join(ln for ln in lines if f" - {entity} - " in ln)

    assert "Transform3D:translation" in columns("/tf") and "Transform3D:quaternion" in columns(
        "/tf"
    )
    assert "InstancePoses3D:translations" in columns("/vehicle/pose")
    assert "Image:buffer" in columns("/camera/left/image")
    assert "TextLog:text" in columns("/events")
