"""`airobots check`: re-fly a log and compare what it makes with what was recorded.

Every recorded POSE, OMEGA and MSTATE is matched with the packet the fresh
simulator produced at the same simulation time (its timestamp); on the
closed route (`flows.refly`) every station command (WRENCH, CINPUTS,
EEFORCE, MINPUTS) is matched with the one the fresh ground station sent for
the same step. Errors per channel: POSE position (m, Euclidean) and attitude
(rad, largest wrapped Euler difference); OMEGA body rate (rad/s, largest
axis); MSTATE end-effector position (m), yaw (rad) and force (N); WRENCH and
EEFORCE force (N) and torque (N m); CINPUTS servo (counts); MINPUTS joint
torque (N m). `exact` compares the packed bytes instead. The first
divergence is the earliest packet past a tolerance (or, exact, with
different bytes), with the field that differs most.
"""

from __future__ import annotations

import math
import os
import time
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

from airobots.codecs import (
    CInputs,
    EEForce,
    MInputs,
    MState,
    Omega,
    Packet,
    PacketType,
    Pose,
    Wrench,
    decode,
)
from airobots.errors import AirobotsError, LogError, PacketError
from airobots.fingerprint import fingerprint_differences, platform_fingerprint
from airobots.flows.refly import Reflight, Sample, packet_timestamp, refly
from airobots.log import layout
from airobots.log.pieces import FlightSpec, flight_files, series_path
from airobots.log.reader import open_log
from airobots.models.frames import wrap_angle_float

EXIT_OK, EXIT_DIVERGED, EXIT_BAD_INPUT = 0, 1, 2


@dataclass(frozen=True)
class Tolerances:
    """Largest errors still counted as the same flight (m, rad, rad/s, N, N m, counts).

    They stand for physics error, not for rounding: a last-bit difference (another
    CPU's float kernels, another numpy) flown closed loop does not stay a last-bit
    difference. Where the wire quantises (OMEGA counts of 8/512 rad/s, integer servo
    counts) the loop takes another step of its limit cycle, and at the wall a
    stick-slip release comes a step earlier or later. Measured on the golden set
    re-flown with its start moved 1 nm / 1e-12 rad (five ways; docs/golden-logs.md),
    the worst were 1.6 mm, 1.8 mrad, 2 OMEGA counts, 1.3 N of contact force at the
    release, 0.074 N and 0.056 N m of station command, 37 servo counts; each default
    is about three times that, and a 5 % heavier vehicle still fails on several.
    --exact is the sharp test.
    """

    pos_m: float = 5e-3
    att_rad: float = 5e-3
    rate_rad_s: float = 0.05  # three OMEGA counts at the default 8 rad/s full scale
    force_n: float = 2.0  # the measured end-effector force; a contact's release dominates
    command_force_n: float = 0.25  # WRENCH and EEFORCE force; 5 % more weight is 0.9 N
    command_torque_nm: float = 0.2  # WRENCH, EEFORCE and MINPUTS torques
    servo_counts: float = 96.0  # CINPUTS, of 4096; 5 % more weight is ~130 on the fan


# channel -> error name -> (unit, tolerance attribute)
METRICS: dict[str, dict[str, tuple[str, str]]] = {
    "POSE": {"position": ("m", "pos_m"), "attitude": ("rad", "att_rad")},
    "OMEGA": {"rate": ("rad/s", "rate_rad_s")},
    "MSTATE": {
        "position": ("m", "pos_m"),
        "yaw": ("rad", "att_rad"),
        "force": ("N", "force_n"),
    },
    "WRENCH": {"force": ("N", "command_force_n"), "torque": ("N m", "command_torque_nm")},
    "EEFORCE": {"force": ("N", "command_force_n"), "torque": ("N m", "command_torque_nm")},
    "CINPUTS": {"servo": ("counts", "servo_counts")},
    "MINPUTS": {"torque": ("N m", "command_torque_nm")},
}


@dataclass(frozen=True)
class Divergence:
    """Where a re-flight first left the recording."""

    channel: str
    sim_time_s: float
    field: str
    recorded: float | None  # None: the re-flight produced no packet there
    reflown: float | None
    error: str  # which error went past which tolerance, or 'bytes differ'


@dataclass(frozen=True)
class ChannelResult:
    """One channel: packets compared, missing in the re-flight, largest errors (and when)."""

    channel: str
    compared: int
    missing: int
    identical: int
    max_error: dict[str, float]
    max_error_time_s: dict[str, float]


