"""`airobots diff` pairs packets by their Timestamp, not by position: a re-sent packet or a
lost one is named as unpaired and shifts none of the pairs after it."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner
from flow_helpers import GOLDEN, copy_log

from airobots.codecs import Pose, decode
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
