"""Fly a log again in a fresh lockstep simulator, in-process.

Two routes, by what the log holds:

- closed: the simulator AND the ground station in the loop, as flown. Where
  the log carries the station's pilot input (JOYSTICK) and its files (gains,
  mission, output kinds in the metadata), the lockstep flight
  (`flows.lockstep_flight.fly_lockstep`) flies again, fed the recorded
  JOYSTICK stream; both the simulator's telemetry and the station's commands
  (WRENCH / CINPUTS, EEFORCE / MINPUTS) are compared with the recording. A
  last-bit difference (another CPU's float kernels) is then corrected by the
  controllers as it was in flight, not amplified.
- open: the inbound WRENCH / CINPUTS / SIMCTL (vehicle channel) and
  MINPUTS / EEFORCE (manipulator channel) datagrams go to the `Simulator`
  in arrival order: the route for a log without a ground station to put in
  the loop. An unstable vehicle flown on recorded commands amplifies any
  difference without bound, so only --exact on the same platform is sharp.

Open-route steps follow the recorded telemetry: before the POSE stamped t (simulation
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

import bisect
import os
import tempfile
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
from airobots.control.station import StationStep
from airobots.errors import ConfigError, LogError, PacketError
from airobots.fingerprint import FINGERPRINT_METADATA
from airobots.flows.flightfiles import (
    META_TOOL_OUTPUT,
    META_VEHICLE_OUTPUT,
    FlightFiles,
    attachments_by_role,
    flight_files,
)
from airobots.flows.lockstep_flight import Pilot, centred_joystick, fly_lockstep
from airobots.log.reader import Datagram, Event, FlightLog, open_log
from airobots.sim.buttons import SimButtons
from airobots.sim.simulator import SimOutput, Simulator

TELEMETRY_TYPES = (PacketType.POSE, PacketType.OMEGA, PacketType.MSTATE)
VEHICLE_TYPES = (PacketType.WRENCH, PacketType.CINPUTS, PacketType.SIMCTL)
MANIPULATOR_TYPES = (PacketType.MINPUTS, PacketType.EEFORCE)
COMMAND_TYPES = (PacketType.WRENCH, PacketType.CINPUTS)
# the ground station's outputs, compared on the closed route
STATION_TYPES = (PacketType.WRENCH, PacketType.CINPUTS, PacketType.EEFORCE, PacketType.MINPUTS)
ROUTES = ("closed", "open")
TIMESTAMP_BITS = {t: PACKET_FACTS[t].width for t in TELEMETRY_TYPES}
# a gap this long before the first telemetry means the log began mid-flight
MAX_LEAD_STEPS = 50


@dataclass(frozen=True, slots=True)
class Sample:
    """One recorded packet, its datagram and its step's simulation time.

    Telemetry is at its own timestamp; a station command at the time of the
    step it starts (the last telemetry before it; 0 for the kick).
    """

    sim_time_ns: int
    log_time_ns: int
    data: bytes
    packet: Packet


@dataclass
class Reflight:
    """A log flown again: the recorded outputs and what the fresh flight produced."""

    path: Path
    route: str  # 'closed' or 'open'
    files: FlightFiles
    route_reason: str = ""
    fingerprint: dict[str, str] | None = None  # the recording platform's, when the log has one
    incomplete: str | None = None  # why the log is not whole (no summary): check fails it
    # the channels compared, in the report's order: telemetry, then the station's commands
    compared: tuple[PacketType, ...] = TELEMETRY_TYPES
    recorded: dict[PacketType, list[Sample]] = field(default_factory=dict)
    produced: dict[PacketType, dict[int, Packet]] = field(default_factory=dict)
    steps: int = 0
    commands: int = 0
    warnings: list[str] = field(default_factory=list)


def packet_timestamp(packet: Packet) -> int:
    """The wire timestamp (ticks of 1e-4 s) of a packet."""
    # every packet class has the field; fields() would build a dict of all of them
    stamp: int = packet.timestamp  # type: ignore[attr-defined]
    return stamp


def _is_watchdog(event: Event) -> bool:
    """The simulator's log line (on /events, name 'sim') of a watchdog engine-off."""
    return event.name == "sim" and "watchdog" in event.message and "engine off" in event.message


