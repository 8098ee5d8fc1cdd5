"""The ground station on the AIRobots UDP protocol.

Listens on the joystick port (JOYSTICK), the telemetry port (POSE, OMEGA) and
the MSTATE port; sends the manipulator command (EEFORCE or MINPUTS) and then
the vehicle command (WRENCH or CINPUTS) to the simulator or the vehicle. It
runs "on telemetry": each POSE, together with the OMEGA and MSTATE of the
same step, is one control period, in real time and in lockstep alike. In
lockstep the simulator waits for a vehicle command before its first step, so
`kick()` sends one (engine off).

Library API::

    gs = GroundStation(core, GroundStationOptions(ports=Ports().with_offset(100)),
                       pilot=MissionPilot())     # or no pilot: buttons from JOYSTICK
    gs.kick()                                    # lockstep only
    stats = gs.run()                             # until the pilot is done, the duration or stop()
    gs.close()

`on_step(step, telemetry)` (optional) sees every period, for logs and tests.
With `publish_plan` (the default) each period also sends the station's plan
(WAYPOINTS, every 2 s and on a change) and its REFERENCE to the manipulator
channel, for the simulator's recording (`control.publish`).

Lossy links: in lockstep, when a step's telemetry (POSE, OMEGA and MSTATE)
has not all come `resend_ns` after the command went, the ground station
sends the same EEFORCE|MINPUTS and WRENCH|CINPUTS again (same Timestamp);
the simulator answers a re-sent command with that step's telemetry, not a
new step. Each re-send is an event; a POSE already used is a duplicate and
ignored. `airobots.control.watch.FlightWatch` turns telemetry gaps, engine
cuts, pose jumps and attitudes past the limit into events, printed through
`log` and kept in the stats; with `abort_on_fatal` (an autopilot mission)
the first fatal one ends `run` and is `stats().aborted`.
"""

from __future__ import annotations

import socket
import threading
import time
from collections import Counter
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from typing import Any

from airobots.codecs import (
    DEFAULT_HOST,
    DEFAULT_PORTS,
    Joystick,
    MState,
    Omega,
    Packet,
    Ports,
    Pose,
    RejectCounter,
    decode,
)
from airobots.control.pilot import MissionPilot
from airobots.control.publish import StationPublisher
from airobots.control.station import (
    PilotInput,
    ReceivedTelemetry,
    StationCore,
    StationStep,
    kick_packets,
    pilot_input,
)
from airobots.control.sticks import CENTRED
from airobots.control.watch import FlightWatch, WatchEvent, WatchLimits
from airobots.errors import ControlError, PacketError
from airobots.net import ReadyWait, bind_udp

Address = tuple[str, int]
StepHook = Callable[[StationStep, ReceivedTelemetry], None]
Log = Callable[[str], None]
MAX_DATAGRAM = 65536
SOCKET_BUFFER_BYTES = 1 << 20
KICK_RETRY_NS = 500_000_000  # lockstep: resend the first command this often until telemetry
FIRST_TELEMETRY_TIMEOUT_NS = 30_000_000_000  # a starting simulator gets this long
FIRST_MSTATE_WAIT_NS = 1_000_000_000  # lockstep: how long a step waits for an MSTATE before any


@dataclass(frozen=True, slots=True)
class GroundStationOptions:
    """Network options; times in ns."""

    ports: Ports = DEFAULT_PORTS
    sim_host: str = DEFAULT_HOST
    listen_host: str = DEFAULT_HOST
    # how long after a POSE to wait for the OMEGA and MSTATE of the same step; None: in
    # lockstep as long as for any telemetry (`telemetry_timeout_ns`: they always come, a
    # lost one in the repeat a re-send brings, so a simulator stalled between a POSE and
    # its companions, e.g. in its recorder's fsync on a busy disk, changes no command),
    # 3 ms in real time (a third of a period)
    companion_wait_ns: int | None = None
    # no telemetry for this long ends `run` with a ControlError
    telemetry_timeout_ns: int = 5_000_000_000
    # joystick silence after which sticks read centred and buttons released
    joystick_timeout_ns: int = 500_000_000
    duration_ns: int | None = None  # of telemetry time; None = until the pilot or stop()
    # lockstep: poll this long for telemetry before sleeping (airobots.net.ReadyWait);
    # only for a ground station in its own process, never beside the simulator's thread
    spin_ns: int = 0
    # lockstep: re-send the last command when its step's telemetry has not come this long after
    resend_ns: int = 30_000_000
    watch: WatchLimits = field(default_factory=WatchLimits)
    abort_on_fatal: bool = False  # an autopilot mission ends at the first fatal event
    # the plan (WAYPOINTS) and each period's REFERENCE to the simulator's manipulator
    # channel, for its recording (control.publish); the simulator does not act on them
    publish_plan: bool = True

    def __post_init__(self) -> None:
        if self.resend_ns <= 0:
            raise ControlError(f"resend_ns must be > 0, got {self.resend_ns}")
        for name in ("companion_wait_ns", "telemetry_timeout_ns", "joystick_timeout_ns", "spin_ns"):
            value = getattr(self, name)
            if value is not None and value < 0:
                raise ControlError(f"{name} must be >= 0, got {value}")


