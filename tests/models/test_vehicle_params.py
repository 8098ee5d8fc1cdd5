"""Vehicle file: defaults, partial files, round trip, errors that name the key."""

from __future__ import annotations

import math
from importlib import resources
from pathlib import Path

import pytest

from airobots.errors import ConfigError
from airobots.models.vehicle import VehicleParams, load_vehicle, vehicle_to_toml


def _write(tmp_path: Path, text: str, name: str = "my.toml") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def test_default_file_ships_in_the_package() -> None:
    res = resources.files("airobots") / "data" / "vehicle" / "dfmav.toml"
    assert res.is_file()
    text = res.read_text()
    # every value line carries a comment (unit, origin)
    value_lines = [
        line for line in text.splitlines() if "=" in line and not line.lstrip().startswith("#")
    ]
    assert value_lines and all("#" in line for line in value_lines)


def test_default_values() -> None:
    p = load_vehicle()
    assert p.body.mass_kg == 1.8
    assert math.isclose(p.hover_thrust_n, 1.8 * 9.81)
    assert p.aero.thrust_max_n == 30.0
    assert p.servo.alpha_max_rad == 0.35
    assert (p.servo.count_centre, p.servo.count_full) == (2048, 4096)
    assert p.gyro.omega_fs_rad_s == 8.0
    assert p.gyro.noise_density_rad_s_sqrt_hz == 0.0
    assert p.cameras.stereo.rate_hz in (10, 20)
    assert (p.cameras.stereo.width_px, p.cameras.stereo.height_px) == (320, 240)
    # landed: the feet (bottom of the bottom hull) rest on the floor at z = 0
    feet_z = p.start_position_ned_m[2] + p.body.hull_bottom_z_frd_m + p.body.hull_thickness_m / 2
    assert math.isclose(feet_z, 0.0, abs_tol=1e-15)
    # the end-effector reaches ahead of the duct
    assert p.manipulator.mount_frd_m[0] + p.manipulator.home_base_m[0] > p.body.hull_radius_m


def test_vane_geometry_from_the_file() -> None:
    p = load_vehicle()
    r = p.aero.vane_positions_frd_m
    t = p.aero.vane_lift_dirs_frd
    assert r.shape == t.shape == (8, 3)
    rv, hv = p.aero.vane_radius_m, p.aero.vane_z_frd_m
    for i in range(8):
        psi = math.radians(45.0 * i)
        assert r[i] == pytest.approx([rv * math.cos(psi), rv * math.sin(psi), hv], abs=1e-15)
        assert t[i] == pytest.approx([-math.sin(psi), math.cos(psi), 0.0], abs=1e-15)


def test_round_trip_through_toml(tmp_path: Path) -> None:
    p = load_vehicle(overrides={"body.mass_kg": 2.25, "cameras.operator.mode": "chase"})
    text = vehicle_to_toml(p)
    back = load_vehicle(_write(tmp_path, text, "effective.toml"))
    assert back == p
    assert isinstance(back, VehicleParams)
    assert vehicle_to_toml(back) == text


def test_partial_file_takes_the_rest_from_the_default(tmp_path: Path) -> None:
    path = _write(tmp_path, "[body]\nmass_kg = 2\n[gyro]\nseed = 7\n")
    p = load_vehicle(path)
    d = load_vehicle()
    assert p.body.mass_kg == 2.0 and isinstance(p.body.mass_kg, float)
    assert p.gyro.seed == 7
    assert p.body.inertia_kg_m2 == d.body.inertia_kg_m2
    assert p.aero == d.aero and p.manipulator == d.manipulator


