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

Memory stays bounded whatever the flight's length: the log is read as a stream (a first
pass tells the route and the span, a second flies), the pilot's JOYSTICK is read as the
re-flight asks for it, and each recorded packet is handed to the caller's `PairSink`
beside the re-flown one of the same channel and simulation time (`Pairing`: the two
streams meet within PAIR_HORIZON_NS), never collected.
"""

from __future__ import annotations

import heapq
import os
import tempfile
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Protocol

from airobots.codecs import (
    Joystick,
    Packet,
    PacketType,
    SimCommand,
    SimCtl,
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
from airobots.flows.lockstep_flight import centred_joystick, fly_lockstep
from airobots.log import layout, pieces
from airobots.log.reader import Datagram, Event, FlightLog, open_log
from airobots.log.timebase import PoseAnchoredClock
from airobots.outputs import side_path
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
# a recorded packet waits this long (simulation time) for its re-flown twin, and a
# re-flown one for its recorded twin: far more than the streams ever drift apart
PAIR_HORIZON_NS = 2_000_000_000
_WANTED = (*TELEMETRY_TYPES, *VEHICLE_TYPES, *MANIPULATOR_TYPES, PacketType.JOYSTICK)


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
    logs: list[Path] = field(default_factory=list)  # its files (the pieces of a split one)
    incomplete: str | None = (
        None  # why the log is not whole (`FlightLog.incomplete`): check fails it
    )
    # the channels compared, in the report's order: telemetry, then the station's commands
    compared: tuple[PacketType, ...] = TELEMETRY_TYPES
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


class PairSink(Protocol):
    """What a re-flight's comparison takes (`flows.check`)."""

    def begin(self, flight: Reflight) -> None:
        """The flight's files and route are known; pairs follow."""

    def pair(self, ptype: PacketType, index: int, sample: Sample, made: Packet | None) -> None:
        """The `index`-th recorded packet of a channel (arrival order) and the re-flown one
        of the same simulation time, None when the re-flight made none."""


class Pairing:
    """Recorded packets meet the re-flown ones of the same channel and simulation time as
    both streams go past; what waits longer than PAIR_HORIZON_NS behind the other stream
    is settled (a recorded packet: missing; a re-flown one: dropped), so only that much of
    either stream is held. A re-flown packet serves every recorded one of its time."""

    def __init__(self, sink: PairSink, channels: tuple[PacketType, ...]) -> None:
        self.sink = sink
        self._index = dict.fromkeys(channels, 0)
        self._made: dict[PacketType, dict[int, Packet]] = {c: {} for c in channels}
        self._waiting: dict[PacketType, dict[int, list[tuple[int, Sample]]]] = {
            c: {} for c in channels
        }
        self._recorded_at = dict.fromkeys(channels, 0)
        self._produced_at = dict.fromkeys(channels, 0)
        self._produced_done = False

    def recorded(self, ptype: PacketType, sample: Sample) -> None:
        """The next recorded packet of a channel (arrival order)."""
        if ptype not in self._index:
            return
        index = self._index[ptype]
        self._index[ptype] = index + 1
        t = sample.sim_time_ns
        made = self._made[ptype].get(t)
        if made is not None or self._produced_done:
            self.sink.pair(ptype, index, sample, made)
        else:
            self._waiting[ptype].setdefault(t, []).append((index, sample))
        self._recorded_at[ptype] = t
        made_now = self._made[ptype]
        while made_now:  # re-flown packets no recorded one can still ask for
            first = next(iter(made_now))
            if first >= t - PAIR_HORIZON_NS:
                break
            del made_now[first]

    def produced(self, ptype: PacketType, time_ns: int, packet: Packet) -> None:
        """A packet the re-flight made at simulation time `time_ns`."""
        if ptype not in self._made:
            return
        self._made[ptype][time_ns] = packet
        for index, sample in self._waiting[ptype].pop(time_ns, ()):
            self.sink.pair(ptype, index, sample, packet)
        self._produced_at[ptype] = time_ns
        waiting = self._waiting[ptype]
        while waiting:  # recorded packets the re-flight has gone past: missing
            first = next(iter(waiting))
            if first >= time_ns - PAIR_HORIZON_NS:
                break
            for index, sample in waiting.pop(first):
                self.sink.pair(ptype, index, sample, None)

    def produced_done(self) -> None:
        """The re-flight is over: what waits is missing, and so is what comes."""
        self._produced_done = True
        for ptype, waiting in self._waiting.items():
            for items in waiting.values():
                for index, sample in items:
                    self.sink.pair(ptype, index, sample, None)
            waiting.clear()

    def count(self, ptype: PacketType) -> int:
        """Recorded packets of a channel so far."""
        return self._index.get(ptype, 0)