def _keep(tel: SimOutput, flight: Reflight) -> None:
    t = tel.time_ns
    flight.produced[PacketType.POSE][t] = tel.pose
    flight.produced[PacketType.OMEGA][t] = tel.omega
    flight.produced[PacketType.MSTATE][t] = tel.mstate


class _CommandFeeder:
    """Applies the recorded commands in the lockstep server's order."""

    def __init__(self, sim: Simulator) -> None:
        self.buttons = SimButtons(sim)  # the WRENCH buttons act as the server has them act
        self.deferred: Packet | None = None

    def feed(self, packet: Packet) -> None:
        """Take the next recorded command (arrival order)."""
        if packet.TYPE in MANIPULATOR_TYPES:
            self.buttons.apply(packet)  # before the vehicle packet it followed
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
                self.buttons.reset()
            return
        self.buttons.apply(packet)

    def finish(self) -> None:
        """Apply what is held back: a step is about to happen."""
        self._flush()


@dataclass
class _Recording:
    """One pass over a log's datagrams: telemetry, station commands and pilot input by step."""

    telemetry: dict[PacketType, list[Sample]]
    commands: dict[PacketType, list[Sample]]
    # clock-telemetry time -> the latest JOYSTICK recorded before that telemetry
    joystick_at: dict[int, Joystick]


def _recording(dgs: list[Datagram], clock: PacketType) -> _Recording:
    rec = _Recording({t: [] for t in TELEMETRY_TYPES}, {t: [] for t in STATION_TYPES}, {})
    unwrappers = {t: TimestampUnwrapper(TIMESTAMP_BITS[t]) for t in TELEMETRY_TYPES}
    step_ns = 0
    joy: Joystick | None = None
    for dg in dgs:
        ptype = PacketType[dg.packet_type]
        try:
            if dg.direction == "out" and ptype in TELEMETRY_TYPES:
                packet = decode(dg.data)
                t = unwrappers[ptype].unwrap_ns(packet_timestamp(packet))
                rec.telemetry[ptype].append(Sample(t, dg.receive_time_ns, dg.data, packet))
                if ptype == clock:
                    step_ns = t
                    if joy is not None:
                        rec.joystick_at[t] = joy
            elif dg.direction == "in" and ptype in STATION_TYPES:
                packet = decode(dg.data)
                rec.commands[ptype].append(Sample(step_ns, dg.receive_time_ns, dg.data, packet))
            elif dg.direction == "in" and ptype == PacketType.JOYSTICK:
                packet = decode(dg.data)
                assert isinstance(packet, Joystick)
                joy = packet
        except PacketError:  # the recorder validated it; a different codec version may not
            continue
    return rec


def _station_evidence(log: FlightLog) -> list[str]:
    """What in the log says how its ground station was set up (files, metadata)."""
    roles = attachments_by_role(log)
    found = [f"{r} file {roles[r].name}" for r in ("gains", "mission") if r in roles]
    meta = log.metadata.get("airobots", {})
    if META_VEHICLE_OUTPUT in meta or META_TOOL_OUTPUT in meta:
        found.append("station outputs in its metadata")
    return found


def _choose_route(p: Path, dgs: list[Datagram], log: FlightLog, wanted: str) -> tuple[str, str]:
    """(route, why) for the log; `wanted` is 'auto', 'closed' or 'open'."""
    inbound = {PacketType[d.packet_type] for d in dgs if d.direction == "in"}
    has_commands = bool(inbound & set(COMMAND_TYPES))
    has_pilot = PacketType.JOYSTICK in inbound
    station = _station_evidence(log)
    if wanted == "open":
        if not has_commands:
            raise LogError(
                f"{p.name} holds no recorded commands (WRENCH, CINPUTS) to fly open loop"
            )
        return "open", "asked for (--route open): the recorded commands into the simulator"
    if wanted == "closed":
        if not has_pilot:
            raise LogError(
                f"{p.name} records no pilot input (JOYSTICK): it cannot be flown closed loop"
            )
        return "closed", "asked for (--route closed): simulator and ground station in the loop"
    if has_pilot and (station or not has_commands):
        what = ", ".join(station) if station else "no station files (the defaults stand in)"
        return "closed", f"the log carries the ground station's pilot input (JOYSTICK) and {what}"
    if has_commands:
        why = "no pilot input (JOYSTICK)" if not has_pilot else "no ground-station files"
        return "open", f"the recorded commands into the simulator: the log has {why}"
    raise LogError(
        f"{p.name} holds no commands to re-fly (WRENCH, CINPUTS or JOYSTICK); "
        f"a log of a real vehicle can be checked with --open-loop"
    )


