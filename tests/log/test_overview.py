"""The overview of a flight (`load_overview`: POSE, MSTATE's force and REFERENCE gathered
window by window into compact columns) holds the same numbers as the whole flight read at
once, so the review's layout, the plan and its errors do not change with the windows."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from airobots.codecs import PacketType
from airobots.log.flight import OVERVIEW_FIELDS, OVERVIEW_TYPES, Flight, load_flight, load_overview
from airobots.log.reader import open_log
from airobots.viewers import replay
from airobots.viewers.compare import compare_flight
from airobots.viewers.plan import log_plan
from airobots.viewers.replay import _Clock, _first_pass, _Look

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
def test_overview_by_windows_is_the_whole_flight(
    name: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    log = GOLDEN / f"{name}.mcap"
    whole = load_flight(log, images=False, types=OVERVIEW_TYPES)
    # windows of 0.7 s: many, and their edges fall between a period's packets
    overview = load_overview(log, window_s=0.7, check_crc=False)
    _same_flight(whole, overview)
    assert len(overview.channel(PacketType.POSE) or ()) > 100
    # what the review's layout and the plan's errors take from it: the same numbers
    plan = log_plan(whole)
    assert (plan is not None) == (name == "contact")
    look_a = _Look.of(whole)
    # replay's first pass: the framing gathered window by window, POSE as its clock
    monkeypatch.setattr(replay, "WINDOW_S", 0.7)
    monkeypatch.setattr(replay, "FIRST_PASS_WINDOW_S", 0.7)
    with open_log(log) as opened:
        first, look_b, _ = _first_pass(opened, None, None)
    framing_a, framing_b = look_a.framing(plan), look_b.framing(plan)
    assert framing_a is not None and framing_b is not None
    assert np.array_equal(framing_a[0], framing_b[0]) and framing_a[1] == framing_b[1]
    vehicle = whole.vehicle()
    contact_a, contact_b = look_a.tool_at_contact(vehicle), look_b.tool_at_contact(vehicle)
    if name == "contact":
        assert contact_a is not None and contact_b is not None
        assert all(np.array_equal(a, b) for a, b in zip(contact_a, contact_b, strict=True))
    else:
        assert contact_a is None and contact_b is None
    # its clock (a few samples of a simulated flight) maps times as the whole POSE does
    pose = whole.channel(PacketType.POSE)
    clock_pose = first.channel(PacketType.POSE)
    assert pose is not None and clock_pose is not None and len(clock_pose) < len(pose) // 10
    assert first.first_pose_sim_ns == whole.first_pose_sim_ns
    assert first.sim_duration_s == whole.sim_duration_s
    a, b = _Clock.of(whole), _Clock.of(first)
    probe = np.linspace(pose.time_ns[0] - 10**9, pose.time_ns[-1] + 10**9, 997).astype(np.int64)
    assert np.array_equal(a.sim_of(probe), b.sim_of(probe))
    sims = np.linspace(pose.sim_ns[0] - 10**9, pose.sim_ns[-1] + 10**9, 997).astype(np.int64)
    assert np.array_equal(a.log_of(sims), b.log_of(sims))
    assert np.array_equal(a.inside(sims), b.inside(sims))
    report_a = compare_flight(whole, plan)[0].as_dict()
    assert report_a == compare_flight(overview, log_plan(overview))[0].as_dict()


def test_overview_of_a_cropped_flight() -> None:
    log = GOLDEN / "contact.mcap"
    whole = load_flight(log, 1.0, 4.0, images=False, types=OVERVIEW_TYPES)
    _same_flight(whole, load_overview(log, 1.0, 4.0, window_s=0.5))