def _keep(tel: SimOutput, pairing: Pairing) -> None:
    t = tel.time_ns
    pairing.produced(PacketType.POSE, t, tel.pose)
    pairing.produced(PacketType.OMEGA, t, tel.omega)
    pairing.produced(PacketType.MSTATE, t, tel.mstate)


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
class _Survey:
    """The first pass over a log's valid datagrams: what it holds, and its span."""

    inbound: set[PacketType] = field(default_factory=set)
    outbound: set[PacketType] = field(default_factory=set)
    clock_first_ns: int | None = None  # the clock telemetry's first and last sim times
    clock_last_ns: int = 0
    pilot_steps: int = 0  # clock telemetry steps with a JOYSTICK recorded before them
    station_commands: set[PacketType] = field(default_factory=set)
    # station commands after the last clock telemetry: the reply to its step, which a
    # finished flight never sent and a log cut mid-flight (recovered, killed) holds
    answered_last_step: bool = False


def _valid(log: FlightLog, types: tuple[PacketType, ...] = _WANTED) -> Iterator[Datagram]:
    return (d for d in log.datagrams([t.name for t in types]) if d.valid)


def _clock_of(outbound: set[PacketType]) -> PacketType | None:
    return next((t for t in TELEMETRY_TYPES if t in outbound), None)


@dataclass(frozen=True, slots=True)
class _Tagged:
    """A recorded packet on its way to the pairing: kind 'tel', 'cmd' or 'joy'."""

    kind: str
    ptype: PacketType
    sample: Sample


def telemetry_clock() -> Callable[[PacketType, Packet, int], int]:
    """A fresh clock for one pass: (channel, telemetry packet, receive ns) -> its sim time
    (ns) by the log's one time base (`log.timebase.PoseAnchoredClock`)."""
    clock = PoseAnchoredClock(TIMESTAMP_BITS, PacketType.POSE)

    def sim_ns(ptype: PacketType, packet: Packet, log_ns: int) -> int:
        return clock.sim_ns(ptype, packet_timestamp(packet), log_ns)

    return sim_ns


def _samples(dgs: Iterator[Datagram], clock: PacketType | None) -> Iterator[_Tagged]:
    """Telemetry at its own timestamp, station commands at their step's (the latest clock
    telemetry before them), JOYSTICK likewise: one pass, in arrival order."""
    sim_ns = telemetry_clock()
    step_ns = 0
    for dg in dgs:
        ptype = PacketType[dg.packet_type]
        try:
            if dg.direction == "out" and ptype in TELEMETRY_TYPES:
                packet = decode(dg.data)
                t = sim_ns(ptype, packet, dg.receive_time_ns)
                if ptype == clock:
                    step_ns = t
                yield _Tagged("tel", ptype, Sample(t, dg.receive_time_ns, dg.data, packet))
            elif dg.direction == "in" and ptype in STATION_TYPES:
                packet = decode(dg.data)
                yield _Tagged("cmd", ptype, Sample(step_ns, dg.receive_time_ns, dg.data, packet))
            elif dg.direction == "in" and ptype == PacketType.JOYSTICK:
                packet = decode(dg.data)
                yield _Tagged("joy", ptype, Sample(step_ns, dg.receive_time_ns, dg.data, packet))
        except PacketError:  # the recorder validated it; a different codec version may not
            continue


