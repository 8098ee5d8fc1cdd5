"""`airobots compare` on constructed logs: a known offset and lag of the flown path."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner
from viewer_logs import ALT_M, OFFSET_EAST_M, SPEED_MPS, write_flight

from airobots.errors import ViewerError
from airobots.log.flight import load_flight
from airobots.viewers.compare import compare_flight
from airobots.viewers.plan import load_plan
from airobots_cli.main import cli

# forces 1.00, 1.01, ..., 1.99 N: mean 1.495, population std 0.01 sqrt((100^2 - 1) / 12)
CONTACT_MEAN_N = 1.495
CONTACT_STD_N = 0.01 * math.sqrt((100**2 - 1) / 12)


@pytest.fixture(scope="module")
def logs(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    d = tmp_path_factory.mktemp("compare")
    out = {"offset": d / "offset.mcap", "lagged": d / "lagged.mcap", "bare": d / "bare.mcap"}
    write_flight(out["offset"], frames=False)
    write_flight(out["lagged"], frames=False, lag_s=0.4)
    write_flight(out["bare"], frames=False, attach_plan=False)
    return out


def test_known_offset_gives_that_error(logs: dict[str, Path]) -> None:
    flight = load_flight(logs["offset"])
    plan = load_plan(flight)
    assert plan is not None and plan.timed and plan.source == "planned_path.csv"
    c, series = compare_flight(flight, plan)
    assert c.samples == 500
    assert c.duration_s == pytest.approx(4.99)
    assert c.cross_track_max_m == pytest.approx(OFFSET_EAST_M, abs=1e-6)
    assert c.cross_track_mean_m == pytest.approx(OFFSET_EAST_M, abs=1e-6)
    assert c.timed_samples == 500
    assert c.timed_max_m == pytest.approx(OFFSET_EAST_M, abs=1e-6)
    assert c.error_kind == "time-aligned" and c.error_m == pytest.approx(OFFSET_EAST_M, abs=1e-6)
    assert c.path_length_m == pytest.approx(499 * 0.01 * SPEED_MPS, abs=1e-5)
    assert c.planned_length_m == pytest.approx(5.0 * SPEED_MPS)
    # the released waypoints (1, 0, -1) and (2, 0, -1): passed 0.2 m aside at 2 s and 4 s
    assert [w.label for w in c.waypoints] == ["wp 1", "wp 2"]
    assert [w.closest_m for w in c.waypoints] == pytest.approx([OFFSET_EAST_M] * 2, abs=1e-6)
    assert [w.closest_at_s for w in c.waypoints] == pytest.approx([2.0, 4.0], abs=1e-6)
    assert [w.reached_at_s for w in c.waypoints] == [None, None]  # never within 0.1 m
    # one contact segment, steps 300..399
    assert len(c.contact_segments) == 1
    seg = c.contact_segments[0]
    assert (seg.start_s, seg.end_s) == pytest.approx((3.0, 3.99), abs=1e-6)
    assert seg.force.mean_n == pytest.approx(CONTACT_MEAN_N, abs=1e-6)
    assert seg.force.std_n == pytest.approx(CONTACT_STD_N, abs=1e-6)
    assert c.contact.samples == 100 and c.contact.max_n == pytest.approx(1.99, abs=1e-6)
    np.testing.assert_allclose(series.cross_track_m, OFFSET_EAST_M, atol=1e-6)


def test_a_lag_shows_in_the_time_aligned_error_only(logs: dict[str, Path]) -> None:
    flight = load_flight(logs["lagged"])
    c, _ = compare_flight(flight, load_plan(flight))
    # 0.4 s late at 0.5 m/s is 0.2 m behind, on top of 0.2 m aside
    assert c.timed_max_m == pytest.approx(math.hypot(OFFSET_EAST_M, 0.4 * SPEED_MPS), abs=1e-6)
    assert c.cross_track_max_m == pytest.approx(OFFSET_EAST_M, abs=1e-6)
    assert [w.closest_at_s for w in c.waypoints] == pytest.approx([2.4, 4.4], abs=1e-6)


def test_planned_from_csv_mission_and_log(logs: dict[str, Path], tmp_path: Path) -> None:
    flight = load_flight(logs["bare"])
    # the bare log's own plan: its released waypoints from the first pose, untimed
    own = load_plan(flight)
    assert own is not None and not own.timed and own.source == "released waypoints"
    csv = tmp_path / "plan.csv"
    csv.write_text(f"t,x,y,z\n0,0,0,{-ALT_M}\n5,{5 * SPEED_MPS},0,{-ALT_M}\n", encoding="utf-8")
    c, _ = compare_flight(flight, load_plan(flight, csv))
    assert c.timed_max_m == pytest.approx(OFFSET_EAST_M, abs=1e-6)
    # the lagged flight as the plan of the on-time one: at equal times 0.2 m ahead at most
    c, _ = compare_flight(load_flight(logs["lagged"]), load_plan(flight, logs["offset"]))
    assert c.timed_max_m == pytest.approx(0.4 * SPEED_MPS, abs=1e-6)
    assert c.cross_track_max_m == pytest.approx(0.0, abs=1e-6)
    # a mission: take off 1 m from the first pose (0, 0.2, -1), then a waypoint 3 m north
    mission = tmp_path / "m.toml"
    mission.write_text(
        "takeoff_altitude_m = 1.0\nland = false\n"
        '[[step]]\nkind = "waypoint"\npos_ned_m = [3.0, 0.2, -2.0]\n',
        encoding="utf-8",
    )
    plan = load_plan(flight, mission)
    assert plan is not None
    np.testing.assert_allclose(plan.pos_ned_m, [[0, 0.2, -1], [0, 0.2, -2], [3, 0.2, -2]])
    c, _ = compare_flight(flight, plan)
    assert c.planned_length_m == pytest.approx(4.0)
    # flying level 1 m below the plan's cruise leg: 1 m off it everywhere past the climb
    assert c.cross_track_max_m == pytest.approx(1.0, abs=1e-6)


def test_cli_table_json_and_max_error(logs: dict[str, Path]) -> None:
    runner = CliRunner()
    res = runner.invoke(cli, ["compare", str(logs["offset"]), "-q"])
    assert res.exit_code == 0, res.output
    assert "time-aligned max / mean / rms (m)   0.200 / 0.200 / 0.200" in res.output
    res = runner.invoke(cli, ["compare", str(logs["offset"]), "--json", "-q"])
    report = json.loads(res.output)
    assert report["error_m"] == pytest.approx(OFFSET_EAST_M, abs=1e-6)
    assert report["contact"]["mean_n"] == pytest.approx(CONTACT_MEAN_N, abs=1e-6)
    ok = runner.invoke(cli, ["compare", str(logs["lagged"]), "--max-error", "0.3", "-q"])
    assert ok.exit_code == 0, ok.output
    bad = runner.invoke(cli, ["compare", str(logs["lagged"]), "--max-error", "0.25", "-q"])
    assert bad.exit_code == 1
    assert "0.283 m > 0.25 m" in bad.output


def test_cli_plot_writes_a_png(logs: dict[str, Path], tmp_path: Path) -> None:
    png = tmp_path / "cmp.png"
    res = CliRunner().invoke(cli, ["compare", str(logs["lagged"]), "--plot", str(png), "-q"])
    assert res.exit_code == 0, res.output
    data = png.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    width, height = int.from_bytes(data[16:20], "big"), int.from_bytes(data[20:24], "big")
    assert (width, height) == (1400, 900)


def test_no_pose_and_bad_plans_are_errors(tmp_path: Path, logs: dict[str, Path]) -> None:
    flight = load_flight(logs["bare"])
    bad = tmp_path / "plan.csv"
    bad.write_text("t,x,y\n0,1,2\n", encoding="utf-8")
    with pytest.raises(ViewerError, match="needs columns t,x,y,z"):
        load_plan(flight, bad)
    other = tmp_path / "plan.json"
    other.write_text("{}", encoding="utf-8")
    with pytest.raises(ViewerError, match=r"expected a mission \.toml, a \.csv or a \.mcap"):
        load_plan(flight, other)
    res = CliRunner().invoke(cli, ["compare", str(other)])
    assert res.exit_code == 2 and "error:" in res.output  # bad input; 1 is --max-error's


@pytest.mark.parametrize("name", ["rand.toml", "rand.csv", "rand.pcap"])
def test_undecodable_plan_files_are_viewer_errors(
    tmp_path: Path, logs: dict[str, Path], name: str
) -> None:
    flight = load_flight(logs["bare"])
    plan = tmp_path / name
    plan.write_bytes(b"\xff\xfe\x80" + bytes(range(128, 256)))
    with pytest.raises(ViewerError, match=r"rand\.(toml|csv|pcap)") as info:
        load_plan(flight, plan)
    assert "UTF-8" in str(info.value) or "expected a mission .toml" in str(info.value)


def test_cli_plot_name_is_refused_before_the_log_is_read(
    logs: dict[str, Path], tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    import airobots.viewers.compare as compare_module

    def never(*_args: object) -> None:
        raise AssertionError("the comparison ran before the figure name was checked")

    monkeypatch.setattr(compare_module, "compare_flight", never)
    txt = tmp_path / "out.txt"
    res = CliRunner().invoke(cli, ["compare", str(logs["lagged"]), "--plot", str(txt), "-q"])
    assert res.exit_code == 2, res.output
    assert f"'{txt}'" in res.output and "partial" not in res.output
    assert not txt.exists() and not list(tmp_path.glob("out*"))
