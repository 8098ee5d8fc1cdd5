"""Chunks decompressed (and CRC-checked) in a child process, a few ahead of the reader.

On a long flight with cameras the reader's main thread is the critical path, and zstd
plus the CRC are a quarter of it (~1.5 s of every 5 minutes of stereo). A thread does
not help: it needs the GIL back after each zstd and CRC call and waits up to the switch
interval each time while the reader runs Python. A child process has its own: it
decompresses the chunks `scan_chunks` will visit, in order, into a ring of slots in
shared memory; the reader copies each into one of its reused record buffers (a ~1.25 MB
memcpy, a tenth of the decompression; a view a consumer keeps then never sees its bytes
change) and hands the slot back at once.

The child (`inflate_child`) is a script of the standard library and the compression
packages (~40 ms to start; a replay starts one a 60 s window); until it says it is
ready the reader decompresses the chunks itself, so its start costs no wait. Anything
the child cannot serve (damage, a chunk larger than its slot, LZ4) the reader
decompresses itself, so every result and error is the one of the inline path. The
shared memory is an anonymous file (memfd on Linux): no name to leak, whoever dies.
"""

from __future__ import annotations

import collections
import contextlib
import mmap
import os
import select
import subprocess
import sys
import tempfile
import weakref
from collections.abc import Callable, Sequence

from airobots.errors import LogError
from airobots.log import inflate_child
from airobots.log.inflate_child import DONE, JOB, READY, RESULT

ENV = "AIROBOTS_INFLATE_CHILD"  # "0": never; "1": for any log; else by MIN_RECORDS_BYTES
# below this much to decompress the child's start and the copies do not pay (bench/replay.py)
MIN_RECORDS_BYTES = 256 << 20
SLOTS = 4  # chunks decompressed ahead: enough to ride out the reader's slow chunks
# how long the reader waits for the child's answer before it decompresses the chunk itself:
# the child is likely mid-way through it (~1 ms a chunk); beyond, a busy machine holds it
WAIT_S = 0.003
# tests: wait for the child's start and answers (up to this many seconds each) instead of
# decompressing here, so that the child serves every chunk it can
PATIENCE_S = 0.0
_PLATFORMS = ("linux", "darwin")
_ALIGN = mmap.PAGESIZE


class ChildDied(LogError):
    """The decompressing child process ended while the reader still needed it."""


def wanted(records_bytes: Sequence[int]) -> bool:
    """Whether chunks of these decompressed sizes are worth a child (ENV decides first)."""
    mode = os.environ.get(ENV, "")
    if mode == "0" or sys.platform not in _PLATFORMS or not sys.executable:
        return False
    if not records_bytes or max(records_bytes) <= 0:
        return False  # sizes unknown (a file whose summary has no chunk index)
    return mode == "1" or sum(records_bytes) >= MIN_RECORDS_BYTES


