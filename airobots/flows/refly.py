"""Fly a log again: its recorded inputs into a fresh lockstep simulator, in-process.

Two routes, by what the log holds:

- commands: the inbound WRENCH / CINPUTS / SIMCTL (vehicle channel) and
  MINPUTS / EEFORCE (manipulator channel) datagrams go to the `Simulator`
  in arrival order.
- joystick: a log with JOYSTICK but no vehicle commands is flown through the
  ground station (`StationCore`) in lockstep, fed the recorded JOYSTICK stream;
  the station's packets go to the simulator as `airobots gs` would send them.

Steps follow the recorded telemetry: before the POSE stamped t (simulation
time, from its timestamp) the simulator is stepped until its clock reads t,
with every command recorded before that POSE applied first. In lockstep that
is one step per vehicle command; in a real-time log it is the simulator's
own schedule, and a POSE the network lost is stepped over all the same.
A real-time simulator's watchdog turning the engine off shows as its log
line on /events (`airobots sim --record`); the re-fly turns it off there too.
On the vehicle channel the lockstep server drains the manipulator channel
before it acts on a packet, so a manipulator packet recorded after a vehicle
packet, before the next, was applied before it; the re-fly does the same.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from airobots.codecs import (
    Joystick,
    Packet,
    PacketType,
    SimCommand,
    SimCtl,
    TimestampUnwrapper,
    decode,
)
from airobots.codecs.facts import PACKET_FACTS
from airobots.control.station import PilotInput, StationCore, kick_packets, pilot_input
from airobots.control.sticks import CENTRED
from airobots.errors import LogError, PacketError
from airobots.flows.flightfiles import FlightFiles, flight_files
from airobots.flows.lockstep_flight import over_the_wire, station_telemetry
from airobots.log.reader import Datagram, Event, open_log
from airobots.sim.simulator import Simulator, Telemetry

TELEMETRY_TYPES = (PacketType.POSE, PacketType.OMEGA, PacketType.MSTATE)
VEHICLE_TYPES = (PacketType.WRENCH, PacketType.CINPUTS, PacketType.SIMCTL)
MANIPULATOR_TYPES = (PacketType.MINPUTS, PacketType.EEFORCE)
COMMAND_TYPES = (PacketType.WRENCH, PacketType.CINPUTS)
# a gap this long before the first telemetry means the log began mid-flight
MAX_LEAD_STEPS = 50


@dataclass(frozen=True, slots=True)
class Sample:
    """One recorded outbound packet: its step's simulation time and its datagram."""

    sim_time_ns: int
    log_time_ns: int
    data: bytes
    packet: Packet


@dataclass
class Reflight:
    """A log flown again: the recorded telemetry and what the fresh simulator produced."""

    path: Path
    route: str  # 'commands' or 'joystick'
    files: FlightFiles
    recorded: dict[PacketType, list[Sample]] = field(default_factory=dict)
    produced: dict[PacketType, dict[int, Packet]] = field(default_factory=dict)
    steps: int = 0
    commands: int = 0
    warnings: list[str] = field(default_factory=list)
    incomplete: str | None = None  # why the log is not whole (no summary): check fails it


def packet_timestamp(packet: Packet) -> int:
    """The wire timestamp (ticks of 1e-4 s) of a packet."""
    return int(packet.fields()["timestamp"])


def _record_telemetry(
    dg: Datagram,
    ptype: PacketType,
    unwrappers: dict[PacketType, TimestampUnwrapper],
    flight: Reflight,
) -> int:
    packet = decode(dg.data)
    t = unwrappers[ptype].unwrap_ns(packet_timestamp(packet))
    flight.recorded[ptype].append(Sample(t, dg.receive_time_ns, dg.data, packet))
    return t


def _is_watchdog(event: Event) -> bool:
    """The simulator's log line (on /events, name 'sim') of a watchdog engine-off."""
    return event.name == "sim" and "watchdog" in event.message and "engine off" in event.message


