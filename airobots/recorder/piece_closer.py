"""Closing and fsyncing a split recording's pieces off the caller's thread.

Closing a piece (its last chunk, the summary, two fsyncs and the rename) takes
tens of ms on a disk, hundreds under load, and a small piece's small chunks
would each be fsync'd; the flight recorder's caller is often the simulator's
lockstep loop, which the ground station re-sends to after 30 ms. `PieceCloser`
runs those closes and fsyncs in one thread, in the order given, so a rotation
costs the caller only the hand-over. A piece handed over is no longer touched
by the recorder; the first failure (a full disk) is kept and raised to the
caller at its next batch (`check`) and by `wait`.
"""

from __future__ import annotations

import os
import queue
import threading
from pathlib import Path
from typing import Protocol

from airobots.errors import AirobotsError, LogError

# pieces waiting for their close: beyond this the caller waits (a disk slower than the
# flight), so memory stays bounded by a few chunks in progress
MAX_WAITING = 8


class Closable(Protocol):
    """A piece's sink: `close` writes its last chunk and summary."""

    def close(self) -> None: ...


class Committable(Protocol):
    """A piece's output: `commit` fsyncs it and renames it to its name."""

    def commit(self) -> object: ...


class _Sync:
    """An fsync of the piece in progress, at its side path."""

    def __init__(self, path: Path, name: str) -> None:
        self.path, self.name = path, name

    def run(self) -> None:
        try:
            fd = os.open(self.path, os.O_RDONLY)
        except FileNotFoundError:  # discarded meanwhile: nothing to keep
            return
        except OSError as err:
            raise LogError(f"cannot write {self.name}: {err.strerror or err}") from err
        try:
            os.fsync(fd)
        except OSError as err:  # a full disk or an I/O error on what was written
            raise LogError(f"cannot write {self.name}: {err.strerror or err}") from err
        finally:
            os.close(fd)


_Job = tuple[Closable, Committable | None] | _Sync | None


class PieceCloser:
    """One thread that closes pieces (`sink.close()`, then `output.commit()`) and fsyncs the
    piece in progress, in the order asked. `syncs`: the recorder leaves fsyncs to it."""

    def __init__(self, syncs: bool = False) -> None:
        self.syncs = syncs
        self._jobs: queue.Queue[_Job] = queue.Queue(MAX_WAITING)
        self._thread: threading.Thread | None = None
        self.error: AirobotsError | None = None  # the first failure, raised to the caller

    def _start(self) -> None:
        if self._thread is None:
            self._thread = threading.Thread(target=self._run, name="piece-closer", daemon=True)
            self._thread.start()

    def submit(self, sink: Closable, output: Committable | None) -> None:
        """Close `sink` and commit `output` (rename it to its name) in the closer's thread;
        waits only while `MAX_WAITING` pieces are waiting."""
        self.check()
        self._start()
        self._jobs.put((sink, output))

    def sync(self, path: Path, name: str) -> bool:
        """fsync the file at `path` (`name` in messages) in the closer's thread; False (not
        asked) when the closer is busy with `MAX_WAITING` jobs: ask again later."""
        self._start()
        try:
            self._jobs.put_nowait(_Sync(path, name))
        except queue.Full:
            return False
        return True

    def _run(self) -> None:
        while True:
            job = self._jobs.get()
            if job is None:
                return
            try:
                if isinstance(job, _Sync):
                    job.run()
                else:
                    sink, output = job
                    sink.close()
                    if output is not None:
                        output.commit()
            except AirobotsError as err:
                # a piece that fails stays at its side name, readable up to its last chunk
                # (McapSink seals it on a full disk; `recover` indexes it if it is not)
                if self.error is None:
                    self.error = err
            except OSError as err:  # none should come through; never lose one silently
                if self.error is None:
                    self.error = LogError(f"cannot close a piece: {err.strerror or err}")

    def check(self) -> None:
        """Raise the first failure of a close or fsync so far (a LogError or OutputError)."""
        if self.error is not None:
            raise self.error

    def wait(self) -> None:
        """Return once every piece handed over is closed; raise the first failure."""
        thread, self._thread = self._thread, None
        if thread is not None:
            self._jobs.put(None)
            thread.join()
        self.check()
