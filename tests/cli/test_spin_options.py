"""`--spin-us` of `airobots sim` and `airobots gs` reaches the loops that poll (net.ReadyWait)."""

from __future__ import annotations

from dataclasses import replace
from typing import Any

import pytest
from click.testing import CliRunner

import airobots.control.udp as gs_udp
import airobots.sim as sim_pkg
from airobots.net import free_port_offset
from airobots_cli.main import cli


@pytest.mark.parametrize(
    ("args", "expected_ns"), [([], 1_000_000), (["--spin-us", "250"], 250_000)]
)
def test_sim_spin_us_sets_the_lockstep_poll(
    monkeypatch: pytest.MonkeyPatch, args: list[str], expected_ns: int
) -> None:
    seen: dict[str, int] = {}
    real = sim_pkg.SimServer

    class Capture(real):  # type: ignore[misc,valid-type]
        def __init__(self, sim: Any, options: sim_pkg.ServerOptions, **kw: Any) -> None:
            seen["spin_ns"] = options.lockstep_spin_ns
            super().__init__(sim, replace(options, duration_ns=0), **kw)  # returns at once

    monkeypatch.setattr(sim_pkg, "SimServer", Capture)
    offset = str(free_port_offset())
    result = CliRunner().invoke(cli, ["sim", "--lockstep", "--port-offset", offset, *args])
    assert result.exit_code == 0, result.output
    assert seen == {"spin_ns": expected_ns}


@pytest.mark.parametrize(("args", "expected_ns"), [([], 1_000_000), (["--spin-us", "0"], 0)])
def test_gs_spin_us_sets_the_ground_station_poll(
    monkeypatch: pytest.MonkeyPatch, args: list[str], expected_ns: int
) -> None:
    seen: dict[str, Any] = {}

    class FakeStation:
        def __init__(self, core: Any, options: gs_udp.GroundStationOptions, **kw: Any) -> None:
            seen["spin_ns"] = options.spin_ns

        def stop(self) -> None: ...
        def kick(self) -> None: ...
        def close(self) -> None: ...

        def run(self, lockstep: bool = False) -> gs_udp.GroundStationStats:
            seen["lockstep"] = lockstep
            return gs_udp.GroundStationStats({}, {}, {}, 0, 0, 0)  # no period flown

    monkeypatch.setattr(gs_udp, "GroundStation", FakeStation)
    result = CliRunner().invoke(cli, ["gs", "--lockstep", *args])
    assert result.exit_code == 0, result.output
    assert seen == {"spin_ns": expected_ns, "lockstep": True}
