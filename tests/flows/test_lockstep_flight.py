"""The in-process lockstep flight: the same inputs write the same log; the log is what flew."""

from __future__ import annotations

from pathlib import Path

import pytest

from airobots.control.modes import FlightMode
from airobots.errors import ConfigError
from airobots.flows.diff import diff_logs
from airobots.flows.lockstep_flight import StickEvent, fly_lockstep, script_pilot
from airobots.log.reader import open_log

STICKS = (StickEvent(0.0, 8), StickEvent(0.1, 0), StickEvent(0.2, 160))


def test_two_flights_of_the_same_sticks_write_the_same_datagrams(tmp_path: Path) -> None:
    a = fly_lockstep(tmp_path / "a.mcap", script_pilot(STICKS), 1.0)
    b = fly_lockstep(tmp_path / "b.mcap", script_pilot(STICKS), 1.0)
    assert a.steps == b.steps == 100
    # the engine starts on the first period's button, the take-off on the 21st
    assert a.modes_seen == (FlightMode.IDLE, FlightMode.TAKE_OFF)
    assert diff_logs(a.path, b.path).identical
    with open_log(a.path) as log:
        # one kick plus one command a period, each answered by that step's telemetry
        assert len(log.packets("WRENCH", "in")) == 100
        assert len(log.packets("POSE", "out")) == 100
        poses = log.packets("POSE").records
        assert poses["z_m"][-1] < poses["z_m"][0] - 0.05  # it took off
        assert log.metadata["airobots"]["station_vehicle_output"] == "wrench"


def test_bad_arguments() -> None:
    with pytest.raises(ConfigError, match="> 0 s"):
        fly_lockstep("unused.mcap", script_pilot(STICKS), 0.0)
    with pytest.raises(ConfigError, match="role"):
        fly_lockstep("unused.mcap", script_pilot(STICKS), 1.0, files={"vehicel": "x.toml"})


def test_the_simulator_options_travel_with_the_log(tmp_path: Path) -> None:
    """Stepped at 2 kHz, re-flown at 2 kHz: exact; the same log without its options is not."""
    from flow_helpers import copy_log

    from airobots.flows.check import check_log
    from airobots.sim import SimOptions

    flight = fly_lockstep(
        tmp_path / "2khz.mcap",
        script_pilot(STICKS),
        1.0,
        sim_options=SimOptions(physics_substeps=4),
    )
    assert check_log(flight.path, exact=True).exit_code == 0
    bare = copy_log(flight.path, tmp_path / "bare.mcap", attachments=False)
    report = check_log(bare, exact=True)
    assert report.exit_code == 1
    assert any("sim_options.json" in w for w in report.warnings)


def test_a_flight_cut_short_keeps_the_earlier_log_and_its_own_beside(tmp_path: Path) -> None:
    """Ctrl-C in a lockstep flight (a sweep point, check's re-fly): the log so far stays at
    its side name, readable; the file at its name (`force` replaces it) is not touched."""
    from airobots.outputs import side_path

    earlier = fly_lockstep(tmp_path / "f.mcap", script_pilot(STICKS), 0.3).path
    before = earlier.read_bytes()
    play = script_pilot(STICKS)

    def cut(last: object, time_ns: int) -> object:
        if time_ns > 500_000_000:
            raise KeyboardInterrupt
        return play(last, time_ns)  # type: ignore[arg-type]

    with pytest.raises(KeyboardInterrupt):
        fly_lockstep(earlier, cut, 1.0)  # type: ignore[arg-type]
    assert earlier.read_bytes() == before
    with open_log(side_path(earlier), warn=None) as log:
        assert log.complete and len(log.packets("POSE", "out")) == 50
