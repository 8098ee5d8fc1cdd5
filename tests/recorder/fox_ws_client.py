"""A Foxglove WebSocket client written from the protocol (`foxglove.websocket.v1`, which
foxglove-sdk's server announces as `foxglove.sdk.v1`), not the SDK's: JSON text frames for
serverInfo/advertise/subscribe, binary MessageData frames (opcode 0x01, uint32
subscription id, uint64 log time ns, payload)."""

from __future__ import annotations

import base64
import json
import struct
import time
from dataclasses import dataclass, field
from typing import Any

from websockets.sync.client import ClientConnection, connect

# the spec's name, and the name foxglove-sdk's server (0.x) gives the same protocol
SUBPROTOCOLS = ("foxglove.websocket.v1", "foxglove.sdk.v1")
MESSAGE_DATA = 0x01
_HEAD = struct.Struct("<BIQ")


@dataclass
class Received:
    """MessageData frames of one subscription: log time (ns), receipt (ns), payload."""

    log_ns: list[int] = field(default_factory=list)
    recv_ns: list[int] = field(default_factory=list)
    payloads: list[bytes] = field(default_factory=list)


class FoxgloveClient:
    """Connects, reads the advertised channels, subscribes by topic."""

    def __init__(self, url: str, timeout_s: float = 10.0) -> None:
        deadline = time.monotonic() + timeout_s
        while True:
            try:
                self.ws: ClientConnection = connect(
                    url, subprotocols=list(SUBPROTOCOLS), legacy=True
                )  # type: ignore[list-item]
                break
            except OSError:
                if time.monotonic() > deadline:
                    raise
                time.sleep(0.1)
        assert self.ws.subprotocol in SUBPROTOCOLS
        self.channels: dict[str, dict[str, Any]] = {}  # topic -> advertised channel
        self.server_info: dict[str, Any] = {}
        self._subs: dict[int, str] = {}
        self.received: dict[str, Received] = {}

    def _handle_text(self, text: str) -> None:
        msg = json.loads(text)
        if msg.get("op") == "serverInfo":
            self.server_info = msg
        elif msg.get("op") == "advertise":
            for ch in msg["channels"]:
                self.channels[ch["topic"]] = ch

    def wait_for_topic(self, topic: str, timeout_s: float = 20.0) -> dict[str, Any]:
        """Read until `topic` is advertised; returns its channel."""
        deadline = time.monotonic() + timeout_s
        while topic not in self.channels:
            left = deadline - time.monotonic()
            if left <= 0:
                raise TimeoutError(f"{topic} not advertised; got {sorted(self.channels)}")
            try:
                frame = self.ws.recv(timeout=left)
            except TimeoutError:
                continue
            if isinstance(frame, str):
                self._handle_text(frame)
        return self.channels[topic]

    def subscribe(self, topic: str) -> None:
        sid = len(self._subs) + 1
        self._subs[sid] = topic
        self.received[topic] = Received()
        ch = self.channels[topic]
        self.ws.send(
            json.dumps({"op": "subscribe", "subscriptions": [{"id": sid, "channelId": ch["id"]}]})
        )

    def read_for(self, seconds: float) -> None:
        """Collect MessageData frames for `seconds`, stamping each on receipt (wall ns)."""
        end = time.monotonic() + seconds
        while (left := end - time.monotonic()) > 0:
            try:
                frame = self.ws.recv(timeout=left)
            except TimeoutError:
                break
            now = time.time_ns()
            if isinstance(frame, str):
                self._handle_text(frame)
                continue
            op, sid, log_ns = _HEAD.unpack_from(frame)
            if op != MESSAGE_DATA or sid not in self._subs:
                continue
            r = self.received[self._subs[sid]]
            r.log_ns.append(log_ns)
            r.recv_ns.append(now)
            r.payloads.append(bytes(frame[_HEAD.size :]))

    def schema_bytes(self, topic: str) -> bytes:
        """The advertised schema (a protobuf FileDescriptorSet, base64 on the wire)."""
        return base64.b64decode(self.channels[topic]["schema"])

    def close(self) -> None:
        self.ws.close()
