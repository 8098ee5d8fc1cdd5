"""`airobots diff` of a recording started later on the same flight and clock: B's packets
are A's own, so they pair unshifted (no invented clock offset, no field differs) and A's
first packets are only in A; the offset is one per sender clock, and a 16-bit channel's
offset is reported modulo its wrap as its `timestamp` field's B - A is."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest
from click.testing import CliRunner
from flow_helpers import GOLDEN, copy_log

from airobots.codecs import PacketType, decode
from airobots.codecs.facts import PACKET_FACTS
from airobots.flows.diff import DiffReport, diff_logs
from airobots.log.reader import Datagram
from airobots_cli.main import cli

HOVER = GOLDEN / "hover.mcap"
SHIFT_TICKS = 123_400  # 12.34 s: past a 16-bit wrap


def _late(seconds: float, shift_ticks: int = 0):  # type: ignore[no-untyped-def]
    """Without the first `seconds` of receive time; Timestamps `shift_ticks` later."""
    t0: list[int] = []

    def edit(i: int, dg: Datagram) -> list[Datagram]:
        if not t0:
            t0.append(dg.receive_time_ns)
        if dg.receive_time_ns - t0[0] < seconds * 1e9:
            return []
        if not (shift_ticks and dg.valid):
            return [dg]
        p = decode(dg.data)
        span = 1 << PACKET_FACTS[p.TYPE].width
        moved = dataclasses.replace(p, timestamp=(p.timestamp + shift_ticks) % span)
        return [dataclasses.replace(dg, data=moved.pack())]

    return edit


@pytest.fixture(scope="module")
def late(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    root = tmp_path_factory.mktemp("late")
    return {
        "1s": copy_log(HOVER, root / "late1.mcap", _late(1.0)),
        "3s": copy_log(HOVER, root / "late3.mcap", _late(3.0)),
        "1s_restamped": copy_log(HOVER, root / "late1r.mcap", _late(1.0, SHIFT_TICKS)),
        "restamped": copy_log(HOVER, root / "restamped.mcap", _late(0.0, SHIFT_TICKS)),
    }


def _assert_late(report: DiffReport, later: str) -> None:
    assert len(report.channels) == 6
    for c in report.channels:
        early, late_count = (c.count_a, c.count_b) if later == "B" else (c.count_b, c.count_a)
        assert late_count < early, c.channel
        only = (c.only_a, c.only_b) if later == "B" else (c.only_b, c.only_a)
        assert only == (early - late_count, 0), c.channel
        assert c.clock_offset_s == 0.0 and c.clock_modulo_s is None, c.channel
        for f in c.fields:  # B's packets are A's own: nothing differs, receive times neither
            assert f.differing == 0 and f.max_abs == 0.0, (c.channel, f)


@pytest.mark.parametrize("which", ["1s", "3s"])
def test_a_later_start_pairs_unshifted(late: dict[str, Path], which: str) -> None:
    report = diff_logs(HOVER, late[which])
    _assert_late(report, "B")
    assert report.channel("in/WRENCH").only_a == 100 if which == "1s" else 300
    text = CliRunner().invoke(cli, ["diff", str(HOVER), str(late[which])])
    assert text.exit_code == 1  # the counts differ
    assert "paired with" not in text.output and " differ" not in text.output, text.output


def test_an_earlier_start_of_b_pairs_unshifted(late: dict[str, Path]) -> None:
    _assert_late(diff_logs(late["3s"], HOVER), "A")


def test_a_later_start_on_another_clock_finds_one_offset_per_clock(
    late: dict[str, Path],
) -> None:
    """Started later and re-stamped 12.34 s: B's packets are found in A 12.34 s off, on
    every channel of both senders (16 bits: modulo 6.5536 s)."""
    report = diff_logs(HOVER, late["1s_restamped"])
    for c in report.channels:
        bits = PACKET_FACTS[PacketType[c.channel.split("/")[1]]].width
        assert round(c.clock_offset_s * 1e4) % (1 << bits) == SHIFT_TICKS % (1 << bits), c
        assert c.only_b == 0 and c.only_a == c.count_a - c.count_b, c.channel
        for f in c.fields:
            if f.field != "timestamp":
                assert f.differing == 0, (c.channel, f)


def test_a_16_bit_offset_agrees_with_its_timestamp_field(late: dict[str, Path]) -> None:
    report = diff_logs(HOVER, late["restamped"])
    for name in ("in/JOYSTICK", "out/OMEGA"):
        c = report.channel(name)
        stamp = {f.field: f for f in c.fields}["timestamp"]
        assert c.clock_modulo_s == pytest.approx(6.5536)
        # 12.34 s modulo 6.5536 s, in (-3.2768, 3.2768] s as the field's B - A
        assert round(c.clock_offset_s * 1e4) == stamp.mean == -7672, c
    pose = report.channel("out/POSE")
    assert pose.clock_offset_s == pytest.approx(12.34) and pose.clock_modulo_s is None
    text = CliRunner().invoke(cli, ["diff", str(HOVER), str(late["restamped"])]).output
    assert text.count("paired with B's Timestamps -0.7672 s off A's, modulo 6.5536 s") == 2
    assert text.count("paired with B's Timestamps +12.3400 s off A's (another") == 4
