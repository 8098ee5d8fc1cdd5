"""The one time base: wrapped timestamps unwrapped and anchored to POSE at each moment."""

from __future__ import annotations

import struct

import numpy as np
import pytest

from airobots.codecs import fragment_frame
from airobots.codecs.timestamps import TICK_NS
from airobots.log.timebase import (
    Anchor,
    ImageClock,
    anchor_of,
    channel_sim_ns,
    image_header,
    sim_clocks,
    unwrap_ticks,
    wrap_period_ns,
)

PERIOD_NS = 10_000_000  # one control period
WRAP16_NS = wrap_period_ns(16)


def _lockstep(n: int, wall_per_step_ns: int, t0_ns: int = 1_700_000_000 * 10**9) -> Anchor:
    """POSE of a lockstep flight that runs `PERIOD_NS / wall_per_step_ns` times real time."""
    sim = (np.arange(n, dtype=np.int64) + 1) * PERIOD_NS
    log = t0_ns + np.arange(n, dtype=np.int64) * wall_per_step_ns
    return Anchor(log, sim)


def _ticks(sim_ns: np.ndarray, bits: int) -> np.ndarray:
    return (sim_ns // TICK_NS) % (1 << bits)


def test_wrap_period_of_16_bits_is_6_5536_s() -> None:
    assert wrap_period_ns(16) == 6_553_600_000


@pytest.mark.parametrize("speed", [0.5, 1.0, 50.0, 400.0])
def test_16_bit_channel_sits_on_pose_at_any_speed(speed: float) -> None:
    """The median offset drifted by whole wraps when lockstep ran faster than real time."""
    anchor = _lockstep(6000, round(PERIOD_NS / speed))  # 60 s of flight, nine wraps
    # OMEGA goes out with each POSE, 50 us later
    log = anchor.log_ns + 50_000
    sim = channel_sim_ns(_ticks(anchor.sim_ns, 16), 16, log, anchor)
    np.testing.assert_array_equal(sim, anchor.sim_ns)


def test_16_bit_channel_that_starts_late_gets_its_epoch() -> None:
    anchor = _lockstep(6000, PERIOD_NS // 20)
    part = slice(3000, 6000)  # a channel first heard at 30 s sim, four wraps in
    sim = channel_sim_ns(_ticks(anchor.sim_ns[part], 16), 16, anchor.log_ns[part], anchor)
    np.testing.assert_array_equal(sim, anchor.sim_ns[part])


def test_a_silence_longer_than_a_wrap_is_bridged_by_pose() -> None:
    """The channel's own sequence cannot see a wrap in a 12 s silence; POSE can."""
    anchor = _lockstep(6000, PERIOD_NS // 7)
    keep = np.r_[0:1000, 2200:6000]  # nothing from 10 s to 22 s
    sim = channel_sim_ns(_ticks(anchor.sim_ns[keep], 16), 16, anchor.log_ns[keep], anchor)
    np.testing.assert_array_equal(sim, anchor.sim_ns[keep])


def test_pause_moves_the_offset_and_the_channel_follows() -> None:
    """Paused for 30 s of wall time: sim minus log jumps; each sample takes the offset of
    its own moment."""
    a = _lockstep(4000, PERIOD_NS)
    log = a.log_ns.copy()
    log[2000:] += 30 * 10**9
    anchor = Anchor(log, a.sim_ns)
    sim = channel_sim_ns(_ticks(a.sim_ns, 16), 16, log + 1_000, anchor)
    np.testing.assert_array_equal(sim, a.sim_ns)


def test_reordered_datagrams_stay_in_their_epoch() -> None:
    anchor = _lockstep(2000, PERIOD_NS)
    order = np.arange(2000)
    order[[700, 701]] = order[[701, 700]]  # swapped in flight, just after a wrap
    sim = channel_sim_ns(_ticks(anchor.sim_ns[order], 16), 16, anchor.log_ns, anchor)
    np.testing.assert_array_equal(sim, anchor.sim_ns[order])


def test_32_bit_channel_keeps_its_own_time() -> None:
    anchor = _lockstep(500, PERIOD_NS // 3)
    cmd = anchor.sim_ns - PERIOD_NS  # commands stamped with the pose they answer
    sim = channel_sim_ns(_ticks(cmd, 32), 32, anchor.log_ns + 20_000, anchor)
    np.testing.assert_array_equal(sim, cmd)


def test_foreign_clock_is_placed_at_its_receive_time() -> None:
    """A joypad stamping its own clock (started 1000 s earlier) is mapped through POSE."""
    anchor = _lockstep(3000, PERIOD_NS)
    own = anchor.sim_ns + 1000 * 10**9 + 1_234_567
    log = anchor.log_ns + 3_000
    sim = channel_sim_ns(_ticks(own, 16), 16, log, anchor)
    np.testing.assert_array_equal(sim, anchor.sim_at(log))
    assert sim.min() >= anchor.start_ns and sim.max() <= anchor.end_ns


def test_without_anchor_the_unwrapped_ticks_come_back() -> None:
    ticks = np.array([65000, 65500, 100, 600])
    np.testing.assert_array_equal(
        channel_sim_ns(ticks, 16, np.arange(4), None), unwrap_ticks(ticks, 16)
    )
    assert unwrap_ticks(ticks, 16)[2] == (65536 + 100) * TICK_NS


def test_anchor_maps_both_ways_and_clips() -> None:
    anchor = _lockstep(100, PERIOD_NS // 10)
    t = anchor.log_ns[[0, 10, 99]] + 5
    np.testing.assert_array_equal(anchor.sim_at(t, clip=False), anchor.sim_ns[[0, 10, 99]] + 5)
    np.testing.assert_array_equal(anchor.log_at(anchor.sim_at(t, clip=False)), t)
    assert anchor.sim_at(t)[2] == anchor.end_ns  # past the last POSE: clipped
    before, after = anchor.log_ns[0] - 10**9, anchor.log_ns[-1] + 10**9
    np.testing.assert_array_equal(anchor.sim_at([before, after]), [anchor.start_ns, anchor.end_ns])
    assert anchor.sim_at([before], clip=False)[0] < anchor.start_ns
    assert anchor_of([], []) is None
    with pytest.raises(ValueError, match="as many"):
        Anchor(np.zeros(2, np.int64), np.zeros(3, np.int64))


def test_image_clock_takes_the_completing_fragments_timestamp() -> None:
    clock = ImageClock({0: "left", 1: "right"}.__getitem__)
    clock.pose(1_000, 100)  # sim 10 ms at log 1000 ns
    stamp = 12_345
    frags = fragment_frame(1, 7, 100, 100, bytes(100 * 100 * 4), stamp, max_payload=15_000)
    assert len(frags) > 1
    for k, frag in enumerate(frags):
        clock.fragment(5_000 + k, frag.pack())
    assert clock.sim_of("right", 5_000 + len(frags) - 1) == stamp * TICK_NS
    # no fragment at that time (raw channel filtered out): the latest POSE offset
    assert clock.sim_of("left", 9_000) == 9_000 + 100 * TICK_NS - 1_000


def test_image_header_rejects_what_is_no_fragment() -> None:
    frag = fragment_frame(2, 3, 4, 4, bytes(64), 99)[0].pack()
    assert image_header(frag) == (2, 3, 99)
    assert image_header(frag[:-1]) is None  # Length no longer matches
    assert image_header(b"\x00" * 10) is None
    pose_like = struct.pack("<11I", 44, 601, *range(9))
    assert image_header(pose_like) is None


def test_sim_clocks_anchors_every_channel_to_the_reference() -> None:
    """The reader's hook: channels by key, POSE the reference."""
    anchor = _lockstep(3000, PERIOD_NS // 50)
    series = {
        "pose": (anchor.log_ns, _ticks(anchor.sim_ns, 32), 32),
        # first heard 20 s in: its own sequence alone starts three wraps early
        "omega": (anchor.log_ns[2000:] + 10_000, _ticks(anchor.sim_ns[2000:], 16), 16),
    }
    clocks = sim_clocks(series, "pose")
    np.testing.assert_array_equal(clocks["pose"], anchor.sim_ns)
    np.testing.assert_array_equal(clocks["omega"], anchor.sim_ns[2000:])
    np.testing.assert_array_equal(
        clocks["omega"], sim_clocks(series, None)["omega"] + 3 * WRAP16_NS
    )