def _keep(tel: Telemetry, flight: Reflight) -> None:
    t = tel.time_ns
    flight.produced[PacketType.POSE][t] = tel.pose
    flight.produced[PacketType.OMEGA][t] = tel.omega
    flight.produced[PacketType.MSTATE][t] = tel.mstate


class _CommandFeeder:
    """Applies the recorded commands in the lockstep server's order."""

    def __init__(self, sim: Simulator) -> None:
        self.sim = sim
        self.deferred: Packet | None = None

    def feed(self, packet: Packet) -> None:
        """Take the next recorded command (arrival order)."""
        if packet.TYPE in MANIPULATOR_TYPES:
            self.sim.apply(packet)  # before the vehicle packet it followed
            return
        self._flush()
        self.deferred = packet

    def _flush(self) -> None:
        packet, self.deferred = self.deferred, None
        if packet is None:
            return
        if isinstance(packet, SimCtl):
            # pause, resume, step and rate only change when steps happen, which
            # the recorded telemetry already tells; reset changes the state
            if packet.command == SimCommand.RESET:
                self.sim.reset()
            return
        self.sim.apply(packet)

    def finish(self) -> None:
        """Apply what is held back: a step is about to happen."""
        self._flush()


def _route(p: Path, dgs: list[Datagram]) -> str:
    """'commands' when the log holds vehicle commands, else 'joystick' when it holds JOYSTICK."""
    inbound = {PacketType[d.packet_type] for d in dgs if d.direction == "in"}
    if inbound & set(COMMAND_TYPES):
        return "commands"
    if PacketType.JOYSTICK in inbound:
        return "joystick"
    raise LogError(
        f"{p.name} holds no commands to re-fly (WRENCH, CINPUTS or JOYSTICK); "
        f"a log of a real vehicle can be checked with --open-loop"
    )


def refly(path: str | os.PathLike[str], vehicle: str | os.PathLike[str] | None = None) -> Reflight:
    """Fly the log at `path` again; `vehicle` (a TOML file) replaces its attached vehicle.

    Raises LogError when the log is unreadable or holds nothing to re-fly.
    """
    p = Path(path)
    wanted = (*TELEMETRY_TYPES, *VEHICLE_TYPES, *MANIPULATOR_TYPES, PacketType.JOYSTICK)
    with open_log(p, warn=None) as log:  # the report carries the warning
        incomplete = log.warning
        try:
            dgs = [d for d in log.datagrams([t.name for t in wanted]) if d.valid]
            watchdog_ns = [e.time_ns for e in log.events() if _is_watchdog(e)]
            meta = log.metadata.get("airobots", {})
        except LogError:  # the reader names the file and the damage itself
            raise
        except Exception as err:  # anything the reader did not foresee, still one line
            raise LogError(f"{p}: cannot read its datagrams ({err})") from err
        route = _route(p, dgs)
        files = flight_files(
            log, None if vehicle is None else Path(vehicle), station=route == "joystick"
        )
    outbound = {PacketType[d.packet_type] for d in dgs if d.direction == "out"}
    clock = next((t for t in TELEMETRY_TYPES if t in outbound), None)
    if clock is None:
        raise LogError(f"{p.name} holds no simulator outputs (POSE, OMEGA, MSTATE) to compare")
    flight = Reflight(p, route, files, incomplete=incomplete)
    if incomplete is not None:
        flight.warnings.append(incomplete)
    flight.warnings.extend(files.warnings)
    if meta.get("mode") == "import":
        source = meta.get("source_format", "a capture")
        flight.warnings.append(
            f"imported from {source}: if its poses are a real vehicle's, "
            f"`airobots check --open-loop` compares the model with it window by window"
        )
    for t in TELEMETRY_TYPES:
        flight.recorded[t] = []
        flight.produced[t] = {}
    unwrappers = {t: TimestampUnwrapper(PACKET_FACTS[t].width) for t in TELEMETRY_TYPES}
    sim = Simulator(files.vehicle, files.scene, files.sim_options)
    with sim:
        if route == "commands":
            _fly_commands(sim, dgs, clock, unwrappers, flight, watchdog_ns)
        else:
            _fly_joystick(sim, dgs, clock, unwrappers, flight)
        flight.steps = sim.steps
    return flight


