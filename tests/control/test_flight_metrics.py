"""The demo's figures against hand-made flights."""

from __future__ import annotations

import numpy as np
import pytest

from airobots.control.flight_log import planned_path_csv
from airobots.control.metrics import hold_error_m, settling_time_s, summarize

MS = 1_000_000


def test_settling_time_is_the_last_exit_from_the_band() -> None:
    t = np.arange(0, 100) * 10 * MS
    v = np.ones(100)
    v[:30] = 0.0  # far off for 0.3 s
    v[40] = 0.9  # one excursion at 0.4 s
    assert settling_time_s(t, v, 1.0, 0.05, 0) == pytest.approx(0.41)
    assert settling_time_s(t, v, 1.0, 0.05, 500 * MS) == 0.0
    v[-1] = 0.0  # still outside at the end: never settled
    assert settling_time_s(t, v, 1.0, 0.05, 0) == float("inf")


def test_hold_error_is_the_worst_distance() -> None:
    p = np.array([[0, 0, -1.0], [0.01, 0, -1.0], [0, -0.02, -1.0]])
    assert hold_error_m(p, (0, 0, -1.0)) == pytest.approx(0.02)


def test_summary_of_a_square_flight() -> None:
    # plan: up 1 m, 1 m north, down; flown 3 cm east of it all along the top
    t = np.arange(0, 400) * 10 * MS
    z = np.concatenate(
        [np.linspace(-0.25, -1.25, 100), np.full(200, -1.25), np.linspace(-1.25, -0.25, 100)]
    )
    x = np.concatenate([np.zeros(100), np.linspace(0, 1, 200), np.ones(100)])
    y = np.concatenate([np.zeros(100), np.full(200, 0.03), np.zeros(100)])
    pos = np.stack([x, y, z], axis=-1)
    plan = [[0, 0, -0.25], [0, 0, -1.25], [1, 0, -1.25], [1, 0, -0.25]]
    force = np.zeros(400)
    sliding = np.zeros(400, dtype=bool)
    sliding[150:250] = True
    force[150:250] = np.where(np.arange(100) % 2, 1.9, 2.1)
    s = summarize(t, pos, plan, [[0.5, 0, -1.25]], force, sliding, -0.25)
    assert s.max_path_deviation_m == pytest.approx(0.03, abs=1e-9)
    assert s.waypoint_errors_m[0] == pytest.approx(0.03, abs=1e-3)  # samples 5 mm apart
    assert s.slide_force.mean_n == pytest.approx(2.0)
    assert s.slide_force.std_n == pytest.approx(0.1)
    assert s.slide_force.lost_samples == 0
    # airborne from 2 cm above the landed height on the way up to the same on the way down
    assert 3.5 < s.flight_time_s < 4.0


def test_plan_attachment_is_an_untimed_csv() -> None:
    text = planned_path_csv([[0, 0, -0.25], [1, 2, -3]]).decode()
    assert text.splitlines() == [
        "t,x,y,z",
        ",0.000000,0.000000,-0.250000",
        ",1.000000,2.000000,-3.000000",
    ]
