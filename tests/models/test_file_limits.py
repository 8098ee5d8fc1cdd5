"""Nothing that cannot fly is loaded: finite numbers, positions inside the int32 wire
range (1e-6 m), contact forces within the vehicle's and tool's limits, and an
explicit start altitude is where the vehicle starts. One line names file, key, value."""

from __future__ import annotations

from pathlib import Path

import pytest
from click.testing import CliRunner

from airobots.control.station_files import make_station
from airobots.errors import ConfigError
from airobots.models.mission import load_mission
from airobots.models.scene import load_scene
from airobots.models.tomlconfig import WIRE_POSITION_MAX_M, read_toml
from airobots.models.vehicle import load_vehicle
from airobots_cli.main import cli

MISSION = """
name = "m"
[[step]]
kind = "waypoint"
pos_ned_m = {pos}
[[step]]
kind = "contact"
wall_point_ned_m = [3.0, 0.0, -1.2]
normal_ned = [-1.0, 0.0, 0.0]
force_n = {force}
slide_ned_m = [0.0, 0.3, 0.0]
slide_speed_mps = 0.1
"""


def _mission(tmp_path: Path, pos: str = "[1.0, 0.0, -1.0]", force: str = "2.0") -> Path:
    path = tmp_path / "m.toml"
    path.write_text(MISSION.format(pos=pos, force=force))
    return path


@pytest.mark.parametrize(
    ("pos", "match"),
    [
        ("[nan, 0, -1]", r"'step\[0\].pos_ned_m\[0\]' in .*m.toml must be finite, got nan"),
        ("[0, inf, -1]", r"'step\[0\].pos_ned_m\[1\]' .* must be finite, got inf"),
        ("[0, 0, -3000.0]", r"'step\[0\].pos_ned_m\[2\]' .* within \+-2147.483647 m"),
    ],
)
def test_a_mission_position_that_cannot_fly_is_refused(
    tmp_path: Path, pos: str, match: str
) -> None:
    with pytest.raises(ConfigError, match=match):
        load_mission(_mission(tmp_path, pos=pos))


def test_a_contact_force_past_the_vehicle_and_tool_is_refused(tmp_path: Path) -> None:
    path = _mission(tmp_path, force="1e9")
    load_mission(path)  # well-formed on its own: the limit is the vehicle's and the tool's
    with pytest.raises(ConfigError, match=r"'step\[1\].force_n' in .*m.toml must be <= 4.18 N"):
        make_station(None, None, str(path), "wrench", "eeforce", False)
    make_station(None, None, str(_mission(tmp_path, force="2.0")), "wrench", "eeforce", False)


def test_the_gs_command_refuses_it_in_one_line(tmp_path: Path) -> None:
    result = CliRunner().invoke(
        cli, ["gs", "--mission", str(_mission(tmp_path, pos="[nan, 0, -1]")), "--duration", "0"]
    )
    assert result.exit_code == 1, result.output
    assert result.output.strip().count("\n") == 0 and "must be finite" in result.output


def test_a_start_position_past_the_wire_range_is_refused(tmp_path: Path) -> None:
    path = tmp_path / "v.toml"
    path.write_text("[start]\nposition_ned_m = [1e12, 0, -3]\n")
    with pytest.raises(
        ConfigError, match=r"'start.position_ned_m\[0\]' in .*v.toml must be within"
    ):
        load_vehicle(path)
    assert pytest.approx(2147.483647) == WIRE_POSITION_MAX_M


def test_an_explicit_start_altitude_is_where_the_vehicle_starts(tmp_path: Path) -> None:
    path = tmp_path / "v.toml"
    path.write_text("[start]\nposition_ned_m = [0, 0, -3]\n")
    vehicle = load_vehicle(path)
    assert not vehicle.start.landed
    assert vehicle.start_position_ned_m == (0.0, 0.0, -3.0)
    path.write_text("[start]\nposition_ned_m = [1, 2, 0]\n")  # no altitude: landed
    assert load_vehicle(path).start_position_ned_m[2] == -load_vehicle().body.landed_com_height_m
    path.write_text("[start]\nposition_ned_m = [0, 0, -3]\nlanded = true\n")  # said so
    assert load_vehicle(path).start.landed
    path.write_text("[start]\nposition_ned_m = [0, 0, -0.1]\n")  # feet in the floor
    with pytest.raises(ConfigError, match="puts the feet below the floor"):
        load_vehicle(path)


