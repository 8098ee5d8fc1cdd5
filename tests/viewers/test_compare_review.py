"""`compare` for review: waypoints in mission order, debounced contact, the timed reference."""

from __future__ import annotations

import numpy as np

from airobots.viewers.compare import (
    CONTACT_GAP_S,
    CONTACT_MIN_S,
    approaches_in_order,
    contact_segments,
)

PERIOD_NS = 10_000_000


def test_a_waypoint_on_the_climb_counts_only_in_its_turn() -> None:
    """Climb through (0, 0, -1) to (0, 0, -2), go to wp 1 at (1, 0, -2), come back to wp 2 at
    (0, 0, -1): wp 2 is reached on the way back, not during the climb."""
    climb = np.stack([np.zeros(100), np.zeros(100), -np.linspace(0, 2, 100)], axis=-1)
    out = np.stack([np.linspace(0, 1, 50), np.zeros(50), np.full(50, -2.0)], axis=-1)
    back = np.stack([np.linspace(1, 0, 50), np.zeros(50), np.linspace(-2, -1, 50)], axis=-1)
    pos = np.vstack([climb, out, back])
    t = np.arange(len(pos), dtype=np.int64) * PERIOD_NS
    wps = np.array([[1.0, 0.0, -2.0], [0.0, 0.0, -1.0]])
    first, second = approaches_in_order(t, pos, wps, 0.05)
    assert first.reached_ns is not None and first.reached_ns >= 140 * PERIOD_NS
    assert second.reached_ns is not None and second.reached_ns > first.reached_ns
    assert second.reached_ns >= 190 * PERIOD_NS


def test_contact_is_debounced() -> None:
    t = np.arange(1000, dtype=np.int64) * PERIOD_NS
    touching = np.zeros(1000, dtype=bool)
    touching[100:101] = True  # a one-sample brush: no contact
    touching[300:500] = True  # the slide, with a short bounce off the wall ...
    touching[500 + int(CONTACT_GAP_S * 100) - 5 : 700] = True  # ... that is merged
    touching[900 : 900 + int(CONTACT_MIN_S * 100) - 1] = True  # too short
    assert contact_segments(t, touching) == [(300, 700)]
    touching[950 : 950 + int(CONTACT_MIN_S * 100) + 1] = True  # just long enough
    assert contact_segments(t, touching)[-1] == (950, 950 + int(CONTACT_MIN_S * 100) + 1)
