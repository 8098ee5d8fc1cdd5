"""The simulator's per-period reuse of what telemetry read (issue 23): the end-effector state
is read once between two periods, and the next period's first tick starts from its joint
states; the flight is the same bit for bit as without the reuse, and nothing stale is read."""

from __future__ import annotations

from airobots.models.scene import load_scene
from airobots.models.vehicle import load_vehicle
from airobots.sim.simulator import SimOptions, Simulator


def _fly(read_between: bool, periods: int = 60) -> tuple[object, ...]:
    """A lift-off with the tool pushed sideways and down (into its soft stops); telemetry
    read between periods (its joint states reused by the next period) or only at the end."""
    vehicle = load_vehicle()
    with Simulator(vehicle, load_scene()) as sim:
        weight = vehicle.body.mass_kg * 9.81
        for k in range(periods):
            sim.command_wrench((0.3, -0.2, -1.05 * weight), (0.0, 0.01, 0.0))
            sim.command_ee_force((0.2, 0.6, 0.8), 0.001 * (k % 3))
            sim.advance()
            if read_between:
                sim.telemetry()
        out = sim.telemetry()
        # not OMEGA: the gyro's noise moves on with every read
        return (out.pose, out.mstate, out.vehicle, out.ee)


def test_reading_telemetry_between_periods_leaves_the_flight_bit_identical() -> None:
    assert _fly(read_between=True) == _fly(read_between=False)


def test_minputs_reads_the_state_telemetry_read() -> None:
    with Simulator(load_vehicle(), load_scene()) as sim:
        for _ in range(3):
            sim.advance()
        telemetry = sim.telemetry()
        sim.command_joint_torques((0.02, -0.01, 0.015, 0.0))  # J^T at this position
        assert sim.ee_state() is telemetry.ee


def test_the_end_effector_state_is_read_again_after_each_period_and_reset() -> None:
    with Simulator(load_vehicle(), load_scene(), SimOptions()) as sim:
        sim.command_ee_force((0.0, 0.5, 0.5))
        first = sim.ee_state()
        assert sim.ee_state() is first  # one read between two periods
        for _ in range(5):
            sim.advance()
        moved = sim.ee_state()
        assert moved is not first
        assert moved.position_base_m != first.position_base_m
        sim.reset()
        again = sim.ee_state()
        assert again is not moved
        assert again.position_base_m == first.position_base_m
