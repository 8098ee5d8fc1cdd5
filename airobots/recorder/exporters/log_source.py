"""The one place where the exporters read a flight log.

Everything an exporter needs from a log goes through `open_source`: the
reader (`airobots.log.reader.open_log`, the one reader of every command) and
the vehicle the flight was flown with (its attached TOML, else the default).
"""

from __future__ import annotations

import tomllib
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

from airobots.errors import AirobotsError
from airobots.log.pieces import FlightSpec
from airobots.log.reader import FlightLog, open_log
from airobots.models.vehicle import VehicleParams, load_vehicle

__all__ = ["FlightLog", "attached_vehicle", "open_source"]


def attached_vehicle(log: FlightLog) -> VehicleParams:
    """The vehicle file attached to `log` (a *.toml with [body] and [manipulator]) that
    loads, else the shipped default vehicle."""
    for name, att in log.attachments.items():
        if not name.endswith(".toml"):
            continue
        try:
            table: dict[str, Any] = tomllib.loads(att.data.decode("utf-8"))
        except (UnicodeDecodeError, tomllib.TOMLDecodeError):
            continue
        if "body" in table and "manipulator" in table:
            try:
                return load_vehicle(None, table)
            except AirobotsError:
                continue
    return load_vehicle(None)


@contextmanager
def open_source(path: FlightSpec) -> Iterator[FlightLog]:
    """Open the flight log at `path` (a file or the set of one flight:
    `airobots.log.pieces`) for an export (LogError if missing or unreadable)."""
    with open_log(path) as log:
        yield log