def _survey(log: FlightLog) -> _Survey:
    out = _Survey()
    for dg in _valid(log):
        (out.inbound if dg.direction == "in" else out.outbound).add(PacketType[dg.packet_type])
    clock = _clock_of(out.outbound)
    joy = False
    for tag in _samples(_valid(log), clock):
        if tag.kind == "cmd":
            out.station_commands.add(tag.ptype)
            out.answered_last_step = True
        elif tag.kind == "joy":
            joy = True
        elif tag.ptype == clock:
            t = tag.sample.sim_time_ns
            first = out.clock_first_ns
            out.clock_first_ns = t if first is None else min(first, t)
            if t >= out.clock_last_ns:
                out.clock_last_ns = t
                out.answered_last_step = False
            out.pilot_steps += joy
    return out


def _station_evidence(log: FlightLog) -> list[str]:
    """What in the log says how its ground station was set up (files, metadata)."""
    roles = attachments_by_role(log)
    found = [f"{r} file {roles[r].name}" for r in ("gains", "mission") if r in roles]
    meta = log.metadata.get("airobots", {})
    if META_VEHICLE_OUTPUT in meta or META_TOOL_OUTPUT in meta:
        found.append("station outputs in its metadata")
    return found


def _choose_route(p: Path, survey: _Survey, log: FlightLog, wanted: str) -> tuple[str, str]:
    """(route, why) for the log; `wanted` is 'auto', 'closed' or 'open'."""
    inbound = survey.inbound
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
    path: pieces.FlightSpec,
    sink: PairSink,
    vehicle: str | os.PathLike[str] | None = None,
    route: str = "auto",
) -> Reflight:
    """Fly the log at `path` (a file, or the set of one split flight: `log.pieces`) again,
    every recorded packet handed to `sink` beside the re-flown one (`PairSink`); `vehicle`
    (a TOML file) replaces its attached vehicle.

    `route` 'auto' flies closed loop where the log allows it, else open loop;
    'closed' or 'open' insists. Raises LogError when the log is unreadable or
    holds nothing to re-fly, ConfigError when a file it needs is invalid.
    """
    if route not in ("auto", *ROUTES):
        raise ConfigError(f"route must be auto, closed or open, got {route!r}")
    logs = pieces.flight_files(path)
    p = pieces.series_path(logs)  # the flight's name
    override = None if vehicle is None else Path(vehicle)
    with open_log(logs, warn=None) as log:  # the report carries the warning
        incomplete, warning = log.incomplete, log.warning
        try:
            survey = _survey(log)
            watchdog_ns = _watchdog_times(log)
            meta = log.metadata.get("airobots", {})
            fingerprint = log.metadata.get(FINGERPRINT_METADATA)
        except LogError:  # the reader names the file and the damage itself
            raise
        except Exception as err:  # anything the reader did not foresee, still one line
            raise LogError(f"{p}: cannot read its datagrams ({err})") from err
        chosen, reason = _choose_route(p, survey, log, route)
        try:
            files = flight_files(log, override, station=chosen == "closed")
        except ConfigError as err:
            has_commands = bool(survey.inbound & set(COMMAND_TYPES))
            if route != "auto" or chosen != "closed" or not has_commands:
                raise
            # the recorded commands need no ground station: an old gains file cannot stop them
            chosen, reason = "open", f"the recorded commands: its station files do not load ({err})"
            files = flight_files(log, override, station=False)
        roles = attachments_by_role(log)
        attached = {r: (a.name, a.data) for r, a in roles.items()}
    clock = _clock_of(survey.outbound)
    if clock is None:
        raise LogError(f"{p.name} holds no simulator outputs (POSE, OMEGA, MSTATE) to compare")
    flight = Reflight(
        p,
        chosen,
        files,
        route_reason=reason,
        fingerprint=fingerprint,
        incomplete=incomplete,
        logs=logs,
    )
    if warning is not None:
        flight.warnings.append(warning)
    flight.warnings.extend(files.warnings)
    if meta.get("mode") == "import":
        source = meta.get("source_format", "a capture")
        flight.warnings.append(
            f"imported from {source}: if its poses are a real vehicle's, "
            f"`airobots check --open-loop` compares the model with it window by window"
        )
    if chosen == "closed":
        flight.compared = (
            *TELEMETRY_TYPES,
            *(t for t in STATION_TYPES if t in survey.station_commands),
        )
    sink.begin(flight)
    pairing = Pairing(sink, flight.compared)
    if chosen == "closed":
        _fly_closed(flight, survey, pairing, clock, attached, override)
    else:
        sim = Simulator(files.vehicle, files.scene, files.sim_options)
        with sim, open_log(logs, warn=None) as log:
            _fly_commands(sim, log, clock, flight, pairing, watchdog_ns)
            flight.steps = sim.steps
        pairing.produced_done()
    return flight


