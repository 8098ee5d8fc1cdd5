"""Shared fixtures: the repository paths and the real logs in ../shared/data."""

from __future__ import annotations

from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
GOLDEN = REPO / "tests" / "golden"


def _shared_data() -> Path:
    for candidate in (REPO.parent / "shared" / "data", Path("/work/shared/data")):
        if candidate.is_dir():
            return candidate
    return REPO.parent / "shared" / "data"


SHARED_DATA = _shared_data()


@pytest.fixture
def golden_dir() -> Path:
    return GOLDEN


@pytest.fixture
def shared_data() -> Path:
    if not SHARED_DATA.is_dir():
        pytest.fail(f"the real logs in {SHARED_DATA} are missing")
    return SHARED_DATA


@pytest.fixture(scope="session")
def demo_flight(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """`airobots demo`'s output folder (flight.mcap, flight.rrd, summary.json), flown once for
    every test that reads it (read only: a test writes its own files under its tmp_path)."""
    from airobots.flows.demo import fly_demo

    out = tmp_path_factory.mktemp("demo")
    fly_demo(out, "wrench", "eeforce", realtime=False, gui=False)
    return out
