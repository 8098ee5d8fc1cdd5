"""The simulator on the network: the UDP loop in real time or in lockstep (PROTOCOL.md, Timing).

Library API::

    options = ServerOptions(ports=DEFAULT_PORTS.with_offset(100), lockstep=True)
    server = SimServer(simulator, options,
                       packet_tap=recorder)  # tap(direction, data, src, dst, time_ns, reason)
    thread = server.start()                          # or server.run() in this thread
    ...
    server.stop(); thread.join(); print(server.stats().as_dict()); server.close()

Real time: steps on absolute deadlines `start + k * period / rtf` of the
monotonic clock (no drift) and holds the last command between packets; after
`watchdog_ns` (0.5 s) without a vehicle command the engine goes off. The loop
sleeps in select() until `spin_ns` before a deadline and spins the rest (a
timed sleep wakes late by a scattered amount), at a real-time priority where
permitted (`raise_priority`). Late steps and the slowest step are counted.

Lockstep: each accepted WRENCH or CINPUTS advances one period, then that
step's camera frames (step listeners), POSE (sent as soon as it is known),
OMEGA and MSTATE go out; nothing is sent before the first vehicle command.
Manipulator packets only replace the held command; that channel is drained
before every step, so the order of the two channels never changes a result.
A vehicle command with the Timestamp of the last step's is a re-send after a
lost datagram: that step's telemetry goes out again (`repeats`), no new step;
a manipulator packet with the last one's Timestamp is skipped alike.
`lockstep_spin_ns` polls for the next command before sleeping
(`airobots.net.ReadyWait`; 0 in-process, where polling takes the GIL).

Both: SIMCTL pause / resume / reset / step N / real-time factor; WAYPOINTS
every 2 s of simulated time and whenever the list changes (`SimButtons`);
`duration_ns` counts simulated time. SIMCTL STEP N is a background count,
one step per turn of the loop with the sockets served in between, so PAUSE,
RESET, a new STEP and stop() end it at once. No channel is read for more
than `DRAIN_LIMIT` datagrams in a turn, so a flood cannot hold the loop.
Figures (jitter, polling, priority): docs/performance.md, Simulator.
"""

from __future__ import annotations

import math
import os
import select
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from airobots.codecs import (
    DEFAULT_HOST,
    DEFAULT_PORTS,
    CInputs,
    EEForce,
    MInputs,
    MState,
    Omega,
    Packet,
    Ports,
    Pose,
    SimCommand,
    SimCtl,
    Waypoints,
    Wrench,
    ticks_from_ns,
)
from airobots.errors import AirobotsError, SimError
from airobots.net import ReadyWait
from airobots.sim.buttons import SimButtons
from airobots.sim.endpoints import DRAIN_LIMIT, PacketTap, Received, SimEndpoints
from airobots.sim.simulator import Simulator

Log = Callable[[str], None]


@dataclass(frozen=True, slots=True)
class ServerOptions:
    """Network and pacing options of `SimServer`; integer ns."""

    ports: Ports = DEFAULT_PORTS
    listen_host: str = DEFAULT_HOST
    gs_host: str = DEFAULT_HOST
    gs_port: int | None = None  # the ground station's source port; None = learn it
    allow_from: tuple[str, ...] = ()
    lockstep: bool = False
    realtime_factor: float = 1.0
    duration_ns: int | None = None  # simulated time; None = until stop()
    watchdog_ns: int = 500_000_000
    waypoints_period_ns: int = 2_000_000_000
    late_threshold_ns: int = 1_000_000
    spin_ns: int = 1_000_000  # real time: busy-wait this last part before each deadline
    realtime_priority: bool = True  # real time: ask for SCHED_FIFO / a higher nice
    # lockstep: poll this long for the next command before blocking (airobots.net.ReadyWait);
    # 0 in-process, where polling would take the GIL from the client's thread
    lockstep_spin_ns: int = 0

    def __post_init__(self) -> None:
        if not (self.realtime_factor > 0.0 and math.isfinite(self.realtime_factor)):
            raise SimError(f"the real-time factor must be > 0, got {self.realtime_factor}")
        for name in ("spin_ns", "lockstep_spin_ns"):
            if getattr(self, name) < 0:
                raise SimError(f"{name} must be >= 0, got {getattr(self, name)}")


