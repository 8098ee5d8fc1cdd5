"""Mission references: trapezoid profiles against closed forms, contact geometry, continuity."""

from __future__ import annotations

import math

import numpy as np
import pytest

from airobots.control.ee_controller import ToolGoal
from airobots.control.sequencer import (
    ACCEL_M_S2,
    Hold,
    Move,
    Sequencer,
    ToolStatus,
    Touch,
    expand_mission,
    planned_path,
    standoff_point,
    trapezoid,
    trapezoid_duration,
)
from airobots.models.mission import ContactStep, load_mission

FREE = ToolStatus(False, 0.0)


def test_trapezoid_matches_the_closed_form() -> None:
    d, v, a = 2.0, 0.5, 0.5
    # accelerate 1 s (0.25 m), cruise 3 s (1.5 m), brake 1 s (0.25 m)
    assert trapezoid_duration(d, v, a) == pytest.approx(5.0)
    assert trapezoid(d, v, a, 0.5) == pytest.approx((0.0625, 0.25, 0.5))
    assert trapezoid(d, v, a, 2.0) == pytest.approx((0.75, 0.5, 0.0))
    assert trapezoid(d, v, a, 4.5) == pytest.approx((2.0 - 0.0625, 0.25, -0.5))
    assert trapezoid(d, v, a, 6.0) == (2.0, 0.0, 0.0)
    # short move: a triangle, peak speed sqrt(a d)
    assert trapezoid_duration(0.1, 0.5, 0.5) == pytest.approx(2 * math.sqrt(0.2))
    _, peak, _ = trapezoid(0.1, 0.5, 0.5, math.sqrt(0.2))
    assert peak == pytest.approx(math.sqrt(0.05))


def test_standoff_puts_the_tool_tip_the_gap_off_the_wall() -> None:
    step = ContactStep((3.0, -0.25, -1.2), (-1.0, 0.0, 0.0), 2.0, (0, 0.5, 0), 0.1, 1.0, 0.3)
    tip = np.array([0.335, 0.0, 0.0])
    stand = standoff_point(step, tip, 0.025)
    assert stand == pytest.approx((3.0 - 0.025 - 0.335, -0.25, -1.2))
    # a wall to the east: the vehicle faces east and the tip offset turns with it
    east = ContactStep((0.0, 3.0, -1.0), (0.0, -1.0, 0.0), 2.0, (0.5, 0, 0), 0.1, 1.0, 0.3)
    assert standoff_point(east, tip, 0.025) == pytest.approx((0.0, 3.0 - 0.36, -1.0), abs=1e-12)


def test_default_mission_expands_into_approach_touch_slide_retract() -> None:
    segs = expand_mission(load_mission(), np.array([0.335, 0, 0]), 0.025)
    phases = [s.phase for s in segs]
    assert phases.count("slide") == 1
    i = phases.index("approach")
    assert phases[i : i + 8] == [
        "approach",
        "approach",
        "touch",
        "press",
        "slide",
        "press",
        "retract",
        "retract",
    ]
    slide = segs[phases.index("slide")]
    assert isinstance(slide, Move) and slide.relative and slide.tool_goal is ToolGoal.PRESS
    assert isinstance(segs[phases.index("touch")], Touch)


def test_references_are_continuous_and_end_on_the_targets() -> None:
    segs = [
        Move((1.0, 0.0, -1.0), 0.0, 0.5, "a"),
        Hold(0.5, "a"),
        Move((0.0, 0.3, 0.0), 0.0, 0.1, "b", relative=True),
    ]
    seq = Sequencer(segs)
    seq.restart(np.array([0.0, 0.0, -1.0]), 0.0)
    last = np.array([0.0, 0.0, -1.0])
    worst_jump = 0.0
    t = 0.0
    while not seq.done and t < 30:
        sp = seq.update(0.01, FREE)
        pos = np.asarray(sp.reference.pos_ned_m)  # a 3-tuple of floats
        worst_jump = max(worst_jump, float(np.linalg.norm(pos - last)))
        last = pos
        t += 0.01
    assert seq.done
    assert last == pytest.approx([1.0, 0.3, -1.0], abs=1e-3)
    # never faster than the cruise speed: at most 0.5 m/s * 10 ms per period
    assert worst_jump <= 0.5 * 0.01 + 1e-9
    expected = (
        trapezoid_duration(1.0, 0.5, ACCEL_M_S2) + 0.5 + trapezoid_duration(0.3, 0.1, ACCEL_M_S2)
    )
    assert t == pytest.approx(expected, abs=0.05)


def test_touch_waits_for_the_force_and_then_moves_on() -> None:
    seq = Sequencer([Touch(2.0), Hold(1.0, "after")])
    seq.restart(np.zeros(3), 0.0)
    for _ in range(100):
        assert seq.update(0.01, ToolStatus(True, 1.5)).phase == "touch"  # 25 % short
    for _ in range(29):
        assert seq.update(0.01, ToolStatus(True, 1.95)).phase == "touch"
    # 0.3 s within 10 % of the goal: touched
    phases = [seq.update(0.01, ToolStatus(True, 1.95)).phase for _ in range(2)]
    assert phases[-1] == "after" and seq.index == 1


def test_planned_path_goes_up_through_every_move_and_down() -> None:
    segs = [
        Move((1.0, 0.0, -1.0), 0.0, 0.5, "a"),
        Move((0.0, 0.5, 0.0), 0.0, 0.1, "b", relative=True),
    ]
    path = planned_path(segs, np.array([0.0, 0.0, -0.25]), 0.75, land=True)
    assert path.tolist() == [
        [0.0, 0.0, -0.25],
        [0.0, 0.0, -1.0],
        [1.0, 0.0, -1.0],
        [1.0, 0.5, -1.0],
        [1.0, 0.5, -0.25],
    ]
