"""A FlightRecorder in a child process: recording off the flight loop's critical path.

`RecorderProcess(path, ...)` takes the same calls as `FlightRecorder`
(`record`, `log_event`, `publish`, `attach`, `close`) and forwards them, in order and in
batches, through a pipe to a FlightRecorder running in a child process, so
decoding, protobuf encoding, compression and fsync run on another core while
the simulator and the ground station fly. The file is the same as the one a
FlightRecorder in this process would write from the same calls (the metadata
is taken here, so it names this process's command line). A recorder that
cannot open its file raises its LogError from the constructor, as
FlightRecorder does; an error in the child while flying comes back from `close`.
"""

from __future__ import annotations

import contextlib
import os
import signal
import socket
import subprocess
import sys
from collections.abc import Iterable, Mapping
from multiprocessing.connection import Connection
from pathlib import Path
from typing import Any

from airobots.errors import LogError
from airobots.recorder.flight_recorder import (
    NO_ADDRESS,
    Address,
    FlightRecorder,
    RecorderConfig,
    RecordStats,
    default_metadata,
)

BATCH_CALLS = 512  # calls per message through the pipe: ~85 control periods of datagrams
_Call = tuple[Any, ...]  # ("r", direction, data, src, dst, t, reason) | ("e", ...) | ("a", ...)


# the child is a fresh interpreter (not multiprocessing's spawn, which re-imports the
# caller's __main__): it reads its arguments, then the batches, from the socket
_CHILD = "import sys; from airobots.recorder.offload import _child; _child(int(sys.argv[1]))"


def _child(fd: int) -> None:
    """Entry point of the child process: serve the connection on file descriptor `fd`."""
    # the parent decides how the file ends (complete, or interrupted: an end of the
    # stream); a SIGINT sent to this process too changes nothing
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    conn = Connection(fd)
    try:
        args = conn.recv()
    except (EOFError, OSError):  # the parent ended before it asked for anything
        return
    _serve(conn, args)


def _serve(conn: Connection, args: dict[str, Any]) -> None:
    """The child: one FlightRecorder, fed from the pipe until None (a complete flight)
    or the end of the stream (the parent interrupted or killed: the file stays partial)."""
    try:
        recorder = FlightRecorder(**args)
    except Exception as err:
        conn.send(("error", str(err)))
        return
    conn.send(("ok", ""))
    record, log_event, attach = recorder.record, recorder.log_event, recorder.attach
    complete = False
    try:
        while True:
            try:
                batch = conn.recv()
            except (EOFError, OSError):  # no more calls, and no None: the flight was cut
                break
            if batch is None:
                complete = True
                break
            for call in batch:
                kind = call[0]
                if kind == "r":
                    record(call[1], call[2], call[3], call[4], call[5], call[6])
                elif kind == "e":
                    log_event(call[1], call[2], call[3], call[4])
                elif kind == "p":
                    recorder.publish(call[1], call[2], call[3], call[4])
                else:
                    attach(call[1], call[2], call[3], call[4])
    finally:
        stats = recorder.close(complete=complete)
        error = recorder.error
    with contextlib.suppress(OSError):  # a parent killed reads nothing back
        conn.send(("closed", (stats, None if error is None else str(error))))


