"""The protocol's WRENCH buttons acting on a `Simulator`, and the waypoints they drop.

The physics model takes commands and offers `reset()`, `landing_reset()` and
its state; what a button press means is protocol (PROTOCOL.md, buttons), so it
lives here, used alike by the UDP server and the in-process lockstep link.
"""

from __future__ import annotations

from collections.abc import Callable

from airobots.codecs import Button, ButtonEdges, Packet, Waypoint, Wrench
from airobots.sim.simulator import Simulator

# called with every button press edge; may return an event line for the log
ButtonListener = Callable[[Button], str | None]


class SimButtons:
    """Command packets into a `Simulator`, with WRENCH press edges acted on.

    Global reset (32), landing reset (48), drop waypoint (66); `listeners`
    (the cameras' view switch) hear every press edge first. `waypoints_version`
    changes with the waypoint list, so a sender knows when to send it again.
    """

    def __init__(self, sim: Simulator) -> None:
        self.sim = sim
        self.listeners: list[ButtonListener] = []
        self.waypoints_version = 0
        self._waypoints: list[Waypoint] = []
        self._edges = ButtonEdges()
        self._next_waypoint_id = 1

    @property
    def waypoints(self) -> tuple[Waypoint, ...]:
        """Waypoints dropped so far (button 66), cleared by a global reset."""
        return tuple(self._waypoints)

    def apply(self, packet: Packet) -> list[str]:
        """Hand one command packet to the simulator, then act on a press edge; event lines."""
        self.sim.apply(packet)
        if not isinstance(packet, Wrench):
            return []
        action = self._edges.update(packet.buttons)
        if action is None:
            return []
        events = [line for f in self.listeners if (line := f(action)) is not None]
        return events + self._act(action)

    def reset(self) -> None:
        """The global reset (button or SIMCTL): the simulator's, waypoints and edges cleared."""
        self._edges.reset()
        self._waypoints.clear()
        self._next_waypoint_id = 1
        self.waypoints_version += 1
        self.sim.reset()

    def _act(self, action: Button) -> list[str]:
        if action == Button.GLOBAL_RESET:
            self.reset()
            return ["global reset"]
        if action == Button.LANDING_RESET:
            self.sim.landing_reset()
            return ["landing reset"]
        if action == Button.DROP_WAYPOINT:
            s = self.sim.vehicle_state()
            x, y, z = s.position_ned_m
            wp = Waypoint(self._next_waypoint_id, x, y, z, s.yaw_rad, 0.0)
            self._next_waypoint_id += 1
            self._waypoints.append(wp)
            self.waypoints_version += 1
            return [f"waypoint {wp.id} dropped at ({x:.3f}, {y:.3f}, {z:.3f}) m NED"]
        return []


__all__ = ["ButtonListener", "SimButtons"]
