"""The operator console's side of the image channel: assemble IMAGE frames, count, save PNGs.

`ImageReceiver` listens on the image port (9040 + offset), feeds every
datagram to `airobots.codecs.FrameAssembler`, and keeps per camera: frames
received, frames lost (FrameSeq numbers that never completed: dropped on
the network, or incomplete when a later frame finished), the wall-clock
frame rate and the rate in simulated time (from the timestamps). With a
save directory, every frame is written as `<camera>_<seq>.png` (RGBA).
"""

from __future__ import annotations

import os
import select
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np

from airobots.codecs import DEFAULT_HOST, Frame, FrameAssembler, TimestampUnwrapper
from airobots.codecs.images import CAMERA_NAMES, HARD_MAX_FRAME_BYTES
from airobots.errors import SimError
from airobots.net import bind_udp
from airobots.outputs import side_path

MAX_DATAGRAM = 65536
DRAIN_LIMIT = 4096  # datagrams per poll


@dataclass
class CameraCounts:
    """What one camera delivered; times in ns (wall: monotonic; sim: from the timestamps)."""

    frames: int = 0
    streams: int = 0  # a sender restart starts a new stream (FrameSeq from 0 again)
    lost_before: int = 0  # lost in the streams before this one
    stream_frames: int = 0  # frames of this stream
    first_seq: int = -1
    last_seq: int = -1
    first_wall_ns: int = 0
    last_wall_ns: int = 0
    first_sim_ns: int = 0
    last_sim_ns: int = 0
    width_px: int = 0
    height_px: int = 0
    unwrap: TimestampUnwrapper = field(default_factory=lambda: TimestampUnwrapper(32))

    @property
    def lost(self) -> int:
        """FrameSeq numbers between the first and the last frame that never arrived whole."""
        if self.frames == 0:
            return 0
        return self.lost_before + (self.last_seq - self.first_seq + 1) - self.stream_frames

    @property
    def fps_wall(self) -> float:
        """Frames per wall-clock second (0 before the second frame)."""
        dt = self.last_wall_ns - self.first_wall_ns
        return (self.frames - 1) / (dt * 1e-9) if self.frames > 1 and dt > 0 else 0.0

    @property
    def fps_sim(self) -> float:
        """Frames per simulated second, from the frames' timestamps."""
        dt = self.last_sim_ns - self.first_sim_ns
        return (self.frames - 1) / (dt * 1e-9) if self.frames > 1 and dt > 0 else 0.0


def save_png(frame: Frame, directory: Path) -> Path:
    """Write an RGBA8 frame as `<camera>_<seq:06d>.png` in `directory`; returns the path."""
    rgba = np.frombuffer(frame.data, dtype=np.uint8).reshape(frame.height, frame.width, 4)
    name = CAMERA_NAMES.get(frame.camera, f"camera{frame.camera}")
    path = directory / f"{name}_{frame.frame_seq:06d}.png"
    side = side_path(path)  # a frame appears complete or not at all (airobots.outputs)
    if not cv2.imwrite(str(side), cv2.cvtColor(rgba, cv2.COLOR_RGBA2BGRA)):
        raise SimError(f"cannot write {path}")
    os.replace(side, path)
    return path


