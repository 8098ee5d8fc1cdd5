"""The Rerun live view: the flight as it is recorded, streamed to a viewer's gRPC endpoint.

The entities, timelines and blueprint are `airobots replay`'s (viewers/replay.py):
the same functions send each batch, so a live view and a replay look alike. The
datagrams the recorder accepted are gathered for `period_s` and sent as columns
(rr.send_columns), a few batches a second. Sim time is each POSE's own Timestamp,
unwrapped; every other sample is placed on it through the latest POSE's offset,
as replay's clock does.
"""

from __future__ import annotations

import socket
import time
import urllib.parse
from collections.abc import Sequence
from typing import Any, cast

import numpy as np
import rerun as rr

from airobots.codecs import CAMERA_NAMES, PacketType, decode_batch
from airobots.codecs.facts import PACKET_FACTS
from airobots.codecs.timestamps import TimestampUnwrapper
from airobots.errors import ViewerError
from airobots.log import layout, schemas
from airobots.log.flight import Channel, Flight
from airobots.log.live import DEFAULT_RERUN_URL, LiveBatch, LiveSink
from airobots.models.scene import Scene
from airobots.models.vehicle import VehicleParams
from airobots.viewers.replay import (
    APPLICATION_ID,
    ReplayStats,
    _Clock,
    _log_body,
    _log_commands,
    _log_mstate,
    _log_pose,
    _log_scene,
    _send_images,
    _Sender,
    blueprint,
)

PERIOD_S = 0.25  # columnar batches sent a second: 4
TRAIL_POINTS = 5000  # the flown path keeps this many POSE samples (thinned beyond)
_LEVELS = {1: "DEBUG", 2: "INFO", 3: "WARN", 4: "ERROR", 5: "CRITICAL"}


def _unreachable(url: str, timeout_s: float = 1.0) -> str | None:
    """Why no viewer can be reached at a rerun+http(s) `url` now, or None when one listens."""
    parts = urllib.parse.urlsplit(url.replace("rerun+", "", 1).replace("rerun://", "http://", 1))
    host = parts.hostname or "127.0.0.1"
    try:
        port = parts.port or (443 if parts.scheme == "https" else 9876)
    except ValueError as err:
        raise ViewerError(f"--rerun-url {url!r}: {err}") from err
    try:
        with socket.create_connection((host, port), timeout=timeout_s):
            return None
    except OSError as err:
        return f"no Rerun viewer at {url} ({err.strerror or err}); start `rerun` first"


class _LiveFlight:
    """What replay's command plots read from a Flight: channels by packet type."""

    def __init__(self, channels: dict[PacketType, Channel]) -> None:
        self._channels = channels

    def channel(self, ptype: PacketType) -> Channel | None:
        return self._channels.get(ptype)