@dataclass(frozen=True, slots=True)
class SimStats:
    """What the server counted; `as_dict()` is the `--stats-json` content."""

    received: dict[str, int]
    rejected: dict[str, int]
    sent: dict[str, int]
    send_errors: int
    steps: int
    late_steps: int
    worst_step_ns: int
    sim_time_ns: int
    wall_time_ns: int
    watchdog_trips: int
    repeats: int = 0  # lockstep: re-sent commands answered with the same step's telemetry
    # from the first step's start to the last step's end: in lockstep, the time the flight took
    # (the wait for the first command and after the last left out of the speed)
    stepping_ns: int = 0

    def as_dict(self) -> dict[str, Any]:
        """Plain JSON-ready dict (times in s and ms)."""
        return {
            "received": self.received,
            "rejected": self.rejected,
            "rejected_total": sum(self.rejected.values()),
            "sent": self.sent,
            "send_errors": self.send_errors,
            "steps": self.steps,
            "late_steps": self.late_steps,
            "worst_step_ms": self.worst_step_ns / 1e6,
            "sim_time_s": self.sim_time_ns / 1e9,
            "wall_time_s": self.wall_time_ns / 1e9,
            "stepping_wall_s": self.stepping_ns / 1e9,
            "watchdog_trips": self.watchdog_trips,
            "repeats": self.repeats,
        }


@dataclass
class _LoopState:
    paused: bool = False
    rtf: float = 1.0
    late_steps: int = 0
    worst_step_ns: int = 0
    watchdog_trips: int = 0
    watchdog_tripped: bool = False
    last_command_ns: int = 0
    waypoints_sent_version: int = -1
    waypoints_sent_ns: int = -(1 << 62)
    rtf_changed: bool = False
    events: list[str] = field(default_factory=list)
    step_remaining: int = 0  # SIMCTL STEP: periods still to step, one per turn of the loop
    step_total: int = 0
    repeats: int = 0
    # lockstep: (type, Timestamp) of the command that made the last step, and its telemetry
    last_command: tuple[int, int] | None = None
    last_telemetry: tuple[Pose, Omega, MState | None] | None = None
    last_tool_ts: tuple[int, int] | None = None
    first_step_ns: int = 0  # monotonic: when the first step began, and the last one ended
    last_step_end_ns: int = 0


IDLE_TICK_NS = 50_000_000  # how often `on_idle` runs while nothing comes
FIFO_PRIORITY = 10  # low among real-time priorities: above every normal process, below the kernel's
NICE_BOOST = -10


def raise_priority() -> str:
    """Ask for a real-time scheduling class for the calling thread; says what was granted.

    SCHED_FIFO first (root or CAP_SYS_NICE), else a nice of -10, else nothing.
    The real-time loop sleeps most of each period, so it takes little from
    other processes, only the moment at which it runs. Processes started
    later (camera workers) do not inherit the class (SCHED_RESET_ON_FORK).
    """
    try:
        policy = os.SCHED_FIFO | os.SCHED_RESET_ON_FORK
        os.sched_setscheduler(0, policy, os.sched_param(FIFO_PRIORITY))
        return f"SCHED_FIFO priority {FIFO_PRIORITY}"
    except (OSError, AttributeError):
        pass
    try:
        os.setpriority(os.PRIO_PROCESS, 0, NICE_BOOST)
        return f"nice {NICE_BOOST}"
    except (OSError, AttributeError):
        return "normal priority (no permission for more)"


