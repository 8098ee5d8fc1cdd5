"""What the ground station publishes for the record: its plan (WAYPOINTS) and reference.

The standalone ground station sends both to the simulator's manipulator
channel, where `airobots sim --record` logs them and the simulator does
nothing else with them (docs/architecture.md, "The ground station's plan in
the simulator's log"), so a two-process log carries the plan and the timed
reference that `compare` and `replay` hold the flight against:

- WAYPOINTS: the planned CoM path, every vertex in order (the take-off's
  start and top, every move's end, the landing point); Id is the mission
  step a vertex ends (0 for a vertex between steps: take-off, slide,
  retract, landing), Hold the hold that follows it. Sent every 2 s of
  telemetry time and whenever the plan changes (it is anchored where the
  take-off started).
- REFERENCE: the position and yaw reference of every period and its phase
  (`codecs.phases`), stamped with that period's POSE Timestamp.
"""

from __future__ import annotations

from airobots.codecs import Reference, Waypoint, Waypoints, phase_code, ticks_from_ns
from airobots.codecs.waypoints import MAX_WAYPOINTS
from airobots.control.sequencer import Hold, Move
from airobots.control.station import StationCore, StationStep
from airobots.models import vec3
from airobots.models.mission import ContactStep

PLAN_PERIOD_NS = 2_000_000_000  # PROTOCOL.md: WAYPOINTS every 2 s and on every change


def plan_waypoints(core: StationCore) -> tuple[Waypoint, ...]:
    """The station's planned CoM path as WAYPOINTS items (NED, m, rad, s); () without a
    mission. Vertices as `StationCore.planned_path_ned_m`, with step ids and holds."""
    mission = core.mission
    if mission is None:
        return ()
    home = core.home_ned_m or vec3.vec(core.vehicle.start_position_ned_m)
    top = (home[0], home[1], home[2] - core.config.takeoff_altitude_m)
    contacts = iter(i for i, s in enumerate(mission.steps, 1) if isinstance(s, ContactStep))
    rows: list[list[float]] = [[0, *home, 0.0, 0.0], [0, *top, 0.0, 0.0]]
    here = top
    for seg in core.sequencer.segments:
        if isinstance(seg, Move):
            t = seg.target_ned_m
            here = vec3.add(here, t) if seg.relative else t
            step = 0
            if seg.phase.startswith("waypoint "):
                step = int(seg.phase.split()[-1])
            elif seg.phase == "approach":
                step = next(contacts, 0)
            rows.append([step, *here, seg.yaw_rad, 0.0])
        elif isinstance(seg, Hold) and rows[-1][0] and rows[-1][5] == 0.0:
            rows[-1][5] = seg.duration_s  # the hold at the step's point
    if mission.land:
        rows.append([0, here[0], here[1], home[2], rows[-1][4], 0.0])
    # a packet holds MAX_WAYPOINTS: a longer plan is published up to there
    return tuple(Waypoint(int(r[0]), *r[1:]) for r in rows[:MAX_WAYPOINTS])


class StationPublisher:
    """Builds the packets to publish after each station period."""

    def __init__(self, core: StationCore) -> None:
        self.core = core
        self._plan: tuple[Waypoint, ...] | None = None
        self._plan_sent_ns: int | None = None

    def packets(self, step: StationStep) -> list[Waypoints | Reference]:
        """WAYPOINTS when due (first, every 2 s of telemetry time, on a change), then the
        period's REFERENCE."""
        out: list[Waypoints | Reference] = []
        ts = ticks_from_ns(step.time_ns, 32)
        if self.core.mission is not None:
            due = self._plan_sent_ns is None or step.time_ns - self._plan_sent_ns >= PLAN_PERIOD_NS
            plan = plan_waypoints(self.core) if due or self._home_moved() else self._plan
            if due or plan != self._plan:
                assert plan is not None
                out.append(Waypoints(plan, ts))
                self._plan, self._plan_sent_ns = plan, step.time_ns
        ref = step.reference
        x, y, z = ref.pos_ned_m
        out.append(Reference(x, y, z, ref.yaw_rad, phase_code(step.phase), ts))
        return out

    def _home_moved(self) -> bool:
        """Has the plan's anchor (where the take-off started) changed since the last list?"""
        plan = self._plan
        home = self.core.home_ned_m
        if plan is None or home is None or not plan:
            return False
        return (plan[0].x_m, plan[0].y_m, plan[0].z_m) != tuple(home)