@dataclass(frozen=True, slots=True)
class GroundStationStats:
    """What the ground station counted."""

    received: dict[str, int]
    rejected: dict[str, int]
    sent: dict[str, int]
    steps: int
    missing_omega: int
    missing_mstate: int
    resends: int = 0  # lockstep: commands sent again after their telemetry did not come
    duplicates: int = 0  # POSEs of a step already run (the answer to a re-send)
    events: tuple[dict[str, object], ...] = ()
    aborted: str | None = None  # the fatal event that ended an autopilot mission

    def as_dict(self) -> dict[str, Any]:
        """Plain JSON-ready dict."""
        return asdict(self)


class GroundStation:
    """Sockets, the control loop on telemetry, and the counters."""

    def __init__(
        self,
        core: StationCore,
        options: GroundStationOptions | None = None,
        pilot: MissionPilot | None = None,
        on_step: StepHook | None = None,
        log: Log | None = None,
    ) -> None:
        self.core = core
        self.options = options or GroundStationOptions()
        self.pilot = pilot
        self.on_step = on_step
        self._log = log or (lambda line: None)
        o = self.options
        self._joystick_sock = self._bind(o.ports.joystick, "joystick")
        self._telemetry_sock = self._bind(o.ports.telemetry, "telemetry")
        self._mstate_sock = self._bind(o.ports.mstate, "mstate")
        self._send_sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.vehicle_dst: Address = (o.sim_host, o.ports.vehicle)
        self.manipulator_dst: Address = (o.sim_host, o.ports.manipulator)
        self.received: Counter[str] = Counter()
        self.sent: Counter[str] = Counter()
        self.rejected = RejectCounter()
        self.steps = 0
        self.missing_omega = 0
        self.missing_mstate = 0
        self.last_step: StationStep | None = None
        self._joystick: Joystick | None = None
        self._joystick_ns = 0
        self._pending_pose: Pose | None = None
        self._omegas: dict[int, Omega] = {}
        self._mstates: dict[int, MState] = {}
        # a simulator without its arm sends no MSTATE: once a step's wait has run out with
        # none ever heard, steps stop waiting for one (until one comes)
        self._mstate_heard = False
        self._mstate_absent = False
        self._stop = threading.Event()
        self._start_ns: int | None = None
        self._kicked_ns = 0
        self._lockstep_joystick = False  # lockstep: the last JOYSTICK holds however old
        self.watch = FlightWatch(o.watch)
        self.resends = 0
        self.duplicates = 0
        self._sent_ns = 0  # when the last command went (or went again)
        self._pending_ns = 0  # when the pending POSE came
        self._last_pose_ts: int | None = None
        self._publisher = StationPublisher(core) if o.publish_plan else None

    def _bind(self, port: int, name: str) -> socket.socket:
        try:
            return bind_udp(port, self.options.listen_host, rcvbuf_bytes=SOCKET_BUFFER_BYTES)
        except OSError as err:
            raise ControlError(
                f"cannot listen for {name} on {self.options.listen_host}:{port}: {err.strerror}"
            ) from err

    def close(self) -> None:
        """Close every socket."""
        for sock in (self._joystick_sock, self._telemetry_sock, self._mstate_sock, self._send_sock):
            sock.close()

    def stop(self) -> None:
        """Ask `run` to end (safe from another thread or a signal handler)."""
        self._stop.set()

    def stats(self) -> GroundStationStats:
        """The counters so far."""
        return GroundStationStats(
            dict(sorted(self.received.items())),
            self.rejected.as_dict(),
            dict(sorted(self.sent.items())),
            self.steps,
            self.missing_omega,
            self.missing_mstate,
            self.resends,
            self.duplicates,
            tuple(e.as_dict() for e in self.watch.events),
            None if self.aborted is None else self.aborted.line(),
        )

    @property
    def aborted(self) -> WatchEvent | None:
        """The fatal event that ended the mission (with `abort_on_fatal`), else None."""
        return self.watch.fatal if self.options.abort_on_fatal else None

    def _tell(self, events: list[WatchEvent]) -> None:
        for event in events:
            self._log(event.line())

    # --- sending ----------------------------------------------------------

    def _send(self, packet: Packet, dst: Address) -> None:
        self._send_sock.sendto(packet.pack(), dst)
        self.sent[packet.TYPE.name] += 1

    def kick(self) -> None:
        """Send one engine-off WRENCH, so a lockstep simulator takes its first step."""
        ee, wrench = kick_packets()
        self._send(ee, self.manipulator_dst)
        self._send(wrench, self.vehicle_dst)
        self._kicked_ns = time.monotonic_ns()

    # --- receiving --------------------------------------------------------

    def _decode(self, data: bytes, expected: tuple[type[Packet], ...]) -> Packet | None:
        try:
            packet = decode(data)
        except PacketError as err:
            self.rejected.add(err.reason)
            return None
        if not isinstance(packet, expected):
            self.rejected.add("wrong_channel")
            return None
        self.received[packet.TYPE.name] += 1
        return packet

    def _drain(self, sock: socket.socket, expected: tuple[type[Packet], ...]) -> list[Packet]:
        packets: list[Packet] = []
        while True:
            try:
                data = sock.recv(MAX_DATAGRAM)
            except BlockingIOError:
                return packets
            except OSError:  # e.g. ICMP port unreachable echoed on Linux
                return packets
            packet = self._decode(data, expected)
            if packet is not None:
                packets.append(packet)

    def _take_joystick(self) -> None:
        for packet in self._drain(self._joystick_sock, (Joystick,)):
            assert isinstance(packet, Joystick)
            self._joystick = packet
            self._joystick_ns = time.monotonic_ns()

    def _take_telemetry(self) -> None:
        for packet in self._drain(self._telemetry_sock, (Pose, Omega)):
            if isinstance(packet, Pose):
                pending = self._pending_pose
                if packet.timestamp == self._last_pose_ts or (
                    pending is not None and packet.timestamp == pending.timestamp
                ):
                    self.duplicates += 1  # the simulator's answer to a re-send, once more
                    continue
                if pending is not None:
                    self._run_period()  # a newer POSE: the last one's companions are not coming
                self._pending_pose = packet
                self._pending_ns = time.monotonic_ns()
            elif isinstance(packet, Omega):
                self._omegas[packet.timestamp] = packet
        for packet in self._drain(self._mstate_sock, (MState,)):
            assert isinstance(packet, MState)
            self._mstates[packet.timestamp] = packet
            self._mstate_heard, self._mstate_absent = True, False

    def _complete(self) -> bool:
        pose = self._pending_pose
        return (
            pose is not None
            and (pose.timestamp & 0xFFFF) in self._omegas
            and (self._mstate_absent or pose.timestamp in self._mstates)
        )

    # --- the control period ----------------------------------------------

    def _pilot_input(self) -> PilotInput:
        if self.pilot is not None:
            return self.pilot.update(self.last_step)
        joy = self._joystick
        if joy is None:
            return PilotInput(0, CENTRED)
        silent = time.monotonic_ns() - self._joystick_ns > self.options.joystick_timeout_ns
        if silent and not self._lockstep_joystick:
            return PilotInput(0, CENTRED)
        return pilot_input(joy, self.core.gains)

    def _run_period(self) -> None:
        pose = self._pending_pose
        assert pose is not None
        self._pending_pose = None
        omega = self._omegas.pop(pose.timestamp & 0xFFFF, None)
        mstate = self._mstates.pop(pose.timestamp, None)
        if mstate is None and not self._mstate_heard:
            self._mstate_absent = True
        self.missing_omega += omega is None
        self.missing_mstate += mstate is None
        # anything older than this step will not be used
        self._omegas.clear()
        self._mstates.clear()
        telemetry = ReceivedTelemetry(pose, omega, mstate)
        self._last_pose_ts = pose.timestamp
        self._take_joystick()
        step = self.core.step(telemetry, self._pilot_input())
        if self._publisher is not None:  # ahead of the command: drained with it, no extra wake
            for packet in self._publisher.packets(step):
                self._send(packet, self.manipulator_dst)
        self._send(step.tool_packet, self.manipulator_dst)
        self._send(step.vehicle_packet, self.vehicle_dst)
        self._sent_ns = time.monotonic_ns()
        self.steps += 1
        self._tell(self.watch.period(pose))
        if step.transition is not None:
            tr = step.transition
            self._log(
                f"[t={step.time_ns / 1e9:.2f} s] {tr.before.value} -> {tr.after.value}"
                f" (buttons {tr.button})"
            )
        self.last_step = step
        if self._start_ns is None:
            self._start_ns = step.time_ns
        if self.on_step is not None:
            self.on_step(step, telemetry)

    def _resend(self, now_ns: int) -> None:
        """Lockstep: the last step's command again, its telemetry having not come."""
        last = self.last_step
        assert last is not None
        waited_ms = (now_ns - self._sent_ns) / 1e6
        self._send(last.tool_packet, self.manipulator_dst)
        self._send(last.vehicle_packet, self.vehicle_dst)
        self._sent_ns = now_ns
        self.resends += 1
        what = "its companions" if self._pending_pose is not None else "telemetry"
        self._tell(
            [
                self.watch.note(
                    "resend",
                    f"command of step {self.steps} sent again (no {what} for {waited_ms:.0f} ms)",
                )
            ]
        )

    def _done(self) -> bool:
        if self._stop.is_set() or self.aborted is not None:
            return True
        if self.pilot is not None and self.pilot.done:
            return True
        d = self.options.duration_ns
        last = self.last_step
        return (
            d is not None
            and last is not None
            and self._start_ns is not None
            and (last.time_ns - self._start_ns >= d)
        )

    def run(self, lockstep: bool = False) -> GroundStationStats:
        """Serve until the pilot is done, the duration has passed or `stop()`; returns counters.

        `lockstep`: the last JOYSTICK holds until the next (no silence timeout),
        since telemetry time is not wall time.
        """
        self._lockstep_joystick = lockstep
        self.watch.lockstep = lockstep
        socks = [self._telemetry_sock, self._mstate_sock, self._joystick_sock]
        o = self.options
        waiter = ReadyWait(socks, o.spin_ns if lockstep else 0)
        last_telemetry_ns = time.monotonic_ns()
        companion_wait_ns = o.companion_wait_ns
        if companion_wait_ns is None:
            companion_wait_ns = o.telemetry_timeout_ns if lockstep else 3_000_000
        while not self._done():
            wait_ns = 50_000_000
            now = time.monotonic_ns()
            # before any MSTATE, a step waits at most 1 s for one: a simulator without its
            # arm sends none, and the telemetry timeout must not end its flight
            companion_ns = (
                companion_wait_ns
                if self._mstate_heard
                else min(companion_wait_ns, FIRST_MSTATE_WAIT_NS)
            )
            if self._pending_pose is not None:
                wait_ns = max(0, self._pending_ns + companion_ns - now)
            if lockstep and self.steps > 0:
                wait_ns = min(wait_ns, max(0, self._sent_ns + o.resend_ns - now))
            ready = waiter.wait(wait_ns)
            now = time.monotonic_ns()
            if self._joystick_sock in ready:
                self._take_joystick()
            if self._telemetry_sock in ready or self._mstate_sock in ready:
                if self.steps > 0:
                    self._tell(self.watch.arrived(now))
                self._take_telemetry()
                last_telemetry_ns = now
            elif self.steps > 0:
                self._tell(self.watch.silent(now))
            pending = self._pending_pose
            if pending is not None and (self._complete() or now - self._pending_ns >= companion_ns):
                self._run_period()
            elif lockstep and self.steps > 0 and now - self._sent_ns >= o.resend_ns:
                self._resend(now)
            if self.steps == 0:
                # nothing yet: the simulator may still be starting, and a lockstep one
                # needs a command to take its first step, so knock again
                if lockstep and now - self._kicked_ns > KICK_RETRY_NS:
                    self.kick()
                if now - last_telemetry_ns > FIRST_TELEMETRY_TIMEOUT_NS:
                    raise ControlError(
                        f"no telemetry on {o.listen_host}:{o.ports.telemetry} within "
                        f"{FIRST_TELEMETRY_TIMEOUT_NS / 1e9:g} s (is the simulator running, "
                        f"and sending to this host?)"
                    )
            elif now - last_telemetry_ns > o.telemetry_timeout_ns:
                raise ControlError(
                    f"no telemetry on {o.listen_host}:{o.ports.telemetry} for "
                    f"{o.telemetry_timeout_ns / 1e9:g} s (is the simulator running, "
                    f"and sending to this host?)"
                )
        return self.stats()