def test_not_landed_keeps_the_given_height(tmp_path: Path) -> None:
    path = _write(tmp_path, "[start]\nlanded = false\nposition_ned_m = [1, 2, -1.5]\n")
    assert load_vehicle(path).start_position_ned_m == (1.0, 2.0, -1.5)


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ("[body]\nmas_kg = 2.0\n", r"unknown key 'body\.mas_kg' in .*my\.toml"),
        ("[bogus]\nx = 1\n", r"unknown table 'bogus' in .*my\.toml"),
        ("[cameras.stereo]\nfoo = 1\n", r"unknown key 'cameras\.stereo\.foo'"),
        ("[body]\nmass_kg = 'heavy'\n", r"'body\.mass_kg' in .*my\.toml must be a number"),
        ("[body]\nmass_kg = true\n", r"'body\.mass_kg' .* must be a number, got a boolean"),
        ("[body]\nmass_kg = -1.0\n", r"'body\.mass_kg' .* must be > 0"),
        ("[body]\ninertia_kg_m2 = [0.1, 0.1]\n", r"'body\.inertia_kg_m2' .* 3 elements"),
        ("[body]\ninertia_kg_m2 = [0.1, -0.1, 0.1]\n", r"'body\.inertia_kg_m2\[1\]' .* > 0"),
        ("[body]\ninertia_kg_m2 = [0.01, 0.01, 0.1]\n", r"'body\.inertia_kg_m2' .*triangle"),
        ("[body]\nhull_top_z_frd_m = 0.5\n", r"'body\.hull_top_z_frd_m'"),
        ("body = 3\n", r"'body' in .*my\.toml must be a table"),
        ("[aero]\nvane_azimuth_deg = [0, 90]\n", r"'aero\.vane_azimuth_deg' .* 8 elements"),
        ("[aero]\nvane_z_frd_m = -0.1\n", r"'aero\.vane_z_frd_m'.*below the CoM"),
        ("[aero]\nthrust_max_n = 10.0\n", r"'aero\.thrust_max_n' .* exceed the hover thrust"),
        ("[servo]\ncount_centre = 1000\n", r"'servo\.count_centre'"),
        ("[gyro]\nseed = 1.5\n", r"'gyro\.seed' .* must be an integer"),
        ("[start]\nlanded = 'yes'\n", r"'start\.landed' .* true or false"),
        ("[cameras.stereo]\nrate_hz = 15\n", r"'cameras\.stereo\.rate_hz' .* one of 10, 20"),
        ("[cameras.operator]\nmode = 'top'\n", r"'cameras\.operator\.mode' .* one of 'front'"),
        ("[cameras.stereo]\nnear_m = 40.0\n", r"'cameras\.stereo\.near_m' .* < far_m"),
        ("[contact]\nrestitution = 1.5\n", r"'contact\.restitution' .* <= 1"),
        (
            "[manipulator]\nworkspace_radius_m = 0.2\n",
            r"'manipulator\.workspace_\*'.*not reachable",
        ),
        ("[manipulator]\nhome_base_m = [0.3, 0, 0]\n", r"'manipulator\.home_base_m'"),
        ("[body]\nmass_kg = inf\n", r"'body\.mass_kg' .* finite"),
    ],
)
def test_bad_files_name_the_key(tmp_path: Path, text: str, match: str) -> None:
    with pytest.raises(ConfigError, match=match):
        load_vehicle(_write(tmp_path, text))


def test_unreadable_files(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="no such file"):
        load_vehicle(tmp_path / "absent.toml")
    with pytest.raises(ConfigError, match="not valid TOML"):
        load_vehicle(_write(tmp_path, "[body\nmass_kg = 1\n"))


def test_overrides() -> None:
    p = load_vehicle(overrides={"gyro.noise_density_rad_s_sqrt_hz": 2e-4, "start": {"yaw_rad": 1}})
    assert p.gyro.noise_density_rad_s_sqrt_hz == 2e-4
    assert p.start.yaw_rad == 1.0
    with pytest.raises(ConfigError, match=r"unknown key 'gyro\.omega_fs' in overrides"):
        load_vehicle(overrides={"gyro.omega_fs": 4.0})


def test_overrides_apply_over_a_file(tmp_path: Path) -> None:
    path = _write(tmp_path, "[body]\nmass_kg = 2.0\n")
    p = load_vehicle(path, overrides={"gyro.seed": 3})
    assert (p.body.mass_kg, p.gyro.seed) == (2.0, 3)


def test_focal_length_from_fov(tmp_path: Path) -> None:
    p = load_vehicle(overrides={"cameras.stereo.fov_deg": 90.0})
    # tan(45 deg) = 1: the focal length is half the image height
    assert math.isclose(p.cameras.stereo.focal_px, p.cameras.stereo.height_px / 2)