class ImageReceiver:
    """Receives IMAGE fragments on one UDP port and assembles frames, per camera."""

    def __init__(
        self,
        port: int,
        host: str = DEFAULT_HOST,
        save_dir: Path | None = None,
        on_frame: Callable[[Frame], None] | None = None,
        max_frame_bytes: int = HARD_MAX_FRAME_BYTES,
    ) -> None:
        try:
            self.sock = bind_udp(port, host)
        except OSError as err:
            raise SimError(f"cannot listen on {host}:{port}: {err.strerror or err}") from err
        self.port = int(self.sock.getsockname()[1])
        self.assembler = FrameAssembler(max_frame_bytes)
        self.cameras: dict[int, CameraCounts] = {}
        self.save_dir = save_dir
        if save_dir is not None:
            save_dir.mkdir(parents=True, exist_ok=True)
        self.saved = 0
        self._on_frame = on_frame

    def close(self) -> None:
        """Close the socket."""
        self.sock.close()

    def _take(self, frame: Frame, now_ns: int) -> None:
        c = self.cameras.setdefault(frame.camera, CameraCounts())
        if c.frames and frame.frame_seq <= c.last_seq:  # the sender restarted: a new stream
            c.lost_before = c.lost
            c.first_seq, c.stream_frames = frame.frame_seq, 0
            c.unwrap = TimestampUnwrapper(32)
            c.streams += 1
        sim_ns = c.unwrap.unwrap_ns(frame.timestamp)
        if c.frames == 0:
            c.first_seq, c.first_wall_ns, c.first_sim_ns = frame.frame_seq, now_ns, sim_ns
            c.streams = 1
        c.frames += 1
        c.stream_frames += 1
        c.last_seq, c.last_wall_ns, c.last_sim_ns = frame.frame_seq, now_ns, sim_ns
        c.width_px, c.height_px = frame.width, frame.height
        if self.save_dir is not None:
            save_png(frame, self.save_dir)
            self.saved += 1
        if self._on_frame is not None:
            self._on_frame(frame)

    def poll(self, timeout_s: float) -> int:
        """Wait up to `timeout_s` for datagrams and take what is there (at most
        `DRAIN_LIMIT`, so a flood cannot hold the loop); frames completed."""
        ready, _, _ = select.select([self.sock], [], [], max(0.0, timeout_s))
        if not ready:
            return 0
        done = 0
        for _ in range(DRAIN_LIMIT):
            try:
                data = self.sock.recv(MAX_DATAGRAM)
            except (BlockingIOError, InterruptedError):
                return done
            frame = self.assembler.feed_datagram(data)
            if frame is not None:
                self._take(frame, time.monotonic_ns())
                done += 1
        return done

    def run(
        self,
        duration_s: float | None,
        report: Callable[[str], None] | None = None,
        interval_s: float = 1.0,
        stop: Callable[[], bool] | None = None,
    ) -> None:
        """Receive for `duration_s` wall seconds (None: until `stop()`), with a report line
        every `interval_s`."""
        start = time.monotonic()
        next_report = start + interval_s
        while True:
            now = time.monotonic()
            if (duration_s is not None and now - start >= duration_s) or (stop and stop()):
                return
            end = start + duration_s if duration_s is not None else now + 0.1
            self.poll(min(next_report, end, now + 0.1) - now)
            if report is not None and time.monotonic() >= next_report:
                report(self.status_line())
                next_report += interval_s

    def status_line(self) -> str:
        """One line: frames, fps and lost frames per camera."""
        if not self.cameras:
            return "no frames yet"
        parts = []
        for cam in sorted(self.cameras):
            c = self.cameras[cam]
            parts.append(
                f"{CAMERA_NAMES.get(cam, cam)} {c.frames} ({c.fps_wall:.1f} fps, lost {c.lost})"
            )
        return ", ".join(parts)

    def summary_lines(self) -> list[str]:
        """The end-of-run report: one line per camera, then the rejected fragments."""
        lines = []
        for cam in sorted(self.cameras):
            c = self.cameras[cam]
            lines.append(
                f"camera {cam} {CAMERA_NAMES.get(cam, '?')}: {c.width_px}x{c.height_px}, "
                f"{c.frames} frames, {c.fps_wall:.2f} fps (wall), {c.fps_sim:.2f} fps (sim time), "
                f"lost {c.lost}" + (f", {c.streams} streams" if c.streams > 1 else "")
            )
        if not lines:
            lines.append("no frames received")
        a = self.assembler
        lines.append(
            f"{a.summary()}; incomplete at the end {a.incomplete}"
            + (f", {self.saved} PNGs in {self.save_dir}" if self.save_dir else "")
        )
        return lines
