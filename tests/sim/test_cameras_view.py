"""`airobots view` on its own: frames in, PNGs and per-camera counts out; errors in one line."""

from __future__ import annotations

import threading
import time
from pathlib import Path

import cv2
import numpy as np
import pytest
from click.testing import CliRunner

from airobots.codecs import fragment_frame
from airobots.net import bind_udp, free_udp_port, send_socket
from airobots.sim.render_receiver import ImageReceiver
from airobots_cli.main import cli


def send_frames(port: int, seqs: list[int], camera: int = 0, w: int = 200, h: int = 150) -> None:
    """Frames of a known gradient, 2 fragments of 60000 bytes each."""
    tx = send_socket()
    img = np.zeros((h, w, 4), np.uint8)
    img[..., 0] = np.arange(w, dtype=np.uint8)[None, :]
    img[..., 3] = 255
    for seq in seqs:
        stamp = 500 * (seq + 1)
        for frag in fragment_frame(camera, seq, w, h, img.tobytes(), stamp):
            tx.sendto(frag.pack(), ("127.0.0.1", port))
    tx.close()


def test_receiver_counts_lost_frames_and_saves_pngs(tmp_path: Path) -> None:
    rx = ImageReceiver(0, save_dir=tmp_path)
    try:
        send_frames(rx.port, [0, 1, 3, 4])  # frame 2 never sent
        # and one fragment only of frame 5: incomplete, then overtaken by frame 6
        tx = send_socket()
        frag = fragment_frame(0, 5, 200, 150, bytes(200 * 150 * 4), 3000)[0]
        tx.sendto(frag.pack(), ("127.0.0.1", rx.port))
        tx.close()
        send_frames(rx.port, [6])
        end = time.monotonic() + 5
        while rx.cameras.get(0, None) is None or rx.cameras[0].frames < 5:
            rx.poll(0.1)
            assert time.monotonic() < end
        c = rx.cameras[0]
        assert (c.frames, c.lost) == (5, 2)
        assert c.fps_sim == pytest.approx(4 / 0.3)  # stamps 500..3500 ticks: 0.05..0.35 s
        saved = cv2.imread(str(tmp_path / "left_000003.png"), cv2.IMREAD_UNCHANGED)
        assert saved is not None and saved.shape == (150, 200, 4)
        assert saved[0, 120, 2] == 120  # R (stored as BGRA) is the column index
        assert "left 5" in rx.status_line() and "lost 2" in rx.status_line()
    finally:
        rx.close()


def test_view_command_prints_per_camera_summary(tmp_path: Path) -> None:
    port = free_udp_port()
    runner = CliRunner()
    sender = threading.Timer(0.5, send_frames, args=(port, [0, 1, 2], 1))
    sender.start()
    result = runner.invoke(
        cli, ["view", "--port", str(port), "--duration", "1.5", "--save", str(tmp_path)]
    )
    sender.join()
    assert result.exit_code == 0, result.output
    assert "camera 1 right: 200x150, 3 frames" in result.output
    assert "lost 0" in result.output
    assert len(list(tmp_path.glob("right_*.png"))) == 3


def test_view_on_a_busy_port_is_one_error_line() -> None:
    busy = bind_udp(0)
    try:
        port = busy.getsockname()[1]
        result = CliRunner().invoke(cli, ["view", "--port", str(port), "--duration", "0.1"])
    finally:
        busy.close()
    assert result.exit_code == 1
    assert f"error: cannot listen on 127.0.0.1:{port}" in result.output
    assert "Traceback" not in result.output