def _step_to(
    sim: Simulator,
    t_ns: int,
    flight: Reflight,
    on_step: Callable[[Telemetry], None] | None = None,
) -> int:
    """Step until the simulation clock reads `t_ns`; returns the steps taken."""
    n = 0
    while sim.time_ns < t_ns:
        tel = sim.step()
        _keep(tel, flight)
        n += 1
        if on_step is not None:
            on_step(tel)
    return n


def _check_lead(sim: Simulator, t_ns: int, flight: Reflight) -> None:
    if sim.steps == 0 and t_ns > MAX_LEAD_STEPS * sim.options.period_ns:
        flight.warnings.append(
            f"the first telemetry is stamped {t_ns / 1e9:.2f} s: the log may begin mid-flight, "
            f"and its start state is not known"
        )


def _fly_commands(
    sim: Simulator,
    dgs: list[Datagram],
    clock: PacketType,
    unwrappers: dict[PacketType, TimestampUnwrapper],
    flight: Reflight,
    watchdog_ns: list[int],
) -> None:
    feeder = _CommandFeeder(sim)
    inputs = set(VEHICLE_TYPES) | set(MANIPULATOR_TYPES)
    trips = sorted(watchdog_ns)
    for dg in dgs:
        while trips and trips[0] <= dg.receive_time_ns:
            # the real-time simulator's watchdog: the commands before it, then the engine off
            trips.pop(0)
            feeder.finish()
            sim.engine_off()
        ptype = PacketType[dg.packet_type]
        try:
            if dg.direction == "in" and ptype in inputs:
                feeder.feed(decode(dg.data))
                flight.commands += 1
            elif dg.direction == "out" and ptype in TELEMETRY_TYPES:
                t = _record_telemetry(dg, ptype, unwrappers, flight)
                if ptype == clock:
                    feeder.finish()
                    _check_lead(sim, t, flight)
                    _step_to(sim, t, flight)
        except PacketError:  # the recorder validated it; a different codec version may not
            continue


def _fly_joystick(
    sim: Simulator,
    dgs: list[Datagram],
    clock: PacketType,
    unwrappers: dict[PacketType, TimestampUnwrapper],
    flight: Reflight,
) -> None:
    files = flight.files
    gains = files.gains
    assert gains is not None  # flight_files(station=True) for this route
    core = StationCore(files.vehicle, gains, files.mission, files.station)
    ee, wrench = kick_packets()
    sim.apply(ee)
    sim.apply(wrench)
    joy: Joystick | None = None

    def station(tel: Telemetry) -> None:
        """One ground-station period on this step's telemetry; its packets go to the sim."""
        pilot = pilot_input(joy, gains) if joy is not None else PilotInput(0, CENTRED)
        step = core.step(station_telemetry(tel), pilot)
        sim.apply(over_the_wire(step.tool_packet))
        sim.apply(over_the_wire(step.vehicle_packet))
        flight.commands += 1

    for dg in dgs:
        ptype = PacketType[dg.packet_type]
        try:
            if dg.direction == "in" and ptype == PacketType.JOYSTICK:
                packet = decode(dg.data)
                assert isinstance(packet, Joystick)
                joy = packet
            elif dg.direction == "out" and ptype in TELEMETRY_TYPES:
                t = _record_telemetry(dg, ptype, unwrappers, flight)
                if ptype == clock:
                    _check_lead(sim, t, flight)
                    _step_to(sim, t, flight, station)
        except PacketError:
            continue


__all__ = ["COMMAND_TYPES", "TELEMETRY_TYPES", "Reflight", "Sample", "packet_timestamp", "refly"]