def _watchdog_times(log: FlightLog) -> list[int]:
    """The log times of the simulator's watchdog engine-offs (only those kept)."""
    out = []
    for _, t, msg in log.messages([layout.TOPIC_EVENTS]):
        if _is_watchdog(Event(t, int(msg.level), msg.name, msg.message)):
            out.append(t)
    return out


def _step_to(sim: Simulator, t_ns: int, pairing: Pairing) -> int:
    """Step until the simulation clock reads `t_ns`; returns the steps taken."""
    n = 0
    while sim.time_ns < t_ns:
        _keep(sim.step(), pairing)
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
    log: FlightLog,
    clock: PacketType,
    flight: Reflight,
    pairing: Pairing,
    watchdog_ns: list[int],
) -> None:
    """The recorded commands into the simulator, in arrival order, one pass over the log:
    each recorded telemetry packet is paired as it is read, the re-flown ones as made."""
    feeder = _CommandFeeder(sim)
    inputs = set(VEHICLE_TYPES) | set(MANIPULATOR_TYPES)
    trips = sorted(watchdog_ns)
    sim_ns = telemetry_clock()
    for dg in _valid(log):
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
                packet = decode(dg.data)
                t = sim_ns(ptype, packet, dg.receive_time_ns)
                if ptype == clock:
                    feeder.finish()
                    _check_lead(sim.steps, t, sim.options.period_ns, flight)
                    _step_to(sim, t, pairing)
                pairing.recorded(ptype, Sample(t, dg.receive_time_ns, dg.data, packet))
        except PacketError:  # the recorder validated it; a different codec version may not
            continue


class StreamedPilot:
    """A pilot that sends, each period, the JOYSTICK recorded for that step, read from the
    log as the flight asks for it (the re-flight's `lockstep_flight.Pilot`).

    A step with none recorded gets the latest before it; before the first, centred
    sticks and no buttons. The flight asks in time order; asked for an earlier step, it
    reads the log again from its start.
    """

    def __init__(self, log: FlightLog, clock: PacketType) -> None:
        self.log, self.clock = log, clock
        self._restart()

    def _restart(self) -> None:
        self._steps = self._joysticks()
        self._now: tuple[int, Joystick] | None = None
        self._next = next(self._steps, None)

    def _joysticks(self) -> Iterator[tuple[int, Joystick]]:
        """(clock step's sim time, the latest JOYSTICK recorded before it)."""
        joy: Joystick | None = None
        for tag in _samples(_valid(self.log), self.clock):
            if tag.kind == "joy":
                assert isinstance(tag.sample.packet, Joystick)
                joy = tag.sample.packet
            elif tag.kind == "tel" and tag.ptype == self.clock and joy is not None:
                yield tag.sample.sim_time_ns, joy

    def __call__(self, last: StationStep | None, time_ns: int) -> Joystick:
        """The recorded JOYSTICK of the step ending at `time_ns` (simulated ns)."""
        if self._now is not None and time_ns < self._now[0]:
            self._restart()
        while self._next is not None and self._next[0] <= time_ns:
            self._now, self._next = self._next, next(self._steps, None)
        return self._now[1] if self._now is not None else centred_joystick(0, time_ns)


