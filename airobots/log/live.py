"""Live views beside the recording: what the recorder writes, handed to viewers as it goes.

The recording is the truth. The recorder hands each processed batch to a `LiveHub`
without waiting: every sink has its own thread and a bounded queue, and a batch
that finds the queue full is dropped and counted per topic, so a slow, absent or
vanished viewer never blocks the recorder or the simulator's loop.

Camera frames go live at most `frame_hz` per camera, JPEG-compressed once (by
whichever sink asks first) for every sink. The sinks: `airobots.recorder.live`
(Foxglove WebSocket) and `airobots.viewers.live_rerun` (Rerun gRPC).
"""

from __future__ import annotations

import queue
import threading
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from typing import Any

from airobots.codecs import Frame, PacketType
from airobots.log import layout, schemas

SINK_NAMES = ("rerun", "foxglove")
DEFAULT_FOXGLOVE_PORT = 8765
DEFAULT_RERUN_URL = "rerun+http://127.0.0.1:9876/proxy"
QUEUE_BATCHES = 64  # batches a sink may lag behind: over a second at the recorder's pace
FRAME_HZ = 5.0  # camera frames a second per camera a viewer is sent
JPEG_QUALITY = 80
JPEG_SCHEMA = "foxglove.CompressedImage"


class LiveFrame:
    """A camera frame on its way to the viewers; its JPEG is made once, on first use."""

    def __init__(self, frame: Frame, time_ns: int, encode: Callable[[], bytes]) -> None:
        self.frame = frame
        self._encode = encode  # -> the foxglove.CompressedImage body
        self.time_ns = time_ns  # log (receive) time of its last fragment
        self.topic = layout.camera_topic(frame.camera)
        self.camera = layout.camera_name(frame.camera)
        self._lock = threading.Lock()
        self._body: bytes | None = None

    def compressed_image(self) -> bytes:
        """foxglove.CompressedImage body (JPEG), encoded once for every sink."""
        with self._lock:
            if self._body is None:
                self._body = self._encode()
            return self._body

    def jpeg(self) -> bytes:
        """The JPEG bytes alone."""
        image: Any = schemas.decode_message(JPEG_SCHEMA, self.compressed_image())
        return bytes(image.data)


@dataclass
class LiveBatch:
    """What one recorder batch adds to the log, as the viewers get it. Times in ns."""

    messages: list[tuple[str, str, int, bytes]] = field(default_factory=list)  # topic, schema
    datagrams: list[tuple[PacketType, int, bytes]] = field(default_factory=list)  # valid ones
    frames: list[LiveFrame] = field(default_factory=list)

    def topics(self) -> Iterable[str]:
        """One topic per message and frame (what a drop loses)."""
        for topic, _, _, _ in self.messages:
            yield topic
        for f in self.frames:
            yield f.topic


class LiveSink:
    """One viewer connection: a thread draining a bounded queue of batches into `send`."""

    name = "live"

    def __init__(self, queue_batches: int = QUEUE_BATCHES) -> None:
        self._queue: queue.Queue[LiveBatch | None] = queue.Queue(queue_batches)
        self.dropped: dict[str, int] = {}  # messages lost per topic
        self.sent = 0  # batches handed to the viewer
        self.error: str | None = None  # why the sink stopped, if it did
        self._thread = threading.Thread(target=self._run, name=f"live-{self.name}", daemon=True)
        self._started = False

    def start(self) -> None:
        """Start the sink's thread."""
        self._started = True
        self._thread.start()

    def offer(self, batch: LiveBatch) -> None:
        """Queue a batch, or drop it and count its messages when the viewer lags."""
        if self.error is None:
            try:
                self._queue.put_nowait(batch)
                return
            except queue.Full:
                pass
        dropped = self.dropped
        for topic in batch.topics():
            dropped[topic] = dropped.get(topic, 0) + 1

    def _run(self) -> None:
        while True:
            batch = self._queue.get()
            if batch is None:
                break
            try:
                self.send(batch)
                self.sent += 1
            except Exception as err:  # a viewer's failure never reaches the recorder
                self.error = f"{type(err).__name__}: {err}"
                self.offer(batch)  # counted as dropped from now on
        try:
            self.finish()
        except Exception as err:  # a viewer gone at the end: said once, never a traceback
            self.error = self.error or f"{type(err).__name__}: {err}"

    def send(self, batch: LiveBatch) -> None:
        """Deliver one batch to the viewer (in the sink's thread)."""
        raise NotImplementedError

    def finish(self) -> None:
        """Flush and disconnect (in the sink's thread, after the last batch)."""

    def close(self, timeout_s: float = 5.0) -> None:
        """Deliver what is queued (within `timeout_s`) and stop."""
        if not self._started:
            self.finish()
            return
        try:
            self._queue.put(None, timeout=timeout_s)
        except queue.Full:
            self.error = self.error or "viewer too slow to drain its queue at the end"
        self._thread.join(timeout_s)


class LiveHub:
    """The recorder's side of the live views: hands batches to every sink without waiting,
    thins camera frames to `frame_hz` per camera."""

    def __init__(self, sinks: Iterable[LiveSink], frame_hz: float = FRAME_HZ) -> None:
        self.sinks = list(sinks)
        self._frame_period_ns = round(1e9 / frame_hz) if frame_hz > 0 else 0
        self._last_frame_ns: dict[int, int] = {}
        self.frames_thinned = 0  # frames not sent live by design (rate), not dropped

    def start(self) -> None:
        """Start every sink's thread."""
        for s in self.sinks:
            s.start()

    def want_frame(self, camera: int, time_ns: int) -> bool:
        """Whether a camera frame at `time_ns` goes live (the rate the viewers can take)."""
        last = self._last_frame_ns.get(camera)
        if last is not None and time_ns - last < self._frame_period_ns:
            self.frames_thinned += 1
            return False
        self._last_frame_ns[camera] = time_ns
        return True

    def offer(self, batch: LiveBatch) -> None:
        """Give a batch to every sink (never blocks)."""
        for s in self.sinks:
            s.offer(batch)

    def dropped(self) -> dict[str, dict[str, int]]:
        """Messages dropped, per sink and topic."""
        return {s.name: dict(sorted(s.dropped.items())) for s in self.sinks}

    def errors(self) -> dict[str, str]:
        """Why a sink stopped, per sink that did."""
        return {s.name: s.error for s in self.sinks if s.error is not None}

    def close(self) -> None:
        """Stop every sink (each gets what it has queued, within a few seconds)."""
        for s in self.sinks:
            s.close()