@dataclass(frozen=True)
class CheckReport:
    """The verdict on one log."""

    path: str
    ok: bool
    exact: bool
    route: str
    steps: int
    commands: int
    channels: tuple[ChannelResult, ...]
    first_divergence: Divergence | None
    tolerances: Tolerances
    vehicle_source: str
    warnings: tuple[str, ...] = ()
    wall_time_s: float = 0.0
    error: str | None = None  # bad input: nothing was compared
    route_reason: str = ""
    platform: str | None = None  # an exact failure: whether the platform differs from the log's
    files: tuple[str, ...] = ()  # the log's files: several for the pieces of a split recording
    incomplete: str | None = None  # why the log is not the whole flight: it fails on that

    @property
    def exit_code(self) -> int:
        """0 within tolerances, 1 past them, 2 bad input."""
        if self.error is not None:
            return EXIT_BAD_INPUT
        return EXIT_OK if self.ok else EXIT_DIVERGED

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready."""
        return asdict(self) | {"exit_code": self.exit_code}

    def lines(self) -> list[str]:
        """The human summary, one line per item."""
        name = Path(self.path).name
        if len(self.files) > 1:
            name += f" ({len(self.files)} files)"
        if self.error is not None:
            return [f"{name}: error: {self.error}"]
        mode = "exact" if self.exact else "within tolerance"
        verdict = "PASS" if self.ok else "FAIL"
        if self.incomplete is not None:  # whatever the re-flight says: that is not the verdict
            verdict = f"FAIL, the log is incomplete: {self.incomplete}"
        out = [
            f"{name}: {verdict} ({mode}; {self.route} route, {self.commands} inputs, "
            f"{self.steps} steps, vehicle from {self.vehicle_source}, {self.wall_time_s:.2f} s)"
        ]
        if self.route_reason:
            out.append(f"  route: {self.route} ({self.route_reason})")
        for w in self.warnings:
            out.append(f"  warning: {w}")
        for ch in self.channels:
            errs = ", ".join(
                f"{k} {v:.3g} {METRICS[ch.channel][k][0]} at {ch.max_error_time_s[k]:.2f} s"
                for k, v in ch.max_error.items()
            )
            miss = f", {ch.missing} missing" if ch.missing else ""
            out.append(
                f"  {ch.channel}: {ch.compared} compared, {ch.identical} identical{miss}; "
                f"max {errs or 'n/a'}"
            )
        d = self.first_divergence
        if d is not None:
            if d.recorded is None or d.reflown is None:
                values = "no re-flown packet"
            else:
                values = f"recorded {d.recorded:.6g}, re-flown {d.reflown:.6g}"
            out.append(
                f"  first divergence: {d.channel} at {d.sim_time_s:.2f} s, {d.field}: "
                f"{values} ({d.error})"
            )
        if self.platform is not None:
            out.append(f"  platform: {self.platform}")
        return out


def _largest(rec: dict[str, float], new: dict[str, float], names: Sequence[str]) -> str:
    """The field among `names` whose values differ most."""
    return max(names, key=lambda n: abs(rec[n] - new[n]))


def packet_errors(
    channel: str, recorded: Packet, reflown: Packet, omega_fs_rad_s: float
) -> dict[str, tuple[float, str]]:
    """Error name -> (error in its unit, the field that differs most) between two packets."""
    if isinstance(recorded, Pose) and isinstance(reflown, Pose):
        a, b = recorded.fields(), reflown.fields()
        pos = math.dist((a["x_m"], a["y_m"], a["z_m"]), (b["x_m"], b["y_m"], b["z_m"]))
        att_names = ("roll_rad", "pitch_rad", "yaw_rad")
        att = max(abs(wrap_angle_float(a[n] - b[n])) for n in att_names)
        return {
            "position": (pos, _largest(a, b, ("x_m", "y_m", "z_m"))),
            "attitude": (att, max(att_names, key=lambda n: abs(wrap_angle_float(a[n] - b[n])))),
        }
    if isinstance(recorded, Omega) and isinstance(reflown, Omega):
        counts = {"vx": recorded.vx - reflown.vx, "vy": recorded.vy - reflown.vy}
        counts["vz"] = recorded.vz - reflown.vz
        worst = max(counts, key=lambda n: abs(counts[n]))
        return {"rate": (abs(counts[worst]) * omega_fs_rad_s / 512.0, worst)}
    if isinstance(recorded, MState) and isinstance(reflown, MState):
        a, b = recorded.fields(), reflown.fields()
        pos_names = ("px_m", "py_m", "pz_m")
        force_names = ("fx_n", "fy_n", "fz_n")
        return {
            "position": (
                math.dist([a[n] for n in pos_names], [b[n] for n in pos_names]),
                _largest(a, b, pos_names),
            ),
            "yaw": (abs(wrap_angle_float(a["yaw_rad"] - b["yaw_rad"])), "yaw_rad"),
            "force": (
                math.dist([a[n] for n in force_names], [b[n] for n in force_names]),
                _largest(a, b, force_names),
            ),
        }
    if isinstance(recorded, (Wrench, EEForce)) and isinstance(reflown, (Wrench, EEForce)):
        a, b = recorded.fields(), reflown.fields()
        forces = ("fx_n", "fy_n", "fz_n")
        torques = tuple(n for n in ("tau_x_nm", "tau_y_nm", "tau_z_nm") if n in a)
        return {
            "force": (
                math.dist([a[n] for n in forces], [b[n] for n in forces]),
                _largest(a, b, forces),
            ),
            "torque": (
                math.dist([a[n] for n in torques], [b[n] for n in torques]),
                _largest(a, b, torques),
            ),
        }
    if isinstance(recorded, CInputs) and isinstance(reflown, CInputs):
        a, b = recorded.fields(), reflown.fields()
        names = tuple(f"servo{i}" for i in range(1, 10))
        worst = _largest(a, b, names)
        return {"servo": (float(abs(a[worst] - b[worst])), worst)}
    if isinstance(recorded, MInputs) and isinstance(reflown, MInputs):
        a, b = recorded.fields(), reflown.fields()
        worst = _largest(a, b, ("tau1_nm", "tau2_nm", "tau3_nm", "tau4_nm"))
        return {"torque": (abs(a[worst] - b[worst]), worst)}
    raise AirobotsError(f"cannot compare {channel} packets {recorded!r} and {reflown!r}")


def _field_value(packet: Packet, name: str) -> float:
    if isinstance(packet, Omega):
        return float(getattr(packet, name))
    return float(packet.fields()[name])


def _value(packet: Packet, name: str) -> float:
    return packet_timestamp(packet) if name == "timestamp" else _field_value(packet, name)


def _first_raw_difference(recorded: Packet, reflown: Packet) -> str:
    names = [n for n in recorded.fields() if n != "timestamp"]
    for name in names:
        if _field_value(recorded, name) != _field_value(reflown, name):
            return name
    return "timestamp"


class _ChannelAcc:
    """One channel's comparison, packet by packet in any order: the first divergence is
    the earliest recorded packet (arrival order) past a tolerance, as a walk would find."""

    def __init__(self, name: str) -> None:
        self.name = name
        self.compared = self.missing = self.identical = 0
        self.max_err: dict[str, float] = {}
        self.max_t: dict[str, float] = {}
        self._max_at: dict[str, int] = {}  # the index of each largest error: ties go earlier
        self.first: tuple[int, int, Divergence] | None = None  # (index, sim ns, divergence)

    def _diverged(self, index: int, sim_ns: int, divergence: Divergence) -> None:
        if self.first is None or index < self.first[0]:
            self.first = (index, sim_ns, divergence)

    def add(
        self,
        index: int,
        s: Sample,
        made: Packet | None,
        tolerances: Tolerances,
        exact: bool,
        omega_fs: float,
    ) -> None:
        name = self.name
        t_s = s.sim_time_ns / 1e9
        try:
            wire = made.pack() if made is not None else b""
        except PacketError:  # the re-flight left the wire's range (flew off, blew up)
            made = None
        if made is None:
            self.missing += 1
            self._diverged(index, s.sim_time_ns, Divergence(name, t_s, "*", None, None, "missing"))
            return
        self.compared += 1
        same_bytes = wire == s.data
        new = decode(wire)  # as a receiver would have seen it
        self.identical += same_bytes
        errors = packet_errors(name, s.packet, new, omega_fs)
        for metric, (err, _) in errors.items():
            best = self.max_err.get(metric, -1.0)
            if err > best or (err == best and index < self._max_at[metric]):
                self.max_err[metric], self.max_t[metric] = err, t_s
                self._max_at[metric] = index
        if self.first is not None and self.first[0] < index:
            return
        if exact and not same_bytes:
            fname = _first_raw_difference(s.packet, new)
            rec_v = _value(s.packet, fname)
            new_v = _value(new, fname)
            self._diverged(
                index,
                s.sim_time_ns,
                Divergence(name, t_s, fname, float(rec_v), float(new_v), "bytes differ"),
            )
            return
        for metric, (err, fname) in errors.items():
            unit, attr = METRICS[name][metric]
            tol = getattr(tolerances, attr)
            if err > tol:
                divergence = Divergence(
                    name,
                    t_s,
                    fname,
                    _field_value(s.packet, fname),
                    _field_value(new, fname),
                    f"{metric} error {err:.3g} {unit} > {tol:g} {unit}",
                )
                self._diverged(index, s.sim_time_ns, divergence)
                return

    def result(self) -> ChannelResult:
        return ChannelResult(
            self.name, self.compared, self.missing, self.identical, self.max_err, self.max_t
        )


class Comparison:
    """The re-flight's `PairSink`: each recorded packet against the re-flown one as they
    come (`flows.refly.Pairing`), so a check holds no more of a flight than that."""

    def __init__(self, tolerances: Tolerances, exact: bool = False) -> None:
        self.tolerances, self.exact = tolerances, exact
        self.omega_fs = 0.0
        self.channels: dict[PacketType, _ChannelAcc] = {}

    def begin(self, flight: Reflight) -> None:
        """The vehicle's gyro full scale and the channels, in the report's order."""
        self.omega_fs = flight.files.vehicle.gyro.omega_fs_rad_s
        self.channels = {t: _ChannelAcc(t.name) for t in flight.compared}

    def pair(self, ptype: PacketType, index: int, sample: Sample, made: Packet | None) -> None:
        """One recorded packet and its re-flown twin (None: the re-flight made none)."""
        self.channels[ptype].add(index, sample, made, self.tolerances, self.exact, self.omega_fs)

    def report(self, flight: Reflight) -> CheckReport:
        """The verdict, once the re-flight is over."""
        results = [acc.result() for acc in self.channels.values()]
        candidates = [
            (acc.first[1], order, acc.first[2])
            for order, acc in enumerate(self.channels.values())
            if acc.first is not None
        ]
        first_div = min(candidates, key=lambda c: (c[0], c[1]))[2] if candidates else None
        total = sum(r.compared + r.missing for r in results)
        warnings = list(flight.warnings)
        if total == 0:
            warnings.append("nothing was compared")
        exact = self.exact
        return CheckReport(
            path=str(flight.path),
            ok=first_div is None and total > 0 and flight.incomplete is None,
            exact=exact,
            route=flight.route,
            steps=flight.steps,
            commands=flight.commands,
            channels=tuple(results),
            first_divergence=first_div,
            tolerances=self.tolerances,
            vehicle_source=flight.files.sources.get("vehicle", "default"),
            warnings=tuple(warnings),
            route_reason=flight.route_reason,
            platform=None if first_div is None or not exact else platform_note(flight.fingerprint),
            files=tuple(str(f) for f in flight.logs),
            incomplete=flight.incomplete,
        )


def platform_note(logged: dict[str, str] | None) -> str:
    """One line on why an exact re-fly may differ: the recording platform against this one."""
    if logged is None:
        return "the log records no platform fingerprint: it may come from other numerics"
    diffs = fingerprint_differences(logged, platform_fingerprint())
    if not diffs:
        return "same as the log's (numpy CPU features, BLAS core, versions): not the platform"
    return (
        f"differs from the log's ({'; '.join(diffs)}): float kernels may differ in the "
        f"last bit, so --exact may fail; check within tolerance"
    )


def _bad(path: FlightSpec, exact: bool, tolerances: Tolerances, message: str) -> CheckReport:
    return CheckReport(
        flight_label(path), False, exact, "", 0, 0, (), None, tolerances, "", error=message
    )


def flight_label(path: FlightSpec) -> str:
    """A flight's name for its report: the file, or the series' for pieces."""
    if isinstance(path, str | os.PathLike):
        return str(path)
    try:
        return str(series_path(flight_files(path)))
    except LogError:
        return ", ".join(str(p) for p in path)


def check_log(
    path: FlightSpec,
    tolerances: Tolerances | None = None,
    exact: bool = False,
    vehicle: str | os.PathLike[str] | None = None,
    route: str = "auto",
) -> CheckReport:
    """Re-fly one log (a file, or the set of one split flight: `log.pieces`) and compare;
    a bad input comes back as a report with `error` set.

    `route`: 'auto' (closed loop where the log carries its ground station, else
    open), 'closed' or 'open' (see `flows.refly`).
    """
    tol = tolerances or Tolerances()
    t0 = time.perf_counter()
    comparison = Comparison(tol, exact)
    try:
        flight = refly(path, comparison, vehicle, route)
    except AirobotsError as err:
        return _bad(path, exact, tol, str(err))
    report = comparison.report(flight)
    return _with_time(report, time.perf_counter() - t0)


def _with_time(report: CheckReport, wall_s: float) -> CheckReport:
    return replace(report, wall_time_s=wall_s)


def _size(path: FlightSpec) -> int:
    items = [path] if isinstance(path, str | os.PathLike) else path
    try:
        return sum(os.path.getsize(p) for p in items)
    except OSError:
        return 0


def flights_of(specs: Sequence[FlightSpec]) -> list[FlightSpec]:
    """The flights `check LOGS...` names, in the order given: each file its own flight, but
    the pieces of one split recording (the same recorder start, distinct file_index), in
    one argument (a folder, a glob, the series' name) or several, one flight. An argument
    that names no file stays as given: its check reports why."""
    out: list[FlightSpec] = []
    series: dict[str, tuple[list[str], set[str], set[tuple[int, int]]]] = {}
    for spec in specs:
        try:
            files = flight_files(spec)
        except LogError:
            out.append(spec)
            continue
        for f in files:
            start, index = _recording_of(f)
            st = f.stat()
            ident = (st.st_dev, st.st_ino)
            group = series.get(start) if start is not None else None
            if group is not None and len(group[0]) > 1 and ident in group[2]:
                continue  # a piece named twice (the set, then its files): read once
            if group is not None and index not in group[1]:
                group[0].append(str(f))
                group[1].add(index)
                group[2].add(ident)
                continue
            names = [str(f)]
            out.append(names)
            if start is not None:
                series[start] = (names, {index}, {ident})
    return [o[0] if isinstance(o, list) and len(o) == 1 else o for o in out]


def _recording_of(path: Path) -> tuple[str | None, str]:
    """(recorder start, piece index) from a log's metadata; (None, "") when it has none."""
    try:
        with open_log(path, warn=None) as log:
            meta = log.metadata.get(layout.METADATA_NAME, {})
    except AirobotsError:
        return None, ""
    if "file_index" not in meta or "start_time_ns" not in meta:
        return None, ""
    return meta["start_time_ns"], meta["file_index"]


def _check_args(args: tuple[FlightSpec, Tolerances, bool, str | None, str]) -> CheckReport:
    return check_log(*args)


@dataclass(frozen=True)
class CheckRun:
    """Reports of many logs, in the order given."""

    reports: tuple[CheckReport, ...]
    wall_time_s: float
    jobs: int
    extra: dict[str, Any] = field(default_factory=dict)

    @property
    def exit_code(self) -> int:
        """2 if any input was bad, else 1 if any log diverged, else 0."""
        codes = [r.exit_code for r in self.reports]
        if EXIT_BAD_INPUT in codes:
            return EXIT_BAD_INPUT
        return EXIT_DIVERGED if EXIT_DIVERGED in codes else EXIT_OK


def check_logs(
    paths: Sequence[FlightSpec],
    tolerances: Tolerances | None = None,
    exact: bool = False,
    vehicle: str | os.PathLike[str] | None = None,
    jobs: int = 1,
    route: str = "auto",
    ray_address: str | None = None,
) -> CheckRun:
    """Check many logs (the pieces of one split recording are one: `flights_of`); `jobs` > 1
    spreads them over a local Ray cluster of that many processes (PyBullet is per process),
    `ray_address` over an existing cluster."""
    tol = tolerances or Tolerances()
    veh = None if vehicle is None else str(vehicle)
    args: list[tuple[FlightSpec, Tolerances, bool, str | None, str]] = [
        (p if isinstance(p, list) else str(p), tol, exact, veh, route) for p in flights_of(paths)
    ]
    t0 = time.perf_counter()
    reports, jobs = _dispatch(args, jobs, ray_address)
    return CheckRun(tuple(reports), time.perf_counter() - t0, jobs)


def _dispatch(
    args: list[tuple[FlightSpec, Tolerances, bool, str | None, str]],
    jobs: int,
    ray_address: str | None,
) -> tuple[list[CheckReport], int]:
    """Map check over the logs: in this process (one job, no cluster), else on Ray, the one
    engine of sweeps and checks; returns the reports in the order given and the parallelism."""
    jobs = max(1, min(jobs, len(args)))
    if jobs == 1 and ray_address is None and not os.environ.get("RAY_ADDRESS"):
        return [_check_args(a) for a in args], 1
    from airobots.flows.cluster import ray_session, run_tasks

    found: dict[int, CheckReport] = {}
    # longest first (file size stands for flight length), so the workers finish together
    order = sorted(range(len(args)), key=lambda i: -_size(args[i][0]))
    with ray_session(jobs, ray_address) as session:
        run = run_tasks(_check_args, args, found.__setitem__, order=order, label="logs")
    if run.interrupted:
        raise KeyboardInterrupt
    for i, message in run.failures.items():
        found[i] = _bad(args[i][0], args[i][2], args[i][1], f"the re-flight failed: {message}")
    return [found[i] for i in range(len(args))], session.cpus
