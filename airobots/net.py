"""Small UDP helpers shared by every endpoint (loopback by default)."""

from __future__ import annotations

import random
import select
import socket
import time
from dataclasses import fields

from airobots.codecs.ports import DEFAULT_HOST, DEFAULT_PORTS
from airobots.errors import AirobotsError

RECV_BUFFER_BYTES = 4 * 1024 * 1024  # room for camera bursts at 20 Hz

try:
    import resource as _resource

    # Linux has a per-thread count; elsewhere the process's is the best there is
    _RUSAGE_WHO = getattr(_resource, "RUSAGE_THREAD", _resource.RUSAGE_SELF)
except ImportError:  # Windows: no count, so polling never backs off
    _resource = None  # type: ignore[assignment]
    _RUSAGE_WHO = 0


def bind_udp(
    port: int,
    host: str = DEFAULT_HOST,
    *,
    blocking: bool = False,
    rcvbuf_bytes: int = RECV_BUFFER_BYTES,
) -> socket.socket:
    """A UDP socket bound to host:port (port 0 picks a free one), large receive buffer."""
    family = socket.AF_INET6 if ":" in host else socket.AF_INET
    sock = socket.socket(family, socket.SOCK_DGRAM)
    try:
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, rcvbuf_bytes)
        sock.bind((host, port))
    except OSError:
        sock.close()
        raise
    sock.setblocking(blocking)
    return sock


class ReadyWait:
    """Waits for any of some sockets to be readable: polls for `spin_ns` first, then blocks.

    For lockstep peers, whose answer comes a fraction of a millisecond after
    their request. A process that blocks lets its CPU go idle, and on a
    virtual machine an idle vCPU halts: waking it again took 75-92 us here
    (Firecracker; `bench/sim.py` measures it), against 8-10 us for a whole
    round trip when neither side sleeps. Polling for the first part of the
    wait keeps the CPU awake; `spin_ns = 0` is a plain blocking wait.

    Polling only pays while a CPU is free for it. When another process wants
    this CPU, the poller is preempted (an involuntary context switch, which
    the kernel counts per thread) and its peer's answer waits behind it: the
    speed fell from 49x to 8x real time beside one busy process. So after a
    preempted poll the next `backoff` waits block; a preemption soon after the
    last (within `SOON_POLLS` clean polls) makes that pause four times longer,
    and polling starts again once it has passed (beside the busy process:
    40x; with no polling at all: 45x). Threads of one process should not poll
    against each other (each poll takes the GIL back from the thread
    computing the answer): keep `spin_ns = 0` there.

    The blocking part has the millisecond resolution of poll(): a wait of
    0.2 ms may take 1 ms when nothing comes; it never ends early.
    """

    BACKOFF_WAITS = 10
    MAX_BACKOFF_WAITS = 10 * 4**5
    SOON_POLLS = 100  # a preemption within this many clean polls of the last: a longer pause

    def __init__(self, socks: list[socket.socket], spin_ns: int = 0) -> None:
        self._socks = list(socks)
        self._by_fd: dict[int, socket.socket] = {s.fileno(): s for s in self._socks}
        self._poller = None
        if hasattr(select, "poll"):  # not on Windows, where select() serves
            self._poller = select.poll()
            for sock in self._socks:
                self._poller.register(sock, select.POLLIN)
        self.spin_ns = spin_ns
        self.backoff = self.BACKOFF_WAITS
        self.blocking_waits_left = 0
        self.preempted_spins = 0  # polls cut short by another process (for benches and stats)
        self.clean_polls = self.SOON_POLLS  # polls since the last preempted one

    def _ready(self, timeout_ns: int) -> list[socket.socket]:
        timeout_ns = max(0, timeout_ns)
        if self._poller is None:
            ready, _, _ = select.select(self._socks, [], [], timeout_ns / 1e9)
            return ready
        events = self._poller.poll(-(-timeout_ns // 1_000_000))  # ms, rounded up
        return [self._by_fd[fd] for fd, _ in events]

    def ready_now(self) -> list[socket.socket]:
        """The sockets readable right now, without waiting."""
        return self._ready(0)

    def wait(self, timeout_ns: int) -> list[socket.socket]:
        """The readable sockets, or [] once `timeout_ns` has passed with none."""
        deadline = time.monotonic_ns() + max(0, timeout_ns)
        if self.spin_ns > 0 and self.blocking_waits_left == 0:
            ready = self._ready(0)
            if ready:  # already there (a fast peer): a clean poll, nothing to measure
                self.clean_polls += 1
                return ready
            switches = _involuntary_switches()
            spin_end = min(deadline, time.monotonic_ns() + self.spin_ns)
            while not ready and time.monotonic_ns() < spin_end:
                ready = self._ready(0)
            self._after_spin(_involuntary_switches() != switches)
            if ready:
                return ready
        elif self.blocking_waits_left > 0:
            self.blocking_waits_left -= 1
        return self._ready(deadline - time.monotonic_ns())

    def _after_spin(self, preempted: bool) -> None:
        if not preempted:
            self.clean_polls += 1
            return
        self.preempted_spins += 1
        # a preemption now and then (a wake-up placed on this CPU) costs one short pause;
        # preemptions that keep coming mean a busy CPU, and the pauses grow
        if self.clean_polls < self.SOON_POLLS:
            self.backoff = min(4 * self.backoff, self.MAX_BACKOFF_WAITS)
        else:
            self.backoff = self.BACKOFF_WAITS
        self.clean_polls = 0
        self.blocking_waits_left = self.backoff


def _involuntary_switches() -> int:
    """Times the calling thread was preempted so far (Linux counts per thread; 0 if unknown)."""
    if _resource is None:
        return 0
    return int(_resource.getrusage(_RUSAGE_WHO).ru_nivcsw)


def send_socket(host: str = DEFAULT_HOST) -> socket.socket:
    """An unbound UDP socket for sending to `host`'s family."""
    family = socket.AF_INET6 if ":" in host else socket.AF_INET
    sock = socket.socket(family, socket.SOCK_DGRAM)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, RECV_BUFFER_BYTES)
    return sock


def free_udp_port(host: str = DEFAULT_HOST) -> int:
    """A UDP port free right now on host (for tests and side-by-side runs)."""
    with bind_udp(0, host) as sock:
        return int(sock.getsockname()[1])


def free_port_offset(start: int = 1000, stop: int = 50000, step: int = 100) -> int:
    """An offset at which every PROTOCOL.md port is free on 127.0.0.1 now.

    For tests, benches and the demo, so that set-ups run side by side; tries
    offsets from a pseudo-random start so parallel runs rarely collide.
    """
    span = (stop - start) // step
    first = random.randrange(span)
    for i in range(span):
        offset = start + ((first + i) % span) * step
        ports = DEFAULT_PORTS.with_offset(offset)
        held: list[socket.socket] = []
        try:
            for f in fields(ports):
                sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
                held.append(sock)
                sock.bind((DEFAULT_HOST, getattr(ports, f.name)))
        except OSError:
            continue
        finally:
            for sock in held:
                sock.close()
        return offset
    raise AirobotsError(f"no port offset in {start}..{stop} has all its ports free")
