"""airobots.models.trajectory against values worked out by hand."""

from __future__ import annotations

import math

import numpy as np
import pytest

from airobots.models import trajectory as tr


def test_path_length_of_a_3_4_5_corner() -> None:
    pts = [[0, 0, 0], [3, 0, 0], [3, 4, 0]]
    assert tr.path_length_m(pts) == pytest.approx(7.0)
    assert tr.path_length_m([[1, 2, 3]]) == 0.0


def test_cross_track_to_an_l_shaped_path() -> None:
    path = [[0, 0, 0], [10, 0, 0], [10, 10, 0]]
    pts = [
        [5, 2, 0],  # beside the first leg: 2 m
        [-3, 4, 0],  # before the start: distance to (0, 0, 0) = 5 m
        [12, 5, -1],  # beside the second leg: sqrt(2^2 + 1^2)
        [10, 0, 0],  # on the corner
    ]
    d = tr.cross_track_m(pts, path)
    np.testing.assert_allclose(d, [2.0, 5.0, math.sqrt(5.0), 0.0], atol=1e-12)


def test_cross_track_blocks_agree_on_many_points() -> None:
    # more points than one block: a helix 0.5 m around the x axis is 0.5 m off it everywhere
    s = np.linspace(0, 40 * math.pi, 10_000)
    pts = np.stack([s / 10, 0.5 * np.cos(s), 0.5 * np.sin(s)], axis=-1)
    d = tr.cross_track_m(pts, [[0.0, 0, 0], [2 * math.pi, 0, 0], [20.0, 0, 0]])
    np.testing.assert_allclose(d, 0.5, atol=1e-12)


def test_cross_track_to_one_point_and_to_nothing() -> None:
    np.testing.assert_allclose(tr.cross_track_m([[1, 2, 2]], [[0, 0, 0]]), [3.0])
    with pytest.raises(ValueError, match="no points"):
        tr.cross_track_m([[1, 2, 2]], np.empty((0, 3)))


def test_time_aligned_error_of_a_known_offset_and_a_lag() -> None:
    # plan: 1 m/s north from t = 0 to 10 s; flight: 0.3 m east of it and 1 s late
    plan_t = np.array([0, 10_000_000_000], dtype=np.int64)
    plan_p = np.array([[0.0, 0.0, -1.0], [10.0, 0.0, -1.0]])
    t = np.arange(-2, 13) * 1_000_000_000
    flown = np.stack(
        [np.clip(t / 1e9 - 1.0, 0, 10), np.full(len(t), 0.3), np.full(len(t), -1.0)], 1
    )
    err = tr.time_aligned_error(t, flown, plan_t, plan_p)
    # only the 11 samples 0..10 s lie inside the plan's span
    assert err.time_ns.tolist() == [k * 1_000_000_000 for k in range(11)]
    # at t = 0 the flight is at 0 (clipped), on the plan: only the 0.3 m offset
    assert err.error_m[0] == pytest.approx(0.3)
    # from 1 s on it is 1 m behind and 0.3 m aside
    np.testing.assert_allclose(err.error_m[1:], math.hypot(1.0, 0.3))
    np.testing.assert_allclose(err.error_ned_m[5], [-1.0, 0.3, 0.0])
    assert err.max_m == pytest.approx(math.hypot(1.0, 0.3))
    expected_rms = math.sqrt((0.09 + 10 * (1.09)) / 11)
    assert err.rms_m == pytest.approx(expected_rms)


def test_time_aligned_error_without_overlap_is_nan() -> None:
    err = tr.time_aligned_error([0], [[0, 0, 0]], [10, 20], [[0, 0, 0], [1, 0, 0]])
    assert err.error_m.size == 0
    assert math.isnan(err.max_m) and math.isnan(err.rms_m)


def test_interpolation_keeps_ns_exact_on_large_times() -> None:
    base = 1_700_000_000_000_000_000  # a 2023 wall time in ns
    pos, inside = tr.interpolate_positions(
        [base + 1], [base, base + 2], [[0.0, 0, 0], [2e-9 * 1e9, 0, 0]]
    )
    assert inside.tolist() == [True]
    assert pos[0, 0] == pytest.approx(1.0)


