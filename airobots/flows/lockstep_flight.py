"""One flight in lockstep, in one process: simulator, ground station and recorder, no sockets.

The loop is the lockstep protocol done by hand: the ground station's kick
(engine-off EEFORCE and WRENCH) makes the first step; then every period the
pilot's JOYSTICK and that step's POSE, OMEGA and MSTATE go to the station,
whose manipulator and vehicle packets make the next step. Every datagram is
handed to the recorder as the simulator's packet tap would see it (same
directions, the default ports as addresses), stamped with a fixed epoch plus
simulation time, so the same inputs write the same log. `tests/golden/`
is made with it.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TypeVar, cast

from airobots.codecs import DEFAULT_PORTS, Joystick, Packet, PacketType, Waypoints, decode
from airobots.codecs.facts import PACKET_FACTS
from airobots.codecs.timestamps import ticks_from_ns
from airobots.control.flight_log import reference_csv
from airobots.control.gains import load_gains
from airobots.control.modes import FlightMode
from airobots.control.pilot import MissionPilot
from airobots.control.station import (
    ReceivedTelemetry,
    StationConfig,
    StationCore,
    StationStep,
    kick_packets,
    pilot_input,
)
from airobots.control.sticks import AXIS_CENTRE
from airobots.errors import ConfigError
from airobots.flows.flightfiles import META_TOOL_OUTPUT, META_VEHICLE_OUTPUT, attach_sim_options
from airobots.models.mission import load_mission
from airobots.models.scene import load_scene
from airobots.models.trajectory import REFERENCE_ATTACHMENT
from airobots.models.vec3 import Vec3
from airobots.models.vehicle import load_vehicle
from airobots.recorder.flight_recorder import FlightRecorder, RecorderConfig
from airobots.recorder.offload import RecorderProcess
from airobots.sim.buttons import SimButtons
from airobots.sim.simulator import SimOptions, SimOutput, Simulator

Address = tuple[str, int]
EPOCH_NS = 1_767_225_600_000_000_000  # 2026-01-01T00:00:00Z: log times = this + sim time
SPACING_NS = 1_000  # between datagrams of one instant, so arrival order is unambiguous

GS_ADDR: Address = ("127.0.0.1", 47000)  # the ground station's sending socket
JOYPAD_ADDR: Address = ("127.0.0.1", 47001)
_HOST = "127.0.0.1"
_PORTS = DEFAULT_PORTS
_TO: dict[PacketType, Address] = {
    t: (_HOST, f.port_of(_PORTS)) for t, f in PACKET_FACTS.items() if t is not PacketType.IMAGE
}
_FROM_SIM: dict[PacketType, Address] = {
    t: (_HOST, getattr(_PORTS, f.sim_port)) for t, f in PACKET_FACTS.items() if f.sim_port
}
# (source, destination) of each datagram the tap records, by direction and type
_ROUTES: dict[tuple[str, PacketType], tuple[Address, Address]] = {
    ("in", t): (JOYPAD_ADDR if t is PacketType.JOYSTICK else GS_ADDR, dst) for t, dst in _TO.items()
} | {("out", t): (src, _TO[t]) for t, src in _FROM_SIM.items()}
WAYPOINTS_PERIOD_NS = 2_000_000_000  # as the simulator server sends them (sim/server.py)

# the pilot: what the joypad sends this period, given the station's last step
Pilot = Callable[[StationStep | None, int], Joystick]


@dataclass(frozen=True, slots=True)
class StickEvent:
    """From `time_s` on (simulated s), hold these buttons and axes (counts, 512 = centre)."""

    time_s: float
    buttons: int = 0
    axes: tuple[int, int, int, int] = (AXIS_CENTRE,) * 4


def centred_joystick(buttons: int, time_ns: int) -> Joystick:
    """A JOYSTICK with centred sticks and `buttons`, stamped at `time_ns`."""
    c = AXIS_CENTRE
    return Joystick(c, c, c, c, buttons, ticks_from_ns(time_ns, 16))


def mission_pilot(land: bool = True) -> Pilot:
    """The mission pilot's buttons, as a joypad would send them (sticks centred)."""
    pilot = MissionPilot(land=land)

    def press(last: StationStep | None, time_ns: int) -> Joystick:
        """The pilot's buttons for this period."""
        return centred_joystick(pilot.update(last).buttons, time_ns)

    return press


def script_pilot(events: Sequence[StickEvent]) -> Pilot:
    """A joypad played from a timeline of stick events (sorted by time)."""
    timeline = sorted(events, key=lambda e: e.time_s)

    def play(last: StationStep | None, time_ns: int) -> Joystick:
        """The latest stick event at `time_ns` (simulated ns)."""
        current = StickEvent(0.0)
        for event in timeline:
            if event.time_s * 1e9 <= time_ns + 1:
                current = event
        a, b, c, d = current.axes
        return Joystick(a, b, c, d, current.buttons, ticks_from_ns(time_ns, 16))

    return play


