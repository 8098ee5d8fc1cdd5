"""`airobots diff` pairs packets by their Timestamp, not by position: a re-sent packet or a
lost one is named as unpaired and shifts none of the pairs after it; a sender clock
offset between the logs is found and taken off first; an empty WAYPOINTS list pairs."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner
from flow_helpers import GOLDEN, copy_log

from airobots.codecs import PacketType, Pose, Waypoint, Waypoints, decode
from airobots.codecs.facts import PACKET_FACTS
from airobots.flows.diff import _Keys, diff_logs
from airobots.log.reader import Datagram
from airobots_cli.main import cli

HOVER = GOLDEN / "hover.mcap"
AT = 250  # the POSE re-sent, lost or moved


def _edit_pose(kind: str):  # type: ignore[no-untyped-def]
    seen = {"n": -1}

    def edit(i: int, dg: Datagram) -> list[Datagram]:
        if dg.packet_type != "POSE":
            return [dg]
        seen["n"] += 1
        if seen["n"] != AT:
            return [dg]
        if kind == "resend":  # the same datagram again, 1 ms later
            return [dg, dataclasses.replace(dg, receive_time_ns=dg.receive_time_ns + 1_000_000)]
        if kind == "lose":
            return []
        p = decode(dg.data)
        assert isinstance(p, Pose)
        return [dataclasses.replace(dg, data=dataclasses.replace(p, x_m=p.x_m + 0.5).pack())]

    return edit


@pytest.fixture(scope="module")
def edited(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    root = tmp_path_factory.mktemp("pairing")
    return {
        k: copy_log(HOVER, root / f"{k}.mcap", _edit_pose(k)) for k in ("resend", "lose", "move")
    }


def test_a_resent_packet_is_unpaired_and_shifts_nothing(edited: dict[str, Path]) -> None:
    report = diff_logs(HOVER, edited["resend"])
    pose = report.channel("out/POSE")
    assert (pose.count_a, pose.count_b) == (600, 601)
    assert (pose.only_a, pose.only_b) == (0, 1)
    (u,) = pose.unpaired
    assert (u.side, u.index) == ("B", AT + 1)
    assert u.timestamp_s == pytest.approx((AT + 1) * 0.01)  # hover's POSE n is at (n+1) 10 ms
    # by position every POSE after it would be one period off; by Timestamp none is
    for f in pose.fields:
        assert f.differing == 0, f
    assert not report.identical
    for other in report.channels:
        if other.channel != "out/POSE":
            assert not other.differs, other
    # the other way round: the re-send is only in A
    back = diff_logs(edited["resend"], HOVER).channel("out/POSE")
    assert (back.only_a, back.only_b) == (1, 0) and back.unpaired[0].side == "A"


def test_a_lost_packet_is_named_and_the_rest_pair(edited: dict[str, Path]) -> None:
    pose = diff_logs(HOVER, edited["lose"]).channel("out/POSE")
    assert (pose.count_a, pose.count_b, pose.only_a, pose.only_b) == (600, 599, 1, 0)
    assert pose.unpaired[0].index == AT
    assert all(f.differing == 0 for f in pose.fields)


def test_a_moved_packet_is_found_at_its_place(edited: dict[str, Path]) -> None:
    pose = diff_logs(HOVER, edited["move"]).channel("out/POSE")
    x = {f.field: f for f in pose.fields}["x_m"]
    assert x.differing == 1 and x.first_index == AT
    assert x.max_abs == pytest.approx(0.5, abs=1e-6)
    assert (pose.only_a, pose.only_b) == (0, 0)


def test_the_cli_names_the_unpaired_packet(edited: dict[str, Path]) -> None:
    runner = CliRunner()
    text = runner.invoke(cli, ["diff", str(HOVER), str(edited["resend"])])
    assert text.exit_code == 1
    assert "out/POSE: 600 vs 601 packets, 1 only in B" in text.output
    assert f"only in B: #{AT + 1} (Timestamp 2.5100 s" in text.output
    as_json = json.loads(
        runner.invoke(cli, ["diff", str(HOVER), str(edited["lose"]), "--json"]).output
    )
    pose = next(c for c in as_json["channels"] if c["channel"] == "out/POSE")
    assert pose["only_a"] == 1 and pose["unpaired"][0]["index"] == AT


def test_keys_unwrap_across_batches_and_count_repeats() -> None:
    """16-bit Timestamps wrap every 6.5536 s; a repeat is the next occurrence, in any batch."""
    keys = _Keys(16)
    first, u1 = keys.keys(np.array([65534, 65535, 65535], dtype="u2"))
    second, u2 = keys.keys(np.array([0, 65535, 1], dtype="u2"))
    assert list(u1) == [65534, 65535, 65535]
    assert list(u2) == [65536, 65535, 65537]  # the late 65535 is not a wrap
    occ = [int(k) & 0xFFFF for k in (*first, *second)]
    assert occ == [0, 0, 1, 0, 2, 0]
    assert len({int(k) for k in (*first, *second)}) == 6


SHIFT_TICKS = 123_400  # 12.34 s: past a 16-bit wrap (6.5536 s), so those channels wrap too


def _shifted(drop_first_pose: bool = False):  # type: ignore[no-untyped-def]
    """Every packet's Timestamp SHIFT_TICKS later (wrapped to its width): the same flight
    on a sender clock started 12.34 s earlier; optionally without the first POSE."""
    seen = {"pose": 0}

    def edit(i: int, dg: Datagram) -> list[Datagram]:
        if not dg.valid:
            return [dg]
        if dg.packet_type == "POSE":
            seen["pose"] += 1
            if drop_first_pose and seen["pose"] == 1:
                return []
        p = decode(dg.data)
        span = 1 << PACKET_FACTS[p.TYPE].width
        moved = dataclasses.replace(p, timestamp=(p.timestamp + SHIFT_TICKS) % span)
        return [dataclasses.replace(dg, data=moved.pack())]

    return edit


@pytest.fixture(scope="module")
def shifted(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    root = tmp_path_factory.mktemp("shifted")
    return {
        "all": copy_log(HOVER, root / "shifted.mcap", _shifted()),
        "lost_first": copy_log(HOVER, root / "lost_first.mcap", _shifted(drop_first_pose=True)),
    }


def _wrapped(ticks: int, bits: int) -> int:
    span, half = 1 << bits, 1 << (bits - 1)
    return half - (half - ticks) % span


def test_a_clock_offset_pairs_every_packet_and_shows_in_the_timestamps(
    shifted: dict[str, Path],
) -> None:
    report = diff_logs(HOVER, shifted["all"])
    assert len(report.channels) == 6
    for c in report.channels:
        bits = PACKET_FACTS[PacketType[c.channel.split("/")[1]]].width
        assert (c.count_a, c.count_b, c.only_a, c.only_b) == (600, 600, 0, 0), c
        # B's clock minus A's, as the channel's Timestamps can tell it (16 bits: mod 6.5536 s)
        offset = round(c.clock_offset_s * 1e4)
        assert offset % (1 << bits) == SHIFT_TICKS % (1 << bits), c.channel
        fields = {f.field: f for f in c.fields}
        stamp = fields.pop("timestamp")
        assert stamp.differing == 600 and stamp.mean == _wrapped(SHIFT_TICKS, bits), c.channel
        assert stamp.max_abs == abs(_wrapped(SHIFT_TICKS, bits))
        for f in fields.values():  # the same flight: every value pairs with itself
            assert f.differing == 0 and f.max_abs == 0.0, (c.channel, f)
    assert report.channel("out/POSE").clock_offset_s == pytest.approx(SHIFT_TICKS * 1e-4)
    text = CliRunner().invoke(cli, ["diff", str(HOVER), str(shifted["all"])])
    assert text.exit_code == 1  # the Timestamps differ
    assert "paired with B's Timestamps +12.3400 s off A's" in text.output
    assert "only in" not in text.output
    # a tolerance on the timestamps leaves nothing that differs
    same = diff_logs(HOVER, shifted["all"], {"timestamp": float(SHIFT_TICKS)})
    assert same.identical


def test_the_offset_is_found_with_the_first_packet_lost(shifted: dict[str, Path]) -> None:
    pose = diff_logs(HOVER, shifted["lost_first"]).channel("out/POSE")
    assert pose.clock_offset_s == pytest.approx(SHIFT_TICKS * 1e-4)
    assert (pose.count_a, pose.count_b, pose.only_a, pose.only_b) == (600, 599, 1, 0)
    (u,) = pose.unpaired
    assert (u.side, u.index) == ("A", 0)
    assert all(f.differing == 0 for f in pose.fields if f.field != "timestamp")


def test_the_same_clock_is_never_shifted(edited: dict[str, Path]) -> None:
    """A lost or re-sent packet near the start is a named one, not an offset of a period."""
    for kind in ("lose", "resend"):
        for c in diff_logs(HOVER, edited[kind]).channels:
            assert c.clock_offset_s == 0.0, (kind, c)


def _with_waypoints(lists: dict[int, tuple[Waypoint, ...]]):  # type: ignore[no-untyped-def]
    """After POSE #n, a WAYPOINTS datagram of lists[n] (its Timestamp the POSE's)."""
    seen = {"n": -1}

    def edit(i: int, dg: Datagram) -> list[Datagram]:
        if dg.packet_type != "POSE":
            return [dg]
        seen["n"] += 1
        if seen["n"] not in lists:
            return [dg]
        p = decode(dg.data)
        wp = Waypoints(lists[seen["n"]], p.timestamp).pack()
        later = dg.receive_time_ns + 1000
        return [
            dg,
            dataclasses.replace(dg, data=wp, packet_type="WAYPOINTS", receive_time_ns=later),
        ]

    return edit