def refly(
    path: str | os.PathLike[str],
    vehicle: str | os.PathLike[str] | None = None,
    route: str = "auto",
) -> Reflight:
    """Fly the log at `path` again; `vehicle` (a TOML file) replaces its attached vehicle.

    `route` 'auto' flies closed loop where the log allows it, else open loop;
    'closed' or 'open' insists. Raises LogError when the log is unreadable or
    holds nothing to re-fly, ConfigError when a file it needs is invalid.
    """
    if route not in ("auto", *ROUTES):
        raise ConfigError(f"route must be auto, closed or open, got {route!r}")
    p = Path(path)
    override = None if vehicle is None else Path(vehicle)
    wanted = (*TELEMETRY_TYPES, *VEHICLE_TYPES, *MANIPULATOR_TYPES, PacketType.JOYSTICK)
    with open_log(p, warn=None) as log:  # the report carries the warning
        incomplete = log.warning
        try:
            dgs = [d for d in log.datagrams([t.name for t in wanted]) if d.valid]
            watchdog_ns = [e.time_ns for e in log.events() if _is_watchdog(e)]
            meta = log.metadata.get("airobots", {})
            fingerprint = log.metadata.get(FINGERPRINT_METADATA)
        except LogError:  # the reader names the file and the damage itself
            raise
        except Exception as err:  # anything the reader did not foresee, still one line
            raise LogError(f"{p}: cannot read its datagrams ({err})") from err
        chosen, reason = _choose_route(p, dgs, log, route)
        try:
            files = flight_files(log, override, station=chosen == "closed")
        except ConfigError as err:
            has_commands = any(
                d.direction == "in" and PacketType[d.packet_type] in COMMAND_TYPES for d in dgs
            )
            if route != "auto" or chosen != "closed" or not has_commands:
                raise
            # the recorded commands need no ground station: an old gains file cannot stop them
            chosen, reason = "open", f"the recorded commands: its station files do not load ({err})"
            files = flight_files(log, override, station=False)
        roles = attachments_by_role(log)
        attached = {r: (a.name, a.data) for r, a in roles.items()}
    outbound = {PacketType[d.packet_type] for d in dgs if d.direction == "out"}
    clock = next((t for t in TELEMETRY_TYPES if t in outbound), None)
    if clock is None:
        raise LogError(f"{p.name} holds no simulator outputs (POSE, OMEGA, MSTATE) to compare")
    flight = Reflight(
        p, chosen, files, route_reason=reason, fingerprint=fingerprint, incomplete=incomplete
    )
    if incomplete is not None:
        flight.warnings.append(incomplete)
    flight.warnings.extend(files.warnings)
    if meta.get("mode") == "import":
        source = meta.get("source_format", "a capture")
        flight.warnings.append(
            f"imported from {source}: if its poses are a real vehicle's, "
            f"`airobots check --open-loop` compares the model with it window by window"
        )
    rec = _recording(dgs, clock)
    flight.recorded = dict(rec.telemetry)
    for t in TELEMETRY_TYPES:
        flight.produced[t] = {}
    if chosen == "closed":
        _fly_closed(flight, rec, clock, attached, override)
    else:
        sim = Simulator(files.vehicle, files.scene, files.sim_options)
        with sim:
            _fly_commands(sim, dgs, clock, flight, watchdog_ns)
            flight.steps = sim.steps
    return flight


def _step_to(sim: Simulator, t_ns: int, flight: Reflight) -> int:
    """Step until the simulation clock reads `t_ns`; returns the steps taken."""
    n = 0
    while sim.time_ns < t_ns:
        _keep(sim.step(), flight)
        n += 1
    return n


def _check_lead(steps: int, t_ns: int, period_ns: int, flight: Reflight) -> None:
    if steps == 0 and t_ns > MAX_LEAD_STEPS * period_ns:
        flight.warnings.append(
            f"the first telemetry is stamped {t_ns / 1e9:.2f} s: the log may begin mid-flight, "
            f"and its start state is not known"
        )


