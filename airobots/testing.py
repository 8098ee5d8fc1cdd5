"""pytest plugin: run a golden log as a regression test in a few lines.

Installed with the package (entry point `pytest11`), so in any suite::

    def test_hover_still_flies(airobots_golden):
        airobots_golden("flights/hover.mcap", exact=True)

or without the fixture::

    from airobots.testing import assert_refly

    def test_contact():
        report = assert_refly("flights/contact.mcap", tolerance_pos_m=0.005)
        assert report.channels[0].compared > 100

`assert_refly` re-flies the log in a fresh lockstep simulator (as
`airobots check` does: closed loop, ground station included, where the log
carries it) and raises AssertionError with the check's summary,
first divergence included, when it goes past the tolerances.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from typing import TYPE_CHECKING

import pytest

if TYPE_CHECKING:
    from airobots.flows.check import CheckReport

# pytest loads this plugin in every session: the simulator is imported only when used
GoldenCheck = Callable[..., "CheckReport"]


def assert_refly(
    path: str | os.PathLike[str],
    *,
    tolerance_pos_m: float | None = None,
    tolerance_att_rad: float | None = None,
    tolerance_rate_rad_s: float | None = None,
    tolerance_force_n: float | None = None,
    exact: bool = False,
    vehicle: str | os.PathLike[str] | None = None,
    route: str = "auto",
) -> CheckReport:
    """Re-fly the log at `path`; raise AssertionError unless it matches (m, rad, rad/s, N).

    A tolerance left None is `airobots check`'s default (`flows.check.Tolerances`);
    `route` is 'auto', 'closed' or 'open' as `airobots check --route`. A log that
    cannot be re-flown (unreadable, nothing to compare) fails too. Returns the
    report for further assertions.
    """
    from airobots.flows.check import Tolerances, check_log

    given = {
        "pos_m": tolerance_pos_m,
        "att_rad": tolerance_att_rad,
        "rate_rad_s": tolerance_rate_rad_s,
        "force_n": tolerance_force_n,
    }
    tol = Tolerances(**{k: v for k, v in given.items() if v is not None})
    report = check_log(path, tol, exact=exact, vehicle=vehicle, route=route)
    if report.exit_code != 0:
        raise AssertionError("\n".join(report.lines()))
    return report


@pytest.fixture
def airobots_golden() -> GoldenCheck:
    """`assert_refly` as a fixture: `airobots_golden(path, exact=True)`."""
    return assert_refly
