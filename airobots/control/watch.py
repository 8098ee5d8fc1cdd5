"""What the ground station must tell the operator: link gaps, engine cuts, pose jumps, attitude.

`FlightWatch` sees each telemetry arrival (wall clock) and each control
period's POSE, and turns what no healthy flight does into `WatchEvent`s:

- `gap`: telemetry stopped for `gap_ns` (reported then, and again when it resumes);
- `engine_cut`: in real time, a silence longer than the simulator's watchdog
  (`watchdog_ns`, 0.5 s): no command can have reached it either (the link is
  down both ways, as through a dead relay), so its watchdog has stopped the
  engine (PROTOCOL.md, Timing);
- `pose_jump`: the position moved further between two periods than
  `pose_jump_m` plus `max_speed_mps` times the telemetry time between them
  (the simulator was reset, or another one answers);
- `time_back`: the telemetry time went back (the simulator restarted);
- `attitude`: roll or pitch past `attitude_limit_rad` (the vehicle is on its side);
- `mission_timeout`: the mission took longer than `mission_timeout_ns` of
  flown time (periods run times the period);
- `resend` (lockstep, from the ground station's loop): a step's telemetry did
  not come in time and the command was sent again.

Events that mean the mission cannot be flown as planned are fatal
(everything but `gap` and `resend`): an `--autopilot` mission ends on the
first one with a non-zero exit. Pure logic, no sockets: times come in.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from airobots.codecs import Pose
from airobots.codecs.timestamps import TICK_NS
from airobots.errors import ControlError

NON_FATAL = frozenset({"gap", "resend"})


@dataclass(frozen=True, slots=True)
class WatchLimits:
    """What counts as an event; times in ns, distances in m, angles in rad."""

    gap_ns: int = 200_000_000  # 20 periods without telemetry
    watchdog_ns: int = 500_000_000  # the simulator's (`airobots sim`, ServerOptions.watchdog_ns)
    pose_jump_m: float = 0.3
    max_speed_mps: float = 10.0  # no flight of the DFMAV is faster
    attitude_limit_rad: float = math.radians(60.0)
    mission_timeout_ns: int | None = None  # of flown time; None = no limit
    period_ns: int = 10_000_000

    def __post_init__(self) -> None:
        for name in ("gap_ns", "watchdog_ns", "period_ns"):
            if getattr(self, name) <= 0:
                raise ControlError(f"{name} must be > 0, got {getattr(self, name)}")
        if self.mission_timeout_ns is not None and self.mission_timeout_ns <= 0:
            raise ControlError(f"the mission timeout must be > 0 s, got {self.mission_timeout_ns}")
        if not (self.pose_jump_m > 0 and self.max_speed_mps > 0):
            raise ControlError("pose_jump_m and max_speed_mps must be > 0")
        if not 0 < self.attitude_limit_rad <= math.pi:
            raise ControlError(
                f"the attitude limit must be 0..pi rad, got {self.attitude_limit_rad}"
            )


@dataclass(frozen=True, slots=True)
class WatchEvent:
    """One thing the operator is told; `time_s` is the telemetry time of the last period."""

    kind: str
    text: str
    time_s: float

    @property
    def fatal(self) -> bool:
        """Does it end an autopilot mission?"""
        return self.kind not in NON_FATAL

    def line(self) -> str:
        """As printed: '[t=12.30 s] event gap: ...'."""
        return f"[t={self.time_s:.2f} s] event {self.kind}: {self.text}"

    def as_dict(self) -> dict[str, object]:
        """JSON-ready."""
        return {"kind": self.kind, "time_s": self.time_s, "text": self.text, "fatal": self.fatal}


@dataclass
class FlightWatch:
    """Watches one flight; call `arrived`, `silent` and `period`, read `events` and `fatal`."""

    limits: WatchLimits = field(default_factory=WatchLimits)
    lockstep: bool = False
    events: list[WatchEvent] = field(default_factory=list)
    fatal: WatchEvent | None = None
    _last_arrival_ns: int | None = None
    _engine_cut_reported: bool = False
    _gap_reported: bool = False
    _last_pose: Pose | None = None
    _time_s: float = 0.0
    _periods: int = 0
    _timed_out: bool = False

    def _add(self, kind: str, text: str) -> WatchEvent:
        event = WatchEvent(kind, text, self._time_s)
        self.events.append(event)
        if event.fatal and self.fatal is None:
            self.fatal = event
        return event

    def note(self, kind: str, text: str) -> WatchEvent:
        """An event seen by the loop itself (a lockstep re-send)."""
        return self._add(kind, text)

    def silent(self, now_ns: int) -> list[WatchEvent]:
        """No telemetry this turn of the loop: a gap once the silence reaches `gap_ns`, and
        in real time an engine cut once it passes the simulator's watchdog (a lockstep
        simulator waits instead)."""
        last = self._last_arrival_ns
        if last is None:
            return []
        silence_ns = now_ns - last
        out: list[WatchEvent] = []
        if not self._gap_reported and silence_ns >= self.limits.gap_ns:
            self._gap_reported = True
            out.append(self._add("gap", f"no telemetry for {silence_ns / 1e9:.2f} s"))
        cut = not self.lockstep and silence_ns > self.limits.watchdog_ns
        if cut and not self._engine_cut_reported:
            self._engine_cut_reported = True
            out.append(
                self._add(
                    "engine_cut",
                    f"no telemetry for {silence_ns / 1e9:.2f} s: no command reached the "
                    f"simulator either, and its {self.limits.watchdog_ns / 1e9:g} s "
                    "watchdog stopped the engine",
                )
            )
        return out

    def arrived(self, now_ns: int) -> list[WatchEvent]:
        """Telemetry came at `now_ns` (monotonic): the end of a gap, if there was one."""
        out = self.silent(now_ns)
        last = self._last_arrival_ns
        self._last_arrival_ns = now_ns
        if self._gap_reported and last is not None:
            out.append(
                self._add("gap", f"telemetry back after a {(now_ns - last) / 1e9:.2f} s gap")
            )
        self._gap_reported = self._engine_cut_reported = False
        return out

    def period(self, pose: Pose) -> list[WatchEvent]:
        """One control period's POSE: time going back, pose jumps, attitude, mission time."""
        out: list[WatchEvent] = []
        last = self._last_pose
        self._last_pose = pose
        self._periods += 1
        self._time_s = pose.timestamp * TICK_NS / 1e9
        lim = self.limits
        if last is not None:
            dt_ticks = pose.timestamp - last.timestamp
            if dt_ticks < 0:
                out.append(
                    self._add(
                        "time_back",
                        f"telemetry time went back from {last.timestamp * TICK_NS / 1e9:.2f} s "
                        "(the simulator restarted)",
                    )
                )
            else:
                moved = math.dist((pose.x_m, pose.y_m, pose.z_m), (last.x_m, last.y_m, last.z_m))
                allowed = lim.pose_jump_m + lim.max_speed_mps * dt_ticks * TICK_NS / 1e9
                if moved > allowed:
                    out.append(
                        self._add(
                            "pose_jump",
                            f"the vehicle moved {moved:.2f} m in {dt_ticks * TICK_NS / 1e9:.2f} s "
                            "(a reset, or another simulator)",
                        )
                    )
        tilt = _tilt_rad(pose)
        if tilt > lim.attitude_limit_rad and not (
            last is not None and _tilt_rad(last) > lim.attitude_limit_rad
        ):
            out.append(
                self._add(
                    "attitude",
                    f"attitude {math.degrees(tilt):.0f} deg past the "
                    f"{math.degrees(lim.attitude_limit_rad):.0f} deg limit",
                )
            )
        timeout = lim.mission_timeout_ns
        if timeout is not None and not self._timed_out and self._periods * lim.period_ns > timeout:
            self._timed_out = True
            out.append(
                self._add("mission_timeout", f"the mission is not done after {timeout / 1e9:g} s")
            )
        return out


def _tilt_rad(pose: Pose) -> float:
    return max(abs(pose.roll_rad), abs(pose.pitch_rad))
