"""compare's REFERENCE streamed beside POSE (issue 20, a flown flight's reference): the
report equals the whole-array one to the last bit (the JSON as text) on flights with the
ground station's plan and REFERENCE packets, across many windows, with re-sent packets,
a reference that starts late and ends early, and one that is the plan itself."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest

from airobots.codecs import MState, Pose, Reference, Waypoint, Waypoints, phase_code
from airobots.log.flight import load_flight
from airobots.recorder.flight_recorder import FlightRecorder
from airobots.viewers import compare_stream
from airobots.viewers.compare import Comparison, compare_flight
from airobots.viewers.compare_stream import compare_log
from airobots.viewers.plan import load_plan

T0_NS = 1_765_000_000_000_000_000
PERIOD_NS = 10_000_000
WINDOWS_S = (60.0, 0.37, 1.3)
STEPS = 3000
LAG_NS = 3 * PERIOD_NS + 8  # a REFERENCE's log time after its POSE's


def _whole(path: Path) -> Comparison:
    flight = load_flight(path, images=False)
    return compare_flight(flight, load_plan(flight))[0]


def _text(c: Comparison) -> str:
    return json.dumps(c.as_dict(), indent=2)


def _write(
    path: Path, plan: bool = True, ref_from: int = 0, ref_to: int = STEPS, resend: int = 0
) -> Path:
    """A lockstep-like flight: the station's plan (WAYPOINTS, in) unless `plan` false, and a
    REFERENCE a period (in, LAG_NS late) from step `ref_from` to `ref_to`, a slide phase
    among others;
    every `resend`-th period's POSE and REFERENCE sent twice (a lockstep re-send)."""
    with FlightRecorder(path) as rec:
        if plan:
            wps = (
                Waypoint(0, 0.0, 0.0, 0.0, 0.0, 0.0),
                Waypoint(1, 0.0, 0.0, -1.0, 0.0, 0.0),
                Waypoint(2, 1.5, 0.0, -1.0, 0.0, 0.0),
                Waypoint(3, 1.5, 1.0, -1.0, 0.0, 0.0),
            )
            rec.record("in", Waypoints(wps, 0).pack(), time_ns=T0_NS)
        for k in range(STEPS):
            t = T0_NS + k * PERIOD_NS
            tick = k * 100
            s = k / STEPS
            x, y, z = 1.5 * s + 0.01 * math.sin(0.3 * k), 0.2 * math.sin(4 * s), -1.0
            times = 2 if resend and k % resend == 0 else 1
            for extra in range(times):
                rec.record("out", Pose(x, y, z, 0, 0, 0, tick).pack(), time_ns=t + 4 + extra)
            force = 1.5 if 1000 <= k < 1800 else 0.0
            rec.record("out", MState(0.12, 0, 0, 0, force, 0, 0, tick).pack(), time_ns=t + 6)
            if ref_from <= k < ref_to:
                phase = (
                    phase_code("slide") if 1100 <= k < 1700 else phase_code(f"waypoint {k // 700}")
                )
                ref = Reference(1.5 * s, 0.2 * math.sin(4 * s + 0.01), -1.0, 0.0, phase, tick)
                for extra in range(times):  # received 3 periods late: POSE samples wait
                    rec.record("in", ref.pack(), time_ns=t + LAG_NS + extra)
    return path


@pytest.fixture()
def streamed_only(monkeypatch: pytest.MonkeyPatch) -> None:
    def refuse(*_: object) -> None:
        raise AssertionError("the stream fell back to whole arrays")

    monkeypatch.setattr(compare_stream, "compare_flight", refuse)


@pytest.mark.parametrize("window_s", WINDOWS_S)
@pytest.mark.parametrize("kind", ["plain", "late_start", "early_end", "resent"])
def test_the_reference_streams_to_the_whole_array_report(
    tmp_path: Path, kind: str, window_s: float, streamed_only: None
) -> None:
    args = {
        "plain": {},
        "late_start": {"ref_from": 400},
        "early_end": {"ref_to": 2500},
        "resent": {"resend": 7},
    }[kind]
    path = _write(tmp_path / f"{kind}.mcap", **args)  # type: ignore[arg-type]
    expected = _whole(path)
    assert expected.error_kind == "time-aligned" and expected.timed_samples > 2000
    assert expected.slide_force is not None and expected.slide_force.samples == 600
    assert expected.plan == "ground station plan (WAYPOINTS)"
    streamed, plan = compare_log(path, window_s=window_s)
    assert _text(streamed) == _text(expected)
    assert plan is not None and plan.reference_time_ns is None  # streamed, not held


@pytest.mark.parametrize("window_s", WINDOWS_S)
def test_a_reference_that_is_the_plan_is_held_whole(
    tmp_path: Path, window_s: float, streamed_only: None
) -> None:
    path = _write(tmp_path / "no_plan.mcap", plan=False)
    expected = _whole(path)
    assert expected.plan.startswith("REFERENCE packets") and expected.timed_samples == STEPS
    streamed, plan = compare_log(path, window_s=window_s)
    assert _text(streamed) == _text(expected)
    assert plan is not None and plan.time_ns is not None and len(plan.time_ns) == STEPS
