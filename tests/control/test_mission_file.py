"""Mission and gains files: the defaults load, bad files name the bad key."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from airobots.control.gains import load_gains
from airobots.errors import ConfigError
from airobots.models.mission import ContactStep, WaypointStep, load_mission


def test_default_inspection_mission() -> None:
    m = load_mission()
    assert m.name == "inspection" and m.land
    kinds = [type(s) for s in m.steps]
    # three waypoints, the contact (approach, touch, slide, retract), the return
    assert kinds == [WaypointStep] * 3 + [ContactStep, WaypointStep]
    c = m.contacts[0]
    assert c.force_n == 2.0
    assert math.dist(c.slide_ned_m, (0, 0, 0)) == pytest.approx(0.5)
    assert c.normal_ned == (-1.0, 0.0, 0.0)
    assert c.facing_yaw_rad == pytest.approx(0.0)  # tool (body +x) points north, into the wall


def _write(tmp_path: Path, text: str) -> Path:
    f = tmp_path / "m.toml"
    f.write_text(text)
    return f


def test_mission_errors_name_the_key(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="unknown key 'cruise_sped_mps'"):
        load_mission(_write(tmp_path, "cruise_sped_mps = 1.0\n"))
    with pytest.raises(ConfigError, match=r"step\[0\].pos_ned_m"):
        load_mission(_write(tmp_path, '[[step]]\nkind = "waypoint"\npos_ned_m = [1, 2]\n'))
    with pytest.raises(ConfigError, match=r"step\[0\].kind"):
        load_mission(_write(tmp_path, '[[step]]\nkind = "hover"\n'))
    contact = (
        '[[step]]\nkind = "contact"\nwall_point_ned_m = [3, 0, -1]\nnormal_ned = [-1, 0, 0]\n'
        "force_n = 2.0\nslide_speed_mps = 0.1\n"
    )
    with pytest.raises(ConfigError, match="perpendicular"):
        load_mission(_write(tmp_path, contact + "slide_ned_m = [0.5, 0, 0]\n"))
    with pytest.raises(ConfigError, match="force_n"):
        load_mission(_write(tmp_path, contact.replace("2.0", "-1.0") + "slide_ned_m = [0, 1, 0]\n"))
    with pytest.raises(ConfigError, match="not found"):
        load_mission(tmp_path / "none.toml")


def test_contact_normal_is_normalised_and_sets_the_facing_yaw(tmp_path: Path) -> None:
    text = (
        '[[step]]\nkind = "contact"\nwall_point_ned_m = [0, 3, -1]\nnormal_ned = [0, -2, 0]\n'
        "force_n = 1.5\nslide_ned_m = [0.3, 0, 0]\nslide_speed_mps = 0.1\n"
    )
    c = load_mission(_write(tmp_path, text)).contacts[0]
    assert c.normal_ned == (0.0, -1.0, 0.0)
    assert c.facing_yaw_rad == pytest.approx(math.pi / 2)  # wall to the east: face east


def test_gains_default_and_partial_override(tmp_path: Path) -> None:
    g = load_gains()
    assert g.expect.altitude_settle_s > 0
    f = tmp_path / "g.toml"
    f.write_text("[attitude]\nyaw_wn_rad_s = 2.5\n")
    assert load_gains(f).attitude.yaw_wn_rad_s == 2.5
    assert load_gains(f).attitude.roll_pitch_wn_rad_s == g.attitude.roll_pitch_wn_rad_s
    f.write_text("[attitude]\nyaw_wn = 2.5\n")
    with pytest.raises(ConfigError, match=r"attitude\.yaw_wn"):
        load_gains(f)
    f.write_text("[atitude]\nyaw_wn_rad_s = 2.5\n")
    with pytest.raises(ConfigError, match="unknown table 'atitude'"):
        load_gains(f)
    f.write_text('[attitude]\nyaw_wn_rad_s = "fast"\n')
    with pytest.raises(ConfigError, match="must be a number"):
        load_gains(f)
