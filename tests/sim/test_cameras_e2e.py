"""Cameras end to end: the simulator on UDP, IMAGE fragments, frames assembled, `airobots view`."""

from __future__ import annotations

import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import cv2
import numpy as np
import pytest
from numpy.typing import NDArray
from sim_helpers import lockstep, wrench
from test_cameras import wall_rectangle_px

from airobots.codecs import DEFAULT_PORTS, Button, Frame
from airobots.net import free_port_offset
from airobots.sim import ServerOptions, SimServer
from airobots.sim.cameras import CameraId, CameraRig
from airobots.sim.render_receiver import ImageReceiver
from airobots.sim.render_stream import CameraStreamOptions, attach_cameras

REPO = Path(__file__).resolve().parents[2]


def pixels(frame: Frame) -> NDArray[np.uint8]:
    return np.frombuffer(frame.data, dtype=np.uint8).reshape(frame.height, frame.width, 4)


def duct_blue(rgba: NDArray[np.uint8]) -> NDArray[np.bool_]:
    """The vehicle's duct (rgba 0.2 0.3 0.8 in body.py), lit or in shade."""
    r, g, b = (rgba[..., k].astype(int) for k in range(3))
    return (b > 90) & (b > r + 50) & (b > g + 30)


def corners(rgba: NDArray[np.uint8], mask: NDArray[np.bool_]) -> int:
    grey = cv2.cvtColor(np.ascontiguousarray(rgba[..., :3]), cv2.COLOR_RGB2GRAY)
    found = cv2.goodFeaturesToTrack(grey, 300, 0.05, 5, mask=mask.astype(np.uint8))
    return 0 if found is None else len(found)


@pytest.mark.slow
@pytest.mark.parametrize("render_in", ["process", "inline"])
def test_lockstep_frames_over_udp_show_the_wall_and_follow_the_buttons(render_in: str) -> None:
    with lockstep() as (sim, server, client):
        ports = server.options.ports
        receiver = ImageReceiver(ports.image)
        got: list[Frame] = []
        receiver._on_frame = got.append
        streamer = attach_cameras(
            sim,
            CameraStreamOptions(port=ports.image, lockstep=True, render_in=render_in),
            buttons=server.buttons,
        )
        try:
            presses = {11: Button.AMBIENT_CAMERA, 21: Button.FRONT_CAMERA}
            for step in range(1, 31):
                client.step(wrench(buttons=int(presses.get(step, 0)), ts=step))  # stamped: a repeat
                receiver.poll(0.0)
            while receiver.poll(0.3):
                pass
            stats = streamer.stats()
        finally:
            streamer.close()
            receiver.close()
        by_cam = {cam: [f for f in got if f.camera == cam] for cam in CameraId}
        # stereo at 20 Hz on steps 5, 10, ...; the operator at 10 Hz on 10, 20, 30
        assert [f.frame_seq for f in by_cam[CameraId.LEFT]] == list(range(6))
        assert [f.timestamp for f in by_cam[CameraId.RIGHT]] == [500 * k for k in range(1, 7)]
        assert [f.timestamp for f in by_cam[CameraId.OPERATOR]] == [1000, 2000, 3000]
        assert receiver.assembler.frames_dropped == receiver.assembler.fragments_rejected == 0
        assert all(c.lost == 0 for c in receiver.cameras.values())
        assert stats.frames == {"left": 6, "right": 6, "operator": 3}
        assert sum(stats.skipped.values()) == 0

        # the left frame shows the textured mockup wall where the geometry puts it
        rig = CameraRig(sim.vehicle.cameras)
        k = rig.intrinsics[CameraId.LEFT]
        left = pixels(by_cam[CameraId.LEFT][-1])
        assert left.shape == (k.height_px, k.width_px, 4)
        u0, u1, v0, v1 = wall_rectangle_px(sim, k)
        h, w = left.shape[:2]
        uu, vv = np.meshgrid(np.arange(w) + 0.5, np.arange(h) + 0.5)
        on_wall = (uu > u0 + 2) & (uu < u1 - 2) & (vv > max(v0, 0) + 2) & (vv < v1 - 2)
        assert corners(left, on_wall) >= 20
        # and it is the very image the simulator's own client renders of that state
        direct = rig.render(sim.client._client, sim.body_id, 0, [CameraId.LEFT])[0].rgba
        assert np.array_equal(direct, left)

        # operator: front (step 10), ambient after button 68 (step 20), front after 65 (step 30)
        front, ambient, front_again = (pixels(f) for f in by_cam[CameraId.OPERATOR])
        h, w = ambient.shape[:2]
        rows, cols = np.nonzero(duct_blue(ambient))
        assert rows.size > 30  # the ambient camera sees the vehicle ...
        assert (
            abs(cols.mean() - w / 2) < 0.05 * w and abs(rows.mean() - h / 2) < 0.08 * h
        )  # ... centred
        assert duct_blue(front).sum() == 0  # the front camera does not see its own duct
        # back to front: the same view again (the landed vehicle only settles by a fraction of a mm)
        diff_again = np.abs(front.astype(int) - front_again.astype(int)).mean()
        assert diff_again < 0.1 * np.abs(front.astype(int) - ambient.astype(int)).mean()


@pytest.mark.slow
def test_real_time_rendering_off_the_control_path_and_airobots_view(tmp_path: Path) -> None:
    offset = free_port_offset()
    ports = DEFAULT_PORTS.with_offset(offset)
    view = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "airobots_cli",
            "view",
            "--port",
            str(ports.image),
            "--save",
            str(tmp_path),
            "--interval",
            "0.5",
        ],
        cwd=REPO,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        assert view.stderr is not None
        first = [view.stderr.readline() for _ in range(3)]  # PyBullet may print its banner first
        assert any("listening for IMAGE fragments" in line for line in first), first
        from sim_helpers import make_sim

        sim = make_sim()
        server = SimServer(sim, ServerOptions(ports=ports, duration_ns=1_000_000_000))
        streamer = attach_cameras(sim, CameraStreamOptions(port=ports.image))
        try:
            assert streamer.render_in == "process"
            stats = server.run()
            streamer.flush()
            cams = streamer.stats()
        finally:
            streamer.close()
            server.close()
            sim.close()
        time.sleep(1.0)  # the last fragments in flight
        view.send_signal(signal.SIGINT)  # Ctrl-C: `view` stops and prints its summary
        out, err = view.communicate(timeout=30)
    finally:
        if view.poll() is None:
            view.kill()
            view.wait()
    assert view.returncode == 0, err
    # 100 steps: every frame due on them was rendered or skipped, never queued
    assert stats.steps == 100
    assert cams.frames["left"] + cams.skipped["left"] == 20
    assert cams.frames["operator"] + cams.skipped["operator"] == 10
    assert cams.frames["left"] >= 1 and cams.frames["operator"] >= 1
    # `airobots view` assembled and saved what was sent, and reports it per camera (on a
    # loaded machine a datagram may be dropped by the kernel: then it says so)
    found = re.search(r"camera 0 left: 320x240, (\d+) frames, .* lost (\d+)", out)
    assert found, out
    received, lost = int(found.group(1)), int(found.group(2))
    assert received >= 1 and received + lost <= cams.frames["left"]
    lefts = sorted(tmp_path.glob("left_*.png"))
    assert len(lefts) == received
    img = cv2.imread(str(lefts[0]), cv2.IMREAD_UNCHANGED)
    assert img is not None and img.shape == (240, 320, 4)
    assert "camera 2 operator: 640x480" in out