def test_closest_approach_and_first_reach() -> None:
    t = np.array([0, 1, 2, 3, 4]) * 1_000_000_000
    flown = [[0, 0, 0], [1, 0, 0], [2, 0, 0], [3, 0, 0], [2, 0, 0]]
    wps = np.array([[2, 0.05, 0], [3, 1, 0], [9, 9, 9]])
    a = tr.closest_approaches(t, flown, wps, radius_m=0.1)
    assert a[0].distance_m == pytest.approx(0.05)
    assert a[0].time_ns == 2_000_000_000  # the first of the two equally close samples
    assert a[0].reached_ns == 2_000_000_000
    assert a[1].distance_m == pytest.approx(1.0) and a[1].time_ns == 3_000_000_000
    assert a[1].reached_ns is None
    assert a[2].distance_m == pytest.approx(math.sqrt(36 + 81 + 81))  # from (3, 0, 0)
    empty = tr.closest_approaches([], np.empty((0, 3)), wps[:1], 0.1)
    assert empty[0].distance_m == math.inf and empty[0].time_ns is None


def test_segments_of_a_mask() -> None:
    assert tr.segments([0, 1, 1, 0, 0, 1, 0, 1]) == [(1, 3), (5, 6), (7, 8)]
    assert tr.segments([1, 1]) == [(0, 2)]
    assert tr.segments([]) == []


def test_force_stats_by_hand() -> None:
    f = [2.0, 4.0, 4.0, 4.0, 5.0, 5.0, 7.0, 9.0, 0.05, 100.0]
    mask = [True] * 9 + [False]
    s = tr.force_stats(f, mask)
    # the textbook set 2,4,4,4,5,5,7,9 has mean 5 and std 2; plus one 0.05 N sample
    values = [2, 4, 4, 4, 5, 5, 7, 9, 0.05]
    mean = sum(values) / 9
    std = math.sqrt(sum((v - mean) ** 2 for v in values) / 9)
    assert s.mean_n == pytest.approx(mean) and s.std_n == pytest.approx(std)
    assert (s.min_n, s.max_n, s.samples, s.lost_samples) == (0.05, 9.0, 9, 1)
    assert tr.force_stats([2, 4, 4, 4, 5, 5, 7, 9]).std_n == pytest.approx(2.0)
    assert tr.force_stats([]).samples == 0


def test_simplify_keeps_corners_within_tolerance() -> None:
    # a dense L: 1001 points north, then 1001 east, with 0.02 mm of noise
    rng = np.random.default_rng(1)
    leg = np.linspace(0, 10, 1001)
    path = np.concatenate(
        [np.stack([leg, 0 * leg, 0 * leg], 1), np.stack([10 + 0 * leg, leg, 0 * leg], 1)]
    )
    path[1:-1] += rng.uniform(-2e-5, 2e-5, path[1:-1].shape)
    simple = tr.simplify_polyline(path, 1e-4)
    assert len(simple) < 20
    assert tr.cross_track_m(path, simple).max() <= 1e-4
    np.testing.assert_allclose(simple[[0, -1]], path[[0, -1]])


def test_cross_track_with_many_segments_is_blocked_the_same() -> None:
    rng = np.random.default_rng(2)
    path = np.cumsum(rng.normal(size=(1500, 3)), axis=0)
    pts = rng.normal(size=(8, 3)) * 10
    # 1499 segments: more than one block of segments (_PAIRS // _BLOCK = 1)
    brute = np.array(
        [min(tr.cross_track_m([p], path[k : k + 2])[0] for k in range(1499)) for p in pts[:8]]
    )
    np.testing.assert_allclose(tr.cross_track_m(pts[:8], path), brute, atol=1e-12)


def test_cross_track_temporaries_stay_small_for_a_long_plan() -> None:
    """A window of POSE samples against a 30-minute patrol's plan (330 segments, and more):
    the temporaries of one block are ~100 B a point-segment pair, 0.4 MB at _PAIRS; 1M
    pairs (100 MB) was a replay's and a compare's peak."""
    import tracemalloc

    rng = np.random.default_rng(3)
    path = np.cumsum(rng.normal(size=(1000, 3)), axis=0)
    pts = rng.normal(size=(tr._BLOCK, 3)) * 10
    tracemalloc.start()
    try:
        tracemalloc.reset_peak()
        base = tracemalloc.get_traced_memory()[0]
        tr.cross_track_m(pts, path)
        peak = tracemalloc.get_traced_memory()[1] - base
    finally:
        tracemalloc.stop()
    assert peak < 10e6, f"cross_track_m: {peak / 1e6:.0f} MB of temporaries"