def _round_up(n: int) -> int:
    return -(-max(n, 1) // _ALIGN) * _ALIGN


def _anonymous_file(size: int) -> int:
    """A descriptor of `size` bytes of memory that no name in the file system points to."""
    if hasattr(os, "memfd_create"):
        fd = os.memfd_create("airobots-chunks")
    else:  # macOS: an unlinked temporary file
        with tempfile.TemporaryFile() as f:
            fd = os.dup(f.fileno())
    try:
        os.ftruncate(fd, size)
    except OSError:
        os.close(fd)
        raise
    return fd


def _stop(proc: subprocess.Popen[bytes]) -> None:
    """End the child: EOF on its jobs, then a kill if it does not go at once."""
    for pipe in (proc.stdin, proc.stdout):
        if pipe is not None:
            with contextlib.suppress(OSError):
                pipe.close()
    try:
        proc.wait(timeout=5)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait()


class ChunkInflater:
    """A child process decompressing chunk records into a ring of shared-memory slots,
    results in the order of submission."""

    def __init__(self, in_bytes: int, out_bytes: int, name: str, slots: int = SLOTS) -> None:
        self.name = name
        self._in = _round_up(in_bytes)
        self._slot_bytes = self._in + _round_up(out_bytes)
        size = slots * self._slot_bytes
        self._fd = _anonymous_file(size)
        try:
            self._shm = mmap.mmap(self._fd, size)
            script = inflate_child.__file__
            args = [str(self._fd), str(slots), str(self._in), str(self._slot_bytes - self._in)]
            # -P: the script's folder (airobots/log) is not put on the child's sys.path;
            # its own process group: Ctrl-C goes to the reader, which ends the child
            self._proc = subprocess.Popen(
                [sys.executable, "-P", script, *args],
                stdin=subprocess.PIPE,
                stdout=subprocess.PIPE,
                pass_fds=(self._fd,),
                process_group=0,
            )
        except BaseException:
            os.close(self._fd)
            raise
        self._finalizer = weakref.finalize(self, _stop, self._proc)
        assert self._proc.stdin is not None and self._proc.stdout is not None
        self._jobs, self._results = self._proc.stdin.fileno(), self._proc.stdout.fileno()
        self._view = memoryview(self._shm)
        os.set_blocking(self._results, False)  # the reader never waits on the child
        self._free = list(range(slots))
        # slots submitted, in order, each with whether the reader gave up waiting for it
        self._pending: collections.deque[list[int]] = collections.deque()
        self._done: collections.deque[tuple[int, int, int]] = collections.deque()
        self._unread = b""
        self._ready = False
        self.served = 0  # chunks whose records came from the child

    @property
    def pid(self) -> int:
        """The child's process id."""
        return self._proc.pid

    @property
    def free(self) -> int:
        """Slots that a chunk can be submitted to (as of the last `poll`)."""
        return len(self._free) if self._ready else 0

    def poll(self) -> None:
        """Read the answers there are (never waits, but in tests: PATIENCE_S)."""
        self._drain(0.0 if self._ready else PATIENCE_S)

    def _drain(self, wait_s: float) -> None:
        """Read the answers there are, after waiting up to `wait_s` for one; ChildDied at
        the end of its pipe."""
        if wait_s > 0:
            select.select([self._results], [], [], wait_s)
        try:
            got = os.read(self._results, 64 * RESULT.size)
        except BlockingIOError:
            return
        if not got:
            self._died()
        data = self._unread + got
        n = len(data) - len(data) % RESULT.size
        self._unread = data[n:]
        for status, length in RESULT.iter_unpack(data[:n]):
            if not self._ready:
                self._ready = status == READY
                continue
            slot, given_up = self._pending.popleft()
            if given_up:
                self._free.append(slot)
            else:
                self._done.append((slot, status, length))

    def answered(self, wait_s: float = 0.0) -> bool:
        """Whether the oldest chunk submitted and not given up is decompressed, after
        waiting up to `wait_s` (PATIENCE_S in tests) for it."""
        if not self._done:
            self._drain(max(wait_s, PATIENCE_S))
        return bool(self._done)

    def give_up(self) -> None:
        """Forget the oldest chunk submitted (not answered): the reader decompresses it, the
        child's answer frees its slot when it comes."""
        for entry in self._pending:
            if not entry[1]:
                entry[1] = 1
                return

    def _died(self) -> None:
        try:
            code = self._proc.wait(timeout=5)
        except subprocess.TimeoutExpired:
            code = None
        how = (
            "it does not answer"
            if code is None
            else f"killed by signal {-code}"
            if code < 0
            else f"exit code {code}"
        )
        raise ChildDied(
            f"{self.name}: the process decompressing its chunks (pid {self._proc.pid}) "
            f"ended ({how}); {ENV}=0 decompresses them in the reading process"
        )

    def submit(self, raw: bytes) -> bool:
        """Hand over one chunk record (opcode and length included); False if it does not
        fit a slot or none is free (the caller decompresses it)."""
        if len(raw) > self._in or not self.free:
            return False
        slot = self._free.pop()
        at = slot * self._slot_bytes
        self._view[at : at + len(raw)] = raw
        try:
            os.write(self._jobs, JOB.pack(slot, len(raw)))
        except BrokenPipeError:
            self._died()
        self._pending.append([slot, 0])
        return True

    def take(self, buffer: Callable[[int], bytearray]) -> bytearray | None:
        """The records of the oldest chunk answered (see `answered`), copied into
        `buffer(length)`; None if the child could not decompress it (the caller does, and
        says why)."""
        slot, status, n = self._done.popleft()
        try:
            if status != DONE:
                return None
            out = buffer(n)
            at = slot * self._slot_bytes + self._in
            with memoryview(out) as dst:
                dst[:] = self._view[at : at + n]
            self.served += 1
            return out
        finally:
            self._free.append(slot)

    def close(self) -> None:
        """End the child and drop the shared memory (safe to call twice)."""
        if self._finalizer.detach() is None:
            return
        _stop(self._proc)
        self._view.release()
        self._shm.close()
        os.close(self._fd)


class InflatedRecords:
    """The decompressed records of the chunks `refs`, one call a chunk and in their order:
    from the child once it is ready, from `inline` before and for what it cannot serve."""

    def __init__(
        self,
        mm: mmap.mmap,
        refs: Sequence[tuple[int, int]],
        inflater: ChunkInflater,
    ) -> None:
        self._mm, self._refs, self._inflater = mm, refs, inflater
        self._submitted: collections.deque[int] = collections.deque()
        self._next = 0  # the first chunk neither submitted nor passed
        # chunks to leave to this process: one each time the child was found behind, so
        # where the reader has little to do a chunk (compare, check) both decompress
        self._skip = 0

    def records(
        self, i: int, inline: Callable[[], bytes | bytearray], buffer: Callable[[int], bytearray]
    ) -> bytes | bytearray:
        """Chunk `i`'s records (calls come for i = 0, 1, 2, ...)."""
        if self._submitted and self._submitted[0] == i:
            self._submitted.popleft()
            got = None
            if not self._inflater.answered():
                self._skip += 1  # the child is behind: leave it one chunk less
            if self._inflater.answered(WAIT_S):
                got = self._inflater.take(buffer)
            else:  # decompressed here rather than waited for longer
                self._inflater.give_up()
            self._top_up(i + 1)
            return got if got is not None else inline()
        self._top_up(i + 1)  # the child works on the next chunks while this one is inflated here
        return inline()

    def close(self) -> None:
        """End the child (safe to call twice)."""
        self._inflater.close()

    def _top_up(self, start: int) -> None:
        inflater = self._inflater
        inflater.poll()
        if not inflater.free:
            return
        self._next = max(self._next, start)
        while inflater.free and self._next < len(self._refs):
            if self._skip:
                self._skip -= 1
                self._next += 1
                continue
            offset, length = self._refs[self._next]
            if not inflater.submit(self._mm[offset : offset + length]):
                break
            self._submitted.append(self._next)
            self._next += 1