TWO = (Waypoint(1, 0.5, 0.0, -1.0, 0.0, 1.0), Waypoint(2, 1.0, 0.0, -1.0, 0.0, 0.0))
ONE = (Waypoint(3, 0.2, 0.1, -1.0, 0.0, 0.0),)


@pytest.fixture(scope="module")
def waypoint_logs(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    root = tmp_path_factory.mktemp("waypoints")
    plans = {"empty": {100: (), 300: TWO}, "lost": {300: TWO}, "one": {100: ONE, 300: TWO}}
    return {k: copy_log(HOVER, root / f"{k}.mcap", _with_waypoints(v)) for k, v in plans.items()}


def test_an_empty_waypoints_list_is_paired_and_named(waypoint_logs: dict[str, Path]) -> None:
    # against the log that lost it: the empty list is named, the list after it pairs
    wps = diff_logs(waypoint_logs["empty"], waypoint_logs["lost"]).channel("out/WAYPOINTS")
    assert (wps.count_a, wps.count_b, wps.only_a, wps.only_b) == (2, 1, 1, 0)
    (u,) = wps.unpaired
    assert (u.side, u.index) == ("A", 0)
    assert all(f.differing == 0 for f in wps.fields), wps.fields
    # against a one-waypoint list of the same Timestamp: paired, the count differs
    wps = diff_logs(waypoint_logs["empty"], waypoint_logs["one"]).channel("out/WAYPOINTS")
    assert (wps.count_a, wps.count_b, wps.only_a, wps.only_b) == (2, 2, 0, 0)
    count = {f.field: f for f in wps.fields}["count"]
    assert (count.differing, count.first_index, count.a_value, count.b_value) == (1, 0, 0, 1)
    # and against itself: nothing differs
    assert diff_logs(waypoint_logs["empty"], waypoint_logs["empty"]).identical
