"""`airobots sim --cameras --record`: the camera frames land in the log, from either render mode."""

from __future__ import annotations

import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

from airobots.codecs import Wrench
from airobots.codecs.ports import DEFAULT_PORTS
from airobots.log.reader import open_log
from airobots.net import free_port_offset

STEPS = 30  # 0.3 s: six stereo frames at 20 Hz, three operator frames at 10 Hz


@pytest.mark.slow
@pytest.mark.parametrize("render_in", ["inline", "process"])
def test_camera_frames_recorded(tmp_path: Path, render_in: str) -> None:
    log_path = tmp_path / "cams.mcap"
    offset = free_port_offset()
    ports = DEFAULT_PORTS.with_offset(offset)
    sim = subprocess.Popen(
        [sys.executable, "-m", "airobots_cli", "sim", "--lockstep", "--cameras",
         "--render-in", render_in, "--record", str(log_path), "--port-offset", str(offset),
         "--duration", str(STEPS / 100)],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    try:
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as gs:
            gs.bind(("127.0.0.1", ports.telemetry))
            gs.settimeout(0.5)
            deadline = time.monotonic() + 90
            hover = Wrench(
                0, 0, -10, 0, 0, 0, 0, 0
            ).pack()  # a re-send (the same stamp) is a repeat
            gs.sendto(hover, ("127.0.0.1", ports.vehicle))
            answered = 0
            while answered < STEPS and time.monotonic() < deadline:
                try:
                    data, _ = gs.recvfrom(65535)
                except TimeoutError:  # the simulator was still starting: knock again
                    gs.sendto(hover, ("127.0.0.1", ports.vehicle))
                    continue
                if data[4:6] == (601).to_bytes(2, "little"):  # a POSE: the step is done
                    answered += 1
                    if answered < STEPS:
                        step = Wrench(0, 0, -10, 0, 0, 0, 0, answered).pack()
                        gs.sendto(step, ("127.0.0.1", ports.vehicle))
        _, err = sim.communicate(timeout=60)
    finally:
        sim.kill()
    assert sim.returncode == 0, err
    log = open_log(log_path)
    frames = list(log.frames())
    by_camera: dict[int, int] = {}
    for _, frame in frames:
        by_camera[frame.camera] = by_camera.get(frame.camera, 0) + 1
        assert len(frame.data) == frame.width * frame.height * 4
    assert by_camera == {0: STEPS // 5, 1: STEPS // 5, 2: STEPS // 10}
