"""Mission phase names <-> the REFERENCE packet's Phase code.

The ground station names its phases ('take off', 'waypoint 3', 'slide', ...):
a code is kind * 256 + number, the number being a trailing step number
('waypoint 3') or 0. Code 0 is no phase; a name of no known kind codes as 0.
"""

from __future__ import annotations

PHASE_KINDS = (
    "",
    "engine off",
    "idle",
    "take off",
    "free flight",
    "auto",
    "landing",
    "waypoint",
    "approach",
    "touch",
    "press",
    "slide",
    "retract",
)
_KIND = {name: k for k, name in enumerate(PHASE_KINDS)}
NUMBERS = 256


def phase_code(name: str) -> int:
    """The Phase code of a phase name; 0 for a name of no known kind."""
    kind, _, number = name.rpartition(" ")
    if kind in _KIND and number.isdigit() and int(number) < NUMBERS:
        return _KIND[kind] * NUMBERS + int(number)
    return _KIND.get(name, 0) * NUMBERS


def phase_name(code: int) -> str:
    """The phase name of a Phase code ('phase N' for a code of no known kind)."""
    kind, number = divmod(int(code), NUMBERS)
    if kind >= len(PHASE_KINDS):
        return f"phase {code}"
    name = PHASE_KINDS[kind]
    return f"{name} {number}" if number else name
