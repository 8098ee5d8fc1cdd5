"""The overview of a flight (`load_overview`: POSE, MSTATE's force and REFERENCE gathered
window by window into compact columns) holds the same numbers as the whole flight read at
once, so the review's layout, the plan and its errors do not change with the windows."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from airobots.codecs import PacketType
from airobots.log.flight import OVERVIEW_FIELDS, OVERVIEW_TYPES, Flight, load_flight, load_overview
from airobots.viewers.compare import compare_flight
from airobots.viewers.plan import log_plan
from airobots.viewers.replay import _framing, _tool_at_contact

GOLDEN = Path(__file__).parents[1] / "golden"


def _same_flight(whole: Flight, overview: Flight) -> None:
    assert set(overview.channels) == {k for k in whole.channels if k[0] in OVERVIEW_TYPES}
    for key, ch in overview.channels.items():
        ref = whole.channels[key]
        assert np.array_equal(ch.time_ns, ref.time_ns), key
        assert np.array_equal(ch.sim_ns, ref.sim_ns), key
        names = OVERVIEW_FIELDS[key[0]] or ref.records.dtype.names
        for name in names or ():
            assert np.array_equal(ch.records[name], ref.records[name]), (key, name)
    assert overview.events == whole.events
    assert [w.time_ns for w in overview.waypoint_lists] == [w.time_ns for w in whole.waypoint_lists]
    assert (overview.start_ns, overview.end_ns) == (whole.start_ns, whole.end_ns)


@pytest.mark.parametrize("name", ["contact", "hover"])
def test_overview_by_windows_is_the_whole_flight(name: str) -> None:
    log = GOLDEN / f"{name}.mcap"
    whole = load_flight(log, images=False, types=OVERVIEW_TYPES)
    # windows of 0.7 s: many, and their edges fall between a period's packets
    overview = load_overview(log, window_s=0.7, check_crc=False)
    _same_flight(whole, overview)
    assert len(overview.channel(PacketType.POSE) or ()) > 100
    # what the review's layout and the plan's errors take from it: the same numbers
    plan = log_plan(whole)
    assert (plan is not None) == (name == "contact")
    framing_a, framing_b = _framing(whole, plan), _framing(overview, plan)
    assert framing_a is not None and framing_b is not None
    assert np.array_equal(framing_a[0], framing_b[0]) and framing_a[1] == framing_b[1]
    contact_a, contact_b = _tool_at_contact(whole), _tool_at_contact(overview)
    if name == "contact":
        assert contact_a is not None and contact_b is not None
        assert all(np.array_equal(a, b) for a, b in zip(contact_a, contact_b, strict=True))
    report_a = compare_flight(whole, plan)[0].as_dict()
    assert report_a == compare_flight(overview, log_plan(overview))[0].as_dict()


def test_overview_of_a_cropped_flight() -> None:
    log = GOLDEN / "contact.mcap"
    whole = load_flight(log, 1.0, 4.0, images=False, types=OVERVIEW_TYPES)
    _same_flight(whole, load_overview(log, 1.0, 4.0, window_s=0.5))