class SimServer:
    """Runs a `Simulator` on the AIRobots UDP protocol."""

    def __init__(
        self,
        simulator: Simulator,
        options: ServerOptions | None = None,
        packet_tap: PacketTap | None = None,
        log: Log | None = None,
        on_idle: Callable[[], None] | None = None,
    ) -> None:
        self.sim = simulator
        # called at least every IDLE_TICK_NS while the loop waits (the recorder's `tick`: its
        # timed flush, which no datagram triggers while the ground station is silent)
        self._on_idle = on_idle
        self._idle_ns = 0  # when it was last called
        self.buttons = SimButtons(simulator)  # the WRENCH buttons and the dropped waypoints
        self.options = options or ServerOptions()
        o = self.options
        self.endpoints = SimEndpoints(
            o.ports, o.listen_host, o.gs_host, o.allow_from, packet_tap, gs_port=o.gs_port
        )
        self._log = log or (lambda line: None)
        self._stop = threading.Event()
        self._state = _LoopState(rtf=o.realtime_factor)
        self._started_ns = 0
        self._finished_ns = 0
        self._thread: threading.Thread | None = None

    # -- control -----------------------------------------------------------

    def start(self) -> threading.Thread:
        """Run the loop in a daemon thread; returns it."""
        self._thread = threading.Thread(target=self.run, name="airobots-sim", daemon=True)
        self._thread.start()
        return self._thread

    def stop(self) -> None:
        """Ask the loop to end (safe from a signal handler or another thread)."""
        self._stop.set()

    def join(self, timeout_s: float | None = None) -> None:
        """Wait for the loop thread started by `start()`."""
        if self._thread is not None:
            self._thread.join(timeout_s)

    def close(self) -> None:
        """Close the sockets (the simulator stays the caller's)."""
        self.endpoints.close()

    @property
    def paused(self) -> bool:
        """True while SIMCTL pause holds the simulation."""
        return self._state.paused

    def stats(self) -> SimStats:
        """The counters so far."""
        e = self.endpoints
        s = self._state
        end = self._finished_ns or time.monotonic_ns()
        return SimStats(
            received=dict(sorted(e.received.items())),
            rejected=e.rejected.as_dict(),
            sent=dict(sorted(e.sent.items())),
            send_errors=e.send_errors,
            steps=self.sim.steps,
            late_steps=s.late_steps,
            worst_step_ns=s.worst_step_ns,
            sim_time_ns=self.sim.time_ns,
            wall_time_ns=end - self._started_ns if self._started_ns else 0,
            watchdog_trips=s.watchdog_trips,
            repeats=s.repeats,
            stepping_ns=s.last_step_end_ns - s.first_step_ns if s.first_step_ns else 0,
        )

    def run(self) -> SimStats:
        """Serve until `stop()` or the duration; returns the counters."""
        self._started_ns = time.monotonic_ns()
        self._log(
            f"simulator {'lockstep' if self.options.lockstep else 'real time'} on "
            f"{self.options.listen_host}:{self.options.ports.vehicle}"
            f"/{self.options.ports.manipulator}, "
            f"telemetry to {self.endpoints.gs_host}:{self.options.ports.telemetry}"
        )
        try:
            if self.options.lockstep:
                self._run_lockstep()
            else:
                self._run_realtime()
            self._end_step_count("stop" if self._stop.is_set() else "the duration")
        finally:
            self._finished_ns = time.monotonic_ns()
        return self.stats()

    # -- shared ------------------------------------------------------------

    def _done(self) -> bool:
        d = self.options.duration_ns
        return self._stop.is_set() or (d is not None and self.sim.time_ns >= d)

    def _idle(self, now_ns: int) -> None:
        """Call `on_idle` if IDLE_TICK_NS have passed since the last call."""
        if self._on_idle is not None and now_ns - self._idle_ns >= IDLE_TICK_NS:
            self._idle_ns = now_ns
            self._on_idle()

    def _emit(self, line: str) -> None:
        self._log(f"[t={self.sim.time_ns / 1e9:.2f} s] {line}")

    def _step_and_send(self) -> None:
        t0 = time.monotonic_ns()
        e = self.endpoints
        sim = self.sim
        sim.advance()
        # the cameras first: a lockstep client that has a step's POSE has its frames too
        sim.notify_listeners()
        # then each packet as soon as it is known: the POSE (a POSE-only client computes
        # its next command meanwhile), OMEGA, MSTATE
        tel = sim.telemetry(on_pose=self._send_pose)
        e.send(tel.omega, e.telemetry_dst)
        if sim.has_manipulator:
            e.send(tel.mstate, e.mstate_dst)
        mstate = tel.mstate if sim.has_manipulator else None
        s = self._state
        s.last_telemetry = (tel.pose, tel.omega, mstate)
        self._maybe_send_waypoints()
        end = time.monotonic_ns()
        if not s.first_step_ns:
            s.first_step_ns = t0
        s.last_step_end_ns = end
        if end - t0 > s.worst_step_ns:
            s.worst_step_ns = end - t0

    def _send_pose(self, pose: Pose) -> None:
        self.endpoints.send(pose, self.endpoints.telemetry_dst)

    def _maybe_send_waypoints(self) -> None:
        s = self._state
        now = self.sim.time_ns
        if (
            self.buttons.waypoints_version != s.waypoints_sent_version
            or now - s.waypoints_sent_ns >= self.options.waypoints_period_ns
        ):
            pkt = Waypoints(self.buttons.waypoints, ticks_from_ns(now, 32))
            self.endpoints.send(pkt, self.endpoints.waypoints_dst)
            s.waypoints_sent_version = self.buttons.waypoints_version
            s.waypoints_sent_ns = now

    def _apply(self, rec: Received) -> None:
        try:
            events = self.buttons.apply(rec.packet)
        except AirobotsError as err:
            # e.g. MINPUTS at a delta singularity: the packet is dropped, the loop goes on
            self.endpoints.rejected.add("unusable")
            self._emit(f"{rec.packet.TYPE.name} ignored: {err}")
            return
        for event in events:
            self._emit(event)

    def _simctl(self, ctl: SimCtl) -> None:
        s = self._state
        cmd = ctl.command
        if cmd == SimCommand.PAUSE:
            self._end_step_count("PAUSE")
            s.paused = True
            self._emit("paused")
        elif cmd == SimCommand.RESUME:
            self._end_step_count("RESUME")
            s.paused = False
            s.rtf_changed = True  # re-anchor the real-time schedule
            self._emit("resumed")
        elif cmd == SimCommand.RESET:
            self._end_step_count("RESET")
            self.buttons.reset()
            s.last_command = s.last_telemetry = s.last_tool_ts = None
            self._emit("reset to the initial state")
        elif cmd == SimCommand.STEP:
            self._end_step_count("a new STEP")
            # a background count, one step per turn of the loop, sockets served in between
            s.step_remaining = s.step_total = ctl.arg
        elif cmd == SimCommand.SET_RTF:
            if ctl.arg == 0:
                self.endpoints.rejected.add("out_of_range")
                self._emit("SIMCTL real-time factor 0 ignored")
                return
            s.rtf = ctl.arg / 1000.0
            s.rtf_changed = True
            self._emit(f"real-time factor {s.rtf:g}")

    def _end_step_count(self, why: str) -> None:
        s = self._state
        if s.step_remaining:
            done = s.step_total - s.step_remaining
            self._emit(f"SIMCTL STEP {s.step_total} ended after {done} steps ({why})")
            s.step_remaining = 0
            s.rtf_changed = True  # real time goes on from now, not from before the count

    def _count_step(self) -> None:
        """One step of a SIMCTL STEP count."""
        s = self._state
        self._step_and_send()
        s.step_remaining -= 1
        if s.step_remaining == 0:
            s.rtf_changed = True
            self._emit(f"SIMCTL STEP {s.step_total} done")

    def _drain_manipulator(self) -> None:
        s = self._state
        for rec in self.endpoints.drain_manipulator():
            pkt = rec.packet
            if self.options.lockstep and isinstance(pkt, EEForce | MInputs):
                key = (int(pkt.TYPE), pkt.timestamp)
                if key == s.last_tool_ts:
                    continue  # the ground station's re-send of the command it holds already
                s.last_tool_ts = key
            self._apply(rec)
        self._log_filter_events()

    def _log_filter_events(self) -> None:
        events = self.endpoints.events
        while events:
            self._emit(events.pop(0))

    def _repeat(self, pkt: Packet) -> bool:
        """Lockstep: is `pkt` the re-sent command of the last step? Then re-send its telemetry."""
        s = self._state
        key = (int(pkt.TYPE), pkt.timestamp)  # type: ignore[attr-defined]
        if key != s.last_command or s.last_telemetry is None:
            s.last_command = key
            return False
        s.repeats += 1
        self._emit(
            f"repeat: {pkt.TYPE.name} of step {self.sim.steps} came again (a re-send); "
            "that step's telemetry sent again"
        )
        e = self.endpoints
        pose, omega, mstate = s.last_telemetry
        e.send(pose, e.telemetry_dst)
        e.send(omega, e.telemetry_dst)
        if mstate is not None:
            e.send(mstate, e.mstate_dst)
        return True

    # -- lockstep ----------------------------------------------------------

    def _run_lockstep(self) -> None:
        e = self.endpoints
        s = self._state
        ready = ReadyWait([e.vehicle_sock], self.options.lockstep_spin_ns)
        wait_ns = IDLE_TICK_NS  # to notice stop() and the duration, and to call on_idle
        while not self._done():
            if s.step_remaining:
                self._serve_lockstep()  # whatever waits, without waiting
                if s.step_remaining and not self._done():
                    self._count_step()
                continue
            if ready.wait(wait_ns):
                self._serve_lockstep()
            else:  # nothing for a while: the busy loop pays nothing for this
                self._idle(time.monotonic_ns())
        self._drain_manipulator()

    def _serve_lockstep(self) -> None:
        """Take what waits on the vehicle channel (at most DRAIN_LIMIT datagrams)."""
        e = self.endpoints
        for _ in range(DRAIN_LIMIT):
            if self._done():
                return
            rec = e.recv_vehicle()
            if rec is False:
                return
            if rec is None or isinstance(rec, bool):
                continue
            pkt = rec.packet
            self._drain_manipulator()
            if isinstance(pkt, SimCtl):
                self._simctl(pkt)
                continue
            if isinstance(pkt, Wrench | CInputs) and self._repeat(pkt):
                continue
            self._apply(rec)
            if not self._state.paused and isinstance(pkt, Wrench | CInputs):
                self._step_and_send()

    # -- real time ---------------------------------------------------------

    def _handle_realtime_input(self, now_ns: int) -> None:
        e = self.endpoints
        self._drain_manipulator()
        for _ in range(DRAIN_LIMIT):
            rec = e.recv_vehicle()
            if rec is False:
                break
            if rec is None or isinstance(rec, bool):
                continue
            if isinstance(rec.packet, SimCtl):
                self._simctl(rec.packet)
                continue
            self._apply(rec)
            s = self._state
            s.last_command_ns = now_ns
            if s.watchdog_tripped:
                s.watchdog_tripped = False
                self._emit("vehicle commands again")
        self._log_filter_events()

    def _watchdog(self, now_ns: int) -> None:
        s = self._state
        if not s.watchdog_tripped and now_ns - s.last_command_ns > self.options.watchdog_ns:
            s.watchdog_tripped = True
            s.watchdog_trips += 1
            self.sim.engine_off()
            self._emit(
                f"watchdog: no vehicle command for {self.options.watchdog_ns / 1e9:g} s, engine off"
            )

    def _run_realtime(self) -> None:
        s = self._state
        if self.options.realtime_priority:
            self._log(f"real-time loop at {raise_priority()}")
        socks = list(self.endpoints.sockets)
        period_ns = self.sim.options.period_ns
        spin_ns = self.options.spin_ns
        clock = time.monotonic_ns
        base_ns = clock()
        s.last_command_ns = base_ns
        k = 1
        deadline = base_ns + round(period_ns / s.rtf)
        while not self._done():
            if s.step_remaining:
                # a SIMCTL STEP count: back to back, the sockets read before every step
                self._handle_realtime_input(clock())
                if s.step_remaining and not self._done():
                    self._count_step()
                    s.last_command_ns = clock()  # no watchdog trip for the count's duration
                if s.rtf_changed:
                    s.rtf_changed = False
                    base_ns, k = clock(), 1
                    deadline = base_ns + round(period_ns / s.rtf)
                continue
            now = clock()
            if now < deadline - spin_ns:
                ready, _, _ = select.select(socks, [], [], (deadline - spin_ns - now) / 1e9)
                if ready:
                    self._handle_realtime_input(clock())
                elif s.paused:  # no steps, no telemetry: nothing else makes the recorder flush
                    self._idle(clock())
                continue
            while now < deadline:  # the last stretch: spin, inputs wait for the step
                now = clock()
            self._handle_realtime_input(now)
            self._watchdog(now)
            if not s.paused:
                if now - deadline > self.options.late_threshold_ns:
                    s.late_steps += 1
                self._step_and_send()
            if s.rtf_changed:
                s.rtf_changed = False
                base_ns, k = deadline, 0
            k += 1
            deadline = base_ns + round(k * period_ns / s.rtf)
            behind = clock() - deadline
            if behind > 10 * period_ns / s.rtf:
                # hopelessly behind (a stall): re-anchor rather than burst through the backlog
                base_ns, k = clock(), 1
                deadline = base_ns + round(period_ns / s.rtf)
