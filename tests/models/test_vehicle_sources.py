"""Every value of the default vehicle file says where it comes from."""

from __future__ import annotations

import re
import tomllib
from pathlib import Path

import airobots

DFMAV = Path(airobots.__file__).parent / "data" / "vehicle" / "dfmav.toml"
SOURCES = ("seed", "PROTOCOL", "estimate", "derived", "setting", "measurement")
VALUE = re.compile(r"^(\w+)\s*=\s*[^#]+#\s*\[(\w+)\]")


def test_each_value_is_labelled_with_its_source() -> None:
    text = DFMAV.read_text(encoding="utf-8")
    keys = [line.split("=")[0].strip() for line in text.splitlines() if re.match(r"^\w+\s*=", line)]
    labelled = {}
    for line in text.splitlines():
        m = VALUE.match(line)
        if m is not None:
            labelled[m.group(1)] = m.group(2)
    unlabelled = [k for k in keys if k not in labelled]
    assert unlabelled == [], f"dfmav.toml values without a [source] label: {unlabelled}"
    assert set(labelled.values()) <= set(SOURCES), set(labelled.values()) - set(SOURCES)
    n_values = sum(len(leaves) for leaves in _tables(tomllib.loads(text)))
    assert len(keys) == n_values  # one line a value: none hides on a continuation line


def test_the_numbers_the_seed_does_not_give_are_estimates() -> None:
    labels = {}
    section = ""
    for line in DFMAV.read_text(encoding="utf-8").splitlines():
        if line.startswith("["):
            section = line.strip("[]")
        m = VALUE.match(line)
        if m is not None:
            labels[f"{section}.{m.group(1)}"] = m.group(2)
    for key in (
        "body.mass_kg",
        "aero.thrust_max_n",
        "servo.alpha_max_rad",
        "body.hull_radius_m",
        "aero.vane_azimuth_deg",
        "cameras.stereo.width_px",
        "cameras.stereo.height_px",
    ):
        assert labels[key] == "estimate", key


def _tables(table: dict) -> list[dict]:
    """The innermost tables (the leaf values' parents) of a parsed TOML table."""
    leaves = {k: v for k, v in table.items() if not isinstance(v, dict)}
    out = [leaves] if leaves else []
    for v in table.values():
        if isinstance(v, dict):
            out.extend(_tables(v))
    return out
