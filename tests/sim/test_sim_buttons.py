"""The WRENCH buttons act in `SimButtons`, the protocol layer; the Simulator only holds commands."""

from __future__ import annotations

from sim_helpers import make_sim, wrench

from airobots.codecs import Button, Waypoint
from airobots.sim.buttons import SimButtons


def test_the_simulator_holds_a_wrench_and_ignores_its_buttons() -> None:
    sim = make_sim()
    try:
        sim.apply(wrench(fz=-5.0, buttons=Button.DROP_WAYPOINT))
        sim.step()
        assert sim.vehicle_command.force_frd_n == (0.0, 0.0, -5.0)
        assert not hasattr(sim, "waypoints") and not hasattr(sim, "button_listeners")
    finally:
        sim.close()


def test_press_edges_drop_waypoints_tell_listeners_and_a_global_reset_clears_them() -> None:
    sim = make_sim()
    heard: list[Button] = []
    try:
        buttons = SimButtons(sim)
        buttons.listeners.append(lambda b: heard.append(b) or f"heard {b.value}")
        v0 = buttons.waypoints_version
        events = buttons.apply(wrench(buttons=Button.DROP_WAYPOINT))
        assert events[0] == "heard 66" and events[1].startswith("waypoint 1 dropped at (")
        assert buttons.apply(wrench(buttons=Button.DROP_WAYPOINT)) == []  # held: no new edge
        buttons.apply(wrench())
        buttons.apply(wrench(buttons=Button.DROP_WAYPOINT))
        wps = buttons.waypoints
        assert [w.id for w in wps] == [1, 2] and buttons.waypoints_version == v0 + 2
        s = sim.vehicle_state()
        assert wps[1] == Waypoint(2, *s.position_ned_m, s.yaw_rad, 0.0)

        sim.command_wrench((0.0, 0.0, -25.0), (0.0, 0.0, 0.0))
        for _ in range(20):
            sim.step()
        assert sim.vehicle_state().position_ned_m[2] < -0.1  # climbing
        assert buttons.apply(wrench(fz=-25.0, buttons=Button.GLOBAL_RESET))[-1] == "global reset"
        assert buttons.waypoints == () and buttons.waypoints_version == v0 + 3
        assert sim.vehicle_command.force_frd_n == (0.0, 0.0, 0.0)  # the reset zeroes commands
        start = sim.vehicle.start_position_ned_m
        assert sim.vehicle_state().position_ned_m[:2] == start[:2]
        assert heard == [Button.DROP_WAYPOINT] * 2 + [Button.GLOBAL_RESET]
        # after a reset a new press drops waypoint 1 again
        buttons.apply(wrench())
        buttons.apply(wrench(buttons=Button.DROP_WAYPOINT))
        assert [w.id for w in buttons.waypoints] == [1]
    finally:
        sim.close()
