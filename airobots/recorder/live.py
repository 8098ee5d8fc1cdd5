"""The Foxglove live view: a WebSocket server (`foxglove.websocket.v1`, foxglove-sdk)
advertising the log's topics, schemas and payloads while the flight is recorded.

The queueing and drop counting are `airobots.log.live`'s; the SDK's server keeps a bounded
backlog per client and drops the oldest, so a client that stops reading costs the loop nothing.
"""

from __future__ import annotations

from typing import Any

from airobots.errors import LogError
from airobots.log import schemas
from airobots.log.live import DEFAULT_FOXGLOVE_PORT, JPEG_SCHEMA, LiveBatch, LiveSink


class FoxgloveLive(LiveSink):
    """A Foxglove WebSocket server (`foxglove.websocket.v1`) advertising the log's topics,
    schemas and payloads (camera frames as foxglove.CompressedImage, JPEG)."""

    name = "foxglove"

    def __init__(
        self, host: str = "127.0.0.1", port: int = DEFAULT_FOXGLOVE_PORT, **kw: Any
    ) -> None:
        import foxglove

        super().__init__(**kw)
        self._foxglove = foxglove
        self._context = foxglove.Context()  # this server's channels only
        try:
            self._server = foxglove.start_server(
                name="airobots", host=host, port=port, context=self._context
            )
        except Exception as err:  # the SDK raises a plain error for a bind failure
            raise LogError(f"cannot serve Foxglove on {host}:{port}: {err}") from err
        self.port = self._server.port
        self.host = host
        self._channels: dict[str, Any] = {}

    def _channel(self, topic: str, schema_name: str) -> Any:
        ch = self._channels.get(topic)
        if ch is None:
            fg = self._foxglove
            blob = schemas.schema_blob(schema_name)
            ch = fg.Channel(
                topic,
                schema=fg.Schema(name=blob.name, encoding=blob.encoding, data=blob.data),
                message_encoding="protobuf",
                context=self._context,
            )
            self._channels[topic] = ch
        return ch

    def send(self, batch: LiveBatch) -> None:
        for topic, schema_name, t, data in batch.messages:
            self._channel(topic, schema_name).log(data, log_time=t)
        for f in batch.frames:
            self._channel(f.topic, JPEG_SCHEMA).log(f.compressed_image(), log_time=f.time_ns)

    def finish(self) -> None:
        self._server.stop()
