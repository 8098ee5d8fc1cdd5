"""The pytest plugin of `airobots.testing`: a golden log as a test in a few lines."""

from __future__ import annotations

from pathlib import Path

import pytest
from flow_helpers import GOLDEN

from airobots.testing import assert_refly


def test_the_fixture_comes_with_the_package(airobots_golden) -> None:  # type: ignore[no-untyped-def]
    report = airobots_golden(GOLDEN / "waypoints.mcap", exact=True)
    assert report.ok and report.route == "closed"


def test_a_diverging_log_fails_with_the_first_divergence(tmp_path: Path) -> None:
    heavy = tmp_path / "heavy.toml"
    heavy.write_text("[body]\nmass_kg = 2.2\n", encoding="utf-8")
    # closed loop the station's servo commands or the flight show it first
    first = r"first divergence: (POSE|OMEGA|MSTATE|CINPUTS|MINPUTS) at"
    with pytest.raises(AssertionError, match=first):
        assert_refly(GOLDEN / "cinputs.mcap", vehicle=heavy)


def test_an_unreadable_log_fails_too(tmp_path: Path) -> None:
    with pytest.raises(AssertionError, match="cannot open"):
        assert_refly(tmp_path / "absent.mcap")
