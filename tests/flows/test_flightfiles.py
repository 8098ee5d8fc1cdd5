"""The files a log carries: roles told by content, defaults with a warning, overrides."""

from __future__ import annotations

from pathlib import Path

import pytest
from flow_helpers import GOLDEN

from airobots.errors import ConfigError
from airobots.flows.flightfiles import flight_files
from airobots.log.attachments import Attachment, attachment_role
from airobots.log.reader import open_log
from airobots.models.mission import ContactStep


def _att(name: str, text: str) -> Attachment:
    return Attachment(name, "application/toml", text.encode(), 0)


@pytest.mark.parametrize(
    ("name", "text", "role"),
    [
        ("a.toml", "[body]\nmass_kg = 2.0\n", "vehicle"),
        ("b.toml", "[[box]]\nname = 'w'\n", "scene"),
        ("c.toml", "name = 'm'\n[[step]]\nkind = 'waypoint'\n", "mission"),
        ("d.toml", "[position]\nhorizontal_zeta = 1.0\n", "gains"),
        # a vehicle file that only changes the manipulator: its name tells
        ("my_vehicle.toml", "title = 'x'\n", "vehicle"),
        ("notes.txt", "[body]\n", None),
        ("broken.toml", "[body\n", None),
    ],
)
def test_roles_by_content_then_name(name: str, text: str, role: str | None) -> None:
    assert attachment_role(_att(name, text)) == role


def test_the_contact_log_flies_in_its_own_scene_with_its_mission() -> None:
    with open_log(GOLDEN / "contact.mcap") as log:
        files = flight_files(log)
    assert files.warnings == ()
    assert files.sources["scene"] == "attachment golden_scene.toml"
    wall = next(b for b in files.scene.box if b.name == "mockup_wall")
    assert wall.center_ned_m[0] == pytest.approx(1.05)
    assert files.mission is not None
    assert isinstance(files.mission.steps[0], ContactStep)


def test_a_vehicle_override_wins_and_a_missing_one_is_an_error(tmp_path: Path) -> None:
    heavy = tmp_path / "heavy.toml"
    heavy.write_text("[body]\nmass_kg = 2.5\n", encoding="utf-8")
    with open_log(GOLDEN / "hover.mcap") as log:
        assert flight_files(log, heavy).vehicle.body.mass_kg == 2.5
        with pytest.raises(ConfigError, match="not found"):
            flight_files(log, tmp_path / "nope.toml")
        bad = tmp_path / "badveh.toml"
        bad.write_text("[body]\nmass_kgg = 2.5\n", encoding="utf-8")
        with pytest.raises(ConfigError) as err:
            flight_files(log, bad)
        # the user's file is named, not the log's attachment it replaces
        assert "badveh.toml" in str(err.value) and "attached" not in str(err.value)