def _tagged(log: FlightLog, clock: PacketType, side: int) -> Iterator[tuple[int, int, _Tagged]]:
    """(sim time, side, packet) of the telemetry and station commands, for the merge."""
    for tag in _samples(_valid(log), clock):
        if tag.kind != "joy":
            yield tag.sample.sim_time_ns, side, tag


def _fly_closed(
    flight: Reflight,
    survey: _Survey,
    pairing: Pairing,
    clock: PacketType,
    attached: dict[str, tuple[str, bytes]],
    vehicle_override: Path | None,
) -> None:
    """The lockstep flight again, fed the recorded JOYSTICK; its log and the recorded one
    then read side by side in simulation time, each packet paired as it comes."""
    files = flight.files
    first_ns, end_ns = survey.clock_first_ns or 0, survey.clock_last_ns
    _check_lead(0, first_ns, files.sim_options.period_ns, flight)
    # the station replies to a step's telemetry one step later in the flight's loop: a log
    # holding that reply (cut mid-flight) is flown one period on, so the reply is made too;
    # the re-flown telemetry past the log's end pairs with nothing and is not counted
    fly_ns = end_ns + files.sim_options.period_ns if survey.answered_last_step else end_ns
    if not survey.station_commands:  # a JOYSTICK-only log: nothing wrong, but say so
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
        with open_log(flight.logs or flight.path, warn=None) as recorded:
            try:
                fly_lockstep(
                    out,
                    StreamedPilot(recorded, clock),
                    fly_ns / 1e9,
                    files=paths,
                    station=files.station,
                    metadata={"mode": "closed-loop re-fly", "reflown_from": flight.path.name},
                    sim_options=files.sim_options,
                )
            except PacketError as err:  # flew off past the wire's range: what was recorded stands
                flight.warnings.append(f"the re-flight stopped: {err}")
                out = side_path(out)  # a flight cut short keeps its log at the side name
            with open_log(out) as reflown:
                _pair_logs(recorded, reflown, clock, flight, pairing, end_ns)
    flight.commands = survey.pilot_steps


def _pair_logs(
    recorded: FlightLog,
    reflown: FlightLog,
    clock: PacketType,
    flight: Reflight,
    pairing: Pairing,
    end_ns: int,
) -> None:
    """Both logs in one merged pass, in simulation time: the streams stay side by side.
    `end_ns`: the recorded flight's last step; the steps flown past it are not counted."""
    merged = heapq.merge(
        _tagged(recorded, clock, 0), _tagged(reflown, clock, 1), key=lambda m: m[0]
    )
    steps = 0
    for _, side, tag in merged:
        if side == 0:
            pairing.recorded(tag.ptype, tag.sample)
            continue
        if tag.kind == "tel" or tag.ptype in flight.compared:
            pairing.produced(tag.ptype, tag.sample.sim_time_ns, tag.sample.packet)
        steps += tag.kind == "tel" and tag.ptype == clock and tag.sample.sim_time_ns <= end_ns
    pairing.produced_done()
    flight.steps = steps


__all__ = [
    "COMMAND_TYPES",
    "PAIR_HORIZON_NS",
    "ROUTES",
    "STATION_TYPES",
    "TELEMETRY_TYPES",
    "PairSink",
    "Pairing",
    "Reflight",
    "Sample",
    "StreamedPilot",
    "packet_timestamp",
    "refly",
]