P = TypeVar("P", bound=Packet)


def over_the_wire(packet: P) -> P:
    """`packet` as its receiver decodes it: fields quantised to the wire's integers."""
    return cast(P, decode(packet.pack()))


def station_telemetry(tel: SimOutput) -> ReceivedTelemetry:
    """The simulator's step output as the ground station receives it (quantised)."""
    return ReceivedTelemetry(
        over_the_wire(tel.pose), over_the_wire(tel.omega), over_the_wire(tel.mstate)
    )


@dataclass(frozen=True)
class FlightResult:
    """What one recorded lockstep flight did."""

    path: Path
    steps: int
    sim_time_ns: int
    final_mode: FlightMode
    modes_seen: tuple[FlightMode, ...]


class _Tap:
    """Stamps datagrams with epoch + simulation time, in call order."""

    def __init__(
        self, recorder: FlightRecorder | RecorderProcess, epoch_ns: int = EPOCH_NS
    ) -> None:
        self.recorder = recorder
        self._record = recorder.record
        self.epoch_ns = epoch_ns
        self._last_ns = -1

    def __call__(
        self, direction: str, packet: Packet, sim_time_ns: int, data: bytes | None = None
    ) -> None:
        t = self.epoch_ns + sim_time_ns
        last = self._last_ns + SPACING_NS
        t = t if t > last else last
        self._last_ns = t
        src, dst = _ROUTES[direction, packet.TYPE]
        self._record(direction, packet.pack() if data is None else data, src, dst, t)


class DirectLink:
    """The simulator and the ground station in one process, in lockstep, without sockets.

    `exchange(tool_packet, vehicle_packet)` is one lockstep period as the UDP
    route does it: each packet goes to the simulator as its receiver decodes
    it (quantised), the simulator steps, and its POSE, OMEGA and MSTATE come
    back as the ground station decodes them. With a recorder, every datagram
    is recorded as the simulator's packet tap would see it (same bytes, same
    order, the default ports as addresses, stamped `epoch_ns` + simulation
    time); `waypoints` adds the simulator server's WAYPOINTS every 2 s.
    Each packet is packed once: those bytes are both recorded and decoded.
    """

    def __init__(
        self,
        sim: Simulator,
        recorder: FlightRecorder | RecorderProcess | None = None,
        *,
        epoch_ns: int = EPOCH_NS,
        record_commands: bool = True,
        waypoints: bool = False,
    ) -> None:
        self.sim = sim
        self.tap = _Tap(recorder, epoch_ns) if recorder is not None else None
        self.record_commands = record_commands
        self.waypoints = waypoints
        self.buttons = SimButtons(sim)  # the WRENCH buttons, as the simulator server has them
        self._waypoints_version = -1
        self._waypoints_sent_ns = -(1 << 62)
        self.events: list[str] = []  # the button events, as they happen

    def _in(self, packet: P) -> P:
        data, received = packet.wire()  # the bytes, and the packet decoded from them
        if self.tap is not None and self.record_commands:
            self.tap("in", packet, self.sim.time_ns, data)
        return received

    def _out(self, packet: P) -> P:
        data, received = packet.wire()
        if self.tap is not None:
            self.tap("out", packet, self.sim.time_ns, data)
        return received

    def exchange(
        self, tool_packet: Packet, vehicle_packet: Packet, joystick: Joystick | None = None
    ) -> tuple[ReceivedTelemetry, Joystick | None]:
        """Send one period's commands, step, and return the station's telemetry.

        `joystick` (optional) is the pilot's JOYSTICK of this period: recorded
        between the commands and the telemetry (where the UDP route's joypad
        sends it) and returned as the station decodes it.
        """
        sim = self.sim
        tool = self._in(tool_packet)
        vehicle = self._in(vehicle_packet)
        buttons = self.buttons
        buttons.apply(tool)
        self.events.extend(buttons.apply(vehicle))
        sim.advance()
        sim.notify_listeners()
        tel = sim.telemetry()
        joy = None
        if joystick is not None:
            data, joy = joystick.wire()
            if self.tap is not None:
                self.tap("in", joystick, sim.time_ns, data)
        station = ReceivedTelemetry(
            self._out(tel.pose), self._out(tel.omega), self._out(tel.mstate)
        )
        if self.waypoints and (
            buttons.waypoints_version != self._waypoints_version
            or sim.time_ns - self._waypoints_sent_ns >= WAYPOINTS_PERIOD_NS
        ):
            self._out(Waypoints(buttons.waypoints, ticks_from_ns(sim.time_ns, 32)))
            self._waypoints_version = buttons.waypoints_version
            self._waypoints_sent_ns = sim.time_ns
        return station, joy


