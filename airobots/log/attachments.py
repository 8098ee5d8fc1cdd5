"""The files a log carries (MCAP attachments) and their roles: ONE rule for which
attachment is the vehicle, the scene, the mission or the gains.

A role is told by the TOML's top-level tables (a mission has `[[step]]`, a vehicle
`[body]`), then by the file name; a vehicle may share `[manipulator]` with a gains
file, so vehicle keys are looked at before gains keys.
"""

from __future__ import annotations

import tomllib
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from typing import Any

ROLES = ("vehicle", "scene", "mission", "gains")
ROLES_BY_PRECEDENCE = ("mission", "vehicle", "gains", "scene")

_KEYS: dict[str, frozenset[str]] = {
    "mission": frozenset({"step", "cruise_speed_mps", "takeoff_altitude_m", "land"}),
    "vehicle": frozenset({"body", "start", "aero", "servo", "gyro", "contact", "cameras"}),
    "gains": frozenset({"position", "attitude", "ground", "sticks", "expect"}),
    "scene": frozenset({"floor", "arena", "box", "mesh", "urdf", "gravity_m_s2"}),
}
_NAME_HINTS: dict[str, tuple[str, ...]] = {
    "vehicle": ("vehicle", "dfmav"),
    "scene": ("scene", "arena"),
    "mission": ("mission",),
    "gains": ("gains",),
}


@dataclass(frozen=True)
class Attachment:
    """A file stored in the log (vehicle, scene, mission, gains, planned path, ...)."""

    name: str
    media_type: str
    data: bytes
    log_time_ns: int


def toml_table(attachment: Attachment) -> dict[str, Any] | None:
    """The attachment parsed as TOML, None if it is not a *.toml that parses."""
    if not attachment.name.lower().endswith(".toml"):
        return None
    try:
        return tomllib.loads(attachment.data.decode("utf-8"))
    except (UnicodeDecodeError, RecursionError, tomllib.TOMLDecodeError):
        return None


def attachment_role(attachment: Attachment) -> str | None:
    """'vehicle', 'scene', 'mission', 'gains' or None for an attachment, by content then name."""
    table = toml_table(attachment)
    if table is None:
        return None
    keys = set(table)
    for role in ROLES_BY_PRECEDENCE:
        if keys & _KEYS[role]:
            return role
    lower = attachment.name.lower()
    for role, hints in _NAME_HINTS.items():
        if any(h in lower for h in hints):
            return role
    return None


def by_role(attachments: Iterable[Attachment] | Mapping[str, Attachment]) -> dict[str, Attachment]:
    """The first attachment of each role."""
    items = attachments.values() if isinstance(attachments, Mapping) else attachments
    found: dict[str, Attachment] = {}
    for att in items:
        role = attachment_role(att)
        if role is not None and role not in found:
            found[role] = att
    return found