class RerunLive(LiveSink):
    """Streams to a Rerun viewer (`rerun` listening, or `rerun --port P --save f.rrd`)."""

    name = "rerun"

    def __init__(
        self,
        url: str = DEFAULT_RERUN_URL,
        vehicle: VehicleParams | None = None,
        scene: Scene | None = None,
        recording_id: str | None = None,
        cameras: Sequence[str] = tuple(CAMERA_NAMES.values()),
        period_s: float = PERIOD_S,
        **kw: Any,
    ) -> None:
        super().__init__(**kw)
        if not url.startswith(("rerun://", "rerun+http://", "rerun+https://")):
            raise ViewerError(
                f"--rerun-url must be a rerun+http://HOST:PORT/proxy url, got {url!r}"
            )
        self.url = url
        self._rec = rr.RecordingStream(APPLICATION_ID, recording_id=recording_id)
        # the SDK buffers for a viewer that is not there and drops it all at the end,
        # uncounted: no viewer listening now is said once, and every batch counted dropped
        self.error = _unreachable(url)
        self._connected = self.error is None
        if self._connected:
            try:
                self._rec.connect_grpc(url, default_blueprint=blueprint(list(cameras)))
            except Exception as err:  # the bindings raise plain errors for a bad url
                raise ViewerError(f"cannot connect to Rerun at {url}: {err}") from err
        self.stats = ReplayStats()
        self._s = _Sender(self._rec, _Clock.empty(), self.stats)
        self._vehicle, self._scene = vehicle, scene
        self._base_flu = (0.0, 0.0, 0.0)
        self._omega_fs = vehicle.gyro.omega_fs_rad_s if vehicle is not None else 0.0
        self._period_s = period_s
        self._next_send = 0.0
        self._rows: dict[PacketType, list[tuple[int, bytes]]] = {}
        self._frames: dict[str, list[Any]] = {}
        self._events: list[tuple[int, bytes]] = []
        self._started_cameras: set[str] = set()
        self._pose_clock = TimestampUnwrapper(PACKET_FACTS[PacketType.POSE].width)
        self._offset_ns: int | None = None  # sim minus log time of the latest POSE
        self._trail: list[np.ndarray] = []
        self._static_sent = False

    # -- the sink's thread -------------------------------------------------------------

    def send(self, batch: LiveBatch) -> None:
        for ptype, t, data in batch.datagrams:
            self._rows.setdefault(ptype, []).append((t, data))
        for f in batch.frames:
            self._frames.setdefault(f.camera, []).append(f)
        for topic, _, t, body in batch.messages:
            if topic == layout.TOPIC_EVENTS:
                self._events.append((t, body))
        now = time.monotonic()
        if now >= self._next_send:
            self._next_send = now + self._period_s
            self._flush()

    def finish(self) -> None:
        if not self._connected:
            return
        try:
            self._flush()
            self._rec.flush(timeout_sec=2.0)
        finally:
            self._rec.disconnect()

    # -- columns -----------------------------------------------------------------------

    def _static(self) -> None:
        if self._static_sent:
            return
        self._static_sent = True
        if self._scene is not None:
            _log_scene(self._rec, self._scene)
        else:
            self._rec.log("/world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        if self._vehicle is not None:
            self._base_flu = _log_body(self._rec, self._vehicle)

    def _sim_of(self, log_ns: np.ndarray) -> np.ndarray:
        return log_ns + (self._offset_ns if self._offset_ns is not None else 0)

    def _channel(self, ptype: PacketType, rows: list[tuple[int, bytes]]) -> Channel | None:
        result = decode_batch(ptype, [d for _, d in rows])
        if not len(result.records):
            return None
        log_ns = np.array([rows[i][0] for i in result.index.tolist()], dtype=np.int64)
        rec = result.records
        if ptype == PacketType.POSE:
            sim_ns = np.array(
                [self._pose_clock.unwrap_ns(int(v)) for v in rec["timestamp"]], dtype=np.int64
            )
            self._offset_ns = int(sim_ns[-1] - log_ns[-1])
        else:
            sim_ns = self._sim_of(log_ns)
        return Channel(ptype, log_ns, sim_ns, rec)

    def _flush(self) -> None:
        self._static()
        rows, self._rows = self._rows, {}
        channels: dict[PacketType, Channel] = {}
        # POSE first: its offset places everything else on sim time
        for ptype in sorted(rows, key=lambda p: p != PacketType.POSE):
            ch = self._channel(ptype, rows[ptype])
            if ch is not None:
                channels[ptype] = ch
        s = self._s
        if (pose := channels.get(PacketType.POSE)) is not None:
            self._trail.append(_log_pose(s, pose))  # also sets the trail to this batch alone
            trail = np.concatenate(self._trail)
            if len(trail) > TRAIL_POINTS:
                trail = trail[:: -(-len(trail) // TRAIL_POINTS)]
                self._trail = [trail]
            self._rec.log(
                "/world/trajectory/flown",
                rr.LineStrips3D([trail], colors=[[40, 120, 255]], radii=[0.01]),
                static=True,
            )
        if (ms := channels.get(PacketType.MSTATE)) is not None:
            _log_mstate(s, ms, self._base_flu)
        _log_commands(s, cast(Flight, _LiveFlight(channels)), self._omega_fs)
        self._send_frames()
        self._send_events()

    def _send_frames(self) -> None:
        frames, self._frames = self._frames, {}
        for camera, batch in frames.items():
            f0 = batch[0].frame
            times = np.array([f.time_ns for f in batch], dtype=np.int64)
            _send_images(
                self._s,
                camera,
                "jpeg",
                (f0.width, f0.height),
                times,
                self._sim_of(times),
                [f.jpeg() for f in batch],
                camera not in self._started_cameras,
            )
            self._started_cameras.add(camera)

    def _send_events(self) -> None:
        events, self._events = self._events, []
        if not events:
            return
        logs: list[Any] = [schemas.decode_message("foxglove.Log", body) for _, body in events]
        times = np.array([t for t, _ in events], dtype=np.int64)
        self._s.columns(
            "/events",
            times,
            rr.TextLog.columns(
                text=[f"[{m.name}] {m.message}" for m in logs],
                level=[_LEVELS.get(int(m.level), "INFO") for m in logs],
            ),
            self._sim_of(times),
        )
