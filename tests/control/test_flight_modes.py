"""The button table drives the modes as PROTOCOL.md (seed table 1) says."""

from __future__ import annotations

import pytest

from airobots.control.modes import Action, FlightMode, ModeMachine

M = FlightMode


def _run(buttons: list[int], touched_down_at: int | None = None) -> list[FlightMode]:
    machine = ModeMachine()
    modes = []
    for i, b in enumerate(buttons):
        machine.update(b, touched_down=touched_down_at is not None and i >= touched_down_at)
        modes.append(machine.mode)
    return modes


def test_start_take_off_land_stop() -> None:
    seq = [0, 8, 0, 160, 160, 0, 1, 1, 16, 16, 16, 0, 80]
    modes = _run(seq, touched_down_at=10)
    assert modes == [
        M.ENGINE_OFF,
        M.IDLE,  # start engine
        M.IDLE,
        M.TAKE_OFF,  # take off held
        M.TAKE_OFF,
        M.FREE_FLIGHT,  # released: hold position
        M.AUTO,  # automatic mode held
        M.AUTO,
        M.LANDING,  # landing held (straight from auto: a new exact value is an edge)
        M.LANDING,
        M.IDLE,  # touchdown
        M.IDLE,
        M.ENGINE_OFF,  # stop engine
    ]


def test_held_modes_end_on_release_and_hold_where_the_vehicle_is() -> None:
    machine = ModeMachine()
    for b in (8, 0, 160, 0, 1):
        machine.update(b)
    assert machine.mode is M.AUTO
    tr = machine.update(0)
    assert tr is not None and tr.after is M.FREE_FLIGHT and Action.HOLD_HERE in tr.actions
    machine.update(16)
    assert machine.mode is M.LANDING
    tr = machine.update(0)
    assert tr is not None and tr.after is M.FREE_FLIGHT and Action.HOLD_HERE in tr.actions


@pytest.mark.parametrize("button", [160, 1, 16])
def test_nothing_flies_before_the_engine_starts(button: int) -> None:
    assert _run([button, 0, button]) == [M.ENGINE_OFF] * 3


def test_take_off_needs_the_engine_idling_and_auto_needs_free_flight() -> None:
    # automatic mode pressed on the ground does nothing; take off from IDLE only
    assert _run([8, 0, 1, 0, 160]) == [M.IDLE, M.IDLE, M.IDLE, M.IDLE, M.TAKE_OFF]


def test_stop_engine_and_global_reset_cut_the_engine_from_any_mode() -> None:
    assert _run([8, 0, 160, 80])[-1] is M.ENGINE_OFF
    machine = ModeMachine()
    for b in (8, 0, 160, 0, 1):
        machine.update(b)
    tr = machine.update(32)
    assert tr is not None and tr.after is M.ENGINE_OFF and Action.GLOBAL_RESET in tr.actions


def test_landing_reset_puts_the_station_back_on_the_ground() -> None:
    # the simulator answers 48 by setting the vehicle down where it is, engine off
    machine = ModeMachine()
    for b in (8, 0, 160, 0, 16):
        machine.update(b)
    assert machine.mode is M.LANDING
    tr = machine.update(48)
    assert tr is not None and tr.after is M.IDLE and Action.RESET_REFERENCES in tr.actions
    assert machine.update(0) is None


def test_one_shot_actions_fire_on_the_press_edge_only() -> None:
    machine = ModeMachine()
    machine.update(8)
    tr = machine.update(2)
    assert tr is not None and tr.actions == (Action.RESET_REFERENCES,)
    assert machine.update(2) is None  # held: no second reset
    tr = machine.update(256)  # IMU reset on the ground
    assert tr is not None and tr.actions == (Action.IMU_RESET,)
    for b in (0, 160, 0):
        machine.update(b)
    assert machine.mode is M.FREE_FLIGHT
    tr = machine.update(256)  # in the air the gyro is not still: ignored
    assert tr is None or Action.IMU_RESET not in tr.actions


def test_simulator_buttons_change_no_mode() -> None:
    machine = ModeMachine()
    machine.update(8)
    for b in (64, 65, 66, 68):
        assert machine.update(b) is None
        assert machine.mode is M.IDLE
