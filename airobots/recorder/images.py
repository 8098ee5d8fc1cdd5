"""Camera frames in a recording: IMAGE fragments reassembled, encoded as Foxglove images.

A frame goes to /camera/<name>/image as foxglove.RawImage ('raw') or to
.../image/compressed as foxglove.CompressedImage (PNG or JPEG), and, thinned
and as JPEG, to the live views. The field order of the images is the one
`airobots.log.flight` reads back.
"""

from __future__ import annotations

import struct
from typing import Protocol

import numpy as np

from airobots.codecs import Frame, FrameAssembler, ImageFragment
from airobots.errors import LogError
from airobots.log import layout, wire_pb
from airobots.log.live import JPEG_QUALITY, LiveFrame, LiveHub
from airobots.recorder.derived import Message

IMAGE_FORMATS = ("raw", "png", "jpeg")

# foxglove.RawImage width, height and step are fixed32 fields (2, 3, 5)
_RAW_IMAGE_SIZE = struct.Struct("<BIBI")
_RAW_IMAGE_STEP = struct.Struct("<BI")


class FrameCounts(Protocol):
    """Where the frames are counted (the recorder's stats)."""

    frames: int
    frames_dropped: int


def image_message(frame: Frame, time_ns: int, fmt: str, jpeg_quality: int) -> Message:
    """A reassembled camera frame as foxglove.RawImage (`fmt` 'raw') or CompressedImage."""
    topic = layout.camera_topic(frame.camera)
    frame_id = layout.camera_frame(frame.camera)
    stamp = wire_pb.timestamp_field(1, time_ns)
    if fmt == "raw":
        body = (
            stamp
            + _RAW_IMAGE_SIZE.pack(0x15, frame.width, 0x1D, frame.height)
            + wire_pb.length_delimited(4, b"rgba8")
            + _RAW_IMAGE_STEP.pack(0x2D, frame.width * 4)
            + wire_pb.length_delimited(6, frame.data)
            + wire_pb.length_delimited(7, frame_id.encode())
        )
        return Message(topic, "foxglove.RawImage", body)
    import cv2

    rgba = np.frombuffer(frame.data, dtype=np.uint8).reshape(frame.height, frame.width, 4)
    if fmt == "png":
        ok, enc = cv2.imencode(".png", cv2.cvtColor(rgba, cv2.COLOR_RGBA2BGRA))
    else:
        ok, enc = cv2.imencode(
            ".jpg",
            cv2.cvtColor(rgba, cv2.COLOR_RGBA2BGR),
            [cv2.IMWRITE_JPEG_QUALITY, jpeg_quality],
        )
    if not ok:
        raise LogError(f"OpenCV could not encode a {frame.width}x{frame.height} frame as {fmt}")
    body = (
        stamp
        + wire_pb.length_delimited(2, enc.tobytes())
        + wire_pb.length_delimited(3, fmt.encode())
        + wire_pb.length_delimited(4, frame_id.encode())
    )
    return Message(topic.replace("/image", "/image/compressed"), "foxglove.CompressedImage", body)


class CameraFrames:
    """Reassembles frames from fragments; encodes each for the log and offers it live."""

    def __init__(
        self,
        max_frame_bytes: int,
        image_format: str,
        jpeg_quality: int,
        counts: FrameCounts,
        live: LiveHub | None = None,
    ) -> None:
        self.assembler = FrameAssembler(max_frame_bytes)
        self.image_format = image_format
        self.jpeg_quality = jpeg_quality
        self.live = live
        self._counts = counts
        self._live_frames: list[LiveFrame] = []

    def feed(
        self, fragment: ImageFragment, time_ns: int, out: list[Message], publish: bool
    ) -> None:
        """Take one fragment; a frame it completes goes to `out` when `publish`."""
        a = self.assembler
        dropped_before = a.frames_dropped
        frame = a.feed(fragment)
        self._counts.frames_dropped += a.frames_dropped - dropped_before
        if frame is None:
            return
        self._counts.frames += 1
        if self.live is not None and self.live.want_frame(frame.camera, time_ns):
            self._live_frames.append(
                LiveFrame(
                    frame,
                    time_ns,
                    lambda: image_message(frame, time_ns, "jpeg", JPEG_QUALITY).data,
                )
            )
        if publish:
            out.append(image_message(frame, time_ns, self.image_format, self.jpeg_quality))

    def take_live(self) -> list[LiveFrame]:
        """The frames for the live views since the last call."""
        frames, self._live_frames = self._live_frames, []
        return frames