def test_scene_positions_stay_in_the_wire_range(tmp_path: Path) -> None:
    path = tmp_path / "s.toml"
    path.write_text("[[box]]\nsize_m = [1, 1, 1]\ncenter_ned_m = [0, 5e9, -1]\n")
    with pytest.raises(ConfigError, match=r"'box\[0\].center_ned_m\[1\]' in .*s.toml"):
        load_scene(path)


def test_toml_nested_3000_deep_is_one_config_error(tmp_path: Path) -> None:
    path = tmp_path / "deep.toml"
    path.write_text("a = " + "[" * 3000 + "1" + "]" * 3000 + "\n")
    with pytest.raises(ConfigError, match="nested too deep"):
        read_toml(path)
    path.write_text("a = " + "[" * 40 + "1" + "]" * 40 + "\n")  # parses, but no config
    with pytest.raises(ConfigError, match="nested over 32 deep"):
        read_toml(path)


@pytest.mark.parametrize(
    ("text", "match"),
    [
        # the weight is no number: the mass is wrong, whatever the fan gives
        (
            "[body]\nmass_kg = 1e308\n",
            r"^'body\.mass_kg' in .*v\.toml is out of range, got 1e\+308",
        ),
        # the file gives only the mass: it is to blame, not the default thrust
        (
            "[body]\nmass_kg = 4.0\n",
            r"^'body\.mass_kg' in .*v\.toml is out of range, got 4\.0: .*30",
        ),
        ("[aero]\nthrust_max_n = 10.0\n", r"^'aero\.thrust_max_n' in .*v\.toml .*, got 10\.0$"),
        (
            "[body]\nhull_bottom_z_frd_m = -0.9\n",
            r"^'body\.hull_bottom_z_frd_m' in .*v\.toml is out of range, got -0\.9: "
            r"hull_top_z_frd_m must be above .* \(hull_top_z_frd_m = -0\.\d+\)$",
        ),
        (
            "[body]\nhull_top_z_frd_m = 0.5\n",
            r"^'body\.hull_top_z_frd_m' in .*v\.toml must be above .*, got 0\.5 \(",
        ),
        ("[servo]\ncount_full = 1000\n", r"^'servo\.count_full' in .*v\.toml .*, got 1000: "),
        ("[cameras.stereo]\nfar_m = 0.001\n", r"^'cameras\.stereo\.far_m' in .*, got 0\.001: "),
        (
            "[manipulator]\nworkspace_radius_m = 0.2\n",
            r"not reachable by the delta \(.*workspace_radius_m = 0\.2\)$",
        ),
    ],
)
def test_a_vehicle_check_between_keys_names_the_key_the_file_gives(
    tmp_path: Path, text: str, match: str
) -> None:
    path = tmp_path / "v.toml"
    path.write_text(text)
    with pytest.raises(ConfigError, match=match):
        load_vehicle(path)


@pytest.mark.parametrize(
    ("normal", "slide", "match"),
    [
        (
            "[0, 0, 0]",
            "[0, 0.3, 0]",
            r"^'step\[1\]\.normal_ned' in .*m\.toml must not be zero, got \[0",
        ),
        (
            "[1e308, 1e308, 0]",
            "[0, 0, 0.3]",
            r"^'step\[1\]\.normal_ned' in .*m\.toml is out of range",
        ),
        (
            "[-1, 0, 0]",
            "[0.3, 0, 0]",
            r"^'step\[1\]\.slide_ned_m' in .*m\.toml must lie along the wall "
            r".*got \[0\.3, 0\.0, 0\.0\]",
        ),
    ],
)
def test_a_contact_geometry_error_names_the_file_and_value(
    tmp_path: Path, normal: str, slide: str, match: str
) -> None:
    path = _mission(tmp_path)
    text = path.read_text().replace("[-1.0, 0.0, 0.0]", normal).replace("[0.0, 0.3, 0.0]", slide)
    path.write_text(text)
    with pytest.raises(ConfigError, match=match):
        load_mission(path)