class _PhaseEvents:
    """Logs a 'phase' event (which `compare` reads) when a step starts a new phase, on the log
    clock (epoch + simulated time), with the message `airobots demo` writes."""

    def __init__(self, recorder: FlightRecorder) -> None:
        self.recorder = recorder
        self.phase: str | None = None

    def __call__(self, step: StationStep) -> None:
        if step.phase != self.phase:
            self.phase = step.phase
            text = f"{step.phase} at {step.time_ns} ns"
            self.recorder.log_event(EPOCH_NS + step.time_ns, 2, "phase", text)


def fly_lockstep(
    out: str | os.PathLike[str],
    pilot: Pilot,
    duration_s: float,
    *,
    files: Mapping[str, str | os.PathLike[str] | None] | None = None,
    station: StationConfig | None = None,
    record_commands: bool = True,
    metadata: Mapping[str, str] | None = None,
    stop_when: Callable[[StationStep], bool] | None = None,
    sim_options: SimOptions | None = None,
    phase_events: bool = False,
    recorder_config: RecorderConfig | None = None,
    reference: bool = False,
) -> FlightResult:
    """Fly `duration_s` simulated seconds (or until `stop_when(step)`) and record it to `out`.

    `files` maps 'vehicle', 'scene', 'mission', 'gains' to TOML paths (None or
    absent: the default); they are attached to the log. `record_commands`
    False leaves the vehicle and manipulator packets out of the log, so that
    only JOYSTICK and the simulator's outputs remain (a log to re-fly through
    the ground station). `sim_options` (default: the simulator's) are stored in
    the log as its `sim_options.json` attachment. `phase_events` logs the
    station's phase changes as 'phase' events, as `airobots demo` does, so that
    `compare` finds the slide (off by default: the golden logs have none).
    `recorder_config` (default: RecorderConfig()) may split the log (`split_bytes`,
    `split_duration_ns`). `reference` attaches the station's own timed reference
    (`REFERENCE_ATTACHMENT`, as `airobots demo` does), so `compare` gives the time-aligned error.
    """
    if duration_s <= 0:
        raise ConfigError(f"the flight duration must be > 0 s, got {duration_s}")
    given = {k: Path(v) for k, v in (files or {}).items() if v is not None}
    unknown = set(given) - {"vehicle", "scene", "mission", "gains"}
    if unknown:
        raise ConfigError(f"unknown flight file role(s): {', '.join(sorted(unknown))}")
    vehicle = load_vehicle(given.get("vehicle"))
    scene = load_scene(given.get("scene"))
    mission = load_mission(given["mission"]) if "mission" in given else None
    gains = load_gains(given.get("gains"))
    if station is None:
        station = StationConfig.for_mission(mission)
    core = StationCore(vehicle, gains, mission, station)
    meta = {
        "software": "airobots",
        "mode": "lockstep in-process flight",
        META_VEHICLE_OUTPUT: station.vehicle_output.value,
        META_TOOL_OUTPUT: station.tool_output.value,
        "commands_recorded": "true" if record_commands else "false",
    }
    meta.update(metadata or {})
    end_ns = round(duration_s * 1e9)
    modes: list[FlightMode] = []
    sim = Simulator(vehicle, scene, sim_options)
    # the simulator first: a simulator that cannot start leaves no log behind
    try:
        recorder = FlightRecorder(
            out,
            recorder_config or RecorderConfig(),
            metadata=meta,
            attachments=list(given.values()),
            force=True,  # a library call: the caller chose `out` (golden logs are remade)
        )
    except BaseException:
        sim.close()
        raise
    with recorder, sim:
        attach_sim_options(recorder, sim.options)
        link = DirectLink(sim, recorder, record_commands=record_commands)
        phases = _PhaseEvents(recorder) if phase_events else None
        refs: list[tuple[int, Vec3]] = []
        ee, wrench = kick_packets()
        last: StationStep | None = None
        tool_packet: Packet = ee
        vehicle_packet: Packet = wrench
        while True:
            # each side acts on what crossed the wire: the quantised packet
            station_tel, joy = link.exchange(
                tool_packet, vehicle_packet, pilot(last, sim.time_ns + sim.options.period_ns)
            )
            assert joy is not None
            last = core.step(station_tel, pilot_input(joy, gains))
            if not modes or modes[-1] is not last.mode:
                modes.append(last.mode)
            if phases is not None:
                phases(last)
            if reference:
                refs.append((last.time_ns, last.reference.pos_ned_m))
            if sim.time_ns >= end_ns or (stop_when is not None and stop_when(last)):
                break
            tool_packet, vehicle_packet = last.tool_packet, last.vehicle_packet
        if reference:
            t_ns, ref_m = zip(*refs, strict=True)
            csv_ = reference_csv(t_ns, ref_m)
            recorder.attach(REFERENCE_ATTACHMENT, "text/csv", csv_, EPOCH_NS + sim.time_ns)
        result = FlightResult(Path(out), sim.steps, sim.time_ns, last.mode, tuple(modes))
    return result