class RecorderProcess:
    """FlightRecorder's calls, recorded by a FlightRecorder in a child process."""

    def __init__(
        self,
        path: str | os.PathLike[str],
        config: RecorderConfig | None = None,
        *,
        metadata: Mapping[str, str] | None = None,
        attachments: Iterable[str | os.PathLike[str] | tuple[str, bytes]] = (),
        force: bool = False,
    ) -> None:
        self.path = Path(path)
        # the metadata of this process (its command line), not the child's
        meta = {**default_metadata("api"), **(metadata or {})}
        # paths are read by the child's FlightRecorder, as they would be here
        items: list[tuple[str, bytes] | str] = []
        for item in attachments:
            if isinstance(item, tuple):
                items.append((item[0], bytes(item[1])))
            else:
                items.append(str(item))
        args = {
            "path": str(self.path),
            "config": config,
            "metadata": meta,
            "attachments": items,
            "force": force,  # the output policy is applied by the child's FlightRecorder
        }
        ours, theirs = socket.socketpair()
        self._process = subprocess.Popen(
            [sys.executable, "-c", _CHILD, str(theirs.fileno())],
            pass_fds=(theirs.fileno(),),
            # its own process group: a Ctrl-C (to the terminal's group) reaches only this
            # process, which decides how the file ends; the child follows the stream
            process_group=0,
            env={**os.environ, "PYTHONPATH": os.pathsep.join(p for p in sys.path if p)},
        )
        theirs.close()
        self._conn = Connection(ours.detach())
        self._conn.send(args)
        self._batch: list[_Call] = []
        self._sending = False
        self.closed = False
        self.stats: RecordStats | None = None
        try:
            status, text = self._conn.recv()
        except EOFError:
            status, text = "error", "the recorder process ended before it opened the log"
        if status != "ok":
            self._process.wait(5.0)
            raise LogError(text)

    def _push(self, call: _Call) -> None:
        batch = self._batch
        batch.append(call)
        if len(batch) >= BATCH_CALLS:
            self._send(batch)

    def _send(self, batch: list[_Call]) -> None:
        # a Ctrl-C may cut a message half-sent: `close(complete=False)` then sends no more
        self._sending = True
        self._batch = []  # emptied first: a Ctrl-C after the send cannot have it sent again
        self._conn.send(batch)
        self._sending = False

    def record(
        self,
        direction: str | None,
        data: bytes,
        src: Address = NO_ADDRESS,
        dst: Address = NO_ADDRESS,
        time_ns: int | None = None,
        reason: str | None = None,
    ) -> None:
        """As FlightRecorder.record (`time_ns` None: stamped in the child on arrival)."""
        if not self.closed:  # _push, inlined: one call a datagram
            batch = self._batch
            batch.append(("r", direction, bytes(data), src, dst, time_ns, reason))
            if len(batch) >= BATCH_CALLS:
                self._send(batch)

    __call__ = record

    def log_event(self, time_ns: int, level: int, name: str, message: str) -> None:
        """As FlightRecorder.log_event."""
        if not self.closed:
            self._push(("e", time_ns, level, name, message))

    def publish(self, topic: str, schema_name: str, time_ns: int, data: bytes) -> None:
        """As FlightRecorder.publish (the scene geometry)."""
        if not self.closed:
            self._push(("p", topic, schema_name, time_ns, bytes(data)))

    def attach(self, name: str, media_type: str, data: bytes, time_ns: int | None = None) -> None:
        """As FlightRecorder.attach."""
        if not self.closed:
            self._push(("a", name, media_type, bytes(data), time_ns))

    def close(self, complete: bool = True) -> RecordStats:
        """Send what is left, let the child close the file; its stats (LogError on its error).
        `complete` False (the flight was interrupted): the file stays partial, as
        FlightRecorder.close(complete=False) leaves it."""
        if self.closed:
            assert self.stats is not None
            return self.stats
        self.closed = True
        try:
            if not complete:
                if self._batch and not self._sending:  # not after a message cut half-way
                    self._conn.send(self._batch)
                # the end of the stream without None: the child keeps the file partial
                with socket.socket(fileno=os.dup(self._conn.fileno())) as sock:
                    sock.shutdown(socket.SHUT_WR)
            else:
                if self._batch:
                    self._conn.send(self._batch)
                self._conn.send(None)
            status, payload = self._conn.recv()
        except (EOFError, BrokenPipeError, OSError) as err:
            raise LogError(f"the recorder process of {self.path} died: {err}") from err
        finally:
            self._process.wait(60.0)
            self._conn.close()
        stats, error = payload if status == "closed" else (RecordStats(), str(payload))
        self.stats = stats
        if error is not None:
            raise LogError(error)
        return stats

    def __enter__(self) -> RecorderProcess:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, *exc: object) -> None:
        self.close(complete=exc_type is None)
