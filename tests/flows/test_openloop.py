"""`airobots check --open-loop`: model against a "measured" flight, a wrong mass by closed form."""

from __future__ import annotations

import json
import math
import tomllib
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner
from flow_helpers import GOLDEN, copy_log

from airobots.errors import LogError
from airobots.flows.openloop import measured_state, open_loop_check
from airobots.log.reader import open_log
from airobots_cli.main import cli

HOVER = GOLDEN / "hover.mcap"
G = 9.81


@pytest.fixture(scope="module")
def measured(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A simulated flight stripped to what a real one holds: commands in, measured POSE out."""
    keep = {"WRENCH", "EEFORCE", "JOYSTICK", "POSE"}
    return copy_log(
        HOVER,
        tmp_path_factory.mktemp("openloop") / "measured.mcap",
        lambda i, dg: [dg] if dg.packet_type in keep else [],
    )


def _total_mass_kg() -> float:
    from airobots.models.scene import load_scene
    from airobots.models.vehicle import load_vehicle
    from airobots.sim import Simulator

    with Simulator(load_vehicle(), load_scene()) as sim:
        c = sim.client
        links = range(-1, c.getNumJoints(sim.body_id))
        return float(sum(c.getDynamicsInfo(sim.body_id, j)[0] for j in links))


def test_the_same_model_stays_close_over_short_horizons(measured: Path) -> None:
    report = open_loop_check(measured, every_s=1.0)
    h = {s.horizon_s: s for s in report.horizons}
    assert sorted(h) == [0.1, 0.5, 1.0]
    assert h[0.1].windows == 5  # windows at 0.01, 1.01, ... 4.01 s fit a 1 s horizon in 6 s
    # only the measured state's errors remain: rates by differences, the manipulator unmeasured
    assert h[0.1].pos_median_m < 2e-4
    assert h[0.1].pos_max_m < 5e-3  # the worst window starts the forward push at 4 s
    assert h[0.5].pos_median_m < 0.02
    assert h[1.0].pos_median_m > h[0.1].pos_median_m


def test_five_percent_more_mass_sinks_as_the_closed_form_says(
    measured: Path, tmp_path: Path
) -> None:
    """Same thrust, mass up by dm: it sinks by g dm / (m + dm) t^2 / 2 from a hover."""
    data = tomllib.loads(_vehicle_text(measured))
    body_kg = data["body"]["mass_kg"]
    heavy = tmp_path / "heavy.toml"
    heavy.write_text(f"[body]\nmass_kg = {body_kg * 1.05!r}\n", encoding="utf-8")
    total = _total_mass_kg()
    dm = 0.05 * body_kg
    # the median window is airborne, where the recorded thrust carries the recorded weight
    report = open_loop_check(measured, vehicle=heavy, every_s=1.0)
    for s in report.horizons:
        expected = 0.5 * G * dm / (total + dm) * s.horizon_s**2
        assert s.pos_median_m == pytest.approx(expected, rel=0.15), s


def _vehicle_text(path: Path) -> str:
    from airobots.log.reader import open_log

    with open_log(path) as log:
        return log.attachments["dfmav.toml"].data.decode()


def test_velocity_and_rate_by_central_differences() -> None:
    from airobots.flows.openloop import _Measured

    t = np.arange(3) * 10_000_000
    pos = np.array([[0.0, 0.0, 0.0], [0.01, -0.02, 0.005], [0.02, -0.04, 0.01]])
    yaw_rate = 0.5
    att = np.array([[0.0, 0.0, yaw_rate * k * 0.01] for k in range(3)])
    m = _Measured(t, t, pos, att)
    _, _, vel, rate = measured_state(m, 1)
    assert vel == pytest.approx([1.0, -2.0, 0.5])
    # the skew part of R^T (R(+w dt) - R(-w dt)) / (2 dt) is sin(w dt) / dt about z
    assert rate == pytest.approx([0.0, 0.0, math.sin(yaw_rate * 0.01) / 0.01], abs=1e-12)


def test_cli_open_loop_and_a_log_without_commands(measured: Path) -> None:
    runner = CliRunner()
    r = runner.invoke(cli, ["check", "--open-loop", str(measured), "--json", "--every", "2"])
    assert r.exit_code == 0, r.output
    payload = json.loads(r.output)
    assert [h["horizon_s"] for h in payload[0]["horizons"]] == [0.1, 0.5, 1.0]
    # the joystick log has no WRENCH: nothing to play against its poses
    bad = runner.invoke(cli, ["check", "--open-loop", str(GOLDEN / "joystick.mcap")])
    assert bad.exit_code == 2
    assert "no AIRobots vehicle commands" in bad.output


def test_an_imported_px4_flight_has_no_commands_to_play(shared_data: Path, tmp_path: Path) -> None:
    """A ULog carries measured poses but no AIRobots commands: both checks say so and exit 2."""
    from airobots.recorder.importers import import_file

    _, recorder = import_file(shared_data / "sample.ulg", tmp_path / "px4.mcap")
    recorder.close()
    runner = CliRunner()
    loop = runner.invoke(cli, ["check", "--open-loop", str(tmp_path / "px4.mcap")])
    assert loop.exit_code == 2
    assert "no AIRobots vehicle commands" in loop.output and "ULog" in loop.output
    refly = runner.invoke(cli, ["check", str(tmp_path / "px4.mcap")])
    assert refly.exit_code == 2 and "--open-loop" in refly.output


@pytest.mark.parametrize(
    ("every_s", "match"),
    [
        (1e-12, r"--every must be at least one control period \(10 ms\), got 1e-12 s"),
        (0.009, r"--every must be at least one control period \(10 ms\), got 0.009 s"),
        (math.nan, "--every must be a finite time > 0 s, got nan"),
        (math.inf, "--every must be a finite time > 0 s, got inf"),
        (0.0, "--every must be a finite time > 0 s, got 0.0"),
    ],
)
def test_every_below_one_control_period_or_not_finite_is_an_error(
    measured: Path, every_s: float, match: str
) -> None:
    with pytest.raises(LogError, match=match):
        open_loop_check(measured, every_s=every_s)


def test_cli_every_below_one_control_period_is_one_error_line(measured: Path) -> None:
    r = CliRunner().invoke(cli, ["check", "--open-loop", str(measured), "--every", "1e-12"])
    assert r.exit_code != 0
    assert "Traceback" not in r.output
    errors = [line for line in r.output.splitlines() if line.startswith("error:")]
    assert len(errors) == 1 and "at least one control period (10 ms)" in errors[0], r.output


def test_every_of_one_control_period_is_allowed(measured: Path, tmp_path: Path) -> None:
    with open_log(measured) as log:
        end_ns = log.start_ns + 400_000_000
    short = copy_log(  # 0.4 s of the flight: a window every 10 ms is a few dozen
        measured, tmp_path / "short.mcap", lambda i, dg: [dg] if dg.receive_time_ns < end_ns else []
    )
    report = open_loop_check(short, every_s=0.01, horizons_s=(0.1,))
    assert report.horizons[0].windows >= 20