def _fly_commands(
    sim: Simulator,
    dgs: list[Datagram],
    clock: PacketType,
    flight: Reflight,
    watchdog_ns: list[int],
) -> None:
    feeder = _CommandFeeder(sim)
    inputs = set(VEHICLE_TYPES) | set(MANIPULATOR_TYPES)
    trips = sorted(watchdog_ns)
    unwrap = TimestampUnwrapper(TIMESTAMP_BITS[clock])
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
            elif dg.direction == "out" and ptype == clock:
                t = unwrap.unwrap_ns(packet_timestamp(decode(dg.data)))
                feeder.finish()
                _check_lead(sim.steps, t, sim.options.period_ns, flight)
                _step_to(sim, t, flight)
        except PacketError:  # the recorder validated it; a different codec version may not
            continue


def replay_pilot(joystick_at: dict[int, Joystick]) -> Pilot:
    """A pilot that sends, each period, the JOYSTICK recorded for that step (lockstep_flight's).

    A step with none recorded gets the latest before it; before the first,
    centred sticks and no buttons.
    """
    times = sorted(joystick_at)

    def replay(last: StationStep | None, time_ns: int) -> Joystick:
        """The recorded JOYSTICK of the step ending at `time_ns` (simulated ns)."""
        joy = joystick_at.get(time_ns)
        if joy is not None:
            return joy
        i = bisect.bisect_right(times, time_ns)
        return joystick_at[times[i - 1]] if i else centred_joystick(0, time_ns)

    return replay


def _fly_closed(
    flight: Reflight,
    rec: _Recording,
    clock: PacketType,
    attached: dict[str, tuple[str, bytes]],
    vehicle_override: Path | None,
) -> None:
    """The lockstep flight again, fed the recorded JOYSTICK; its log read back and kept."""
    files = flight.files
    clock_times = [s.sim_time_ns for s in rec.telemetry[clock]]
    first_ns, end_ns = min(clock_times), max(clock_times)
    _check_lead(0, first_ns, files.sim_options.period_ns, flight)
    flight.compared = (*TELEMETRY_TYPES, *(t for t in STATION_TYPES if rec.commands[t]))
    for t in flight.compared:
        flight.recorded.setdefault(t, rec.commands.get(t, []))
        flight.produced[t] = {}
    if not any(rec.commands.values()):  # a JOYSTICK-only log: nothing wrong, but say so
        flight.route_reason += "; it records no station commands, so only the simulator's"
        flight.route_reason += " outputs are compared"
    with tempfile.TemporaryDirectory(prefix="airobots-refly-") as tmp_name:
        tmp = Path(tmp_name)
        paths: dict[str, str | os.PathLike[str] | None] = {}
        for role, (name, data) in attached.items():
            (tmp / role).mkdir()
            paths[role] = tmp / role / Path(name).name
            Path(paths[role]).write_bytes(data)  # type: ignore[arg-type]
        if vehicle_override is not None:
            paths["vehicle"] = vehicle_override
        out = tmp / "reflown.mcap"
        try:
            fly_lockstep(
                out,
                replay_pilot(rec.joystick_at),
                end_ns / 1e9,
                files=paths,
                station=files.station,
                metadata={"mode": "closed-loop re-fly", "reflown_from": flight.path.name},
                sim_options=files.sim_options,
            )
        except PacketError as err:  # flew off past the wire's range: what was recorded stands
            flight.warnings.append(f"the re-flight stopped: {err}")
        with open_log(out) as log:
            new = _recording([d for d in log.datagrams() if d.valid], clock)
    for t in flight.compared:
        made = new.telemetry[t] if t in TELEMETRY_TYPES else new.commands[t]
        flight.produced[t] = {s.sim_time_ns: s.packet for s in made}
    flight.steps = len(new.telemetry[clock])
    flight.commands = len(rec.joystick_at)


__all__ = [
    "COMMAND_TYPES",
    "ROUTES",
    "STATION_TYPES",
    "TELEMETRY_TYPES",
    "Reflight",
    "Sample",
    "packet_timestamp",
    "refly",
    "replay_pilot",
]
